"""The LTI helpers every other module uses: frequency responses, grids, norms, winding
numbers, realizations, cascades and discretizations (one place for each, as scipy.signal's
``_lti_conversion``).  SISO transfer functions are python-control objects; realizations are
(A, B, C, D) tuples of 2-D arrays.  Nothing here knows about plants, families or designs
beyond duck-typed roots (``characteristic_band``).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from typing import Any

import control
import numpy as np
import scipy.linalg
import scipy.signal
import slycot
from scipy.optimize import brentq

from .threads import quiet_warnings

__all__ = ["polyval", "trim_leading", "tf_freqresp", "frequency_grid", "characteristic_band",
           "refined_max", "first_crossing",
           "hinf_norm", "winding_number", "closed_loop_rhp_poles", "removable_at_zero",
           "rolloff_filter",
           "ss_realization", "companion_realizations",
           "series_realization", "cascade",
           "expm_blocks", "discretize_foh", "discretize_zoh_split", "split_delay",
           "block_diagonal", "series_block_diagonal", "balanced_realization", "in_time_unit",
           "CRITICAL_DISTANCE", "BLOCK_CONDMAX", "BALANCED_CONDMAX"]

#: ``min_w |M(jw)|`` at or below which a loop counts as touching the critical point
#: (:func:`winding_number`): not certified stable, whatever the winding
CRITICAL_DISTANCE = 1e-9

#: bound on the condition number of the block-diagonalizing similarity
#: (:func:`block_diagonal`): rounding in the new coordinates grows at most by this factor
BLOCK_CONDMAX = 100.0


def polyval(c: np.ndarray, s: np.ndarray) -> np.ndarray:
    """``c_0 s^n + ... + c_n`` by Horner's rule, the recursion and rounding of
    ``numpy.polyval`` without its per-call conversions (the frequency responses of a design
    evaluate polynomials tens of thousands of times, mostly of a few coefficients).

    Parameters
    ----------
    c : numpy.ndarray
        Coefficients, descending powers, at least one.
    s : numpy.ndarray
        Where to evaluate.

    Returns
    -------
    numpy.ndarray
        The values, the shape of ``s``.

    Examples
    --------
    >>> import numpy as np
    >>> polyval(np.array([1.0, 2.0, 3.0]), np.array([2j]))   # -4 + 4j + 3
    array([-1.+4.j])
    """
    y = np.full(np.shape(s), c[0], dtype=np.result_type(c, s))
    for ci in c[1:]:
        y = y * s + ci
    return y


def trim_leading(c: np.ndarray) -> np.ndarray:
    """``c`` without its leading zeros (``numpy.trim_zeros(c, "f")`` of a 1-D array; that
    function costs 20 microseconds a call in numpy 2).

    Parameters
    ----------
    c : numpy.ndarray
        1-D coefficients.

    Returns
    -------
    numpy.ndarray
        A view from the first nonzero entry (empty when all are zero).

    Examples
    --------
    >>> trim_leading(np.array([0.0, 0.0, 1.0, 0.0]))
    array([1., 0.])
    """
    nz = np.flatnonzero(c)
    return c[nz[0]:] if nz.size else c[:0]


def tf_freqresp(sys: control.TransferFunction, w: np.ndarray) -> np.ndarray:
    """Complex ``sys(jw)`` of a SISO transfer function, by polynomial evaluation.

    Parameters
    ----------
    sys : control.TransferFunction
        SISO, proper or not.
    w : numpy.ndarray
        Frequencies in rad/s.

    Returns
    -------
    numpy.ndarray
        ``num(jw) / den(jw)``, complex, the shape of ``w``.
    """
    s = 1j * np.asarray(w, dtype=float)
    return polyval(sys.num[0][0], s) / polyval(sys.den[0][0], s)


def frequency_grid(band: tuple[float, float], points: int = 2000) -> np.ndarray:
    """Logarithmically spaced frequencies over ``band``.

    Parameters
    ----------
    band : tuple of float
        ``(w_min, w_max)`` in rad/s, both positive.
    points : int, optional
        Number of frequencies.

    Returns
    -------
    numpy.ndarray
        ``points`` frequencies from ``w_min`` to ``w_max`` inclusive.
    """
    return np.logspace(np.log10(band[0]), np.log10(band[1]), points)


def characteristic_band(plant: Any, qf: Any = None) -> tuple[float, float]:
    """Frequencies (rad/s) spanning every pole, zero and the delay corner 1/taun (capped at
    1000x the fastest root), widened 100x.  A zero of Q's factors counts up to the fastest
    pole or plant root only: above Q's poles it rolls off, and a zero far above them (a
    reduced filter's numerator with a roundoff-sized leading coefficient puts one at 1e9
    rad/s) would spread the grid's points over decades no figure depends on.

    Parameters
    ----------
    plant : DelayPlant
        Anything with ``poles``, ``zeros`` and ``delay``.
    qf : QFilter, optional
        Its factors' poles and zeros are spanned too.

    Returns
    -------
    tuple of float
        ``(w_min, w_max)``.
    """
    roots, q_zeros = [plant.poles, plant.zeros], []
    if qf is not None:
        for f in qf.q_factors + qf.q_over_pn_factors:
            roots.append(np.roots(f.den[0][0]))
            q_zeros.append(np.roots(f.num[0][0]))

    def magnitudes(rs: list) -> np.ndarray:
        m = np.abs(np.concatenate([np.atleast_1d(r) for r in rs])) if rs else np.zeros(0)
        return m[m > 0]
    mags = list(magnitudes(roots)) or [1.0]
    mags += list(np.minimum(magnitudes(q_zeros), max(mags)))
    if plant.delay > 0:
        # a delay corner far above every pole and zero adds nothing but dynamic range
        mags.append(min(1.0 / plant.delay, 1e3 * max(mags)))
    return min(mags) / 100.0, max(mags) * 100.0


#: points of each round of :func:`refined_max`'s zoom (a bracket shrinks 16-fold a round)
REFINE_POINTS = 33


def refined_max(f: Callable[..., np.ndarray], w: np.ndarray, xtol: float = 1e-10
                ) -> tuple[float, float]:
    """Maximum of a scalar function of w over a grid, refined near the top point: a zoom in
    log w between its neighbors, each round :data:`REFINE_POINTS` evenly spaced points
    (one vectorised call of ``f``) and the bracket narrowed to the best one's neighbors,
    until it is ``xtol`` wide.  A function that is smooth near its top is known to
    ``f'' xtol^2`` there; the rounds are about eight calls of ``f`` instead of Brent's
    thirty-odd scalar ones (of the same cost: a call's Python overhead, not its points, is
    the time).

    Parameters
    ----------
    f : callable
        ``f(w) -> numpy.ndarray`` of real values, vectorised over ``w``.
    w : numpy.ndarray
        Increasing frequency grid.
    xtol : float, optional
        Width of the last bracket, in log w.

    Returns
    -------
    value : float
        The refined maximum (never below the grid's).
    w_peak : float
        Where it is attained.

    Examples
    --------
    The peak of ``1 / |1 - w^2 + 0.02 j w|`` (damping 0.01) between grid points:

    >>> import numpy as np
    >>> v, at = refined_max(lambda w: 1 / np.abs(1 - w ** 2 + 0.02j * w),
    ...                     np.geomspace(0.1, 10.0, 50))
    >>> round(v, 4), round(at, 6)
    (50.0025, 0.9999)
    """
    v = f(w)
    k = int(np.argmax(v))
    best, at = float(v[k]), float(w[k])
    lo, hi = np.log(w[max(k - 1, 0)]), np.log(w[min(k + 1, w.size - 1)])
    while hi - lo > xtol:
        x = np.linspace(lo, hi, REFINE_POINTS)
        fx = f(np.exp(x))
        j = int(np.argmax(fx))
        if fx[j] > best:
            best, at = float(fx[j]), float(np.exp(x[j]))
        lo, hi = x[max(j - 1, 0)], x[min(j + 1, x.size - 1)]
    return best, at


def first_crossing(f: Callable[..., np.ndarray], level: float, w: np.ndarray
                   ) -> float | None:
    """Smallest w where a function starting below ``level`` reaches it (brentq on the bracket).

    Parameters
    ----------
    f : callable
        ``f(w) -> numpy.ndarray``, vectorised over ``w``.
    level : float
        The level to reach.
    w : numpy.ndarray
        Increasing frequency grid that brackets the crossing.

    Returns
    -------
    float or None
        The crossing frequency; ``w[0]`` if ``f`` starts at or above ``level``; None if it
        never reaches it on the grid.
    """
    v = f(w) - level
    above = np.flatnonzero(v >= 0)
    if above.size == 0:
        return None
    k = int(above[0])
    if k == 0:
        return float(w[0])
    return float(brentq(lambda x: f(np.array([x]))[0] - level, w[k - 1], w[k], xtol=1e-12))


def hinf_norm(factors: Sequence[control.TransferFunction]) -> float:
    """``||prod factors||_inf`` of stable rational factors.

    AB13DD (Bruinsma-Steinbuch) on their series connection, and the peak of the product of
    the factors' own frequency responses on a grid spanning every root, refined near its
    top; the larger of the two.  The grid guards AB13DD against ill-conditioned
    realizations: for ``Gr/PM`` of a plant with a sixfold pole it reported 18.5 where the
    factors peak at 20.03.

    Parameters
    ----------
    factors : sequence of control.TransferFunction
        Stable, proper SISO factors of the product.

    Returns
    -------
    float
        The H-infinity norm of the product.

    Examples
    --------
    A resonance of damping 0.01 peaks at ``1/(2 zeta sqrt(1 - zeta^2))``:

    >>> import control
    >>> z = 0.01
    >>> round(hinf_norm([control.tf([1.0], [1.0, 2 * z, 1.0])]), 4)
    50.0025

    References
    ----------
    N. A. Bruinsma and M. Steinbuch, "A fast algorithm to compute the H-infinity norm of a
    transfer function matrix", Systems & Control Letters 14, 1990 (SLICOT AB13DD).
    """
    # the cascade of each factor's own small realization (python-control's conversion of
    # each factor was two thirds of the time of a call), handed to AB13DD as
    # control.linfnorm does, without building a StateSpace (a fifth of a call)
    a, b, c, d = series_realization(factors)
    n = a.shape[0]
    ab = float(np.abs(d[0, 0])) if n == 0 else float(slycot.ab13dd(
        "C", "I", "S", "Z" if d[0, 0] == 0 else "D", n, 1, 1, a, np.eye(n), b, c, d, 1e-8)[0])
    mags = np.abs(np.concatenate([np.roots(trim_leading(c)) for f in factors
                                  for c in (f.num[0][0], f.den[0][0])] + [np.ones(1)]))
    mags = mags[mags > 0]
    w = frequency_grid((mags.min() / 100.0, mags.max() * 100.0), 2000)
    def resp(x: np.ndarray) -> np.ndarray:
        return np.abs(np.prod([tf_freqresp(f, x) for f in factors], axis=0))
    return max(ab, refined_max(resp, w)[0])


def winding_number(m_of_w: Callable[..., np.ndarray], band: tuple[float, float],
                   points: int = 4000, max_refine: int = 25,
                   values: np.ndarray | None = None) -> tuple[int, float]:
    """Encirclements of 0 by ``M(jw)`` for w in (-inf, inf) and ``min |M|``.

    M is real at w = 0 and tends to 1; by conjugate symmetry the winding over the whole
    axis is twice the unwrapped phase change over [0, w_max] divided by 2 pi.  The grid
    is refined wherever consecutive phase steps exceed pi/4.  ``band[1]`` must lie where
    ``|M - 1| < 1`` from there on (Q strictly proper: :func:`characteristic_band` ensures it),
    or, for a sampled loop, be the Nyquist frequency, where ``M`` is real again and the
    same count covers the whole unit circle (:mod:`dobsyn.digital`).

    Parameters
    ----------
    m_of_w : callable
        ``M(w) -> numpy.ndarray`` of complex values, vectorised, defined at ``w = 0``.
    band : tuple of float
        ``(w_min, w_max)`` of the logarithmic grid (0 is added in front).
    points : int, optional
        Initial grid size.
    max_refine : int, optional
        Rounds of bisection where the phase jumps.
    values : numpy.ndarray, optional
        ``M`` on the initial grid (0, then ``frequency_grid(band, points)``), when the
        caller has it (several members sharing Q's response); ``m_of_w`` is then called
        only where the grid is refined.

    Returns
    -------
    winding : int
        Net encirclements of the origin (0 for a stable loop by the Nyquist criterion on a
        stable open loop, docs/method.md section 5).
    min_modulus : float
        ``min_w |M(jw)|`` on the refined grid (distance to the critical point); 0 when ``M``
        is not finite somewhere on the grid (then no count is certified).

    Examples
    --------
    ``M = (s - 1)/(s + 1)`` (one RHP zero) encircles the origin once; ``(s + 2)/(s + 1)``
    does not:

    >>> winding_number(lambda w: (1j * w - 1) / (1j * w + 1), (1e-3, 1e3))[0]
    -1
    >>> winding_number(lambda w: (1j * w + 2) / (1j * w + 1), (1e-3, 1e3))[0]
    0
    """
    w = np.concatenate([[0.0], frequency_grid(band, points)])
    m = m_of_w(w) if values is None else values
    if not np.all(np.isfinite(m)):   # a pole on the contour, or an overflow: not certified
        return 0, 0.0
    for _ in range(max_refine):
        steps = np.abs(np.angle(m[1:] / m[:-1]))
        bad = np.flatnonzero(steps > np.pi / 4)
        if bad.size == 0:
            break
        mid = 0.5 * (w[bad] + w[bad + 1])
        w = np.sort(np.concatenate([w, mid]))
        m = m_of_w(w)
    phase = np.sum(np.angle(m[1:] / m[:-1]))
    return int(round(phase / np.pi)), float(np.min(np.abs(m)))


def removable_at_zero(f: Callable[[np.ndarray], np.ndarray], eps: float
                      ) -> Callable[[np.ndarray], np.ndarray]:
    """``f`` with its value at ``w = 0``, where it is not finite, a removable singularity (a
    zero against a pole, as ``Q Pn^-1`` against an integrating plant), replaced by its limit:
    Richardson extrapolation ``2 f(eps) - f(2 eps)`` (error ``O(eps^2)``).

    Parameters
    ----------
    f : callable
        Vectorised ``w -> f(w)``, finite for ``w != 0``.
    eps : float
        The extrapolation's step, small against the scale on which f varies.

    Returns
    -------
    callable
        Vectorised, finite at 0.

    Examples
    --------
    ``(s / (s + 1)) (1 / s)`` at ``s = 0`` is 1:

    >>> g = removable_at_zero(lambda w: (1j * w / (1j * w + 1)) / (1j * w), 1e-6)
    >>> round(float(abs(g(np.array([0.0]))[0])), 9)
    1.0
    """
    def g(w: np.ndarray) -> np.ndarray:
        w = np.asarray(w, dtype=float)
        zero = w == 0
        if not np.any(zero):
            return f(w)
        out = np.empty(w.shape, dtype=complex)
        out[~zero] = f(w[~zero])
        out[zero] = _value_at_zero(f, eps)
        return out
    return g


def _value_at_zero(f: Callable[[np.ndarray], np.ndarray], eps: float) -> complex:
    """``f(0)`` when it is finite there, else ``2 f(eps) - f(2 eps)``."""
    try:
        with np.errstate(all="ignore"):
            v = complex(f(np.array([0.0]))[0])
        if np.isfinite(v):
            return v
    except np.linalg.LinAlgError:   # a state-space response at its own pole
        pass
    near = f(np.array([eps, 2 * eps]))
    return complex(2 * near[0] - near[1])


def closed_loop_rhp_poles(loop: Callable[[np.ndarray], np.ndarray],
                          band: tuple[float, float],
                          open_rhp: Sequence[complex] | np.ndarray = (),
                          integrators: int = 0, at_zero: float | None = None,
                          points: int = 4000) -> tuple[int, float]:
    """Closed-loop poles in the open right half-plane of the unity feedback around ``L``, by
    the Nyquist criterion with the open loop's unstable poles counted: ``Z = P - N``, ``N``
    the counter-clockwise encirclements of -1 by ``L(jw)`` (docs/method.md section 15.5),
    the imaginary axis indented around the poles at the origin.

    The count is the winding of ``F(s) = (1 + L(s)) (s/(s + 1))^k prod_p (s - p)/(s + conj p)``
    (:func:`winding_number`): the factors cancel the ``k`` poles of ``L`` at the origin and
    its poles ``p`` in the open right half-plane without moving any zero of ``1 + L`` (each
    ``(s - p)/(s + conj p)`` has modulus 1 on the axis and no pole there or to its right),
    so ``F`` is analytic in the closed right half-plane and its zeros there are exactly the
    closed-loop poles (``Z`` is minus the winding of ``F``, each Blaschke factor's -1
    counting one open-loop pole); delays ``e^{-tau s}`` are carried exactly by ``L``.

    Parameters
    ----------
    loop : callable
        ``w -> L(jw)``, vectorised; need not be finite at ``w = 0``.
    band : tuple of float
        ``(w_min, w_max)``, ``w_max`` where ``|L| < 1`` from there on (``L`` strictly
        proper).
    open_rhp : sequence of complex, optional
        The poles of ``L`` with a positive real part, with multiplicity, pairs complete.
    integrators : int, optional
        The order ``k`` of ``L``'s pole at the origin.
    at_zero : float, optional
        ``lim_{s -> 0} s^k L(s)`` when ``k > 0`` (``F(0)``, real); default: ``L(0)`` with
        ``k = 0`` and ``s^k L(s)`` at ``1e-9 band[0]`` otherwise.
    points : int, optional
        Initial grid of :func:`winding_number`.

    Returns
    -------
    rhp_poles : int
        Closed-loop poles with a positive real part (0: stable, unless ``min_modulus`` is 0).
    min_modulus : float
        ``min_w |F(jw)|`` (0 when ``F`` is not finite somewhere, or a closed-loop pole lies
        on the axis: not certified).

    References
    ----------
    H. Nyquist, "Regeneration theory", Bell Syst. Tech. J. 11, 1932; the indentation at the
    origin as in K. J. Astrom and R. M. Murray, Feedback Systems, 2nd ed., section 10.2.

    Examples
    --------
    ``e^{-0.4 s}/(s - 1)`` with a proportional gain: stable for ``K = 2``, not for ``K = 0.5``
    (too little to hold the pole) nor ``K = 4.5`` (too much for the delay):

    >>> import numpy as np
    >>> def count(k):
    ...     loop = lambda w: k * np.exp(-0.4j * w) / (1j * w - 1)
    ...     return closed_loop_rhp_poles(loop, (1e-3, 1e3), open_rhp=[1.0])[0]
    >>> count(0.5), count(2.0), count(4.5)
    (1, 0, 2)
    """
    w_eps = 1e-9 * band[0]
    blaschke = [complex(p) for p in open_rhp]

    def f_of(w: np.ndarray) -> np.ndarray:
        s = 1j * np.asarray(w, dtype=float)
        with np.errstate(divide="ignore", invalid="ignore"):
            f = (1.0 + loop(w)) * (s / (s + 1.0)) ** integrators
        for p in blaschke:
            f = f * (s - p) / (s + np.conj(p))
        if integrators:   # F(0) = lim s^k L(s) times the Blaschke factors' (-1)^P
            zero = (at_zero if at_zero is not None
                    else float(np.real(loop(np.array([w_eps]))[0] * (1j * w_eps) ** integrators)))
            f = np.where(w == 0, zero * (-1.0) ** len(blaschke), f)
        return f

    winding, min_modulus = winding_number(f_of, band, points)   # F has no RHP pole: Z = -N
    return -winding, min_modulus


def rolloff_filter(eps: float, rho: int) -> control.TransferFunction:
    """``Gr = 1/(eps s + 1)^rho`` (docs/method.md Eq. 10).

    Parameters
    ----------
    eps : float
        Time constant.
    rho : int
        Order (the relative degree the filter adds).

    Returns
    -------
    control.TransferFunction
        ``Gr``, with ``Gr(0) = 1``.
    """
    den = np.array([1.0])
    for _ in range(rho):
        den = np.polymul(den, [eps, 1.0])
    return control.tf([1.0], den)


def in_time_unit(sys: control.TransferFunction, h: float) -> control.TransferFunction:
    """``G(s'/h)``: the same filter with time measured in units of ``h`` seconds (``s' = h
    s``), denominator monic.  Coefficient k of ``s^n`` becomes ``c_k h^{-n}``, so a filter
    with poles near ``1/h`` gets coefficients near 1: what a companion realization, its
    exponential or its invariant zeros need when the plant is written in hours or in
    microseconds (coefficients spanning ``p^n`` overflow or lose the small roots).

    Parameters
    ----------
    sys : control.TransferFunction
        A SISO filter in seconds.
    h : float
        The time unit, s.

    Returns
    -------
    control.TransferFunction
        ``G(s'/h)``: the response at ``w' = w h`` equals ``G(jw)``.

    Examples
    --------
    >>> import control
    >>> g = in_time_unit(control.tf([1.0], [3600.0, 1.0]), 3600.0)
    >>> [float(x) for x in g.num[0][0]], [float(x) for x in g.den[0][0]]
    ([1.0], [1.0, 1.0])
    """
    num, den = trim_leading(sys.num[0][0]), trim_leading(sys.den[0][0])
    def scale(c: np.ndarray) -> np.ndarray:
        return c * float(h) ** -np.arange(c.size - 1, -1, -1, dtype=float)
    num, den = scale(np.asarray(num, float)), scale(np.asarray(den, float))
    return control.tf(num / den[0], den / den[0])


def ss_realization(sys: control.LTI) -> tuple[np.ndarray, ...]:
    """Balanced-scaling realization of a SISO transfer function.

    The controllable canonical form of :func:`companion_realizations`.

    Parameters
    ----------
    sys : control.TransferFunction
        Proper SISO transfer function.

    Returns
    -------
    tuple of numpy.ndarray
        ``(A, B, C, D)`` as 2-D arrays; no state for a zero or a static gain.
    """
    if not np.any(sys.num[0][0]):  # Q = 0 of a feedback controller or of no DOB at all
        return np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.zeros((1, 1))
    num, den = trim_leading(sys.num[0][0]), trim_leading(sys.den[0][0])
    if den.size == 1:   # a static gain (A = 1 without RHP zeros): no state, scipy gives one
        return np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.array([[num[0] / den[0]]])
    return tuple(x[0] for x in companion_realizations(num[None, :], den[None, :]))


def companion_realizations(num: np.ndarray, den: np.ndarray) -> tuple[np.ndarray, ...]:
    """Balanced controllable canonical forms of S transfer functions of one order k >= 1.

    With ``den`` scaled monic and ``num`` padded to k + 1 coefficients: ``A`` has first row
    ``-den[1:]`` and ones below the diagonal, ``B = e_1``, ``C = num[1:] - num[0] den[1:]``,
    ``D = num[0]`` (scipy's ``tf2ss`` form); then a diagonal power-of-two similarity per
    system (LAPACK gebal through ``matrix_balance``) so that rows and columns of A have
    comparable norms.

    Parameters
    ----------
    num : numpy.ndarray
        ``(S, <= k + 1)`` numerator coefficients, descending powers of s.
    den : numpy.ndarray
        ``(S, k + 1)`` denominator coefficients, leading ones nonzero.

    Returns
    -------
    tuple of numpy.ndarray
        ``(A, B, C, D)`` of shapes ``(S, k, k)``, ``(S, k, 1)``, ``(S, 1, k)``, ``(S, 1, 1)``.

    References
    ----------
    T. Kailath, *Linear Systems*, Prentice-Hall, 1980, section 2.1 (controller form);
    B. N. Parlett and C. Reinsch, "Balancing a matrix for calculation of eigenvalues and
    eigenvectors", Numer. Math. 13, 1969 (gebal).
    """
    S, k = den.shape[0], den.shape[1] - 1
    lead = den[:, :1]
    den = den / lead
    num = np.hstack([np.zeros((S, k + 1 - num.shape[1])), num]) / lead
    a = np.zeros((S, k, k))
    a[:, 0, :] = -den[:, 1:]
    a[:, np.arange(1, k), np.arange(k - 1)] = 1.0
    b = np.zeros((S, k, 1))
    b[:, 0, 0] = 1.0
    c = (num[:, 1:] - num[:, :1] * den[:, 1:])[:, None, :]
    for i in range(S):
        with np.errstate(invalid="ignore"):   # scipy casts its unused permutation to int
            _, (scale, _) = scipy.linalg.matrix_balance(a[i], permute=False, separate=True)
        a[i] *= (1 / scale)[:, None] * scale[None, :]
        b[i] /= scale[:, None]
        c[i] *= scale[None, :]
    return a, b, c, num[:, :1, None]


def series_realization(factors: Sequence[control.LTI]) -> tuple[np.ndarray, ...]:
    """Realization of ``prod factors`` as a cascade of each factor's realization.

    Building Q from its factors keeps every block small and well scaled; one companion
    form of the product would have coefficients spanning many decades.

    Parameters
    ----------
    factors : sequence of control.TransferFunction
        Proper SISO factors, the first applied first.

    Returns
    -------
    tuple of numpy.ndarray
        ``(A, B, C, D)`` of the product (:func:`cascade` of :func:`ss_realization`).
    """
    return cascade([ss_realization(f) for f in factors])


def cascade(blocks: Sequence[tuple[np.ndarray, ...]]) -> tuple[np.ndarray, ...]:
    """Series connection of SISO (A, B, C, D) blocks, first block first (continuous or discrete).

    Parameters
    ----------
    blocks : sequence of tuple of numpy.ndarray
        ``(A, B, C, D)`` per block.

    Returns
    -------
    tuple of numpy.ndarray
        ``(A, B, C, D)`` of the series connection, block-lower-triangular ``A``.
    """
    a, b, c, d = blocks[0]
    for a2, b2, c2, d2 in blocks[1:]:  # x2' = a2 x2 + b2 (c x + d v)
        n1, n2 = a.shape[0], a2.shape[0]
        big = np.zeros((n1 + n2, n1 + n2))
        big[:n1, :n1], big[n1:, n1:], big[n1:, :n1] = a, a2, b2 @ c
        b = np.vstack([b, b2 @ d])
        c = np.hstack([d2 @ c, c2])
        a, d = big, d2 @ d
    return a, b, c, d


_ABC = tuple[np.ndarray, np.ndarray, np.ndarray]   # a realization's (A, B, C)


def block_diagonal(a: np.ndarray, b: np.ndarray, c: np.ndarray,
                   condmax: float = BLOCK_CONDMAX) -> tuple:
    """Similar realization ``(S^-1 A S, S^-1 B, C S)`` with ``S^-1 A S`` block diagonal.

    ``S = D T``: ``D`` the diagonal, power-of-two balancing of A (LAPACK gebal, exact in
    floating point), ``T`` the block-diagonalizing transformation of the balanced matrix with
    ``cond(T) <= condmax`` (SLICOT MB03RD, :func:`_modal_form`); eigenvalues too close
    to be split within that bound share a block, in real Schur form.  The input-output map is
    unchanged; the exponential ``e^{Ah}`` of a block-diagonal A is block diagonal with the
    same blocks, so a step costs ``sum n_i^2`` multiply-adds instead of ``n^2``.

    Parameters
    ----------
    a, b, c : numpy.ndarray
        ``(n, n)``, ``(n, m)`` and ``(p, n)``.
    condmax : float
        Bound on ``cond(T)``.

    Returns
    -------
    tuple
        ``(A, B, C, sizes)``: the new matrices and the block sizes along the diagonal.

    References
    ----------
    C. Bavely and G. W. Stewart, "An algorithm for computing reducing subspaces by block
    diagonalization", SIAM J. Numer. Anal. 16(2), 1979 (SLICOT MB03RD).
    """
    n = a.shape[0]
    if n == 0:
        return a, b, c, np.zeros(0, dtype=int)
    _, (scale, _) = scipy.linalg.matrix_balance(a, permute=False, separate=True)
    scaled = a * (1 / scale)[:, None] * scale[None, :], b / scale[:, None], c * scale[None, :]
    out = _split(*scaled, condmax)
    if not _same_response((a, b, c), out[:3]):
        # a near-defective cluster stays one block in real Schur form, whose strictly upper
        # part can be so large that the block's resolvent and exponential lose every digit
        # (a 12-fold Laguerre pole: 59 % error in Q(jw)); the balanced matrix is kept whole
        return (*scaled, np.array([n]))
    return out


#: bound on the condition number of the block-diagonalizing transformation from a balanced
#: start (:func:`series_block_diagonal`): lightly damped poles close together (a reduced R
#: on an arc toward -0.3 rad/s, ah_g2_n8) split only above 1e3; the rounding of a step in
#: those coordinates is then at most 1e4 eps = 2e-12 of the state's scale
BALANCED_CONDMAX = 1e4


def series_block_diagonal(factors: Sequence[control.TransferFunction],
                          condmax: float = BLOCK_CONDMAX,
                          balanced_condmax: float = BALANCED_CONDMAX) -> tuple:
    """:func:`block_diagonal` of the series connection of stable SISO factors
    (:func:`series_realization`), also tried from better-conditioned starts when its blocks
    hold eigenvalues far apart (:func:`_spread`).

    A high-order factor's companion form has a Vandermonde eigenvector matrix (cond 1.7e4
    for a convex engine's R of order 18), and MB03RD then leaves its poles in one block (17
    of 18; the simulator's step costs ``sum n_i^2``).  The other starts are the cascade of
    each factor's balanced realization (:func:`balanced_realization`) and that cascade's
    own balanced realization (balancing the cascade of companion forms at once lost 4e-4
    of Q Pn^-1's response on simc_lhp_zero; balancing a cascade whose Hankel singular
    values fall to 1e-15, a rolloff of order 8, loses its response too).  The first
    block form that costs less and has the factors' response (:func:`_same_response`, as
    :func:`block_diagonal` checks its own) is kept.

    Parameters
    ----------
    factors : sequence of control.TransferFunction
        Proper SISO factors, first factor first.
    condmax : float
        Bound on the block-diagonalizing transformation's condition number from the
        companion forms.
    balanced_condmax : float
        The bound from a balanced start.

    Returns
    -------
    tuple
        ``(A, B, C, D, sizes)``.
    """
    a, b, c, d = series_realization(factors)
    out = block_diagonal(a, b, c, condmax)
    if _spread(out):
        for start in _balanced_starts(factors):
            other = _split(*start, balanced_condmax)
            if (np.sum(other[3] ** 2) < np.sum(out[3] ** 2)
                    and _same_response((a, b, c), other[:3])):
                out = other
                break
    return (*out[:3], d, out[3])


def _balanced_starts(factors: Sequence[control.TransferFunction]) -> Iterator[_ABC]:
    """The cascade of each factor's balanced realization (its companion form where that is
    not stable and minimal; none when no factor has one), then that cascade's balanced
    realization when it has one."""
    parts, changed = [], False
    for f in factors:
        fa, fb, fc, fd = ss_realization(f)
        bal = balanced_realization(fa, fb, fc) if fa.shape[0] > 2 else None
        parts.append((*bal, fd) if bal is not None else (fa, fb, fc, fd))
        changed = changed or bal is not None
    if not changed:
        return
    a, b, c, _ = cascade(parts)
    yield a, b, c
    whole = balanced_realization(a, b, c)
    if whole is not None:
        yield whole


def _split(a: np.ndarray, b: np.ndarray, c: np.ndarray, condmax: float) -> tuple:
    """``(T^-1 A T, T^-1 B, C T, sizes)`` of :func:`_modal_form`, zero outside the blocks."""
    blocks, t, sizes = _modal_form(a, condmax)
    block = np.repeat(np.arange(len(sizes)), sizes)   # the block of each row and column
    mask = block[:, None] == block[None, :]
    return (np.where(mask, blocks, 0.0), np.linalg.solve(t, b), c @ t,
            np.asarray(sizes, int))


#: eigenvalues of one block farther from their mean than this fraction of their largest
#: modulus are distinct ones a better-conditioned start may split (a computed k-fold pole
#: is a ring of radius about eps^(1/k) of its modulus: 0.05 at k = 12, 0.22 at k = 24)
SPREAD = 0.3


def _spread(out: tuple) -> bool:
    """Whether a block of three or more rows of :func:`_split`'s form holds eigenvalues
    farther than :data:`SPREAD` of their largest modulus from their mean."""
    ends = np.cumsum(out[3])
    for s, e in zip(ends - out[3], ends, strict=True):
        if e - s > 2:
            lam = np.linalg.eigvals(out[0][s:e, s:e])
            if np.max(np.abs(lam - lam.mean())) > SPREAD * np.max(np.abs(lam)):
                return True
    return False


def balanced_realization(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> _ABC | None:
    """The balanced realization of a stable, minimal ``(A, B, C)``: a similar one whose
    controllability and observability Gramians are equal and diagonal (the Hankel singular
    values); the square-root method at full order (SLICOT AB09AD, no state removed).

    Parameters
    ----------
    a, b, c : numpy.ndarray
        ``(n, n)``, ``(n, m)`` and ``(p, n)``, continuous time.

    Returns
    -------
    tuple of numpy.ndarray or None
        ``(A, B, C)``; None when ``a`` is not stable or the realization not minimal (it
        would lose the states of least Hankel singular value).

    References
    ----------
    B. C. Moore, "Principal component analysis in linear systems: controllability,
    observability, and model reduction", IEEE Trans. Automatic Control 26(1), 1981;
    M. S. Tombs and I. Postlethwaite, "Truncated balanced realization of a stable
    non-minimal state-space system", Int. J. Control 46(4), 1987 (the square-root method).
    """
    n = a.shape[0]
    lam = np.linalg.eigvals(a)
    if n == 0 or np.any(lam.real >= 0.0):
        return None
    try:
        with quiet_warnings():   # AB09AD warns when it lowers the order: refused below
            nr, ar, br, cr, _ = slycot.ab09ad("C", "B", "N", n, b.shape[1], c.shape[0], a, b, c,
                                              nr=n, tol=0.0)
    except (slycot.exceptions.SlycotError, ValueError):
        return None
    return None if nr < n else (ar[:n, :n], br[:n], cr[:, :n])


def _modal_form(a: np.ndarray, condmax: float, steps: int = 8) -> tuple:
    """``(T^-1 A T, T, sizes)``: SLICOT MB03RD on the real Schur form of ``a`` at the bounds
    ``pmax = condmax^(k/steps)``, k = 0..steps, on the transformation's elements; of those
    with ``cond(T) <= condmax``, the one of least ``sum sizes^2`` (the cost of a step), the
    smallest pmax on a tie; the Schur form whole when none passes.

    python-control's ``bdschur`` bisects pmax while a block stays defective: up to a hundred
    MB03RD calls for a repeated pole (the filters' ``(lam s + 1)^rho``, one block whatever
    pmax), 4 ms for a 3x3 matrix; the ladder costs ``steps + 1`` calls and finds the same
    blocks on the shipped examples (cond(T) is not monotone in pmax, so each rung is tried
    until one splits the spectrum into its real eigenvalues and complex pairs, the least
    cost there is: no later rung can then be chosen).
    """
    from slycot import mb03rd
    schur, z = scipy.linalg.schur(a)
    best = schur, z, np.array([a.shape[0]])
    least = a.shape[0] + 2 * int(np.count_nonzero(np.diag(schur, -1)))   # 1 a real, 4 a pair
    for k in range(steps + 1):
        blocks, t, sizes, _ = mb03rd(a.shape[0], schur.copy(), z.copy(),
                                     pmax=condmax ** (k / steps))
        if np.linalg.cond(t) <= condmax and np.sum(sizes ** 2) < np.sum(best[2] ** 2):
            best = blocks, t, np.asarray(sizes)
            if np.sum(best[2] ** 2) == least:
                break
    return best


#: Relative agreement :func:`block_diagonal` requires of its result with its input.
SAME_RESPONSE = 1e-8


#: the directions :func:`_beside` tries, the real axis first
_TURNS = np.exp(1j * np.linspace(0.0, np.pi, 7))


def _beside(lam: np.ndarray, rad: np.ndarray) -> np.ndarray:
    """A point ``lam_i + rad_i e^{j theta}`` beside each eigenvalue, off the spectrum by
    construction: the first direction of :data:`_TURNS` whose point is at least ``rad_i / 2``
    from every eigenvalue, else the one farthest from them (a point pushed right from one
    eigenvalue can land on another: ``-20 + 10 = -10``, a singular resolvent)."""
    cand = lam[:, None] + rad[:, None] * _TURNS[None, :]
    gap = np.min(np.abs(cand[:, :, None] - lam[None, None, :]), axis=2) / rad[:, None]
    ok = gap >= 0.5
    pick = np.where(ok.any(axis=1), np.argmax(ok, axis=1), np.argmax(gap, axis=1))
    return cand[np.arange(lam.size), pick]


def _same_response(first: tuple[np.ndarray, ...], second: tuple[np.ndarray, ...],
                   tol: float = SAME_RESPONSE) -> bool:
    """Whether two realizations ``(A, B, C)`` have the same response (to ``tol`` relative to
    its largest value) at ``z = lambda_i + |lambda_i| / 2`` beside each eigenvalue of the first
    and on a circle around them all: where rounding in a non-normal block shows."""
    lam = np.linalg.eigvals(first[0])
    r = float(np.max(np.abs(lam))) + 1.0
    z = np.concatenate([_beside(lam, 0.5 * np.abs(lam) + 1e-3 * r),
                        2 * r * np.exp(1j * np.linspace(0.1, np.pi - 0.1, 8))])

    def response(a: np.ndarray, b: np.ndarray, c: np.ndarray
                 ) -> np.ndarray:   # C (zI - A)^-1 B at every z, one batched solve
        return c @ np.linalg.solve(z[:, None, None] * np.eye(a.shape[0]) - a, b)

    h1, h2 = response(*first), response(*second)
    return bool(np.max(np.abs(h1 - h2)) <= tol * np.max(np.abs(h1)))


def expm_blocks(a: np.ndarray, b: np.ndarray, h: float | np.ndarray) -> tuple[np.ndarray, ...]:
    """``Phi = e^{Ah}``, ``Gam = int_0^h e^{As} ds B``, ``Lam = int_0^h e^{As}(h - s)/h ds B``
    from one exponential of ``[[A, B, 0], [0, 0, I/h], [0, 0, 0]] h``.

    Parameters
    ----------
    a, b : numpy.ndarray
        State and input matrices ``(n, n)`` and ``(n, m)``, or stacks of them ``(S, n, n)``
        and ``(S, n, m)`` (one batched exponential for many systems).
    h : float or numpy.ndarray
        Step; an array ``(S,)`` gives each system of a stack its own.

    Returns
    -------
    tuple of numpy.ndarray
        ``(Phi, Gam, Lam)``, stacked like ``a``.

    Examples
    --------
    For ``A = -1``, ``B = 1`` and ``h = 1``: ``e^{-1}``, ``1 - e^{-1}`` and
    ``int_0^1 e^{-s}(1 - s) ds = e^{-1}``:

    >>> import numpy as np
    >>> phi, gam, lam = expm_blocks(-np.ones((1, 1)), np.ones((1, 1)), 1.0)
    >>> np.allclose([phi[0, 0], gam[0, 0], lam[0, 0]], [np.exp(-1), 1 - np.exp(-1), np.exp(-1)])
    True

    References
    ----------
    C. F. Van Loan, "Computing integrals involving the matrix exponential", IEEE
    Trans. Automatic Control 23(3), 1978.
    """
    n, m = a.shape[-1], b.shape[-1]
    hh = np.asarray(h, float)[..., None, None]
    big = np.zeros(a.shape[:-2] + (n + 2 * m, n + 2 * m))
    big[..., :n, :n], big[..., :n, n:n + m] = a * hh, b * hh
    big[..., n:n + m, n + m:] = np.eye(m)
    e = scipy.linalg.expm(big)
    return e[..., :n, :n], e[..., :n, n:n + m], e[..., :n, n + m:]


def discretize_foh(a: np.ndarray, b: np.ndarray, h: float
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Triangle-hold (FOH) step: ``x+ = Phi x + G0 v_k + G1 v_{k+1}`` for v linear on the step
    (docs/method.md section 9).

    Parameters
    ----------
    a, b, h
        As :func:`expm_blocks`.

    Returns
    -------
    tuple of numpy.ndarray
        ``(Phi, G0, G1)`` with ``G0 = Gam - Lam`` and ``G1 = Lam`` (:func:`expm_blocks`).

    Examples
    --------
    An integrator driven by a ramp from 0 to 1 over the step gains exactly 1/2:

    >>> import numpy as np
    >>> phi, g0, g1 = discretize_foh(np.zeros((1, 1)), np.ones((1, 1)), 1.0)
    >>> float(phi[0, 0]), float(g0[0, 0] * 0.0 + g1[0, 0] * 1.0)
    (1.0, 0.5)
    """
    phi, gam, lam = expm_blocks(np.atleast_2d(a), np.atleast_2d(b), h)
    return phi, gam - lam, lam


def discretize_zoh_split(a: np.ndarray, b: np.ndarray, h: float, alpha: float | np.ndarray
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """ZOH step with the input switching at ``alpha h``: ``x+ = Phi x + Ga v_old + Gb v_new``
    (a step input delayed by a fraction of the step stays exact).

    Parameters
    ----------
    a, b, h
        As :func:`expm_blocks`.
    alpha : float or numpy.ndarray
        Switching instant as a fraction of the step, in [0, 1] (per system of a stack).

    Returns
    -------
    tuple of numpy.ndarray
        ``(Phi, Ga, Gb)``.

    Examples
    --------
    An integrator whose input switches from 0 to 1 at 0.3 of the step gains exactly 0.7:

    >>> import numpy as np
    >>> phi, ga, gb = discretize_zoh_split(np.zeros((1, 1)), np.ones((1, 1)), 1.0, 0.3)
    >>> round(float(ga[0, 0] * 0.0 + gb[0, 0] * 1.0), 12)
    0.7
    """
    a, b, alpha = np.atleast_2d(a), np.atleast_2d(b), np.asarray(alpha, float)
    phi1, gam1, _ = expm_blocks(a, b, alpha * h)
    phi2, gam2, _ = expm_blocks(a, b, (1 - alpha) * h)
    return phi2 @ phi1, phi2 @ gam1, gam2


def split_delay(delay: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """``delay = (m + f) h`` with integer m and f in [0, 1) (rounding noise snapped).

    Parameters
    ----------
    delay : numpy.ndarray
        Delays.
    h : float
        Step.

    Returns
    -------
    m : numpy.ndarray of int
        Whole steps.
    f : numpy.ndarray
        Fractions of a step.
    """
    ratio = np.asarray(delay, float) / h
    m = np.floor(ratio + 1e-9).astype(int)
    f = ratio - m
    f[np.abs(f) < 1e-9] = 0.0
    return m, np.clip(f, 0.0, 1.0)
