"""The ``[simulation]`` scenario: exogenous signals, horizon, step, noise and limits.

A model-layer type: config builds it, the simulator and the convex engine's time-domain
objective read it, nothing here simulates.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from .plant import DelayPlant

__all__ = ["Signal", "Scenario", "evaluate", "settled_horizon", "saturation_notes",
           "response_time", "time_scales",
           "default_step", "default_event_time", "SETTLE", "STEPS_PER_SCALE", "RESOLVED",
           "DEFAULT_TOLERANCE", "STEP_BUDGET", "SETTLED", "HORIZON_DOUBLINGS", "SETTLE_STEPS",
           "settles", "doubled", "next_horizon"]

#: a horizon reaches this many response times (delay + decay time constants) past the last event
SETTLE = 10.0
#: the default step resolves the fastest relevant time scale in this many steps
STEPS_PER_SCALE = 100
#: time scales shorter than this fraction of the slowest are not resolved by the default step
#: (the exact discretization integrates them; only the signals' interpolation sees dt)
RESOLVED = 1e-3
#: relative accuracy (docs/method.md Eq. 22) a step chosen by dobsyn is checked against
DEFAULT_TOLERANCE = 1e-3
#: most time steps per member of a run at defaults; a longer one is coarsened, and says so
STEP_BUDGET = 2_000_000
#: a run has settled when ``|e|`` over the second half of its time after the first event
#: stays at or below this fraction of its peak (docs/method.md Eq. 25)
SETTLED = 1e-3
#: the most times a horizon is doubled for a loop to settle (32x the plant's horizon)
HORIZON_DOUBLINGS = 5
#: most time steps per member a horizon is doubled to (ten default budgets: a servo at
#: microsecond steps needs more than one budget to show that it settles)
SETTLE_STEPS = 20_000_000


@dataclass(frozen=True)
class Signal:
    """One exogenous signal: ``step``, ``ramp``, ``sine`` or ``array`` (summed in lists).

    Attributes
    ----------
    type : str
        ``"step"``, ``"ramp"``, ``"sine"`` or ``"array"``.
    time : float
        Onset (the signal is 0 before it).
    value : float
        Step height.
    slope : float
        Ramp slope per second.
    amplitude : float
        Sine amplitude.
    frequency : float
        Sine frequency, rad/s.
    phase : float
        Sine phase, rad.
    t : tuple
        Array sample times (increasing).
    values : tuple
        Array values, linearly interpolated, held after the end.

    Examples
    --------
    A unit step at t = 1, evaluated on a grid:

    >>> import numpy as np, dobsyn
    >>> from dobsyn.scenario import evaluate
    >>> evaluate([dobsyn.Signal("step", time=1.0, value=2.0)], np.array([0.0, 1.0, 2.0])).tolist()
    [0.0, 2.0, 2.0]
    """

    type: str
    time: float = 0.0
    value: float = 0.0
    slope: float = 0.0
    amplitude: float = 0.0
    frequency: float = 0.0
    phase: float = 0.0
    t: tuple = ()
    values: tuple = ()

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
        Times, in the model's time unit.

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
    """``[simulation]``: horizon, step, signals, noise, optional digital DOB and saturation.

    Attributes
    ----------
    t_final : float
        Horizon.
    dt : float
        Simulation step.
    sample_time : float or None
        The digital DOB's sample time (None: the continuous DOB).
    reference : tuple[Signal, ...]
        Reference signals (summed).
    disturbance : tuple[Signal, ...]
        Input-disturbance signals (summed).
    noise_std : float
        Standard deviation of the measurement noise.
    noise_seed : int
        Its seed (one stream per member).
    u_min : float
        Lower command limit.
    u_max : float
        Upper command limit.
    samples : int
        Random members of a Monte Carlo run besides the nominal and corners.
    seed : int
        Their seed.
    tolerance : float or None
        Asked relative accuracy (simulation.accurate_scenario).
    dt_reason : str
        Why this dt (the rule of :func:`default_step`).
    horizon_reason : str
        Why this t_final (:func:`settled_horizon`).

    Examples
    --------
    A load step at t = 1 on a 10 s run at 10 ms:

    >>> import dobsyn
    >>> sc = dobsyn.Scenario(t_final=10.0, dt=0.01,
    ...                      disturbance=(dobsyn.Signal("step", time=1.0, value=1.0),))
    >>> sc.steps
    1000
    """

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
    tolerance: float | None = None
    dt_reason: str = "given"
    horizon_reason: str = "given"

    @property
    def steps(self) -> int:
        """Time steps of the run, ``t_final/dt``."""
        return int(round(self.t_final / self.dt))

    def time(self) -> np.ndarray:
        """The run's time grid, ``0, dt, ..., t_final``."""
        return np.arange(self.steps + 1) * self.dt

    @property
    def disturbance_start(self) -> float:
        """When the first disturbance event comes (0 without one)."""
        return min((s.time for s in self.disturbance), default=0.0)


def settles(sc: Scenario) -> bool:
    """Whether the error of ``sc`` goes to rest, so that a horizon can be checked for it: no
    measurement noise, and every signal a step or an array (held after its end); a ramp or a
    sine leaves an error that a longer horizon only repeats.

    Parameters
    ----------
    sc : Scenario
        The scenario.

    Returns
    -------
    bool
        True when the settling of its runs can be judged.
    """
    return sc.noise_std == 0 and all(s.type in ("step", "array")
                                     for s in (*sc.disturbance, *sc.reference))


def doubled(sc: Scenario) -> Scenario:
    """``sc`` with twice the time after its first event, the same step (docs/method.md
    Eq. 25: a loop that has not settled is judged again on this horizon).

    Parameters
    ----------
    sc : Scenario
        The scenario.

    Returns
    -------
    Scenario
        ``t_final = t0 + 2 (t_final - t0)``, ``t0`` the first disturbance onset.
    """
    t0 = min(sc.disturbance_start, sc.t_final)
    return dataclasses.replace(sc, t_final=t0 + 2 * (sc.t_final - t0),
                               horizon_reason=sc.horizon_reason + ", doubled to settle")


def next_horizon(sc: Scenario, late_fraction: float, doublings: int) -> Scenario | None:
    """The scenario a run of ``sc`` is judged on again (:func:`doubled`), or None when it has
    settled (``late_fraction <= SETTLED``, docs/method.md Eq. 25), cannot settle
    (:func:`settles`), has been doubled :data:`HORIZON_DOUBLINGS` times or would pass
    :data:`SETTLE_STEPS` steps a member: the one rule every settled figure follows.

    Parameters
    ----------
    sc : Scenario
        The scenario just run.
    late_fraction : float
        Its runs' largest ``|e|`` over the second half of the time after the first event,
        over their peaks.
    doublings : int
        How many times ``sc`` is already the doubled horizon.

    Returns
    -------
    Scenario or None
        The doubled scenario, or None to stop.
    """
    if late_fraction <= SETTLED or not settles(sc) or doublings >= HORIZON_DOUBLINGS:
        return None
    nxt = doubled(sc)
    return None if nxt.steps > SETTLE_STEPS else nxt


def response_time(plant: DelayPlant) -> float:
    """``tau + sum_k 1/|Re p_k|`` over the real poles and one pole of each complex pair: the
    delay plus the decay time constants of the modes, the time the plant takes to respond (a
    chain of n lags takes the sum of their time constants, its mean residence time; a
    lightly damped pair's envelope decays as ``e^{-zeta w_n t}``); 0 for a static,
    delay-free plant (docs/method.md Eq. 23). An integrator has no decay of its own: each
    adds the time of the rest once more, as a loop around it at a similar speed settles
    (``(1 + m)`` times that of the rest for ``m`` integrators).

    Parameters
    ----------
    plant : DelayPlant
        The plant.

    Returns
    -------
    float
        In the model's time unit.
    """
    return (1 + plant.integrators) * plant.rest_time


def saturation_notes(plant: DelayPlant, sc: Scenario) -> list[str]:
    """What actuator limits do to an integrating or unstable plant's DOB loop, one line each
    (none for a stable plant or without limits).

    At rest the plant's input must cancel a constant load ``d`` exactly (the integrator turns
    any remainder into a ramp): with the steps' final load outside ``[u_min, u_max]`` the output
    drifts whatever the controller. Inside the range an integrating plant's loop comes back:
    the stable realisation (docs/method.md Eq. 30) feeds the output back at DC, so what the
    integrator gathered while the actuator sat at its limit is removed (docs/simulation.md).
    An unstable plant's does not come back past a load well inside the range.

    Parameters
    ----------
    plant : DelayPlant
        The nominal plant.
    sc : Scenario
        Its saturation and disturbance steps.

    Returns
    -------
    list of str
        The notes.
    """
    unstable = plant.unstable_poles.size > 0
    if not (plant.integrators or unstable) or not (math.isfinite(sc.u_min)
                                                    or math.isfinite(sc.u_max)):
        return []
    kind = "an unstable" if unstable else "an integrating"
    load = sum(x.value for x in sc.disturbance if x.type == "step")
    if not sc.u_min < -load < sc.u_max:
        return [f"the load {load:g} needs u = {-load:g} at rest, outside the actuator range "
                f"[{sc.u_min:g}, {sc.u_max:g}]: {kind} plant's output drifts after it, "
                "whatever the controller"]
    if unstable:
        return ["an unstable plant with actuator limits: while the command sits at a limit "
                "the unstable mode grows on the range left over, and past a load well inside "
                "the range the loop does not come back (the reactor e^(-0.4s)/(s-1) at +-1.5 "
                "recovers from a step load of 0.85, not from 0.9; docs/simulation.md)"]
    return []


def settled_horizon(plant: DelayPlant, signals: Sequence[Signal], at_least: float) -> float:
    """``max(at_least, t_last + SETTLE T_r)``, ``T_r`` the :func:`response_time`: long enough
    for the loop to settle after the last event of ``signals`` (a horizon that ends before
    it rewards a slow loop, and a response still moving reads as not settled).

    Parameters
    ----------
    plant : DelayPlant
        The plant (its :func:`response_time`).
    signals : sequence of Signal
        The events (their ``time``).
    at_least : float
        The shortest horizon returned.

    Returns
    -------
    float
        In the model's time unit.
    """
    last = max([s.time for s in signals] + [0.0])
    return max(at_least, last + SETTLE * response_time(plant))


def time_scales(plant: DelayPlant, signals: Sequence[Signal] = (), time_unit: str = "s"
                ) -> list[tuple[float, str]]:
    """The time scales a run must resolve: the dead time (unless numerically none), the time
    constants ``1/|p|`` of the poles and ``1/|z|`` of the zeros, ``1/w`` of each sine signal;
    those but the delay below :data:`RESOLVED` x :func:`response_time` are dropped (a pole a
    thousand times faster than the plant's response is integrated exactly and leaves no
    trace at dt).

    Parameters
    ----------
    plant : DelayPlant
        The nominal plant.
    signals : sequence of Signal, optional
        The scenario's signals (their sine frequencies).
    time_unit : str, optional
        The model's time unit, for the words.

    Returns
    -------
    list of (float, str)
        Each time scale (in the model's time unit) and what it is, fastest first.
    """
    u = time_unit
    delay = [] if plant.delay_free else [(plant.delay, f"the {plant.delay:.3g} {u} dead time")]
    out = [(1.0 / abs(p), f"the time constant 1/|p| = {1.0 / abs(p):.3g} {u}")
           for p in plant.poles if abs(p) > 0]
    out += [(1.0 / abs(z), f"the zero's 1/|z| = {1.0 / abs(z):.3g} {u}")
            for z in plant.zeros if abs(z) > 0]
    out += [(1.0 / s.frequency, f"the {s.frequency:.3g} rad/{u} sine's 1/w")
            for s in signals if s.type == "sine" and s.frequency > 0]
    floor = RESOLVED * response_time(plant)
    return sorted(delay + [x for x in out if x[0] >= floor])   # the delay always counts


def default_step(plant: DelayPlant, signals: Sequence[Signal] = (),
                 sample_time: float | None = None,
                 time_unit: str = "s") -> tuple[float, str]:
    """The step of a run when none is given: the fastest of :func:`time_scales` over
    :data:`STEPS_PER_SCALE`, then the largest whole fraction of the sample time at or below it
    (a digital DOB's sample time must be a whole number of steps), docs/method.md Eq. 24.
    Its accuracy is checked after the design by step doubling (docs/method.md Eq. 22).

    Parameters
    ----------
    plant : DelayPlant
        The nominal plant.
    signals : sequence of Signal, optional
        The scenario's signals.
    sample_time : float, optional
        The digital DOB's sample time.
    time_unit : str, optional
        The model's time unit, for the words.

    Returns
    -------
    dt : float
        In the model's time unit.
    reason : str
        The rule, in words (``"1/100 of the 600 s dead time"``).
    """
    scales = time_scales(plant, signals, time_unit)
    if not scales:
        dt, why = 1e-3, "1 ms: the plant has no time scale (static, no delay)"
    else:
        fast, what = scales[0]
        dt, why = fast / STEPS_PER_SCALE, f"1/{STEPS_PER_SCALE} of {what}"
    if sample_time is not None:
        n = max(1, math.ceil(sample_time / dt - 1e-9))
        dt, why = sample_time / n, why + (f", as 1/{n} of the {sample_time:.3g} {time_unit} "
                                          "sample time")
    return dt, why


def default_event_time(plant: DelayPlant) -> float:
    """When the default disturbance step comes: a round tenth of :func:`response_time` (a
    power of ten), 1 s for a plant without one.  The response from rest does not depend on it.

    Parameters
    ----------
    plant : DelayPlant
        The nominal plant.

    Returns
    -------
    float
        In the model's time unit.
    """
    slow = response_time(plant)
    return 10.0 ** math.floor(math.log10(slow / 10.0)) if slow > 0 else 1.0
