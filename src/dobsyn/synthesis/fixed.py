"""The fixed-form DOB ``Q = A(s)/(lam s + 1)^rho`` at the limits the user set.

The allpass-corrected textbook filter (docs/method.md section 12): ``Q = A Gr`` with
``Gr = 1/(lam s + 1)^rho`` and ``R = 1``, so it is a ``Q = A Gr R`` design like the others and
shares their realization and certificates.  Its one knob lam is bounded below by the same
exact limits as every engine, checked on a frequency grid with every sampled member:

* ``max_p max_w |Delta_p(jw) Q(jw)| <= rs_target`` (R3 on the members themselves),
* ``max_w |Q Pn^{-1}(jw)| <= noise_gain`` (R4), and
* ``max_w |1 - Q'(jw)| <= ms`` (the nominal sensitivity peak).

On a stable or integrating plant all three fall as lam grows (a slower Q), so the smallest
admissible lam is found by bisection in log lam (on an unstable plant, where the
interpolation at the pole makes a slow Q peak, a scan finds the window of admissible lam
first: :func:`~dobsyn.search.smallest_passing`); which lam is best for the disturbance
scenario is decided by the caller, who can simulate (:func:`dobsyn.design.design`).

:func:`lead_form` adds one lead-lag ``R = (alpha s + 1)/(gamma s + 1)``, which keeps the
relative degree: ``alpha = lam`` gives ``A/((lam s + 1)^(rho-1) (gamma s + 1))``, the rho
time constants no longer equal (on a delay-dominant plant one slow pole and fast ones that
only make ``Q Pn^{-1}`` proper), and ``alpha = gamma`` the plain form.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar

import control
import numpy as np

from ..errors import InfeasibleError
from ..family import envelope
from ..loop import QFilter, sensitivity
from ..lti import characteristic_band, frequency_grid, hinf_norm, rolloff_filter
from ..plant import DelayPlant
from ..search import SCAN_POINTS, smallest_passing
from . import EngineResult

__all__ = ["FixedResult", "fixed_form", "lead_form", "limit_figures", "admissible",
           "smallest_admissible_lam",
           "LIMIT_GRID_POINTS"]

LIMIT_GRID_POINTS = 3000   #: grid of the limit checks (the certificates refine afterwards)


@dataclass(frozen=True, kw_only=True)
class FixedResult(EngineResult):
    """A fixed-form design, ``Q = A/(lam s + 1)^rho`` times the lead-lag R when it won, in
    the fields of :class:`~dobsyn.synthesis.EngineResult` (``rolloff`` is
    ``1/(lam s + 1)^rho``; no bandwidth, H-infinity level or Padé order; ``full_order`` 0
    for R = 1, 1 with a lead-lag) and its own.

    Attributes
    ----------
    lam : float
        The form's time constant.
    rs_margin : float
        ``max_p max_w |Delta_p Q'|`` on the grid.
    noise_gain : float
        ``||Q Pn^-1||_inf``.
    sensitivity_peak : float
        ``max_w |1 - Q'|`` on the grid.
    lead : tuple or None
        ``(alpha, gamma)`` of ``R = (alpha s + 1)/(gamma s + 1)``, if any.
    """

    #: the engine's name in design.json and summaries (one of :data:`dobsyn.engines.ENGINES`)
    engine: ClassVar[str] = "fixed"
    lam: float
    rs_margin: float
    noise_gain: float
    sensitivity_peak: float
    lead: tuple | None = None

    #: what stops a design of this engine when no user limit binds (the summary's words)
    stopped_by: ClassVar[str] = ("the fixed form's time constants (their least IAE is inside "
                                 "the limits)")

    def describe(self, time_unit: str = "s") -> str:
        """The summary's words for this Q's engine: lam, and the lead-lag if any.

        Parameters
        ----------
        time_unit : str
            The model's time unit, which lam, alpha and gamma are in.

        Returns
        -------
        str
            The words.
        """
        lead, u = self.lead, time_unit
        return f"fixed form A/(lam s + 1)^rho, lam = {self.lam:.4g} {u}" + (
            f", lead-lag (alpha s + 1)/(gamma s + 1), alpha = {lead[0]:.4g} {u}, "
            f"gamma = {lead[1]:.4g} {u}" if lead else "")


def fixed_form(plant: DelayPlant, lam: float, members: Sequence[DelayPlant],
               w: np.ndarray | None = None, env: np.ndarray | None = None) -> FixedResult:
    """``Q = A/(lam s + 1)^rho`` with its three limit figures (module docstring).

    Parameters
    ----------
    plant : DelayPlant
        The nominal plant.
    lam : float
        The filter time constant.
    members : sequence of DelayPlant
        The members the RS margin is measured on.
    w : numpy.ndarray, optional
        Frequency grid (default over the plant's roots).
    env : numpy.ndarray, optional
        The members' envelope on ``w`` when already known.

    Returns
    -------
    FixedResult
        The filter and its ``rs_margin``, ``noise_gain`` and ``sensitivity_peak``.
    """
    rho = max(plant.relative_degree, 1)
    gr = rolloff_filter(lam, rho)
    qf = QFilter.from_structure(plant, gr, control.tf([1.0], [1.0]), lag=lam)
    fig = limit_figures(plant, qf, members, w, env)
    return FixedResult(qfilter=qf, rolloff=gr, lam=float(lam), **fig)


def lead_form(plant: DelayPlant, lam: float, alpha: float, gamma: float,
              members: Sequence[DelayPlant], w: np.ndarray | None = None,
              env: np.ndarray | None = None) -> FixedResult:
    """``Q = A/(lam s + 1)^rho (alpha s + 1)/(gamma s + 1)`` with its three limit figures
    (module docstring).

    Parameters
    ----------
    plant : DelayPlant
        The nominal plant.
    lam : float
        The roll-off time constant.
    alpha, gamma : float
        The lead-lag's zero and pole time constants.
    members : sequence of DelayPlant
        The members the RS margin is measured on.
    w : numpy.ndarray, optional
        Frequency grid (default over the plant's roots).
    env : numpy.ndarray, optional
        The members' envelope on ``w`` when already known.

    Returns
    -------
    FixedResult
        The filter and its figures, ``lead = (alpha, gamma)``.
    """
    rho = max(plant.relative_degree, 1)
    gr = rolloff_filter(lam, rho)
    qf = QFilter.from_structure(plant, gr, control.tf([alpha, 1.0], [gamma, 1.0]), lag=lam)
    fig = limit_figures(plant, qf, members, w, env)
    return FixedResult(qfilter=qf, rolloff=gr, lam=float(lam), **fig, full_order=1,
                       lead=(float(alpha), float(gamma)))


def limit_figures(plant: DelayPlant, qf: QFilter, members: Sequence[DelayPlant],
                  w: np.ndarray | None = None, env: np.ndarray | None = None) -> dict:
    """The three limit figures of any Q (module docstring): ``rs_margin`` (members),
    ``noise_gain`` (exact norm) and ``sensitivity_peak``.

    Parameters
    ----------
    plant : DelayPlant
        The nominal plant.
    qf : QFilter
        The filter.
    members : sequence of DelayPlant
        The members of ``max_w max_p |Delta_p Q'|``.
    w : numpy.ndarray, optional
        Frequency grid (default a grid over the plant's and Q's roots).
    env : numpy.ndarray, optional
        The members' envelope ``max_p |Delta_p|`` on ``w`` when already known.

    Returns
    -------
    dict
        ``{"rs_margin", "noise_gain", "sensitivity_peak"}``.
    """
    w = frequency_grid(characteristic_band(plant, qf), LIMIT_GRID_POINTS) if w is None else w
    env = envelope(plant, members, w) if env is None else env
    return {"rs_margin": float(np.max(np.abs(qf.q_resp(w)) * env)),
            "noise_gain": hinf_norm(qf.q_over_pn_factors),
            "sensitivity_peak": float(np.max(np.abs(sensitivity(qf, w))))}


def admissible(r: FixedResult, rs_target: float, noise_gain: float, ms: float) -> bool:
    """Whether a fixed form meets the three limits on its grid.

    Parameters
    ----------
    r : FixedResult
        The form.
    rs_target, noise_gain, ms : float
        The limits.

    Returns
    -------
    bool
        Each figure at or below its limit.
    """
    return r.rs_margin <= rs_target and r.noise_gain <= noise_gain and r.sensitivity_peak <= ms


def smallest_admissible_lam(plant: DelayPlant, members: Sequence[DelayPlant], rs_target: float,
                            noise_gain: float, ms: float, iters: int = 30) -> FixedResult:
    """The fastest fixed form within every limit (bisection in log lam on a fixed grid).

    Parameters
    ----------
    plant : DelayPlant
        The nominal plant.
    members : sequence of DelayPlant
        The members of the RS margin.
    rs_target, noise_gain, ms : float
        The limits.
    iters : int, optional
        Bisection steps.

    Returns
    -------
    FixedResult
        The smallest admissible lam's filter.

    Raises
    ------
    InfeasibleError
        Naming the limit when even a very slow filter fails.
    """
    lo, hi = 1e-4 / plant.fastest_scale, 1e4 / plant.fastest_scale
    w = frequency_grid(characteristic_band(plant), LIMIT_GRID_POINTS)
    env = envelope(plant, members, w)   # the members do not move with lam: once
    best, found = smallest_passing(lambda lam: fixed_form(plant, lam, members, w, env),
                                   lambda r: admissible(r, rs_target, noise_gain, ms), lo, hi,
                                   iters, 1.002, SCAN_POINTS if plant.unstable_poles.size else 0)
    if not found and plant.unstable_poles.size:
        raise InfeasibleError(
            f"fixed form: no lam from {lo:.3g} to {hi:.3g} (time units) meets every limit (the "
            "interpolation at the unstable pole makes a slow form peak; at the largest: rs "
            f"{best.rs_margin:.3g} vs rs_target {rs_target:g}, noise gain {best.noise_gain:.3g} "
            f"vs {noise_gain:g}, sensitivity peak {best.sensitivity_peak:.3g} vs ms {ms:g})")
    if not found:
        raise InfeasibleError(
            f"fixed form: even lam = {hi:.3g} (time units) misses a limit "
            f"(rs {best.rs_margin:.3g} vs rs_target {rs_target:g}, noise gain "
            f"{best.noise_gain:.3g} vs {noise_gain:g}, sensitivity peak "
            f"{best.sensitivity_peak:.3g} vs ms {ms:g})")
    return best


