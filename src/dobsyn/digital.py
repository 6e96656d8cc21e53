"""The DOB as a discrete filter at a sample time Ts, and the certificates of the sampled loop.

::

    u_r[k] ------------------>(+)-- u[k] --[sat]--+---> ua[k], held on [k Ts, (k+1) Ts)
                               ^ -                 |
                               |                   |
                   dhat[k] = qp[k] - q[k]          |
                               |                   |
      q[k]  = (z^{-L} Hq~(z) ua)[k]      <---------+   Q e^{-taun s}: step invariant (ZOH)
      qp[k] = (Hqp(z) y_meas)[k]         <-- y_meas[k] Q Pn^{-1}: Tustin, prewarped

Why these two discretizations:

* The Q path is driven by the held command ``ua``, which *is* piecewise constant, so the
  step-invariant (zero-order-hold) equivalent is exact: ``q[k]`` equals the continuous
  ``(Q e^{-taun s} ua)(k Ts)``.  The delay ``taun = (m + f) Ts`` (whole samples m, fraction
  f in [0, 1)) is kept exactly by the modified z-transform: the held input switches at
  ``f Ts`` inside the step (Franklin, Powell & Workman, *Digital Control of Dynamic
  Systems*, 3rd ed. 1998, section 6.3; Astrom & Wittenmark, *Computer-Controlled
  Systems*, 3rd ed. 1997, section 2.3).  No Thiran or Lagrange approximation is needed.
* The y path is driven by a sampled continuous signal, for which no discretization is
  exact.  Tustin maps the open left half plane onto the open unit disk and the whole
  jw axis onto the unit circle, so it keeps Q Pn^{-1} stable, its DC gain (hence
  ``Q(0) = 1`` offset-free recovery) and its peak gain (the noise bound R4).  It is
  prewarped at the DOB bandwidth w_b, where the loop's cancellation matters most:
  ``s = (w_b / tan(w_b Ts / 2)) (z - 1)/(z + 1)`` (Astrom & Wittenmark section 8.2).

Before discretizing, the poles and zeros of R faster than the Nyquist frequency pi/Ts
are residualised (DC gain kept), as docs/method.md section 6 pitfall 3 demands; A and Gr are
untouched, so Q still vanishes at every RHP zero.  Both filters are realized as
second-order sections: poles mapped exactly (``e^{p Ts}``, bilinear image), zeros of the
ZOH equivalent as invariant zeros (SLICOT AB08ND through python-control), the relative
degree of the Q path carried as a whole-sample delay line of length L.

The sampled loop is certified against the ZOH-sampled family (modified z-transform of
every member, exact delays): ``M_d = 1 - Hq + Hqp Pd`` is the discrete counterpart of
docs/method.md Eq. (5) (nominally ``M = 1 + Q' Delta``), and every certificate of
:mod:`dobsyn.certificates` that depends on the loop is recomputed on the unit circle.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import control
import numpy as np
import scipy.linalg
import scipy.signal

from . import __version__
from .certificates import DC_TOL
from .config import verification_members
from .designfile import read_design, spec_fingerprint
from .errors import InfeasibleError, InputError
from .files import jsonable
from .loop import LoopFilters, QFilter, sensitivity
from .lti import (
    CRITICAL_DISTANCE,
    cascade,
    characteristic_band,
    discretize_zoh_split,
    first_crossing,
    frequency_grid,
    in_time_unit,
    refined_max,
    series_realization,
    split_delay,
    ss_realization,
    winding_number,
)
from .options import BANDWIDTH_LEVEL, LIMIT_TOL
from .plant import DelayPlant, conjugate_closed
from .realization import (
    FORMS,
    PRECISIONS,
    Roundoff,
    Sections,
    describe,
    roundoff,
    section_pole_radius,
)

__all__ = ["DiscreteFilters", "DiscreteDOB", "SampledCertificates", "discretize",
           "residualise_fast_modes", "zoh_freqresp", "zoh_sampler", "certify_sampled",
           "dob_bandwidth", "largest_sample_time", "TS_SERIES", "TS_DECADES"]

TS_SERIES = (5.0, 2.0, 1.0)   #: the sample times proposed, x 10^k: what a controller offers
TS_DECADES = 5               #: decades below the representable limit searched

#: largest relative deviation of the second-order sections from the exact discretization
#: that a deployed filter may have (checked on the frequency grid)
SECTIONS_TOL = 1e-6
SECTIONS_GRID_POINTS = 2000   #: six decades below the Nyquist frequency
#: largest roundoff bound at u, per unit peak of y, u and u_r, a deployed filter may have
#: (0.1 % of the signal range: the resolution of a 10-bit actuator)
ROUNDOFF_LIMIT = 1e-3


# -------------------------------------------------------------------- pieces
def residualise_fast_modes(sys: control.TransferFunction, w_max: float
                           ) -> tuple[control.TransferFunction, tuple[complex, ...]]:
    """Drop the left-half-plane poles and zeros of ``sys`` with ``|root| > w_max``.

    Each dropped factor ``(s - r)`` becomes the constant ``(-r)``, so the DC gain and the
    response well below ``|r|`` are kept (singular-perturbation residualisation of a fast
    mode).  Zeros are all dropped; poles only as long as the result stays proper
    (fastest first).  Right-half-plane roots are never touched.  Returns the new transfer
    function and the removed roots.

    Parameters
    ----------
    sys : control.TransferFunction
        A stable SISO filter.
    w_max : float
        Roots faster than this (rad/s) are residualised.

    Returns
    -------
    reduced : control.TransferFunction
        The filter without them, same DC gain.
    removed : tuple of complex
        The roots removed.
    """
    z, p, k = scipy.signal.tf2zpk(sys.num[0][0], sys.den[0][0])
    def fast(r):
        return r.real < 0 and abs(r) > w_max

    def groups(roots):  # a real root or a conjugate pair, as one unit
        return [[r] if abs(r.imag) <= 1e-12 * abs(r) else [r, np.conj(r)]
                for r in roots if r.imag >= -1e-12 * abs(r)]

    keep_z, removed, gain = [], [], complex(k)
    for g in groups(z):
        if fast(g[0]):
            removed += g
            gain *= np.prod([-r for r in g])
        else:
            keep_z += g
    keep_p = [g for g in groups(p)]
    for g in sorted((g for g in keep_p if fast(g[0])), key=lambda g: -abs(g[0])):
        if sum(map(len, keep_p)) - len(g) >= len(keep_z):
            keep_p.remove(g)
            removed += g
            gain /= np.prod([-r for r in g])
    if not removed:
        return sys, ()
    poles = [r for g in keep_p for r in g]
    num = np.real(gain) * np.real(np.poly(keep_z)) if keep_z else np.array([np.real(gain)])
    return control.tf(num, np.real(np.poly(poles)) if poles else [1.0]), tuple(removed)


def dob_bandwidth(filters: LoopFilters) -> float | None:
    """First w with ``|1 - Q(jw) e^{-jw taun}| = 1/sqrt 2`` (as :func:`dobsyn.certify`).

    Parameters
    ----------
    filters : LoopFilters
        The loop's filters.

    Returns
    -------
    float or None
        The bandwidth in rad/s; None if ``|1 - Q'|`` never reaches 1/sqrt 2.
    """
    qf = QFilter(filters.q_factors, filters.q_over_pn_factors, filters.delay)
    roots = np.concatenate([np.atleast_1d(r) for f in qf.q_factors for r in (f.poles(), f.zeros())])
    mags = np.abs(roots[np.abs(roots) > 0])
    if mags.size == 0:
        return None
    w = frequency_grid((mags.min() / 100, mags.max() * 100), 3000)
    return first_crossing(lambda x: np.abs(sensitivity(qf, x)), BANDWIDTH_LEVEL, w)


def _pairs(r) -> np.ndarray:
    """Exact conjugate pairs for zpk2sos (roots from eigenvalue solvers are near-pairs)."""
    return conjugate_closed(r, tol=1e-9)


def invariant_zeros(a, b, c, d) -> np.ndarray:
    """Finite zeros of a SISO state-space system: generalized eigenvalues of the Rosenbrock
    pencil ``[[A, B], [C, D]] - z [[I, 0], [0, 0]]`` (QZ, LAPACK ggev).

    Used instead of AB08ND, whose rank decisions drop the sampling zero near -1 of a fast
    sampled filter (first Markov parameter ~1e-5).
    """
    n = a.shape[0]
    pencil = np.block([[a, b], [c, d]])
    e = np.zeros((n + 1, n + 1))
    e[:n, :n] = np.eye(n)
    alpha, beta = scipy.linalg.eig(pencil, e, right=False, homogeneous_eigvals=True)
    finite = np.abs(beta) > 1e-8 * np.abs(alpha)
    return alpha[finite] / beta[finite]


def _sos_freqresp(sos: np.ndarray, theta: np.ndarray) -> np.ndarray:
    return scipy.signal.sosfreqz(sos, worN=np.asarray(theta, float))[1]


def _zoh_parts(a, b, ts: float, delay: float):
    """``x+ = Phi x + Ga v[k-m-1] + Gb v[k-m]`` for an input delayed by ``(m + f) Ts``."""
    m, f = (v[0] for v in split_delay(np.array([delay]), ts))
    m, f = int(m), float(f)
    phi, ga, gb = discretize_zoh_split(a, b, ts, f)
    return phi, ga, gb, m, f


def zoh_freqresp(plant: DelayPlant, ts: float, w: np.ndarray) -> np.ndarray:
    """Frequency response at ``z = e^{jw Ts}`` of the ZOH-sampled ``P(s) e^{-tau s}``.

    Modified z-transform with the delay ``tau = (m + f) Ts`` exact::

        Pd(z) = z^{-m} [ c (zI - Phi)^{-1} (Gb + Ga z^{-1}) + d z^{-[f > 0]} ]

    Parameters
    ----------
    plant : DelayPlant
        The plant.
    ts : float
        Sample time in seconds.
    w : numpy.ndarray
        Frequencies in rad/s, up to the Nyquist frequency.

    Returns
    -------
    numpy.ndarray
        Complex ``Pd(e^{jw Ts})``.
    """
    return zoh_sampler(plant, ts)(w)


def zoh_sampler(plant: DelayPlant, ts: float):
    """:func:`zoh_freqresp` of one plant as a function of w (the discretization done once).

    Parameters
    ----------
    plant, ts
        As :func:`zoh_freqresp`.

    Returns
    -------
    callable
        ``w -> Pd(e^{jw Ts})``.
    """
    h = _time_unit([plant.tf])   # in the plant's own time unit, as discretize
    a, b, c, d = ss_realization(in_time_unit(plant.tf, h))
    phi, ga, gb, m, f = _zoh_parts(a, b, ts / h, plant.delay / h)

    def resp(w):
        z = np.exp(1j * np.asarray(w, float) * ts)
        return (_split_ss_resp(phi, ga, gb, c, z) + d[0, 0] * (1 / z if f > 0 else 1.0)) * z ** (-m)
    return resp


def _split_ss_resp(phi, ga, gb, c, z: np.ndarray) -> np.ndarray:
    """``c (zI - Phi)^{-1} (Gb + Ga z^{-1})`` at the points z."""
    n = phi.shape[0]
    if n == 0:
        return np.zeros(z.shape, dtype=complex)
    lhs = z[:, None, None] * np.eye(n)[None] - phi[None]
    rhs = (gb[:, 0][None, :] + ga[:, 0][None, :] / z[:, None])[..., None]
    return np.linalg.solve(lhs, rhs)[..., 0] @ c[0]


# ------------------------------------------------------------ discretization
@dataclass(frozen=True, eq=False)
class DiscreteFilters:
    """The two filters of the discrete DOB at ``ts`` (module docstring).

    ``q_sos`` realizes ``Hq~``; the Q path is ``z^{-q_delay} Hq~(z)`` (``q_delay >= 1``
    whole samples: the delay of taun plus the relative degree).  ``qp_sos`` realizes
    ``Hqp``.  Sections are rows ``[b0, b1, b2, 1, a1, a2]`` (scipy's layout, z^{-1}).
    ``q_ss = (Phi, Ga, Gb, c, m)`` and ``qp_ss = (a, b, c, d)`` are the same filters in
    state space (the simulator's digital mode runs these).

    Attributes
    ----------
    ts : float
        Sample time.
    prewarp : float or None
        Tustin's prewarping frequency (None: none).
    removed_modes : tuple
        Modes of R too fast for ts, residualised.
    continuous : LoopFilters
        The continuous filters after residualisation.
    q_sos : numpy.ndarray
        Sections of ``Hq~``.
    q_delay : int
        Whole samples of the Q path's delay.
    qp_sos : numpy.ndarray
        Sections of ``Hqp``.
    q_ss : tuple
        ``(Phi, Ga, Gb, c, m)``, the Q path in state space.
    qp_ss : tuple
        ``(a, b, c, d)``, ``Hqp`` in state space.
    form : str
        The sections' form.
    precision : str
        Their coefficients' precision.
    q_sections : Sections
        ``q_sos`` as the target stores them.
    qp_sections : Sections
        ``qp_sos`` as the target stores them.
    """

    ts: float
    prewarp: float | None
    removed_modes: tuple
    continuous: LoopFilters
    q_sos: np.ndarray
    q_delay: int
    qp_sos: np.ndarray
    q_ss: tuple
    qp_ss: tuple
    form: str = "df2t"
    precision: str = "double"
    q_sections: Sections = field(init=False, repr=False)
    qp_sections: Sections = field(init=False, repr=False)

    def __post_init__(self):
        # the sections as the target stores them (form and rounding): every response and
        # certificate of the deployed filter is computed from these
        object.__setattr__(self, "q_sections", Sections.from_sos(self.q_sos, self.form,
                                                                 self.precision))
        object.__setattr__(self, "qp_sections", Sections.from_sos(self.qp_sos, self.form,
                                                                  self.precision))

    def realized(self, form: str, precision: str) -> DiscreteFilters:
        """The same filters stored in another form or precision."""
        return dataclasses.replace(self, form=form, precision=precision)

    @property
    def realization_error(self) -> float:
        """max over both paths of ``|H_sos - H_ss| / max |H_ss|`` on :data:`SECTIONS_GRID_POINTS`
        points of the unit circle: the sections reproduce the exact discretization (a
        self-check)."""
        w = frequency_grid((self.nyquist * 1e-6, self.nyquist), SECTIONS_GRID_POINTS)
        z = np.exp(1j * w * self.ts)
        phi, ga, gb, c, m = self.q_ss
        exact_q = _split_ss_resp(phi, ga, gb, c, z) * z ** (-m)
        a, b, c2, d = self.qp_ss
        exact_qp = _split_ss_resp(a, np.zeros_like(b), b, c2, z) + d[0, 0]
        def err(h, e):
            return np.max(np.abs(h - e)) / max(np.max(np.abs(e)), 1e-300)
        theta = w * self.ts   # the double sections in z, before any form or rounding
        q = _sos_freqresp(self.q_sos, theta) * np.exp(-1j * theta * self.q_delay)
        return float(max(err(q, exact_q), err(_sos_freqresp(self.qp_sos, theta), exact_qp)))

    @property
    def nyquist(self) -> float:
        return math.pi / self.ts

    def q_freqresp(self, w: np.ndarray) -> np.ndarray:
        """``Hq(e^{jw Ts})``, the deployed Q e^{-taun s}."""
        theta = np.asarray(w, float) * self.ts
        return self.q_sections.freqresp(theta) * np.exp(-1j * theta * self.q_delay)

    def qp_freqresp(self, w: np.ndarray) -> np.ndarray:
        """``Hqp(e^{jw Ts})``, the deployed Q Pn^{-1}."""
        return self.qp_sections.freqresp(np.asarray(w, float) * self.ts)


def _sample_time(ts) -> float:
    if isinstance(ts, bool) or not (isinstance(ts, (int, float)) and math.isfinite(ts) and ts > 0):
        raise InputError("ts", f"the sample time must be a positive number of seconds, got {ts!r}")
    return float(ts)


def _q_path(factors, delay: float, ts: float):
    """SOS and delay line of the ZOH equivalent of ``prod(factors) e^{-delay s}``."""
    a, b, c, d = series_realization(factors)
    if a.shape[0] == 0:   # Q = 0 (a feedback controller run as a DOB loop)
        return np.array([[0.0, 0, 0, 1, 0, 0]]), 1, (np.zeros((0, 0)), np.zeros((0, 1)),
                                                    np.zeros((0, 1)), np.zeros((1, 0)), 0)
    if abs(d[0, 0]) > 0:
        raise InputError("q", "Q must be strictly proper to be run as a digital DOB")
    phi, ga, gb, m, f = _zoh_parts(a, b, ts, delay)
    # Hq = z^{-m} c (zI - Phi)^{-1}(Gb + Ga z^{-1}) = z^{-m-[f>0]} G(z), G proper:
    #   f > 0:  G = c Gb + c (zI - Phi)^{-1} (Phi Gb + Ga);   f = 0:  G = c (zI - Phi)^{-1} Gb
    g = (phi, phi @ gb + ga, c, c @ gb) if f > 0 else (phi, gb, c, np.zeros((1, 1)))
    extra = 1 if f > 0 else 0
    zeros = _pairs(invariant_zeros(*g))
    cont_poles = _pairs(np.concatenate([np.atleast_1d(fa.poles()) for fa in factors]))
    poles = _pairs(np.exp(cont_poles * ts))
    rel = poles.size - zeros.size
    # gain from G(1) = Q(0); 1 - e^{p Ts} by expm1 keeps slow poles accurate
    g1 = float((g[2] @ np.linalg.solve(np.eye(phi.shape[0]) - g[0], g[1]) + g[3])[0, 0])
    k = g1 * np.prod(-np.expm1(cont_poles * ts)) / np.prod(1 - zeros)
    sos = scipy.signal.zpk2sos(np.concatenate([zeros, np.zeros(rel)]), poles, float(np.real(k)))
    return sos, m + extra + rel, (phi, ga, gb, c, m)


def discretize(filters: LoopFilters, ts: float) -> DiscreteFilters:
    """The discrete DOB of ``filters`` at ``ts`` (see the module docstring).

    Fast modes are residualised in the factors Q and Q Pn^{-1} share (R of a structured
    design), so both change consistently; the prewarp frequency is the DOB bandwidth of
    the given Q (plain Tustin if it has none below the Nyquist frequency).

    Parameters
    ----------
    filters : LoopFilters
        The continuous design's filters.
    ts : float
        Sample time (s).

    Returns
    -------
    DiscreteFilters
        The sampled Q e^{-taun s} (ZOH, modified z-transform) and Q Pn^{-1} (prewarped Tustin)
        as cascaded second-order sections.

    References
    ----------
    Franklin, Powell and Workman (1998), chapter 6; docs/method.md section 10.
    """
    ts = _sample_time(ts)
    # in the filters' own time unit h (a filter of 1e4 rad/s sampled at 10 us is the same
    # problem as one of 1 rad/s at 0.1 s): the z-domain filters are the same, and the
    # companion forms, exponentials and invariant zeros are computed on coefficients near 1
    h = _time_unit(filters)
    df = _discretize_unit(_in_unit(filters, h), ts / h)
    return dataclasses.replace(df, ts=ts, prewarp=df.prewarp and df.prewarp / h,
                               removed_modes=tuple(np.asarray(df.removed_modes) / h),
                               continuous=_in_unit(df.continuous, 1.0 / h))


def _time_unit(filters) -> float:
    """1 / the geometric mean of the pole magnitudes of ``filters`` (LoopFilters or a
    sequence of transfer functions); 1 s when they have none."""
    if isinstance(filters, LoopFilters):
        filters = filters.q_factors + filters.q_over_pn_factors
    poles = np.concatenate([np.atleast_1d(f.poles()) for f in filters] + [np.zeros(0)])
    mags = np.abs(poles[np.abs(poles) > 0])
    return float(np.exp(-np.mean(np.log(mags)))) if mags.size else 1.0


def _in_unit(filters: LoopFilters, h: float) -> LoopFilters:
    """``filters`` with time in units of h (:func:`~dobsyn.lti.in_time_unit`); a factor Q and
    Q Pn^-1 share stays shared (the residualisation of R tells them apart by identity)."""
    done: dict = {}

    def unit(f):
        if id(f) not in done:
            done[id(f)] = in_time_unit(f, h)
        return done[id(f)]
    return LoopFilters(tuple(map(unit, filters.q_factors)),
                       tuple(map(unit, filters.q_over_pn_factors)),
                       filters.prefilter, filters.delay / h)


def _discretize_unit(filters: LoopFilters, ts: float) -> DiscreteFilters:
    """:func:`discretize` of filters written in their own time unit (:func:`_time_unit`),
    ``ts`` in that unit."""
    wn = math.pi / ts
    removed: list = []
    swap = {}
    for f in filters.q_factors:
        if any(f is g for g in filters.q_over_pn_factors):
            new, gone = residualise_fast_modes(f, wn)
            swap[id(f)], removed = new, removed + list(gone)
    cont = LoopFilters(tuple(swap.get(id(f), f) for f in filters.q_factors),
                       tuple(swap.get(id(f), f) for f in filters.q_over_pn_factors),
                       filters.prefilter, filters.delay)
    wb = dob_bandwidth(filters)
    prewarp = wb if (wb is not None and wb < wn) else None
    fs = prewarp / (2 * math.tan(prewarp * ts / 2)) if prewarp else 1 / ts

    q_sos, q_delay, q_ss = _q_path(cont.q_factors, cont.delay, ts)

    zs, ps, k = [], [], 1.0
    for f in cont.q_over_pn_factors:
        z, p, kk = scipy.signal.tf2zpk(f.num[0][0], f.den[0][0])
        zs.append(z)
        ps.append(p)
        k *= kk
    zd, pd, kd = scipy.signal.bilinear_zpk(np.concatenate(zs), np.concatenate(ps), k, fs)
    qp_sos = scipy.signal.zpk2sos(_pairs(zd), _pairs(pd), float(np.real(kd)))
    qp_ss = cascade([tuple(np.atleast_2d(x) for x in scipy.signal.cont2discrete(
        ss_realization(f), 1 / fs, method="bilinear")[:4]) for f in cont.q_over_pn_factors])
    return DiscreteFilters(ts, prewarp, tuple(removed), cont, q_sos, int(q_delay), qp_sos,
                           q_ss, qp_ss)


# ------------------------------------------------------------- certificates
@dataclass(frozen=True)
class SampledCertificates:
    """Certificates of the sampled loop (module docstring), beside the continuous ones.

    ``family_worst_rs = max_p max_w |M_d - 1| = max |Hqp Pd - Hq|`` is the sampled
    counterpart of ``max |Delta_p Q'|``; ``nominal_mismatch = max |M_d - 1|`` of the nominal
    model (exactly 0 in continuous time).  Stability: winding of ``M_d(e^{jw Ts})`` around
    0 over the unit circle for every member (all blocks are stable and ``M_d(inf) = 1``, so
    zero winding means no closed-loop pole outside the unit circle).

    Attributes
    ----------
    ts : float
        Sample time.
    nyquist_frequency : float
        ``pi/ts``.
    prewarp_frequency : float or None
        Tustin's prewarping frequency (None: none).
    removed_modes : tuple
        Modes of R too fast for ts, residualised.
    q_dc : float
        ``Hq(1)``.
    loop_dc : float
        ``Hqp(1) Pd(1)``.
    noise_gain : float
        ``max |Hqp|`` on the unit circle.
    continuous_noise_gain : float
        The continuous design's.
    family_worst_rs : float
        ``max_p max_w |M_d - 1|``.
    continuous_family_worst_rs : float
        The continuous design's ``max |Delta_p Q'|``.
    nominal_mismatch : float
        ``max |M_d - 1|`` of the nominal model.
    family_members_checked : int
        Members sampled and checked.
    family_all_stable : bool
        Every ``M_d`` winds 0 times around 0.
    family_unstable_members : tuple
        Indices of those that do not.
    family_min_abs_m : float
        ``min_p min_w |M_d|``.
    disturbance_bandwidth : float or None
        First w where ``|1 - Hq| = 1/sqrt 2``.
    continuous_disturbance_bandwidth : float or None
        The continuous design's.
    realization_error : float
        The sections against the exact discretization, relative.
    precision : str
        ``"double"`` or ``"single"``.
    realization : str
        The sections' form (``"df2t"`` or ``"delta"``).
    section_pole_radius : float
        The largest pole radius of the sections.
    roundoff : Roundoff or None
        The roundoff bound at u (None: not computed).
    """

    ts: float
    nyquist_frequency: float
    prewarp_frequency: float | None
    removed_modes: tuple
    q_dc: float
    loop_dc: float
    noise_gain: float
    continuous_noise_gain: float
    family_worst_rs: float
    continuous_family_worst_rs: float
    nominal_mismatch: float
    family_members_checked: int
    family_all_stable: bool
    family_unstable_members: tuple
    family_min_abs_m: float
    disturbance_bandwidth: float | None
    continuous_disturbance_bandwidth: float | None
    realization_error: float
    precision: str = "double"
    realization: str = "df2t"
    section_pole_radius: float = 0.0
    roundoff: Roundoff | None = None

    @property
    def margin_loss(self) -> float:
        """How much of the RS margin sampling costs (positive: lost)."""
        return self.family_worst_rs - self.continuous_family_worst_rs

    def failures(self, rs_target: float = 1.0, noise_gain: float = np.inf) -> list[str]:
        out = []
        if not self.realization_error <= SECTIONS_TOL:
            out.append(f"the second-order sections deviate {self.realization_error:.2g} from the "
                       "exact discretization")
        if not self.section_pole_radius < 1:
            out.append(f"a section's pole as stored in {self.precision} precision lies at radius "
                       f"{self.section_pole_radius:.9g} >= 1")
        r = self.roundoff
        if r is not None and self.roundoff_per_unit > ROUNDOFF_LIMIT:
            out.append(f"{self.precision}-precision roundoff may reach {self.roundoff_per_unit:.3g}"
                       f" of the signal peak at u (limit {ROUNDOFF_LIMIT:g})")
        if r is not None and not r.settled and self.precision == "single":
            out.append(f"the roundoff bound did not settle within {r.samples} samples (the loop "
                       "is too slow for this Ts in single precision)")
        if abs(self.q_dc - 1) > DC_TOL or abs(self.loop_dc - 1) > DC_TOL:
            out.append(f"DC gains Hq(1) = {self.q_dc:.6g}, Hqp(1) Pd(1) = {self.loop_dc:.6g} != 1")
        if not self.family_all_stable:
            out.append("the sampled loop is unstable for members "
                       f"{list(self.family_unstable_members)}")
        if self.family_worst_rs > rs_target:
            out.append(f"sampled family worst |M_d - 1| = {self.family_worst_rs:.4g} > RS target "
                       f"{rs_target:.4g} (continuous {self.continuous_family_worst_rs:.4g})")
        if self.noise_gain > noise_gain * (1 + LIMIT_TOL):
            out.append(f"sampled noise gain max |Hqp| = {self.noise_gain:.4g} > {noise_gain:.4g}")
        return out

    @property
    def roundoff_per_unit(self) -> float:
        """The roundoff bound at ``u`` when ``y``, ``u`` and ``u_r`` peak at 1."""
        r = self.roundoff
        return 0.0 if r is None else r.bound(1.0, 1.0, 1.0)

    def arithmetic_failures(self) -> list[str]:
        """The failures another form or precision may cure: sections as stored, roundoff,
        DC gains (the others are the sampled loop's, whatever the arithmetic)."""
        return [f for f in self.failures() if f.startswith(("a section", "single-", "double-",
                                                           "the roundoff", "DC gains"))]

    def to_dict(self) -> dict:
        d = asdict(self)
        d["removed_modes"] = _roots_json(self.removed_modes)
        d["roundoff"] = None if self.roundoff is None else self.roundoff.to_dict()
        d["family_unstable_members"] = list(self.family_unstable_members)
        d["margin_loss"] = self.margin_loss
        return d

    def summary(self) -> str:
        def f(x):
            return "n/a" if x is None else f"{x:.4g}"
        return "\n".join([
            f"sampled    Ts = {self.ts:g} s (Nyquist {self.nyquist_frequency:.4g} rad/s), Tustin "
            f"prewarped at {f(self.prewarp_frequency)} rad/s, {len(self.removed_modes)} fast "
            "modes of R residualised",
            f"margin     sampled family worst |M_d - 1| = {self.family_worst_rs:.4g} (continuous "
            f"{self.continuous_family_worst_rs:.4g}, loss {self.margin_loss:+.3g}) over "
            f"{self.family_members_checked} members, "
            + ("all stable" if self.family_all_stable else
               f"UNSTABLE for {list(self.family_unstable_members)}"),
            f"noise      max |Hqp| = {self.noise_gain:.4g} "
            f"(continuous {self.continuous_noise_gain:.4g}); "
            f"nominal mismatch max |M_d - 1| = {self.nominal_mismatch:.3g}; bandwidth "
            f"{f(self.disturbance_bandwidth)} rad/s (continuous "
            f"{f(self.continuous_disturbance_bandwidth)})",
            f"arithmetic {self.precision} precision, {describe(self.realization)} sections: pole "
            f"radius <= {self.section_pole_radius:.7g}, DC gains {self.q_dc:.7g} / "
            f"{self.loop_dc:.7g}, roundoff at u <= {self.roundoff_per_unit:.2g} per unit peak of "
            "y, u and u_r",
        ])


def _on_grids(f):
    """``f`` remembering its values on the grids it is called on (a grid is its bytes)."""
    seen: dict[bytes, np.ndarray] = {}

    def g(x):
        x = np.asarray(x, dtype=float)
        key = x.tobytes()
        if key not in seen:
            seen[key] = f(x)
        return seen[key]
    return g


@np.errstate(over="ignore", invalid="ignore", divide="ignore")   # non-finite M_d: not certified
def certify_sampled(df: DiscreteFilters, nominal: DelayPlant, members: Sequence[DelayPlant],
                    continuous: Mapping[str, Any], points: int = 3000,
                    with_roundoff: bool = True, stop_above: float | None = None
                    ) -> SampledCertificates:
    """The sampled-loop certificates of ``df`` against the ZOH-sampled ``members``.

    ``continuous`` holds the continuous design's ``noise_gain``, ``family_worst_rs`` and
    ``disturbance_bandwidth`` (as in design.json) for the comparison.  Frequencies run from
    the plant's characteristic band up to the Nyquist frequency, where ``M_d`` is real.

    Parameters
    ----------
    df : DiscreteFilters
        The discrete Q e^{-taun s}, Q Pn^{-1} and prefilter.
    nominal : DelayPlant
        The nominal plant.
    members : sequence of DelayPlant
        The members sampled and checked (Nyquist of each ``M_d``).
    continuous : mapping of str to float or None
        The continuous design's figures.
    points : int, optional
        Frequency grid size.
    with_roundoff : bool, optional
        Also bound the roundoff of the target's arithmetic (:func:`~dobsyn.realization.roundoff`).
    stop_above : float, optional
        Stop at the first member that is unstable or whose ``max |M_d - 1|`` exceeds this (the
        certificate then covers the members checked so far, and fails).

    Returns
    -------
    SampledCertificates
        Stability of every member, RS margin, noise gain and bandwidth of the sampled loop,
        and their loss against the continuous design.
    """
    ts, wn = df.ts, df.nyquist
    lo = min(characteristic_band(nominal)[0], wn / 1e4)
    w = frequency_grid((lo, wn), points)
    # every member's M_d is evaluated on the same grids: the filters' responses once per grid
    hq, hqp = _on_grids(df.q_freqresp), _on_grids(df.qp_freqresp)
    def loop_of(pd):   # M_d of one member, its sampler bound now
        return lambda x: 1 - hq(x) + hqp(x) * pd(x)
    m_of = [loop_of(zoh_sampler(p, ts)) for p in members]
    pd_nom = zoh_sampler(nominal, ts)
    def m_nom(x):
        return 1 - hq(x) + hqp(x) * pd_nom(x)

    worst, unstable, min_m, checked = 0.0, [], np.inf, 0
    for i, m in enumerate(m_of):
        worst = max(worst, refined_max(lambda x, m=m: np.abs(m(x) - 1), w)[0])
        n_wind, mm = winding_number(m, (lo, wn), points)
        min_m = min(min_m, mm)
        checked += 1
        if n_wind != 0 or mm <= CRITICAL_DISTANCE:
            unstable.append(i)
        if stop_above is not None and (unstable or worst > stop_above):
            break   # failed already: a sample-time search needs no more members
    zero = np.array([0.0])
    def sens(x):
        return np.abs((1 - hq(x)) / m_nom(x))
    return SampledCertificates(
        ts=ts, nyquist_frequency=wn, prewarp_frequency=df.prewarp,
        removed_modes=df.removed_modes,
        q_dc=float(np.real(hq(zero)[0])),
        loop_dc=float(np.real(hqp(zero)[0] * pd_nom(zero)[0])),
        noise_gain=refined_max(lambda x: np.abs(hqp(x)), w)[0],
        continuous_noise_gain=float(continuous["noise_gain"]),
        family_worst_rs=float(worst),
        continuous_family_worst_rs=float(continuous["family_worst_rs"]),
        nominal_mismatch=refined_max(lambda x: np.abs(m_nom(x) - 1), w)[0],
        family_members_checked=checked, family_all_stable=not unstable,
        family_unstable_members=tuple(unstable), family_min_abs_m=float(min_m),
        disturbance_bandwidth=first_crossing(sens, BANDWIDTH_LEVEL, w),
        continuous_disturbance_bandwidth=continuous.get("disturbance_bandwidth"),
        realization_error=df.realization_error, precision=df.precision,
        realization=df.form,
        section_pole_radius=section_pole_radius(df.q_sections, df.qp_sections),
        roundoff=(roundoff(df.q_sections, df.q_delay, df.qp_sections, pd_nom, ts)
                  if with_roundoff else None))


# ------------------------------------------------------------------ the DOB
def _limit(v, name: str) -> float:
    if v is None:
        return -math.inf if name == "u_min" else math.inf
    if not isinstance(v, (int, float)) or math.isnan(v):
        raise InputError(name, f"must be a number, got {v!r}")
    return float(v)


#: ``DiscreteDOB.status`` values (the ``status`` output of the C and Structured Text code)
STATUS_AUTOMATIC, STATUS_MANUAL, STATUS_LIMITED = 0, 1, 2


class DiscreteDOB:
    """The deployable discrete DOB: ``step(y_meas, u_r) -> u`` once per sample.

    ``u[k] = sat(u_r[k] - d_hat[k])``, ``d_hat = (Hqp y_meas)[k] - (Hq ua)[k]``; with
    ``antiwindup`` (default) the Q path is fed the applied, saturated command ``ua`` so the
    disturbance estimate does not wind up while the actuator is at a limit;
    ``antiwindup=False`` feeds the unsaturated command (for comparison only).

    Manual mode (bumpless transfer): ``step(y, u_r, manual=True, u_manual=v)`` applies
    ``sat(v)`` and feeds it to the Q path, so ``d_hat`` keeps estimating the disturbance
    from the command the plant really receives.  An outer controller that tracks
    ``u_manual + d_hat`` while in manual (its command in automatic would then apply exactly
    ``u_manual``) switches over with no step beyond one sample's change of ``d_hat``.

    The state is three arrays: the Q path's delay line and the two cascades' states; the
    sections run in ``filters.form`` with the coefficients rounded to ``filters.precision``
    (the arithmetic here is double precision: the reference that single-precision targets
    are checked against, within ``certificates.roundoff``).

    Build with :meth:`from_design` or :meth:`from_file`; both refuse (``InfeasibleError``)
    a sample time at which the sampled loop fails its certificates in every form, and
    (``InputError``) one that cannot represent the allpass factor or the DOB bandwidth.

    Attributes
    ----------
    filters : DiscreteFilters
        The sections, their form and precision, the delay line length.
    u_min, u_max : float
        Command limits (infinite when none).
    antiwindup : bool
        Feed the Q path the applied command (True) or the unsaturated one.
    certificates : SampledCertificates or None
        The sampled-loop certificates of the stored sections (None when not verified).
    fingerprint : str
        The design's ``spec_fingerprint``.
    realization_note : str
        Which form was taken and why (empty when the first form passed).
    d_hat : float
        The disturbance estimate of the last sample.
    status : int
        :data:`STATUS_AUTOMATIC`, :data:`STATUS_MANUAL` or :data:`STATUS_LIMITED` (automatic,
        command at a limit) after the last sample.
    """

    def __init__(self, filters: DiscreteFilters, u_min: float | None = None,
                 u_max: float | None = None, antiwindup: bool = True,
                 certificates: SampledCertificates | None = None, fingerprint: str = "",
                 realization_note: str = ""):
        self.filters = filters
        self.u_min, self.u_max = _limit(u_min, "u_min"), _limit(u_max, "u_max")
        if self.u_min >= self.u_max:
            raise InputError("u_max", f"must exceed u_min ({self.u_max:g} <= {self.u_min:g})")
        self.antiwindup = antiwindup
        self.certificates = certificates
        self.fingerprint = fingerprint
        self.realization_note = realization_note
        self._q = filters.q_sections.step_function()
        self._qp = filters.qp_sections.step_function()
        self.reset()

    @property
    def ts(self) -> float:
        return self.filters.ts

    def reset(self) -> None:
        """Zero every state (the loop at rest)."""
        self.q_state = np.zeros((len(self.filters.q_sos), 2))
        self.qp_state = np.zeros((len(self.filters.qp_sos), 2))
        self.u_line = np.zeros(self.filters.q_delay)
        self.head = 0
        self.d_hat = 0.0
        self.status = STATUS_AUTOMATIC

    def step(self, y_meas: float, u_r: float, manual: bool = False,
             u_manual: float = 0.0) -> float:
        """The command for this sample from the measurement and the outer controller's command
        (in manual, ``sat(u_manual)``, the states tracking it)."""
        q = self._q(self.q_state, float(self.u_line[self.head]))
        qp = self._qp(self.qp_state, float(y_meas))
        self.d_hat = qp - q
        u = float(u_manual) if manual else float(u_r) - self.d_hat
        ua = min(max(u, self.u_min), self.u_max)
        self.status = (STATUS_MANUAL if manual else
                       STATUS_LIMITED if ua != u else STATUS_AUTOMATIC)
        self.u_line[self.head] = ua if (self.antiwindup or manual) else u
        self.head = self.head + 1 if self.head + 1 < self.u_line.size else 0
        return ua

    # ---------------------------------------------------------------- builders
    @classmethod
    def from_design(cls, design, ts: float, u_min: float | None = None,
                    u_max: float | None = None, verify: bool = True,
                    precision: str = "double") -> DiscreteDOB:
        """From a :class:`~dobsyn.Design`; limits default to its ``[simulation]`` ones;
        ``precision`` is the target's (``"double"`` or ``"single"``).

        Parameters
        ----------
        design : Design
            The continuous design.
        ts : float
            Sample time, s.
        u_min, u_max : float, optional
            Command limits (default the design's ``[simulation]`` ones).
        verify : bool, optional
            Certify the sampled loop on the verification members.
        precision : str, optional
            ``"double"`` or ``"single"``.

        Returns
        -------
        DiscreteDOB
            At rest; refused when the sampled loop fails its certificates.

        Examples
        --------
        An H-infinity design sampled at 10 ms, its sampled loop certified again on every
        member; at rest, a measured step of 1 gives the command that starts to reject it:

        >>> import control, dobsyn
        >>> d = dobsyn.design(dobsyn.Spec.from_tf(control.tf([1.0], [1.0, 1.0]), 0.5,
        ...                                       engine="hinf"))
        >>> dob = dobsyn.DiscreteDOB.from_design(d, 0.01)
        >>> dob.certificates.family_all_stable
        True
        >>> bool(dob.step(1.0, 0.0) < 0)
        True
        """
        c = design.certificates
        return cls._build(LoopFilters.from_design(design), design.spec, ts, u_min, u_max,
                          {"noise_gain": c.noise_gain, "family_worst_rs": c.family_worst_rs,
                           "disturbance_bandwidth": c.disturbance_bandwidth},
                          verification_members(design.spec) if verify else None,
                          spec_fingerprint(design.spec), precision)

    @classmethod
    def from_file(cls, path: str | Path, ts: float, u_min: float | None = None,
                  u_max: float | None = None, verify: bool = True,
                  precision: str = "double") -> DiscreteDOB:
        """From a design.json written by ``dobsyn design`` (version and fingerprint checked)."""
        stored = read_design(path)
        return cls._build(stored.filters, stored.spec, ts, u_min, u_max, stored.continuous,
                          verification_members(stored.spec) if verify else None,
                          stored.fingerprint, precision)

    @classmethod
    def _build(cls, filters, spec, ts, u_min, u_max, continuous, members, fingerprint,
               precision="double"):
        if precision not in PRECISIONS:
            raise InputError("precision", f"must be one of {sorted(PRECISIONS)}, got "
                             f"{precision!r}")
        sim = spec.simulation
        u_min = sim.u_min if u_min is None else u_min
        u_max = sim.u_max if u_max is None else u_max
        plant = spec.family().nominal
        _check_representable(_sample_time(ts), plant, continuous.get("disturbance_bandwidth"))
        exact = discretize(filters, ts)
        if members is None:
            return cls(exact.realized(FORMS[0], precision), u_min, u_max,
                       fingerprint=fingerprint)
        d = spec.design
        tried = []
        limits = (1.0 if d.fixed else d.rs_target, d.noise_gain)
        for form in FORMS:   # the first form whose stored sections keep every certificate
            df = exact.realized(form, precision)
            cert = certify_sampled(df, plant, members, continuous, with_roundoff=False,
                                   stop_above=limits[0])
            bad = cert.failures(*limits)
            if not bad:   # the roundoff bound last: it is the costly one
                cert = dataclasses.replace(cert, roundoff=roundoff(
                    df.q_sections, df.q_delay, df.qp_sections, zoh_sampler(plant, df.ts), df.ts))
                bad = cert.failures(*limits)
            if bad and len(cert.arithmetic_failures()) < len(bad):
                tried.append((form, "; ".join(bad)))
                break   # the sampled loop itself fails: no form can cure it
            if not bad:
                note = "".join(f"{describe(f)} in {precision} precision fails ({why}); "
                               for f, why in tried)
                note += f"{describe(form)} taken" if tried else ""
                return cls(df, u_min, u_max, certificates=cert, fingerprint=fingerprint,
                           realization_note=note)
            tried.append((form, "; ".join(bad)))
        why = "; ".join(f"{describe(f)}: {b}" for f, b in tried)
        raise InfeasibleError(f"sample time {exact.ts:g} s: the sampled loop fails its "
                              f"certificates in {precision} precision ({why}); sample faster")

    def to_dict(self) -> dict:
        """The exported filter: sections, delay line, limits, how it was discretized."""
        df = self.filters
        def lim(v):
            return v if math.isfinite(v) else None
        return {
            "format": "dobsyn-discrete-dob", "dobsyn_version": __version__, "ts": df.ts,
            "spec_fingerprint": self.fingerprint,
            "equation": "u[k] = sat(u_r[k] - qp[k] + q[k]); q = z^-L Hq~(z) ua, qp = Hqp(z) y_meas",
            "q_path": {"delay_samples": df.q_delay, "sos": df.q_sos.tolist(),
                       "discretization": "step invariant (ZOH) of Q e^{-taun s}, taun = (m + f) Ts "
                                         "exact (modified z-transform)"},
            "q_over_pn": {"sos": df.qp_sos.tolist(),
                          "discretization": "Tustin" + (f" prewarped at {df.prewarp:.6g} rad/s"
                                                        if df.prewarp else "")},
            "sos_layout": "[b0, b1, b2, a0 = 1, a1, a2] per section, in z^-1, direct form II "
                          "transposed, cascaded",
            "precision": df.precision,
            "realization": {
                "form": df.form, "description": describe(df.form), "note": self.realization_note,
                "layout": ("[b0, b1, b2, a1, a2]" if df.form == "df2t" else
                           "[c0, c1, c2, d1, d2] in rho = z - 1: y = c0 x + s1; s1 += c1 x - d1 y"
                           " + s2; s2 += c2 x - d2 y (s2 updated from its old value)"),
                "q_coefficients": df.q_sections.coef.tolist(),
                "qp_coefficients": df.qp_sections.coef.tolist(),
            },
            "u_min": lim(self.u_min), "u_max": lim(self.u_max),
            "removed_modes": _roots_json(df.removed_modes),
            "sampled_certificates": (None if self.certificates is None
                                     else self.certificates.to_dict()),
        }

    def to_json(self) -> str:
        return json.dumps(jsonable(self.to_dict()), indent=2) + "\n"


def _roots_json(roots) -> list:
    return [[float(np.real(r)), float(np.imag(r))] for r in roots]


def _check_representable(ts: float, plant: DelayPlant, bandwidth: float | None) -> None:
    """The Nyquist frequency must lie above every RHP zero (else the allpass factor aliases)
    and above the DOB bandwidth; the delay is exact at any Ts."""
    wn = math.pi / ts
    if plant.rhp_zeros.size and np.max(np.abs(plant.rhp_zeros)) >= wn:
        raise InputError("ts", f"{ts:g} s is too long: its Nyquist frequency {wn:.4g} rad/s is "
                         f"below the RHP zero at {np.max(np.abs(plant.rhp_zeros)):.4g} rad/s")
    if bandwidth is not None and bandwidth >= wn:
        raise InputError("ts", f"{ts:g} s is too long: its Nyquist frequency {wn:.4g} rad/s is "
                         f"below the DOB bandwidth {bandwidth:.4g} rad/s")


def largest_sample_time(make, plant: DelayPlant, bandwidth: float | None):
    """The largest sample time of the 1-2-5 series (:data:`TS_SERIES` x 10^k) that keeps
    every sampled-loop certificate, tried downward from the representable limit (the
    Nyquist frequency above the RHP zeros and the DOB bandwidth, :func:`_check_representable`)
    for :data:`TS_DECADES` decades.  The certificates need not fail monotonically with Ts, so
    the first that passes from above is taken, never one interpolated between tries.

    Parameters
    ----------
    make : callable
        ``ts -> DiscreteDOB``, certified (raises InfeasibleError when the sampled loop fails,
        InputError when ts cannot represent the design).
    plant : DelayPlant
        The nominal plant (its RHP zeros).
    bandwidth : float or None
        The continuous design's disturbance bandwidth, rad/s.

    Returns
    -------
    dob : DiscreteDOB
        The filter at the proposed sample time.
    statement : str
        The proposal in words, with the next larger try and why it failed.

    Raises
    ------
    InfeasibleError
        When no sample time in the searched decades keeps the certificates.
    """
    rates = [float(np.max(np.abs(plant.rhp_zeros)))] if plant.rhp_zeros.size else []
    rates += [bandwidth] if bandwidth else []
    limit = math.pi / max(rates or [plant.fastest_scale])
    k = math.floor(math.log10(limit))
    tries = [m * 10.0 ** (k - j) for j in range(TS_DECADES + 1) for m in TS_SERIES]
    why = None
    for ts in (t for t in tries if t < limit):
        try:
            dob = make(ts)
        except (InfeasibleError, InputError) as e:
            why = (ts, str(e).split(": ", 1)[-1])
            continue
        above = (f"; {why[0]:g} s fails ({why[1]})" if why else "")
        return dob, (f"Ts = {ts:g} s proposed: the largest of the 1-2-5 series below the "
                     f"representable {limit:.3g} s that keeps every sampled-loop certificate"
                     + above)
    raise InfeasibleError(f"no sample time from {limit:.3g} s down {TS_DECADES} decades keeps "
                          "the sampled-loop certificates" + (f" ({why[1]})" if why else ""))

