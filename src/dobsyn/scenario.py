"""The ``[simulation]`` scenario: exogenous signals, horizon, step, noise and limits.

A model-layer type: config builds it, the simulator and the convex engine's time-domain
objective read it, nothing here simulates.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

__all__ = ["Signal", "Scenario", "evaluate", "settled_horizon", "SETTLE"]

#: a horizon reaches this many (delay + slowest time constant) past the last event
SETTLE = 10.0


@dataclass(frozen=True)
class Signal:
    """One exogenous signal: ``step``, ``ramp``, ``sine`` or ``array`` (summed in lists)."""

    type: str
    time: float = 0.0
    value: float = 0.0       #: step height
    slope: float = 0.0       #: ramp slope per second
    amplitude: float = 0.0   #: sine amplitude
    frequency: float = 0.0   #: sine frequency, rad/s
    phase: float = 0.0       #: sine phase, rad
    t: tuple = ()            #: array sample times (increasing)
    values: tuple = ()       #: array values, linearly interpolated, held after the end

    def __call__(self, t: np.ndarray) -> np.ndarray:
        on = t >= self.time
        if self.type == "step":
            return np.where(on, self.value, 0.0)
        if self.type == "ramp":
            return np.where(on, self.slope * (t - self.time), 0.0)
        if self.type == "sine":
            return np.where(on, self.amplitude * np.sin(self.frequency * (t - self.time)
                                                         + self.phase), 0.0)
        return np.interp(t, np.asarray(self.t), np.asarray(self.values), left=0.0)


def evaluate(signals: Sequence[Signal], t: np.ndarray) -> np.ndarray:
    """The sum of ``signals`` sampled at ``t``.

    Parameters
    ----------
    signals : sequence of Signal
        Steps, ramps, sines and arrays (each zero before its start).
    t : numpy.ndarray
        Times in seconds.

    Returns
    -------
    numpy.ndarray
        ``sum_i signals[i](t)``; zeros for no signal.
    """
    out = np.zeros_like(t)
    for s in signals:
        out = out + s(t)
    return out


@dataclass(frozen=True)
class Scenario:
    """``[simulation]``: horizon, step, signals, noise, optional digital DOB and saturation."""

    t_final: float = 30.0
    dt: float = 0.001
    sample_time: float | None = None
    reference: tuple[Signal, ...] = ()
    disturbance: tuple[Signal, ...] = (Signal("step", time=1.0, value=1.0),)
    noise_std: float = 0.0
    noise_seed: int = 0
    u_min: float = -math.inf
    u_max: float = math.inf
    samples: int = 200
    seed: int = 0
    tolerance: float | None = None   #: asked relative accuracy (dobsyn.simulate.accurate_scenario)

    @property
    def steps(self) -> int:
        return int(round(self.t_final / self.dt))

    def time(self) -> np.ndarray:
        return np.arange(self.steps + 1) * self.dt

    @property
    def disturbance_start(self) -> float:
        return min((s.time for s in self.disturbance), default=0.0)


def settled_horizon(plant, signals: Sequence[Signal], at_least: float) -> float:
    """``max(at_least, t_last + SETTLE (tau + T_max))``: long enough for the loop to settle
    after the last event of ``signals`` (a horizon that ends before it rewards a slow loop,
    and a response still moving reads as not settled).

    Parameters
    ----------
    plant : DelayPlant
        Its delay ``tau`` and slowest time constant ``T_max = max 1/|p|`` over its poles.
    signals : sequence of Signal
        The events (their ``time``).
    at_least : float
        The shortest horizon returned, in seconds.

    Returns
    -------
    float
        Seconds.
    """
    slow = plant.delay + (float(np.max(1.0 / np.abs(plant.poles))) if plant.order else 0.0)
    last = max([s.time for s in signals] + [0.0])
    return max(at_least, last + SETTLE * slow)
