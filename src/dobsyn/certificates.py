"""Certificates of a DOB design, computed on the exact-delay loop (docs/method.md section 5).

Each number is a computation:

* stability/properness of ``Q`` and ``Q Pn^{-1}``: roots of the assembled
  denominators (the polynomials that get implemented), degrees;
* ``robust_stability_margin = ||W_T Q||_inf`` (rational, so exact: SLICOT AB13DD
  through ``control.linfnorm``), docs/method.md R3;
* ``family_worst_rs = max_p max_w |Q'| (|Delta_p| + r_p)`` on a dense grid with local
  refinement, ``r_p`` a measured member's between-point bound (0 for a model;
  :mod:`dobsyn.measured`);
* exact-delay Nyquist: the winding number of ``M(jw) = 1 + Q' Delta_p`` around 0 for
  every member, on a grid refined until consecutive phase steps are below pi/4 (for a
  measured member ``min |M|`` less ``|Q'| r_p``: every response within the bound).  On an
  unstable plant it counts the closed loop's unstable poles as well: ``M = (1 + L)(1 - Q')``
  with ``L`` the member's loop, and when Q meets Eq. (28) and the member keeps the nominal's
  number of unstable poles, ``Z = P_L - W(1 + L) = -W(M)`` (docs/method.md 15.5); a Q that
  misses the interpolation at an unstable pole fails every member;
* ``noise_gain = ||Q Pn^{-1}||_inf`` (AB13DD), docs/method.md R4;
* ``disturbance_bandwidth``: first w where ``|1 - Q'(jw)| = 1/sqrt 2``;
* ``recovery_bandwidth``: first w where ``max_p |Delta_p (1 - Q')/M| = 0.1``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import control
import numpy as np

from .family import PlantFamily, relative_deviation, with_measured_points
from .interpolation import conditions, interpolation_error
from .loop import QFilter, recovery_error, return_difference, sensitivity
from .lti import (
    CRITICAL_DISTANCE,
    characteristic_band,
    first_crossing,
    frequency_grid,
    hinf_norm,
    refined_max,
    winding_number,
)
from .margins import gain_margins
from .measured import MeasuredPlant
from .options import BANDWIDTH_LEVEL, LIMIT_TOL
from .plant import DelayPlant

__all__ = ["Certificates", "certify", "members_stable"]

RECOVERY_TOL = 0.1
MARGIN_POINTS = 3000   #: the grid the gain margins' crossings are bracketed on
DC_TOL = 1e-6
WINDING_POINTS = 4000   #: the Nyquist count's initial grid


@dataclass(frozen=True)
class Certificates:
    """Results of :func:`certify`; ``failures`` lists what does not hold.

    Attributes
    ----------
    q_stable : bool
        Q's assembled denominator is Hurwitz.
    q_proper : bool
        Q is strictly proper.
    q_over_pn_stable : bool
        ``Q Pn^-1``'s assembled denominator is Hurwitz.
    q_over_pn_proper : bool
        ``Q Pn^-1`` is proper.
    dc_gain : float
        ``Q(0)`` (1 for a DOB).
    robust_stability_margin : float or None
        ``||W_T Q||_inf`` (AB13DD); None for an unstable Q.
    family_worst_rs : float
        ``max_p max_w |Q'| (|Delta_p| + r_p)`` on the refined grid.
    family_members_checked : int
        Members of the exact-delay Nyquist.
    family_all_stable : bool
        Every member's ``M = 1 + Q' Delta_p`` winds 0 times around 0.
    family_unstable_members : tuple[int, ...]
        Indices of the members that fail it.
    family_min_abs_m : float
        ``min_p min_w |M|`` (less ``|Q'| r_p`` for a measured member).
    noise_gain : float
        ``||Q Pn^-1||_inf`` (AB13DD).
    sensitivity_peak : float
        ``max_w |1 - Q'|``.
    disturbance_bandwidth : float or None
        First w where ``|1 - Q'(jw)| = 1/sqrt 2`` (None if none).
    recovery_bandwidth : float or None
        First w where ``max_p |Delta_p (1 - Q')/M| = 0.1`` (None with one member).
    gamma : float or None
        The engine's H-infinity level (None without one).
    pade_order : int or None
        The synthesis' Padé order (None: the delay exact).
    pade_error : float or None
        Its exact-delay check (docs/method.md Eq. 13).
    gain_margin_lower : float
        The largest over the members of the lower gain margin of ``L = Q' (1 + Delta_p) /
        (1 - Q')``, the loop the DOB closes (:func:`~dobsyn.margins.gain_margins`): the
        factor on the plant's gain below which the loop is lost; 0 for a stable plant's.
    gain_margin_upper : float
        The smallest over the members of the upper gain margin (infinity: none up to
        :data:`~dobsyn.margins.K_MAX`).
    interpolation : float
        On an integrating or unstable plant, ``max |Q^(j)(p) - tau^j e^{p tau}| / j!`` over
        its poles ``p`` at the origin (``j = 1 .. m``) and in the right half-plane (``j = 0 ..
        m_p - 1``), each relative to ``1 + |tau^j e^{p tau}|/j!``
        (:func:`~dobsyn.interpolation.interpolation_error`): the nominal load response is
        stable and offset-free only when it is 0 (docs/method.md Eq. 28); 0 for a stable
        plant.
    realisation_stable : bool
        On an unstable plant, the blocks of the stable realisation as implemented (``Q_s``,
        ``R_E`` and ``E``, docs/method.md Eq. 30-32) are Hurwitz: no hidden mode can grow;
        True for Fig. 1 on any other plant.

    Examples
    --------
    The certificates of a fixed-form Q on the assumed family of ``e^{-0.5 s}/(2 s + 1)``: none
    fails.

    >>> import control, dobsyn
    >>> from dobsyn.synthesis.fixed import fixed_form
    >>> spec = dobsyn.Spec.from_tf(control.tf([1.0], [2.0, 1.0]), 0.5)
    >>> p = spec.family().nominal
    >>> c = dobsyn.certify(fixed_form(p, 0.5, [p]).qfilter, spec.family(), None,
    ...                    spec.family().members())
    >>> c.failures(), c.q_stable
    ([], True)
    """

    q_stable: bool
    q_proper: bool
    q_over_pn_stable: bool
    q_over_pn_proper: bool
    dc_gain: float
    robust_stability_margin: float | None
    family_worst_rs: float
    family_members_checked: int
    family_all_stable: bool
    family_unstable_members: tuple[int, ...]
    family_min_abs_m: float
    noise_gain: float
    sensitivity_peak: float
    disturbance_bandwidth: float | None
    recovery_bandwidth: float | None
    gamma: float | None = None
    pade_order: int | None = None
    pade_error: float | None = None
    gain_margin_lower: float = 0.0
    gain_margin_upper: float = float("inf")
    interpolation: float = 0.0
    realisation_stable: bool = True

    def failures(self, rs_target: float = 1.0, noise_gain: float = np.inf) -> list[str]:
        """One line per certificate that fails: stability and properness of Q and ``Q Pn^-1``,
        ``Q(0) = 1``, the exact-delay Nyquist of every member, the RS figure against
        ``rs_target`` and the noise gain against ``noise_gain``; empty when every one holds."""
        out = []
        if not self.q_stable:
            out.append("Q is unstable")
        if not self.q_over_pn_stable:
            out.append("Q Pn^-1 is unstable (internal stability R1 fails: Q does not vanish "
                       "at the RHP zeros, or Pn^-1 is used directly)")
        if not (self.q_proper and self.q_over_pn_proper):
            out.append("Q Pn^-1 is improper (relative degree R2 fails)")
        if abs(self.dc_gain - 1.0) > DC_TOL:
            out.append(f"Q(0) = {self.dc_gain:.6g} != 1")
        if self.interpolation > DC_TOL:
            out.append("Q misses the interpolation at the plant's integrators or unstable "
                       f"poles by {self.interpolation:.3g} (Q^(j)(p) = tau^j e^(p tau), "
                       "docs/method.md Eq. 28): the load response leaves an offset or grows")
        if not self.realisation_stable:
            out.append("the stable realisation has an unstable block (Q_s, R_E or E, "
                       "docs/method.md Eq. 30)")
        if not self.family_all_stable:
            out.append("exact-delay Nyquist fails for members "
                       f"{list(self.family_unstable_members)}")
        if self.robust_stability_margin is not None and self.robust_stability_margin > rs_target:
            figure, limit = _apart(self.robust_stability_margin, rs_target)
            out.append(f"RS margin ||W_T Q||_inf = {figure} > {limit}")
        if self.noise_gain > noise_gain * (1 + LIMIT_TOL):
            figure, limit = _apart(self.noise_gain, noise_gain)
            out.append(f"noise gain {figure} > {limit}")
        return out

    def to_dict(self) -> dict:
        """design.json's ``certificates`` object."""
        d = asdict(self)
        d["family_unstable_members"] = list(self.family_unstable_members)
        return d


def _apart(value: float, limit: float) -> tuple[str, str]:
    """``value`` and ``limit`` to 4 significant digits, more where they would read equal (a
    figure just past its limit must not print as "0.8 > 0.8")."""
    for digits in range(4, 18):
        a, b = f"{value:.{digits}g}", f"{limit:.{digits}g}"
        if a != b:
            break
    return a, b


def _dob_loop(qf: QFilter, delta: Callable[[np.ndarray], np.ndarray]
              ) -> Callable[[np.ndarray], np.ndarray]:
    """``w -> L(jw) = Q'(1 + Delta)/(1 - Q')``, the loop the DOB closes around a member."""
    def loop(x: np.ndarray) -> np.ndarray:
        return qf.q_prime(x) * (1.0 + delta(x)) / sensitivity(qf, x)
    return loop


def certify(qf: QFilter, family: PlantFamily, w_t: control.TransferFunction | None = None,
            members: list[DelayPlant] | None = None, points: int = 3000,
            **synthesis_info: Any) -> Certificates:
    """Every check of docs/method.md section 5 on the exact-delay loop; see the module docstring.

    ``members`` defaults to the family's nominal, corners and samples;
    ``synthesis_info`` (gamma, pade_order, pade_error) is recorded as given.

    Parameters
    ----------
    qf : QFilter
        The design's Q and Q Pn^{-1}, as factors.
    family : PlantFamily
        The plant family.
    w_t : control.TransferFunction, optional
        The uncertainty weight, for ``||W_T Q||``.
    members : list of DelayPlant, optional
        The members checked.
    points : int, optional
        Frequency-grid points (refined where needed).
    **synthesis_info
        Recorded as given.

    Returns
    -------
    Certificates
        Every figure and flag of docs/method.md section 5, computed on the exact-delay loop.

    Examples
    --------
    A fixed-form Q on the assumed family of ``e^{-0.5 s}/(2 s + 1)``:

    >>> import control, dobsyn
    >>> from dobsyn.synthesis.fixed import fixed_form
    >>> p = dobsyn.DelayPlant.from_tf(control.tf([1.0], [2.0, 1.0]), 0.5)
    >>> qf = fixed_form(p, 0.5, [p]).qfilter   # Q = 1/(0.5 s + 1)
    >>> fam = dobsyn.Spec.from_tf(control.tf([1.0], [2.0, 1.0]), 0.5).family()
    >>> c = dobsyn.certify(qf, fam, None, fam.members())
    >>> c.family_all_stable, c.family_members_checked, round(c.noise_gain, 3)
    (True, 37, 4.0)
    """
    plant = family.nominal
    members = family.members() if members is None else members
    band = characteristic_band(plant, qf)
    w = with_measured_points(frequency_grid(band, points), members)

    q_poles = np.roots(qf.q.den[0][0])
    qp_poles = np.roots(qf.q_over_pn.den[0][0])
    q_stable = bool(np.all(q_poles.real < 0))
    qp_stable = bool(np.all(qp_poles.real < 0))
    q_proper = qf.q.num[0][0].size <= qf.q.den[0][0].size
    qp_proper = qf.q_over_pn.num[0][0].size <= qf.q_over_pn.den[0][0].size
    dc = float(np.real(qf.q_resp(np.array([0.0]))[0]))

    rs = None
    if w_t is not None and q_stable:
        rs = hinf_norm((w_t,) + tuple(qf.q_factors))
    noise = hinf_norm(qf.q_over_pn_factors) if (qp_stable and qp_proper) else float("inf")

    deltas_of = [lambda x, m=m: relative_deviation(plant, m, x) for m in members]
    # a measured member's between-point bound r: |Delta_true - Delta| <= r (dobsyn.measured)
    radius_of = [lambda x, m=m: m.response_radius(x) / np.abs(plant.freqresp(x))
                 for m in members]
    worst = 0.0
    for d, r in zip(deltas_of, radius_of, strict=True):
        worst = max(worst, refined_max(lambda x, d=d, r=r: np.abs(qf.q_prime(x))
                                       * (np.abs(d(x)) + r(x)), w)[0])

    unstable, min_m, margins = [], np.inf, [(0.0, np.inf)]
    missed = interpolation_error(plant, qf.q_factors) if conditions(plant) else 0.0
    if _closable(plant, qf, missed):
        grid = frequency_grid(band, MARGIN_POINTS)
        shared = qf.q_prime(grid) / sensitivity(qf, grid)   # Q'/(1 - Q'), every member's
        margins = [gain_margins(_dob_loop(qf, d), band, MARGIN_POINTS,
                                values=shared * (1.0 + d(grid))) for d in deltas_of]
        for i, (d, r) in enumerate(zip(deltas_of, radius_of, strict=True)):
            n_wind, mm = _nyquist(qf, d, band)
            if isinstance(members[i], MeasuredPlant):   # every M within |Q'| r of the curve
                mm = min(mm, -refined_max(lambda x, d=d, r=r: np.abs(qf.q_prime(x)) * r(x)
                                          - np.abs(return_difference(qf, d(x), x)[0]), w)[0])
            min_m = min(min_m, mm)
            if n_wind != 0 or mm <= CRITICAL_DISTANCE:
                unstable.append(i)
    else:
        unstable = list(range(len(members)))

    def s_abs(x: np.ndarray) -> np.ndarray:
        return np.abs(sensitivity(qf, x))
    s_peak = refined_max(s_abs, w)[0]
    bw = first_crossing(s_abs, BANDWIDTH_LEVEL, w)
    rec = None
    if len(members) > 1:
        def d_all(x: np.ndarray) -> np.ndarray:
            return np.max(recovery_error(qf, np.array([d(x) for d in deltas_of]), x), axis=0)
        rec = first_crossing(d_all, RECOVERY_TOL, w)
    return Certificates(
        q_stable=q_stable, q_proper=q_proper, q_over_pn_stable=qp_stable,
        q_over_pn_proper=qp_proper, dc_gain=dc, robust_stability_margin=rs,
        family_worst_rs=float(worst), family_members_checked=len(members),
        family_all_stable=not unstable, family_unstable_members=tuple(unstable),
        family_min_abs_m=float(min_m), noise_gain=noise, sensitivity_peak=s_peak,
        disturbance_bandwidth=bw, recovery_bandwidth=rec,
        gain_margin_lower=max(m[0] for m in margins),
        gain_margin_upper=min(m[1] for m in margins),
        interpolation=missed, realisation_stable=_realisation_stable(plant, qf), **synthesis_info)


def _closable(plant: DelayPlant, qf: QFilter, missed: float) -> bool:
    """Whether the Nyquist count of :func:`certify` applies: Q and ``Q Pn^-1`` stable and
    proper, and Q interpolating every unstable pole (``missed``, the interpolation error; a
    pole Q does not interpolate stays a pole of every member's loop)."""
    return (bool(np.all(np.roots(qf.q.den[0][0]).real < 0))
            and bool(np.all(np.roots(qf.q_over_pn.den[0][0]).real < 0))
            and qf.q_over_pn.num[0][0].size <= qf.q_over_pn.den[0][0].size
            and (plant.unstable_poles.size == 0 or missed <= DC_TOL))


def _nyquist(qf: QFilter, delta: Callable[[np.ndarray], np.ndarray],
             band: tuple[float, float],
             shared: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[int, float]:
    """``(W, min |M|)`` of one member's return difference ``M = 1 + Q' Delta``
    (:func:`~dobsyn.lti.winding_number`): its loop is stable when ``W = 0`` and ``M`` keeps
    off 0 (docs/method.md section 5 and 15.5).  ``shared``, the winding grid and ``Q'`` on
    it, spares the members of one Q computing ``Q'`` again."""
    values = None if shared is None else 1.0 + shared[1] * delta(shared[0])
    return winding_number(lambda x: return_difference(qf, delta(x), x)[0], band,
                          WINDING_POINTS, values=values)


def members_stable(qf: QFilter, plant: DelayPlant, members: list[DelayPlant]) -> np.ndarray:
    """Whether each member's exact-delay loop is stable, by :func:`certify`'s Nyquist count
    (the open-loop unstable poles counted: ``Z = -W(M) + (n_m - n)`` for a member with
    ``n_m`` unstable poles against the nominal's ``n``, docs/method.md 15.5): the verdict
    of a loop whose growth is too slow for a simulated horizon to show.

    Parameters
    ----------
    qf : QFilter
        The design's Q and ``Q Pn^-1``, as factors.
    plant : DelayPlant
        The nominal plant.
    members : list of DelayPlant
        The members, each with the nominal's integrators.

    Returns
    -------
    numpy.ndarray
        One bool per member; every one False where Q is not stable, not proper, or misses
        the interpolation at an unstable pole.

    Examples
    --------
    The reactor ``e^{-0.4 s}/(s - 1)``'s fixed form at lam = 1 holds a member of 0.6 times
    the gain, not one of 0.5, whose slow oscillation a 30 s run barely shows:

    >>> import control, dobsyn
    >>> from dobsyn.synthesis.fixed import fixed_form
    >>> def reactor(k):
    ...     return dobsyn.DelayPlant.from_tf(control.tf([k], [1.0, -1.0]), 0.4)
    >>> qf = fixed_form(reactor(1.0), 1.0, [reactor(1.0)]).qfilter
    >>> members_stable(qf, reactor(1.0), [reactor(0.6), reactor(0.5)]).tolist()
    [True, False]
    """
    missed = interpolation_error(plant, qf.q_factors) if conditions(plant) else 0.0
    out = np.zeros(len(members), dtype=bool)
    if not _closable(plant, qf, missed):
        return out
    band = characteristic_band(plant, qf)
    w = np.concatenate([[0.0], frequency_grid(band, WINDING_POINTS)])
    shared = (w, qf.q_prime(w))
    for i, m in enumerate(members):
        def delta(x: np.ndarray, m: DelayPlant = m) -> np.ndarray:
            return relative_deviation(plant, m, x)
        n_wind, mm = _nyquist(qf, delta, band, shared)
        extra = m.unstable_poles.size - plant.unstable_poles.size
        out[i] = -n_wind + extra == 0 and mm > CRITICAL_DISTANCE
    return out


def _realisation_stable(plant: DelayPlant, qf: QFilter) -> bool:
    """Whether every block of the stable realisation as built is Hurwitz (True without one).
    """
    sf = qf.stable_form
    if sf is None:
        return True
    dens = [sf.q_s.den[0][0], plant.reflected_den] + [f.den[0][0] for f in sf.r_e_factors]
    return all(bool(np.all(np.roots(d).real < 0)) for d in dens if d.size > 1)
