"""How accurate a simulation's step is: step doubling on the nominal loop (Richardson), and
the step halved until a tolerance is met."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ..loop import LoopFilters
from ..plant import DelayPlant
from ..scenario import Scenario
from .assemble import simulate_members

__all__ = ["Accuracy", "MAX_HALVINGS", "estimate_error", "accurate_scenario"]


@dataclass(frozen=True)
class Accuracy:
    """The estimated error of a simulation (:func:`estimate_error`), and what was asked.

    Attributes
    ----------
    dt : float
        The step simulated with.
    estimated_error : float
        ``max_t |y_dt - y|`` of the nominal loop over its peak ``|y|``, estimated.
    tolerance : float or None
        ``[simulation] tolerance``, if given.
    halvings : int
        How many times dt was halved to meet it.
    """

    dt: float
    estimated_error: float
    tolerance: float | None = None
    halvings: int = 0

    @property
    def met(self) -> bool | None:
        """Whether the estimate is within the tolerance (None when none was asked)."""
        return None if self.tolerance is None else self.estimated_error <= self.tolerance

    def to_dict(self) -> dict:
        """simulation.json's ``accuracy``."""
        return {"dt": self.dt, "estimated_error": self.estimated_error,
                "tolerance": self.tolerance, "met": self.met, "halvings": self.halvings,
                "method": "step doubling on the nominal loop (Richardson, error O(dt^2))"}


MAX_HALVINGS = 6   #: at most dt/64 when a tolerance asks for more accuracy


def estimate_error(filters: LoopFilters, nominal: DelayPlant, sc: Scenario) -> float:
    """Relative error of the nominal loop's output at ``sc.dt``, by step doubling.

    The rational blocks are advanced exactly for inputs linear between samples, so the
    error of a smooth run is ``C dt^2`` (first-order hold; the delays are exact).  With
    ``y_h`` the output at step h, ``y_dt - y_{dt/2} = (3/4) C dt^2`` on the common samples,
    hence ``err(dt) ~ (4/3) max |y_dt - y_{dt/2}|`` (Richardson extrapolation).  The noise
    is left out: its samples are a model of the sensor, not a numerical error.

    Parameters
    ----------
    filters : LoopFilters
        The loop's filters.
    nominal : DelayPlant
        The plant of the estimate.
    sc : Scenario
        The scenario (dt, horizon, signals, digital mode, limits).

    Returns
    -------
    float
        The estimated ``max |y_dt - y| / max |y|``; 0 for a zero response.

    References
    ----------
    L. F. Richardson, "The deferred approach to the limit", Phil. Trans. R. Soc. A 226, 1927.
    """
    return _richardson(_nominal_output(filters, nominal, sc, sc.dt),
                       _nominal_output(filters, nominal, sc, sc.dt / 2))


def _nominal_output(filters: LoopFilters, nominal: DelayPlant, sc: Scenario, dt: float
                    ) -> np.ndarray:
    """The nominal loop's output in ``sc`` at step ``dt``, noise off."""
    return simulate_members([nominal], filters, dataclasses.replace(sc, noise_std=0.0, dt=dt))[0][0]


def _richardson(coarse: np.ndarray, fine: np.ndarray) -> float:
    """``(4/3) max |coarse - fine| / max |fine|`` on the common samples (fine at half the step)."""
    fine = fine[::2]
    n = min(coarse.size, fine.size)
    peak = float(np.max(np.abs(fine[:n])))
    return 4.0 / 3.0 * float(np.max(np.abs(coarse[:n] - fine[:n]))) / peak if peak > 0 else 0.0


def accurate_scenario(filters: LoopFilters, nominal: DelayPlant, sc: Scenario
                      ) -> tuple[Scenario, Accuracy]:
    """``sc`` with dt halved until :func:`estimate_error` meets ``sc.tolerance`` (at most
    :data:`MAX_HALVINGS` times); without a tolerance, ``sc`` and its estimate.

    Parameters
    ----------
    filters : LoopFilters
        The loop's filters.
    nominal : DelayPlant
        The nominal plant.
    sc : Scenario
        The scenario; ``sc.tolerance`` the asked relative accuracy.

    Returns
    -------
    scenario : Scenario
        The scenario to simulate (its dt the accepted step).
    accuracy : Accuracy
        The estimate at that step.
    """
    coarse = _nominal_output(filters, nominal, sc, sc.dt)
    fine = _nominal_output(filters, nominal, sc, sc.dt / 2)
    err, k = _richardson(coarse, fine), 0
    while sc.tolerance is not None and err > sc.tolerance and k < MAX_HALVINGS:
        # the last fine run is the next coarse one
        sc = dataclasses.replace(sc, dt=sc.dt / 2)
        coarse, fine = fine, _nominal_output(filters, nominal, sc, sc.dt / 2)
        err, k = _richardson(coarse, fine), k + 1
    return sc, Accuracy(sc.dt, err, sc.tolerance, k)
