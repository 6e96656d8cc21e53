"""The fixed-form DOB ``Q = A(s)/(lam s + 1)^rho`` at the limits the user set.

The allpass-corrected textbook filter (docs/method.md section 12): ``Q = A Gr`` with
``Gr = 1/(lam s + 1)^rho`` and ``R = 1``, so it is a ``Q = A Gr R`` design like the others and
shares their realisation and certificates.  Its one knob lam is bounded below by the same
exact limits as every engine, checked on a frequency grid with every sampled member:

* ``max_p max_w |Delta_p(jw) Q(jw)| <= rs_target`` (R3 on the members themselves),
* ``max_w |Q Pn^{-1}(jw)| <= noise_gain`` (R4), and
* ``max_w |1 - Q'(jw)| <= ms`` (the nominal sensitivity peak).

All three fall as lam grows (a slower Q), so the smallest admissible lam is found by
bisection in log lam; which lam is best for the disturbance scenario is decided by the
caller, who can simulate (:func:`dobsyn.design.design`).

:func:`lead_form` adds one lead-lag ``R = (alpha s + 1)/(gamma s + 1)``, which keeps the
relative degree: ``alpha = lam`` gives ``A/((lam s + 1)^(rho-1) (gamma s + 1))``, the rho
time constants no longer equal (on a delay-dominant plant one slow pole and fast ones that
only make ``Q Pn^{-1}`` proper), and ``alpha = gamma`` the plain form.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import control
import numpy as np

from ..errors import InfeasibleError
from ..loop import QFilter, sensitivity
from ..lti import characteristic_band, frequency_grid, hinf_norm, rolloff_filter
from ..plant import DelayPlant
from .convex import envelope

__all__ = ["FixedResult", "fixed_form", "lead_form", "limit_figures", "smallest_admissible_lam",
           "smallest_passing", "least_cost_upward", "limit_slack", "LIMIT_GRID_POINTS", "KNOB_STEP",
           "KNOB_STEPS"]

LIMIT_GRID_POINTS = 3000   #: grid of the limit checks (the certificates refine afterwards)
KNOB_STEP, KNOB_STEPS = 1.25, 12   #: scan above the smallest admissible knob (lam, tau_c)


@dataclass(frozen=True)
class FixedResult:
    """A fixed-form design in the fields every engine's result has."""

    qfilter: QFilter
    rolloff: control.TransferFunction
    lam: float
    rs_margin: float            #: max_p max_w |Delta_p Q'| on the grid
    noise_gain: float           #: ||Q Pn^{-1}||_inf
    sensitivity_peak: float     #: max_w |1 - Q'| on the grid
    wb: float | None = None
    gamma: float | None = None
    pade_order: int | None = None
    pade_error: float | None = None
    full_order: int = 0         #: R = 1 has no state (1 with a lead-lag)
    lead: tuple | None = None   #: (alpha, gamma) of R = (alpha s + 1)/(gamma s + 1), if any


def fixed_form(plant: DelayPlant, lam: float, members: Sequence[DelayPlant],
               w: np.ndarray | None = None) -> FixedResult:
    """``Q = A/(lam s + 1)^rho`` with its three limit figures (module docstring).

    Parameters
    ----------
    plant : DelayPlant
        The nominal plant.
    lam : float
        The filter time constant in seconds.
    members : sequence of DelayPlant
        The members the RS margin is measured on.
    w : numpy.ndarray, optional
        Frequency grid (default over the plant's roots).

    Returns
    -------
    FixedResult
        The filter and its ``rs_margin``, ``noise_gain`` and ``sensitivity_peak``.
    """
    rho = max(plant.relative_degree, 1)
    gr = rolloff_filter(lam, rho)
    qf = QFilter.from_structure(plant, gr, control.tf([1.0], [1.0]))
    fig = limit_figures(plant, qf, members, w)
    return FixedResult(qf, gr, float(lam), fig["rs_margin"], fig["noise_gain"],
                       fig["sensitivity_peak"])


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
        The roll-off time constant in seconds.
    alpha, gamma : float
        The lead-lag's zero and pole time constants in seconds.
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
    qf = QFilter.from_structure(plant, gr, control.tf([alpha, 1.0], [gamma, 1.0]))
    fig = limit_figures(plant, qf, members, w, env)
    return FixedResult(qf, gr, float(lam), fig["rs_margin"], fig["noise_gain"],
                       fig["sensitivity_peak"], full_order=1, lead=(float(alpha), float(gamma)))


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
    def ok(r):
        return (r.rs_margin <= rs_target and r.noise_gain <= noise_gain
                        and r.sensitivity_peak <= ms)
    best, found = smallest_passing(lambda lam: fixed_form(plant, lam, members, w), ok, lo, hi,
                                   iters, 1.002)
    if not found:
        raise InfeasibleError(
            f"fixed form: even lam = {hi:.3g} s misses a limit (rs {best.rs_margin:.3g} vs "
            f"rs_target {rs_target:g}, noise gain {best.noise_gain:.3g} vs {noise_gain:g}, "
            f"sensitivity peak {best.sensitivity_peak:.3g} vs ms {ms:g})")
    return best


def smallest_passing(make, ok, lo: float, hi: float, iters: int = 40, ratio: float = 1.001):
    """Bisection in log knob for the smallest value in [lo, hi] whose ``make(knob)`` passes
    ``ok`` (which must be monotone: passing from some knob upward).

    Parameters
    ----------
    make : callable
        ``knob -> result``.
    ok : callable
        ``result -> bool``.
    lo, hi : float
        The bracket, positive.
    iters : int, optional
        At most this many bisections.
    ratio : float, optional
        Stop when ``hi / lo`` is below it.

    Returns
    -------
    result : object
        ``make`` of the smallest passing knob, or ``make(hi)``.
    passed : bool
        False when even ``hi`` fails.
    """
    best = make(hi)
    if not ok(best):
        return best, False
    for _ in range(iters):
        mid = np.sqrt(lo * hi)
        r = make(mid)
        if ok(r):
            hi, best = mid, r
        else:
            lo = mid
        if hi / lo < ratio:
            break
    return best, True


def least_cost_upward(make, cost, knob0: float, first=None, step: float = KNOB_STEP,
                      steps: int = KNOB_STEPS):
    """The least ``cost(make(knob))`` over ``knob0 * step**k``, k = 0..steps, from the smallest
    admissible knob upward (every limit figure falls as the knob grows, so all stay
    admissible).  The cost (a worst-case IAE) is not monotone in the knob, so this scans; it
    stops after two rises in a row.

    Parameters
    ----------
    make : callable
        ``knob -> result``.
    cost : callable
        ``result -> float``.
    knob0 : float
        The smallest admissible knob.
    first : object, optional
        ``make(knob0)`` when already built.
    step : float, optional
        Ratio between scanned knobs.
    steps : int, optional
        Most steps.

    Returns
    -------
    result : object
        The least-cost result.
    cost : float
        Its cost.
    """
    best = make(knob0) if first is None else first
    best_c, rises = cost(best), 0
    for k in range(1, steps + 1):
        r = make(knob0 * step ** k)
        c = cost(r)
        if c < best_c:
            best, best_c, rises = r, c, 0
        else:
            rises += 1
            if rises >= 2:
                break
    return best, best_c


def limit_slack(figures, limits) -> np.ndarray:
    """``log(limit/figure)`` per limit (RS margin, noise gain, sensitivity peak): all >= 0
    exactly when every limit is met, scaled alike whatever the units (an optimiser's
    inequality constraints).  A non-finite figure counts as far outside, an infinite limit
    as far inside.

    Parameters
    ----------
    figures : sequence of float
        The measured figures.
    limits : sequence of float
        Their bounds, in the same order.

    Returns
    -------
    numpy.ndarray
        One slack per limit.
    """
    fig = np.asarray(figures, dtype=float)
    lim = np.asarray(limits, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.log(lim / fig)
    out[~np.isfinite(fig)] = -1e3
    out[np.isinf(lim)] = 1e3
    return np.where(np.isnan(out), -1e3, out)
