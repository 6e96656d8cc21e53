"""Searches the engines and the baselines share: a bisection for the smallest admissible knob,
an upward scan for the least cost, COBYLA under the limits, and the limits as slacks.

Generic numerics (numpy and scipy only): the fixed form's lam, the PID's tau_c, the filtered
Smith predictor's and the lead-lag's time constants are all tuned by these, so every method is
searched the same way under the same limits (docs/method.md section 12).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TypeVar

import numpy as np

__all__ = ["smallest_passing", "least_cost_upward", "SCAN_POINTS", "limit_slack", "optimize",
           "KNOB_STEP", "KNOB_STEPS", "OPTIMIZER_ITERATIONS", "OPTIMIZER_RESTARTS", "RESTART_GAIN"]

KNOB_STEP, KNOB_STEPS = 1.25, 12   #: scan above the smallest admissible knob (lam, tau_c)
SCAN_POINTS = 33   #: knobs a bracket whose top fails is scanned at (4 per decade over 1e8)
OPTIMIZER_ITERATIONS = 150   #: COBYLA evaluations for an optimal PID or FSP tuning
#: COBYLA restarts from the best admissible point, while a run gains more than
#: :data:`RESTART_GAIN` of the cost (its simplex can stop short of the optimum)
OPTIMIZER_RESTARTS = 3
RESTART_GAIN = 1e-3
_T = TypeVar("_T")   #: what a search makes from its knobs: a design, a tuned method


def smallest_passing(make: Callable[[float], _T], ok: Callable[[_T], bool], lo: float,
                     hi: float, iters: int = 40, ratio: float = 1.001,
                     scan: int = 0) -> tuple[_T, bool]:
    """Bisection in log knob for the smallest value in [lo, hi] whose ``make(knob)`` passes
    ``ok`` (passing from some knob upward).  When ``hi`` fails, ``scan`` knobs spaced evenly
    in log from ``lo`` look for a window of passing knobs (an unstable plant's fixed forms
    pass between two knobs: too fast breaks the noise gain, too slow the sensitivity peak
    that the interpolation at the unstable pole forces); the bisection then runs below the
    first passing one.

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
    scan : int, optional
        Knobs tried when ``hi`` fails (:data:`SCAN_POINTS` for an unstable plant; default
        none).

    Returns
    -------
    result : object
        ``make`` of the smallest passing knob, or ``make(hi)``.
    passed : bool
        False when even ``hi`` fails.
    """
    best = make(hi)
    if not ok(best):
        grid = np.geomspace(lo, hi, scan + 1)[:-1] if scan else np.zeros(0)
        for i, knob in enumerate(grid):
            r = make(knob)
            if ok(r):
                lo, hi, best = (grid[i - 1] if i else lo / 2), knob, r
                break
        else:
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


def least_cost_upward(make: Callable[[float], _T], cost: Callable[[_T, float], float],
                      knob0: float,
                      first: _T | None = None, step: float = KNOB_STEP,
                      steps: int = KNOB_STEPS,
                      ok: Callable[[_T], bool] | None = None,
                      bound: Callable[[_T], float] | None = None) -> tuple[_T, float]:
    """The least ``cost(make(knob))`` over ``knob0 * step**k``, k = 0..steps, from the smallest
    admissible knob upward (on a stable plant every limit figure falls as the knob grows, so
    all stay admissible; a knob that fails ``ok`` counts as a rise).  The cost (a worst-case
    IAE) is not monotone in the knob, so this scans; it stops after two rises in a row.
    Each knob is called ``cost(result, above)`` with the
    best cost so far: a cost that returns any value above ``above`` once it knows it will
    pass it (:func:`~dobsyn.simulation.searching_worst_iae`) gives the same scan.

    With ``bound``, a cheaper lower bound of the cost (the worst IAE of the members that bind,
    :func:`~dobsyn.simulation.searching_settled`), the scan compares bounds and the least is
    then confirmed lazily: the knob of least bound has its cost computed, until the least is
    a computed cost (no other knob's bound is below it), which is then the least cost of the
    knobs scanned (every cost is at least its bound).

    Parameters
    ----------
    make : callable
        ``knob -> result``.
    cost : callable
        ``(result, above) -> float``.
    knob0 : float
        The smallest admissible knob.
    first : object, optional
        ``make(knob0)`` when already built.
    step : float, optional
        Ratio between scanned knobs.
    steps : int, optional
        Most steps.
    ok : callable, optional
        ``result -> bool``, whether a knob is admissible (default: every one).
    bound : callable, optional
        ``result -> float``, at most ``cost(result)``.

    Returns
    -------
    result : object
        The least-cost result.
    cost : float
        Its cost.
    """
    best = make(knob0) if first is None else first
    best_c, rises = cost(best, np.inf), 0
    scanned: list[list] = [[best_c, True, best]]   # [value, whether the cost, result]
    for k in range(1, steps + 1):
        r = make(knob0 * step ** k)
        admitted = ok is None or ok(r)
        c = (bound(r) if bound is not None else cost(r, best_c)) if admitted else np.inf
        scanned.append([c, bound is None or not admitted, r])
        if c < best_c:
            best, best_c, rises = r, c, 0
        else:
            rises += 1
            if rises >= 2:
                break
    while True:   # the first of least value, its cost computed (a no-op without a bound)
        least = min(scanned, key=lambda e: e[0])
        if least[1]:
            return least[2], least[0]
        least[0], least[1] = cost(least[2], np.inf), True


def limit_slack(figures: Sequence[float | None], limits: Sequence[float]) -> np.ndarray:
    """``log(limit/figure)`` per limit (RS margin, noise gain, sensitivity peak): all >= 0
    exactly when every limit is met, scaled alike whatever the units (an optimizer's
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


def optimize(make: Callable[[np.ndarray], _T], x0: np.ndarray,
             slack: Callable[[_T], np.ndarray], cost: Callable[[_T], float],
             check: Callable[[_T], _T | None] | None = None,
             iterations: int = OPTIMIZER_ITERATIONS) -> tuple[_T, float]:
    """The least ``cost`` over ``make(exp(x))`` subject to ``slack(result) >= 0`` (COBYLA,
    Powell 1994: derivative-free, one inequality per entry of ``slack``), from ``x0`` (log
    knobs, admissible), restarted from the best admissible point (at most
    :data:`OPTIMIZER_RESTARTS` times, while a run gains more than :data:`RESTART_GAIN` of the
    cost).  Never worse than the start: the best admissible point evaluated whose
    ``check(result)`` (a full stability certificate, returning the certified result or None)
    passes is returned, of the five best, else the start.

    Parameters
    ----------
    make : callable
        ``knobs -> result or None``, knobs positive.
    x0 : numpy.ndarray
        Log knobs of an admissible start.
    slack : callable
        ``result -> numpy.ndarray`` of limit slacks.
    cost : callable
        ``result -> float``.
    check : callable, optional
        ``result -> certified result or None``.
    iterations : int, optional
        Most evaluations per run.

    Returns
    -------
    result : object
        The best admissible certified result (the start's if none is better).
    cost : float
        Its cost.

    References
    ----------
    M. J. D. Powell, "A direct search optimization method that models the objective and
    constraint functions by linear interpolation", Advances in Optimization and Numerical
    Analysis, Kluwer, 1994 (COBYLA, scipy.optimize).
    """
    from scipy.optimize import minimize

    seen: dict[tuple, tuple] = {}   # log knobs -> (result, cost, slack, x), each computed once
    certified: Callable[[_T], _T | None] = check or (lambda r: r)

    def at(x: np.ndarray) -> tuple:
        key = tuple(np.round(x, 12))
        if key not in seen:
            m = make(np.exp(x))
            seen[key] = (m, cost(m), np.asarray(slack(m), dtype=float), np.array(x, float))
        return seen[key]

    start = at(np.asarray(x0, dtype=float))
    cap = 1e3 * start[1]   # an unstable trial's inf cost, bounded for COBYLA's merit function
    def admissible() -> list[tuple]:
        return sorted((v for v in seen.values() if np.all(v[2] >= 0)
                                     and v[1] < start[1]), key=lambda v: v[1])
    x, best = start[3], start[1]
    for _ in range(1 + OPTIMIZER_RESTARTS):
        minimize(lambda x: min(at(x)[1], cap), x, method="COBYLA",
                 constraints=[{"type": "ineq", "fun": lambda x: at(x)[2]}],
                 options={"maxiter": iterations, "rhobeg": 0.3, "tol": 1e-3})
        ranked = admissible()
        if not ranked or ranked[0][1] > best * (1 - RESTART_GAIN):
            break
        x, best = ranked[0][3], ranked[0][1]
    for m, c, _, _ in admissible()[:5]:
        checked = certified(m)
        if checked is not None:
            return checked, c
    checked = certified(start[0])
    return (start[0] if checked is None else checked), start[1]
