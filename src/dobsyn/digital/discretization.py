"""Discretization of the DOB's two filters at a sample time (the package docstring has the
diagram and the reasons): R's modes beyond the Nyquist frequency residualized, the Q path
step invariant with its delay exact (modified z-transform), ``Q Pn^-1`` by prewarped
Tustin, both as second-order sections; and the ZOH-sampled plant the sampled loop is
certified against.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import control
import numpy as np
import scipy.linalg
import scipy.signal
from numpy.typing import ArrayLike

from ..errors import InputError
from ..interpolation import lag_power, taylor
from ..loop import LoopFilters, QFilter, sensitivity
from ..lti import (
    cascade,
    discretize_zoh_split,
    first_crossing,
    frequency_grid,
    in_time_unit,
    series_realization,
    split_delay,
    ss_realization,
    tf_freqresp,
)
from ..options import BANDWIDTH_LEVEL
from ..plant import DelayPlant, conjugate_closed
from ..stable_form import fir_response, held_weights
from .realization import Sections, round_to

__all__ = ["DiscreteFilters", "discretize", "residualize_fast_modes", "dob_bandwidth",
           "origin_zeros", "w_series", "sampled_interpolation_factor",
           "fir_freqresp",
           "invariant_zeros", "zoh_freqresp", "zoh_sampler", "checked_sample_time",
           "SECTIONS_GRID_POINTS"]

SECTIONS_GRID_POINTS = 2000   #: six decades below the Nyquist frequency


def residualize_fast_modes(sys: control.TransferFunction, w_max: float
                           ) -> tuple[control.TransferFunction, tuple[complex, ...]]:
    """Drop the left-half-plane poles and zeros of ``sys`` with ``|root| > w_max``.

    Each dropped factor ``(s - r)`` becomes the constant ``(-r)``, so the DC gain and the
    response well below ``|r|`` are kept (singular-perturbation residualization of a fast
    mode).  Zeros are all dropped; poles only as long as the result stays proper
    (fastest first).  Right-half-plane roots are never touched.  Returns the new transfer
    function and the removed roots.

    Parameters
    ----------
    sys : control.TransferFunction
        A stable SISO filter.
    w_max : float
        Roots faster than this (rad/s) are residualized.

    Returns
    -------
    reduced : control.TransferFunction
        The filter without them, same DC gain.
    removed : tuple of complex
        The roots removed.
    """
    z, p, k = scipy.signal.tf2zpk(sys.num[0][0], sys.den[0][0])
    def fast(r: complex) -> bool:
        return r.real < 0 and abs(r) > w_max

    def groups(roots: np.ndarray) -> list[list[complex]]:  # a real root or a pair, one unit
        return [[r] if abs(r.imag) <= 1e-12 * abs(r) else [r, np.conj(r)]
                for r in roots if r.imag >= -1e-12 * abs(r)]

    keep_z, removed, gain = [], [], complex(k)
    for g in groups(z):
        if fast(g[0]):
            removed += g
            gain *= complex(np.prod([-r for r in g]))
        else:
            keep_z += g
    keep_p = [g for g in groups(p)]
    for g in sorted((g for g in keep_p if fast(g[0])), key=lambda g: -abs(g[0])):
        if sum(map(len, keep_p)) - len(g) >= len(keep_z):
            keep_p.remove(g)
            removed += g
            gain /= complex(np.prod([-r for r in g]))
    if not removed:
        return sys, ()
    poles = [r for g in keep_p for r in g]
    num = np.real(gain) * np.real(np.poly(keep_z)) if keep_z else np.array([np.real(gain)])
    return control.tf(num, np.real(np.poly(poles)) if poles else [1.0]), tuple(removed)


def dob_bandwidth(filters: LoopFilters) -> float | None:
    """First w with ``|1 - Q(jw) e^{-jw taun}| = 1/sqrt 2`` (as :func:`dobsyn.certify`; for a
    stable realisation from ``1 - Q_s e^{-jw taun} - H = (1 - Q') E/Du``).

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
    fir = filters.fir
    if fir is None:
        return first_crossing(lambda x: np.abs(sensitivity(qf, x)), BANDWIDTH_LEVEL, w)
    # a stable realisation: 1 - Q_s e^{-jw tau} - H = (1 - Q') E/Du, and E/Du = 1 - fir
    def sens(x: np.ndarray) -> np.ndarray:
        return np.abs((sensitivity(qf, x) - fir_response(fir, qf.delay, x))
                      / (1 - tf_freqresp(fir, x)))
    return first_crossing(sens, BANDWIDTH_LEVEL, w)


def _pairs(r: np.ndarray) -> np.ndarray:
    """Exact conjugate pairs for zpk2sos (roots from eigenvalue solvers are near-pairs)."""
    return conjugate_closed(r, tol=1e-9)


def invariant_zeros(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Finite zeros of a SISO state-space system: generalized eigenvalues of the Rosenbrock
    pencil ``[[A, B], [C, D]] - z [[I, 0], [0, 0]]`` (QZ, LAPACK ggev).

    Used instead of AB08ND, whose rank decisions drop the sampling zero near -1 of a fast
    sampled filter (first Markov parameter ~1e-5).

    Parameters
    ----------
    a, b, c, d : array_like
        The realization (one input, one output).

    Returns
    -------
    numpy.ndarray
        The finite zeros, complex.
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


def _zoh_parts(a: np.ndarray, b: np.ndarray, ts: float, delay: float
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, int, float]:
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
        Sample time.
    w : numpy.ndarray
        Frequencies in rad/s, up to the Nyquist frequency.

    Returns
    -------
    numpy.ndarray
        Complex ``Pd(e^{jw Ts})``.
    """
    return zoh_sampler(plant, ts)(w)


def zoh_sampler(plant: DelayPlant, ts: float) -> Callable[[ArrayLike], np.ndarray]:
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

    def resp(w: ArrayLike) -> np.ndarray:
        z = np.exp(1j * np.asarray(w, float) * ts)
        return (_split_ss_resp(phi, ga, gb, c, z) + d[0, 0] * (1 / z if f > 0 else 1.0)) * z ** (-m)
    return resp


def _split_ss_resp(phi: np.ndarray, ga: np.ndarray, gb: np.ndarray, c: np.ndarray,
                   z: np.ndarray) -> np.ndarray:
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
        Modes of R too fast for ts, residualized.
    continuous : LoopFilters
        The continuous filters after residualization.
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
    fir_weights : numpy.ndarray
        On a plant with integrators or unstable poles, the FIR of the stable realisation on the held
        commands, ``sum_i w_i u_{j-1-i}`` (:func:`dobsyn.stable_form.held_weights`,
        docs/method.md Eq. 32); empty otherwise.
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
    fir_weights: np.ndarray = field(default_factory=lambda: np.zeros(0))
    q_sections: Sections = field(init=False, repr=False)
    qp_sections: Sections = field(init=False, repr=False)

    def __post_init__(self) -> None:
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
        def err(h: np.ndarray, e: np.ndarray) -> float:
            return np.max(np.abs(h - e)) / max(np.max(np.abs(e)), 1e-300)
        theta = w * self.ts   # the double sections in z, before any form or rounding
        q = _sos_freqresp(self.q_sos, theta) * np.exp(-1j * theta * self.q_delay)
        return float(max(err(q, exact_q), err(_sos_freqresp(self.qp_sos, theta), exact_qp)))

    @property
    def nyquist(self) -> float:
        """The Nyquist frequency ``pi/ts``."""
        return math.pi / self.ts

    def q_freqresp(self, w: np.ndarray) -> np.ndarray:
        """``Hq(e^{jw Ts})``, the deployed Q e^{-taun s}: the command's whole feedback, with the
        FIR ``sum_i w_i z^{-1-i}`` of a stable realisation (:attr:`fir_weights`)."""
        theta = np.asarray(w, float) * self.ts
        out = self.q_sections.freqresp(theta) * np.exp(-1j * theta * self.q_delay)
        return out + fir_freqresp(self.fir_stored, theta)

    @property
    def fir_stored(self) -> np.ndarray:
        """:attr:`fir_weights` rounded to :attr:`precision`, as the target stores them."""
        return round_to(self.fir_weights, self.precision)

    def qp_freqresp(self, w: np.ndarray) -> np.ndarray:
        """``Hqp(e^{jw Ts})``, the deployed Q Pn^{-1}."""
        return self.qp_sections.freqresp(np.asarray(w, float) * self.ts)


def fir_freqresp(weights: np.ndarray, theta: ArrayLike) -> np.ndarray:
    """``W(e^{j theta}) = sum_i w_i e^{-j (1 + i) theta}``: the FIR of the stable realisation on
    the held commands (0 for none).

    Parameters
    ----------
    weights : numpy.ndarray
        ``w_0 .. w_{M-1}``.
    theta : array_like
        ``w Ts``, radians per sample.

    Returns
    -------
    numpy.ndarray
        Complex, on ``theta``.
    """
    theta = np.asarray(theta, float)
    if weights.size == 0:
        return np.zeros(theta.shape, complex)
    return np.exp(-1j * np.outer(theta, np.arange(1, weights.size + 1))) @ weights


def checked_sample_time(ts: object) -> float:
    """``ts`` as a float, refused unless a positive finite number.

    Parameters
    ----------
    ts : float
        The sample time, in the model's time unit.

    Returns
    -------
    float
        The same sample time.

    Raises
    ------
    InputError
        Naming ``ts`` when it is not a positive finite number.
    """
    if isinstance(ts, bool) or not (isinstance(ts, (int, float)) and math.isfinite(ts) and ts > 0):
        raise InputError("ts", "the sample time must be a positive number (in the model's "
                         f"time unit), got {ts!r}")
    return float(ts)


def _q_path(factors: Sequence[control.TransferFunction], delay: float, ts: float
            ) -> tuple[np.ndarray, int, tuple]:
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


def origin_zeros(factors: Sequence[control.TransferFunction]) -> int:
    """The exact zeros at ``s = 0`` of the product of ``factors`` (trailing zero coefficients
    of the numerators less those of the denominators): ``Q Pn^-1`` has one per pole of the
    plant at the origin, built from its factors.

    Parameters
    ----------
    factors : sequence of control.TransferFunction
        The factors.

    Returns
    -------
    int
        The zeros at the origin of their product.
    """
    def trailing(p: np.ndarray) -> int:
        return int(p.size - np.trim_zeros(p, "b").size)
    return sum(trailing(f.num[0][0]) - trailing(f.den[0][0]) for f in factors)


def w_series(sos: np.ndarray, delay: int, order: int) -> np.ndarray:
    """The Taylor coefficients at ``z = 1`` in ``w = 1 - z^{-1}`` of ``z^{-delay}`` times the
    sections ``sos`` (rows ``[b0, b1, b2, 1, a1, a2]`` in ``z^{-1}``), up to ``w^order``:
    ``1 - H = O((z - 1)^{m+1})`` when they are ``1, 0, .., 0`` to ``w^m`` (docs/method.md
    Eq. 35).

    Parameters
    ----------
    sos : numpy.ndarray
        The sections.
    delay : int
        Whole samples of delay.
    order : int
        The highest power kept.

    Returns
    -------
    numpy.ndarray
        Ascending coefficients.

    Examples
    --------
    ``z^{-2} = (1 - w)^2 = 1 - 2 w + w^2``:

    >>> w_series(np.array([[1.0, 0, 0, 1, 0, 0]]), 2, 2).tolist()
    [1.0, -2.0, 1.0]
    """
    def in_w(c: np.ndarray) -> np.ndarray:   # c0 + c1 (1 - w) + c2 (1 - w)^2, descending
        return np.polyadd(np.polyadd([c[0]], c[1] * np.array([-1.0, 1.0])),
                          c[2] * np.array([1.0, -2.0, 1.0]))
    out = np.zeros(order + 1)
    out[0] = 1.0
    for row in np.atleast_2d(sos):
        out = np.convolve(out, taylor(in_w(row[:3]), in_w(row[3:]), order))[:order + 1]
    lag = np.array([math.comb(delay, j) * (-1.0) ** j for j in range(order + 1)])
    return np.convolve(out, lag)[:order + 1]


def _zoh_w_series(factors: Sequence[control.TransferFunction], delay: float, ts: float,
                  order: int) -> np.ndarray:
    """:func:`w_series` of the step-invariant equivalent of ``prod(factors) e^{-delay s}``
    (strictly proper), from its state space: with ``A0 = (I - Phi)^{-1}``,
    ``(zI - Phi)^{-1} = (1 - w) sum_k (-A0 Phi)^k A0 w^k``."""
    a, b, c, _ = series_realization(factors)
    phi, ga, gb, m, _ = _zoh_parts(a, b, ts, delay)
    a0 = np.linalg.inv(np.eye(phi.shape[0]) - phi)
    step, v = -a0 @ phi, a0.copy()
    r, q = np.zeros(order + 1), np.zeros(order + 1)
    for k in range(order + 1):
        r[k], q[k] = float((c @ v @ (gb + ga))[0, 0]), float((c @ v @ ga)[0, 0])
        v = step @ v
    series = np.convolve(np.convolve([1.0, -1.0], r - np.r_[0.0, q[:-1]]),
                         [math.comb(m, j) * (-1.0) ** j for j in range(order + 1)])
    return series[:order + 1]


def sampled_interpolation_factor(filters: LoopFilters, ts: float, m: int, lag: float
                                 ) -> control.TransferFunction:
    """``Phi_s = (1 + b_1 s + .. + b_m s^m)/(lag s + 1)^m`` such that the step-invariant
    ``Hq`` of ``Q Phi_s e^{-taun s}`` meets ``1 - Hq = O((z - 1)^{m+1})``: the sampled form
    of the interpolation at an integrating plant's origin (docs/method.md Eq. 35; the
    continuous Q meets Eq. 28, and a hold adds about half a sample of lag, which leaves an
    offset after a step load). Linear in b: ``Hq(b) = H_0 + sum_j b_j H_j``,
    ``H_j`` the equivalent of ``Q s^j e^{-taun s}/(lag s + 1)^m``.

    Only Fig. 1's ``Q Pn^{-1}`` (with the plant's zeros at the origin) needs it: the stable
    realisation that dobsyn's designs deploy (docs/method.md Eq. 30) feeds ``y`` back at DC,
    and the step-invariant ``Hq(1) = 1`` is then all a step load needs.

    Parameters
    ----------
    filters : LoopFilters
        The continuous filters (in the discretization's time unit).
    ts : float
        Sample time.
    m : int
        Poles of the plant at the origin.
    lag : float
        The time constant of Phi_s's poles.

    Returns
    -------
    control.TransferFunction
        ``Phi_s``, biproper, ``Phi_s(0) = 1``.
    """
    den = lag_power(lag, m)
    cols = [_zoh_w_series(filters.q_factors + (control.tf(np.r_[1.0, np.zeros(j)], den),),
                          filters.delay, ts, m) for j in range(m + 1)]
    b = np.linalg.solve(np.array(cols[1:]).T[1:], -np.array(cols[0])[1:])
    return control.tf(np.r_[b[::-1], 1.0], den)


def discretize(filters: LoopFilters, ts: float) -> DiscreteFilters:
    """The discrete DOB of ``filters`` at ``ts`` (see the module docstring).

    Fast modes are residualized in the factors Q and Q Pn^{-1} share (R of a structured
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

    Examples
    --------
    The fixed-form DOB of ``e^{-0.5 s}/(2 s + 1)`` at 50 ms: the 0.5 s delay and Q's relative
    degree are a delay line of whole samples:

    >>> import control, dobsyn
    >>> from dobsyn.synthesis.fixed import fixed_form
    >>> p = dobsyn.DelayPlant.from_tf(control.tf([1.0], [2.0, 1.0]), 0.5)
    >>> qf = fixed_form(p, 0.5, [p]).qfilter   # Q = 1/(0.5 s + 1)
    >>> df = dobsyn.discretize(dobsyn.LoopFilters.from_qfilter(qf), 0.05)
    >>> df.ts, df.q_delay
    (0.05, 11)
    """
    ts = checked_sample_time(ts)
    # in the filters' own time unit h (a filter of 1e4 rad/s sampled at 10 us is the same
    # problem as one of 1 rad/s at 0.1 s): the z-domain filters are the same, and the
    # companion forms, exponentials and invariant zeros are computed on coefficients near 1
    h = _time_unit(filters)
    df = _discretize_unit(_in_unit(filters, h), ts / h)
    return dataclasses.replace(df, ts=ts, prewarp=df.prewarp and df.prewarp / h,
                               removed_modes=tuple(np.asarray(df.removed_modes) / h),
                               continuous=_in_unit(df.continuous, 1.0 / h))


def _time_unit(filters: LoopFilters | Sequence[control.TransferFunction]) -> float:
    """1 / the geometric mean of the pole magnitudes of ``filters`` (LoopFilters or a
    sequence of transfer functions); 1 s when they have none."""
    if isinstance(filters, LoopFilters):
        filters = filters.q_factors + filters.q_over_pn_factors
    poles = np.concatenate([np.atleast_1d(f.poles()) for f in filters] + [np.zeros(0)])
    mags = np.abs(poles[np.abs(poles) > 0])
    return float(np.exp(-np.mean(np.log(mags)))) if mags.size else 1.0


def _in_unit(filters: LoopFilters, h: float) -> LoopFilters:
    """``filters`` with time in units of h (:func:`~dobsyn.lti.in_time_unit`); a factor Q and
    Q Pn^-1 share stays shared (the residualization of R tells them apart by identity)."""
    done: dict = {}

    def unit(f: control.TransferFunction) -> control.TransferFunction:
        if id(f) not in done:
            done[id(f)] = in_time_unit(f, h)
        return done[id(f)]
    qf = filters.qfilter
    return LoopFilters(tuple(map(unit, filters.q_factors)),
                       tuple(map(unit, filters.q_over_pn_factors)),
                       filters.prefilter, filters.delay / h,
                       None if filters.fir is None else in_time_unit(filters.fir, h),
                       None if qf is None else QFilter(tuple(map(unit, qf.q_factors)),
                                                       tuple(map(unit, qf.q_over_pn_factors)),
                                                       qf.delay / h))


def _discretize_unit(filters: LoopFilters, ts: float) -> DiscreteFilters:
    """:func:`discretize` of filters written in their own time unit (:func:`_time_unit`),
    ``ts`` in that unit."""
    wn = math.pi / ts
    removed: list = []
    swap = {}
    for f in filters.q_factors:
        if any(f is g for g in filters.q_over_pn_factors):
            new, gone = residualize_fast_modes(f, wn)
            swap[id(f)], removed = new, removed + list(gone)
    cont = dataclasses.replace(
        filters, q_factors=tuple(swap.get(id(f), f) for f in filters.q_factors),
        q_over_pn_factors=tuple(swap.get(id(f), f) for f in filters.q_over_pn_factors))
    wb = dob_bandwidth(filters)
    prewarp = wb if (wb is not None and wb < wn) else None
    fs = prewarp / (2 * math.tan(prewarp * ts / 2)) if prewarp else 1 / ts
    m = origin_zeros(filters.q_over_pn_factors)
    if m > 0:   # Fig. 1 on an integrating plant: the hold's lag corrected in both paths (35)
        phi = sampled_interpolation_factor(cont, ts, m, max(1.0 / (wb or wn), ts))
        cont = dataclasses.replace(cont, q_factors=cont.q_factors + (phi,),
                                   q_over_pn_factors=cont.q_over_pn_factors + (phi,))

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
    fir = (held_weights(cont.fir, cont.delay, ts) if cont.fir is not None else np.zeros(0))
    return DiscreteFilters(ts, prewarp, tuple(removed), cont, q_sos, int(q_delay), qp_sos,
                           q_ss, qp_ss, fir_weights=fir)
