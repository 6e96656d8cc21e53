"""The filtered Smith predictor as a Q filter.

The FSP of Normey-Rico and Camacho is a DOB (docs/method.md section 12, Eq. 20), so dobsyn can both
compare with it and choose it; :func:`dobsyn.search.optimize` (COBYLA under the user's
limits) tunes it, as it tunes the optimal PID.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import control
import numpy as np

from ..loop import QFilter
from ..lti import rolloff_filter
from ..plant import DelayPlant, modes
from ..reduction import half_rule, unstable_first_order
from ..search import OPTIMIZER_ITERATIONS, optimize
from . import EngineResult

__all__ = ["FspResult", "primary_pi", "fsp_filter", "best_fsp", "FSP_START_GRID"]


@dataclass(frozen=True, kw_only=True)
class FspResult(EngineResult):
    """A filtered Smith predictor as a ``Q = A Gr R`` design: the fields of
    :class:`~dobsyn.synthesis.EngineResult` (``qfilter`` is ``Q = Fr C P0/(1 + C P0)``,
    ``rolloff`` ``1/(tf s + 1)^rho``; no bandwidth, H-infinity level or Padé order) and its
    own.

    Attributes
    ----------
    prefilter : control.TransferFunction
        ``C/(1 + C P0)``, the FSP's set-point path.
    tuning : dict
        ``t0``, ``tf``, ``Kc``, ``tau_I``, ``beta``.
    """

    #: the engine's name in design.json and summaries (one of :data:`dobsyn.engines.ENGINES`)
    engine: ClassVar[str] = "fsp"
    prefilter: control.TransferFunction
    tuning: dict

    #: what stops a design of this engine when no user limit binds (the summary's words)
    stopped_by: ClassVar[str] = "the predictor's structure"

    def describe(self, time_unit: str = "s") -> str:
        """The summary's words for this Q's engine: the predictor's structure.

        Parameters
        ----------
        time_unit : str
            The model's time unit.

        Returns
        -------
        str
            The words.
        """
        return "filtered Smith predictor, PI primary and filter (Gr = 1/(tf s + 1)^rho)"


def primary_pi(plant: DelayPlant, t0: float) -> tuple[float, float] | None:
    """``(Kc, tau_I)`` of the FSP's primary PI for the delay-free model, closed-loop time
    constant ``t0``: SIMC's (Skogestad 2003) on the :func:`~dobsyn.reduction.half_rule`
    first-order reduction, its integrating rule for an integrating plant; for one real
    unstable pole (the unified FSP, Normey-Rico and Camacho, J. Process Control 19, 2009)
    the PI that puts the delay-free loop of ``K/(T s - 1)``
    (:func:`~dobsyn.reduction.unstable_first_order`) at a double pole ``-1/t0``:
    ``K Kc = 1 + 2 T/t0``, ``tau_I = t0 (t0 + 2 T)/T``.  None for another unstable plant.

    Parameters
    ----------
    plant : DelayPlant
        The nominal plant.
    t0 : float
        The primary loop's time constant.

    Returns
    -------
    tuple of float or None
        ``Kc``, ``tau_I``.
    """
    if plant.unstable_poles.size:
        u = unstable_first_order(plant)
        if u is None:
            return None
        big_t = -u.tau1
        return (1 + 2 * big_t / t0) / -u.k, t0 * (t0 + 2 * big_t) / big_t
    r = half_rule(DelayPlant.from_coefficients(plant.num, plant.stable_den, 0.0), 1)
    theta0 = r.theta if r.theta > 1e-9 * r.tau1 else 0.0
    if plant.integrators:   # SIMC's integrating rule (Skogestad 2003), the lag the rest's
        return (1.0 / (plant.static_gain * (t0 + theta0) * (4 * (t0 + theta0)) ** (
            plant.integrators - 1)), 4 * (t0 + theta0))
    return r.tau1 / (r.k * (t0 + theta0)), min(r.tau1, 4 * (t0 + theta0))


def fsp_filter(plant: DelayPlant, t0: float, tf: float) -> FspResult | None:
    """The filtered Smith predictor (Normey-Rico and Camacho 2007, "Control of Dead-time
    Processes", Springer, ch. 5) with a PI primary controller, as the DOB loop it equals::

        r -> [C] -> u -> [P0 e^{-tau s}] -> y          y_p = P0 u + Fr (y - P0 e^{-taun s} u)
              ^ -                                      u   = C (r - y_p)
              +---- y_p

    Solving for u gives ``u = C/(1 + C P0) r - Q Pn^{-1} y + Q e^{-taun s} u`` with
    ``Q = Fr C P0/(1 + C P0)`` and ``Q Pn^{-1} = Fr C/(1 + C P0)`` (docs/method.md Eq. 20): a
    DOB whose Q is the primary loop's complementary sensitivity times the robustness filter.
    C is :func:`primary_pi` with closed-loop time constant ``t0`` (for a stable first-order
    P0 its integral time cancels the lag and ``C P0/(1 + C P0) = 1/(t0 s + 1)``).
    ``Fr = (beta s + 1)/(tf s + 1)``, beta placing a zero of ``1 - Q e^{-taun s}`` on the
    slowest real pole p of P0 (no slow mode in the disturbance response):
    ``Fr(p) = e^{taun p}/T(p)``; for FOPDT ``k e^{-L s}/(T s + 1)``,
    ``beta = T (1 - (1 - t0/T)(1 - tf/T) e^{-L/T})`` (Eq. 21).

    Q is kept in the ``A Gr R`` form of every design, exactly: with ``num = N_s prod(-s +
    xi)`` (A's zeros) and ``Gr = 1/(tf s + 1)^rho``, ``R = (beta s + 1)(tf s + 1)^(rho - 1)
    Kc g N_s prod(s + conj xi)/den``, g = 1 or ``tau_I s + 1``, den the primary loop's
    characteristic polynomial.  None when the primary loop is unstable, Q would be biproper
    (a plant of relative degree 0) or no primary PI is defined (an unstable plant with
    more than one unstable pole).

    Parameters
    ----------
    plant : DelayPlant
        The nominal plant.
    t0 : float
        Closed-loop time constant of the primary loop, s.
    tf : float
        Robustness-filter time constant, s.

    Returns
    -------
    FspResult or None
        The DOB form (QFilter, tuning) of the predictor.
    """
    rho = plant.relative_degree
    if rho < 1:
        return None
    pi = primary_pi(plant, t0)
    if pi is None:
        return None
    kc, tau_i = pi
    d = plant.den
    # a PI zero placed on a pole of P0 is cancelled by construction: (tau_I s + 1) | D
    quot, _ = np.polydiv(d, [tau_i, 1.0])
    # D(-1/tau_I) against the size of its terms there: a test in no particular time unit
    z = -1.0 / tau_i
    if abs(np.polyval(d, z)) <= 1e-9 * np.polyval(np.abs(d), abs(z)):
        g, d_c = np.array([1.0]), quot
    else:
        g, d_c = np.array([tau_i, 1.0]), d
    den = np.polyadd(np.polymul([tau_i, 0.0], d_c), kc * np.polymul(g, plant.num))
    if not np.all(np.roots(den).real < 0):
        return None
    t_num = kc * np.polymul(g, plant.num)          # C P0/(1 + C P0) = t_num/den
    s_num = kc * np.polymul([tau_i, 1.0], d_c)     # C/(1 + C P0) = s_num/den
    beta = 0.0
    real = [x.real for x in modes(plant.poles) if x.imag == 0]
    if real and plant.delay > 0 and not (plant.integrators or plant.unstable_poles.size):
        p = max(real)   # the slowest real pole
        fr_p = np.exp(plant.delay * p) * np.polyval(den, p) / np.polyval(t_num, p)
        b = (fr_p * (1 + tf * p) - 1) / p
        beta = float(b) if np.isfinite(b) else 0.0
    r_num = np.polymul(np.polymul([beta, 1.0], _power([tf, 1.0], rho - 1)),
                       kc * np.polymul(g, np.polymul(plant.stable_num, plant.allpass_den)))
    gr = rolloff_filter(tf, rho)
    # an integrating or unstable plant: the interpolation at its poles instead (Normey-Rico
    # and Camacho 2002 and 2009 fit the filter's zeros to it), the factor's poles at -1/tf
    qf = QFilter.from_structure(plant, gr, control.tf(r_num, den), lag=tf)
    return FspResult(qfilter=qf, rolloff=gr, prefilter=control.tf(s_num, den),
                     tuning={"t0": t0, "tf": tf, "Kc": kc, "tau_I": tau_i, "beta": beta})


def _power(p: Sequence[float], k: int) -> np.ndarray:
    out = np.array([1.0])
    for _ in range(k):
        out = np.convolve(out, p)
    return out


FSP_START_GRID = (0.25, 0.5, 1.0, 2.0, 4.0, 8.0)   #: t0 and tf scan, in units of theta


def best_fsp(plant: DelayPlant, slack: Callable[[Any], np.ndarray], cost: Callable[..., float],
             make: Callable[[float, float], Any] | None = None,
             iterations: int = OPTIMIZER_ITERATIONS) -> tuple[Any, float]:
    """The FSP of least ``cost`` with ``slack(result) >= 0``: the admissible start of least
    cost on a grid of ``t0`` and ``tf`` (:data:`FSP_START_GRID` x the effective delay theta,
    at least a tenth of the lag;
    the figures are not monotone in them, beta moving with both), then both optimized
    jointly (:func:`dobsyn.search.optimize`).  ``make(t0, tf)`` defaults to :func:`fsp_filter`.

    Parameters
    ----------
    plant : DelayPlant
        The nominal plant.
    slack : callable
        ``result -> numpy.ndarray`` of limit slacks (>= 0 admissible).
    cost : callable
        ``(result, above=inf) -> float``, which may return any value above ``above`` once it
        knows the cost passes it (:func:`dobsyn.objective.tuning_cost`).
    make : callable, optional
        ``(t0, tf) -> result or None``.
    iterations : int, optional
        Optimizer evaluations.

    Returns
    -------
    result : FspResult or None
        The best admissible predictor.
    cost : float
        Its cost (inf when none).
    """
    make = make or (lambda t0, tf: fsp_filter(plant, t0, tf))
    r = unstable_first_order(plant) if plant.unstable_poles.size else None
    if r is None and plant.unstable_poles.size:
        return None, np.inf
    r = r or half_rule(plant.without_integrators, 1)
    theta = max(r.theta, 0.1 * abs(r.tau1))   # a lag-dominant or delay-free plant: the lag
    grid = [make(a * theta, b * theta / 2) for a in FSP_START_GRID for b in FSP_START_GRID]
    ok = [m for m in grid if m is not None and np.all(slack(m) >= 0)]
    if not ok:
        return None, np.inf
    start, least = ok[0], np.inf
    for m in ok:   # the first of least cost; a bounded cost stops once it passes the least
        c = cost(m, least)
        if c < least:
            start, least = m, c
    def guarded(m: Any) -> np.ndarray:   # an FspResult, a baseline's row, or None
        return -np.ones(3) if m is None else slack(m)
    return optimize(lambda k: make(k[0], k[1]), np.log([start.tuning["t0"], start.tuning["tf"]]),
                    guarded, lambda m: np.inf if m is None else cost(m), None, iterations)
