"""Weights of the mixed-sensitivity problem, as small first-class helpers.

* :func:`makeweight`            first-order weight through (0, dc), (wc, 1), (inf, hf)
                                (MATLAB ``makeweight``; Skogestad & Postlethwaite 2005, Eq. 2.105).
* :func:`performance_weight`    ``W_S = (s/Ms + wb)/(s + wb es)`` (docs/method.md section 3,
                                S&P Eq. 2.105) times a lightly damped peak at each
                                known disturbance frequency (beyond the paper).
* :func:`actuator_weight`       ``W_2 = Gr / (PM * noise_gain)`` so that
                                ``W_2 R = Q Pn^{-1} / noise_gain`` (docs/method.md R4, section 3).
* :func:`fit_uncertainty_weight` stable minimum-phase ``W_T`` with ``|W_T| >= envelope``,
                                the role of MATLAB's ``ucover``.
* :func:`uncertainty_weight`    that fit over a plant family's exact-delay envelope.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import control
import numpy as np
from scipy.optimize import minimize
from scipy.special import expit

from .family import PlantFamily, with_measured_points
from .family import envelope as delta_envelope
from .lti import characteristic_band, frequency_grid
from .plant import DelayPlant

__all__ = ["makeweight", "performance_weight", "resonant_peak", "actuator_weight",
           "fit_uncertainty_weight", "uncertainty_weight", "WeightFit"]

FIT_POINTS, CHECK_POINTS = 300, 3000   #: the W_T fit's grid and the grid it is checked on


def makeweight(dc: float, wc: float, hf: float) -> control.TransferFunction:
    """First-order weight with ``|W(0)| = dc``, ``|W(j wc)| = 1``, ``|W(inf)| = hf``.

    ``W(s) = (hf s + dc a)/(s + a)``, ``a = wc sqrt((1 - hf^2)/(dc^2 - 1))``; needs
    ``dc < 1 < hf`` or ``dc > 1 > hf``.

    Parameters
    ----------
    dc : float
        Gain at w = 0.
    wc : float
        Frequency (rad/s) where the gain is 1.
    hf : float
        Gain as w -> inf.

    Returns
    -------
    control.TransferFunction
        The weight ``W(s)``.

    Raises
    ------
    ValueError
        When the gains do not straddle 1 or a value is not positive.

    References
    ----------
    MATLAB's ``makeweight``; RobustAndOptimalControl.jl ``makeweight``.

    Examples
    --------
    Gain 0.1 at DC, 1 at 2 rad/s, 10 at high frequency:

    >>> import control, dobsyn
    >>> w = dobsyn.makeweight(0.1, 2.0, 10.0)
    >>> round(float(abs(control.evalfr(w, 0))), 6), round(float(abs(control.evalfr(w, 2j))), 6)
    (0.1, 1.0)
    """
    if not ((dc < 1 < hf) or (dc > 1 > hf)) or dc <= 0 or hf <= 0 or wc <= 0:
        raise ValueError("makeweight needs 0 < dc < 1 < hf or dc > 1 > hf > 0, and wc > 0")
    a = wc * np.sqrt((1 - hf ** 2) / (dc ** 2 - 1))
    return control.tf([hf, dc * a], [1.0, a])


def resonant_peak(w0: float, peak: float, zeta: float = 0.5) -> control.TransferFunction:
    """``(s^2 + 2 zeta w0 s + w0^2)/(s^2 + 2 (zeta/peak) w0 s + w0^2)``: gain ``peak`` at w0,
    about 1 elsewhere (the W_S factor of a sinusoidal disturbance, docs/method.md section 3).

    Parameters
    ----------
    w0 : float
        Disturbance frequency in rad/s.
    peak : float
        Gain at ``w0``.
    zeta : float, optional
        Damping of the numerator (the width of the peak).

    Returns
    -------
    control.TransferFunction
        The factor.
    """
    return control.tf([1.0, 2 * zeta * w0, w0 ** 2], [1.0, 2 * zeta / peak * w0, w0 ** 2])


def performance_weight(wb: float, ms: float = 2.0, es: float = 1e-4,
                       disturbance_frequencies: Sequence[float] = (), peak: float = 20.0
                       ) -> control.TransferFunction:
    """``W_S = (s/Ms + wb)/(s + wb es) * prod_k resonant_peak(w_k, peak)``.

    ``1/|W_S|`` bounds ``|1 - Q'|``: ``es`` at low frequency (step rejection),
    crossing 1 near ``wb``, ``Ms`` at high frequency, ``~Ms/peak`` at each ``w_k``.

    Parameters
    ----------
    wb : float
        Bandwidth (rad/s) where ``|W_S|`` crosses 1.
    ms : float, optional
        Sensitivity peak allowed at high frequency.
    es : float, optional
        Steady-state error allowed (low-frequency ``|1 - Q'|``).
    disturbance_frequencies : sequence of float, optional
        Frequencies (rad/s) of periodic disturbances to reject.
    peak : float, optional
        Gain of each resonant peak.

    Returns
    -------
    control.TransferFunction
        ``W_S``.

    References
    ----------
    Skogestad and Postlethwaite (2005), Eq. 2.105; docs/method.md section 3.

    Examples
    --------
    ``W_S`` at 1 rad/s: ``(s/2 + 1)/(s + 1e-4)``, large at low frequency, ``1/Ms`` above:

    >>> import dobsyn
    >>> ws = dobsyn.performance_weight(1.0)
    >>> ws.num[0][0].tolist(), ws.den[0][0].tolist()
    ([0.5, 1.0], [1.0, 0.0001])
    """
    ws = control.tf([1.0 / ms, wb], [1.0, wb * es])
    for wk in disturbance_frequencies:
        ws = ws * resonant_peak(float(wk), peak)
    return ws


def actuator_weight(pm: control.TransferFunction, gr: control.TransferFunction,
                    noise_gain: float) -> control.TransferFunction:
    """``W_2 = Gr / (PM noise_gain)``: biproper, stable, minimum phase.

    With ``R = K Sv`` the synthesis bounds ``|W_2 R| = |Q Pn^{-1}| / noise_gain``
    (docs/method.md section 3) because ``Q Pn^{-1} = Gr R / PM``.

    Parameters
    ----------
    pm : control.TransferFunction
        The minimum-phase factor ``PM`` of the nominal plant.
    gr : control.TransferFunction
        The roll-off factor ``Gr``.
    noise_gain : float
        The bound on ``||Q Pn^{-1}||_inf``.

    Returns
    -------
    control.TransferFunction
        ``W_2``.

    Examples
    --------
    ``W_2`` of a minimum-phase part ``1/(s + 0.5)`` and a roll-off ``1/(0.1 s + 1)`` at noise
    gain 20:

    >>> import control, dobsyn
    >>> pm = control.tf([1.0], [2.0, 1.0])
    >>> w2 = dobsyn.actuator_weight(pm, control.tf([1.0], [0.1, 1.0]), 20.0)
    >>> round(float(abs(control.evalfr(w2, 0))), 6)   # |Pm(0)| = 1: 1/(1 * 20)
    0.05
    """
    return control.tf(np.polymul(gr.num[0][0], pm.den[0][0]),
                      np.polymul(gr.den[0][0], pm.num[0][0]) * noise_gain)


@dataclass(frozen=True)
class WeightFit:
    """A fitted ``W_T`` and how it was checked.

    Attributes
    ----------
    weight : control.TransferFunction
        ``W_T = k prod_i (s/z_i + 1)/(s/p_i + 1)``.
    order : int
        Its order.
    mean_excess_db : float
        Mean of ``20 log10(|W_T| / envelope)`` on the fit grid.
    min_ratio_dense : float
        ``min |W_T| / envelope`` on the dense check grid (at least 1).
    """

    weight: control.TransferFunction
    order: int
    mean_excess_db: float
    min_ratio_dense: float


_FLOOR = 1e-4  # envelope floor: a member set with no gain uncertainty has Delta(0) = 0


def _log_mag(theta: np.ndarray, w: np.ndarray) -> np.ndarray:
    n = (theta.size - 1) // 2
    logk, lz, lp = theta[0], theta[1:1 + n], theta[1 + n:]
    lw = np.log(w)[:, None]
    return (logk + 0.5 * np.sum(np.log1p(np.exp(2 * (lw - lz))), axis=1)
            - 0.5 * np.sum(np.log1p(np.exp(2 * (lw - lp))), axis=1))


def _log_mag_jac(theta: np.ndarray, w: np.ndarray) -> np.ndarray:
    """``d log|W_T(jw)| / d theta`` (rows: w): 1 for ``log k``, ``-sigma(2 (log w - log z_i))``
    and ``+sigma(2 (log w - log p_i))``, sigma the logistic function (the derivative of
    ``0.5 log(1 + e^{2x})``): exact gradients, so SLSQP needs no finite differences."""
    n = (theta.size - 1) // 2
    lw = np.log(w)[:, None]
    return np.hstack([np.ones((w.size, 1)), -expit(2 * (lw - theta[1:1 + n])),
                      expit(2 * (lw - theta[1 + n:]))])


def _theta_to_tf(theta: np.ndarray) -> control.TransferFunction:
    n = (theta.size - 1) // 2
    z, p = np.exp(theta[1:1 + n]), np.exp(theta[1 + n:])
    k = np.exp(theta[0])
    num, den = np.array([k]), np.array([1.0])
    for zi, pi in zip(z, p, strict=False):
        num = np.polymul(num, [1.0 / zi, 1.0])
        den = np.polymul(den, [1.0 / pi, 1.0])
    return control.tf(num / den[0], den / den[0])


def _fit_order(w: np.ndarray, le: np.ndarray, n: int) -> np.ndarray:
    lw = np.log(w)
    fits = []   # (mean log excess, theta) of each start
    lo, hi = lw[0], lw[-1]
    rise = max(le.max() - le[0], 0.0)
    for start in range(3):
        centers = lo + (hi - lo) * (np.arange(n) + 0.5 + 0.25 * (start - 1)) / n
        lz = centers
        lp = centers + max(rise, 0.5) / n
        theta0 = np.concatenate([[le[0] + 0.1], lz, lp])
        # start feasible: lift the gain until the constraint holds
        theta0[0] += max(0.0, np.max(le - _log_mag(theta0, w))) + 1e-3
        res = minimize(lambda t: np.mean(_log_mag(t, w) - le), theta0, method="SLSQP",
                       jac=lambda t: np.mean(_log_mag_jac(t, w), axis=0),
                       constraints=[{"type": "ineq", "fun": lambda t: _log_mag(t, w) - le,
                                     "jac": lambda t: _log_mag_jac(t, w)}],
                       bounds=[(None, None)] + [(lo - 3, hi + 3)] * (2 * n),
                       options={"maxiter": 300, "ftol": 1e-9})
        t = res.x
        t[0] += max(0.0, np.max(le - _log_mag(t, w)))  # restore feasibility exactly
        fits.append((float(np.mean(_log_mag(t, w) - le)), t))
    return min(fits, key=lambda f: f[0])[1]


def fit_uncertainty_weight(w: np.ndarray, envelope: np.ndarray, w_dense: np.ndarray,
                           envelope_dense: np.ndarray, max_order: int = 4,
                           tolerance_db: float = 1.0) -> WeightFit:
    """Fit ``W_T = k prod_i (s/z_i + 1)/(s/p_i + 1)``, ``z_i, p_i > 0``, over an envelope.

    Minimizes the mean log excess ``mean(log|W_T| - log env)`` subject to
    ``log|W_T| >= log env`` on the fit grid (SLSQP, a few starts), for orders
    1..max_order; keeps the lowest order within ``tolerance_db`` of the best.
    The gain is then raised until ``|W_T| >= envelope`` on the dense grid too.

    Parameters
    ----------
    w, envelope : numpy.ndarray
        The fit grid (rad/s) and ``max_p |Delta_p|`` on it.
    w_dense, envelope_dense : numpy.ndarray
        The dense check grid and the envelope on it.
    max_order : int, optional
        Largest order tried.
    tolerance_db : float, optional
        The lowest order within this mean excess of the best is kept.

    Returns
    -------
    WeightFit
        The weight, its order and the fit figures.

    References
    ----------
    Skogestad and Postlethwaite (2005), section 7.4; docs/method.md section 8.

    Examples
    --------
    A weight over a 10 % gain error plus a 0.05 s unmodelled delay, fitted on 300 points and
    checked on 3000:

    >>> import numpy as np, dobsyn
    >>> def env(w):
    ...     return 0.1 + np.abs(1 - np.exp(-0.05j * w))
    >>> w, wd = np.geomspace(1e-2, 1e2, 300), np.geomspace(1e-2, 1e2, 3000)
    >>> fit = dobsyn.fit_uncertainty_weight(w, env(w), wd, env(wd), 2)
    >>> fit.order, fit.min_ratio_dense >= 1.0
    (1, True)
    """
    le = np.log(np.maximum(envelope, _FLOOR))
    fits = []
    for n in range(1, max_order + 1):
        t = _fit_order(w, le, n)
        fits.append((20 / np.log(10) * np.mean(_log_mag(t, w) - le), n, t))
    best = min(f[0] for f in fits)
    excess, n, theta = next(f for f in fits if f[0] <= best + tolerance_db)
    led = np.log(np.maximum(envelope_dense, _FLOOR))
    lift = max(0.0, np.max(led - _log_mag(theta, w_dense)))
    theta = theta.copy()
    theta[0] += lift + 1e-6  # a hair above, so the dense check holds after rounding
    ratio = float(np.min(np.exp(_log_mag(theta, w_dense) - led)))
    return WeightFit(_theta_to_tf(theta), n, float(excess), ratio)


def uncertainty_weight(family: PlantFamily, max_order: int = 4,
                       members: list[DelayPlant] | None = None) -> WeightFit:
    """Fit ``W_T`` over ``max_p |Delta_p(jw)|`` (exact delays) of every family member.

    Fitted on a 300-point grid, checked (and the gain raised if needed) on a
    3000-point grid over the same band (docs/method.md section 3).  ``members`` defaults to
    the family's nominal, corners and samples.

    Parameters
    ----------
    family : PlantFamily
        The plant family.
    max_order : int, optional
        Largest order of W_T tried.
    members : list of DelayPlant, optional
        The members the envelope is taken over.

    Returns
    -------
    WeightFit
        The fitted ``W_T`` and its fit figures.

    Examples
    --------
    ``W_T`` over the assumed +-10 % gain and delay of ``e^{-0.5 s}/(2 s + 1)``, at or above
    every member's ``|Delta_p|`` on the dense check grid:

    >>> import control, dobsyn
    >>> fam = dobsyn.Spec.from_tf(control.tf([1.0], [2.0, 1.0]), 0.5).family()
    >>> fit = dobsyn.uncertainty_weight(fam)
    >>> fit.order, fit.min_ratio_dense >= 1.0
    (1, True)
    """
    members = family.members() if members is None else members
    band = characteristic_band(family.nominal)
    w, wd = (with_measured_points(frequency_grid(band, n), members)
             for n in (FIT_POINTS, CHECK_POINTS))
    plant = family.nominal
    return fit_uncertainty_weight(w, delta_envelope(plant, members, w), wd,
                                  delta_envelope(plant, members, wd), max_order)

