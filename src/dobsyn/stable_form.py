"""The internally stable realisation of the DOB law on a plant with integrators or unstable
poles (docs/method.md 15.3, Eqs. 30-32).

The two filters of Fig. 1 solve ``(1 - Q e^{-tau s}) u = u_r - Q Pn^{-1} y``; with
``Pn = N/(Ds Du)``, ``Du = s^m prod_k (s - p_k)`` over the poles in the closed right
half-plane, ``(1 - Q e^{-tau s})^{-1}`` has the poles ``p_k``, cancelled only between the
filters: a hidden mode that grows (or, at the origin, that holds whatever offset a
saturated command left).  Dividing the law by ``Du/E`` (``E`` stable, monic, of the degree of
``Du``: :attr:`~dobsyn.plant.DelayPlant.reflected_den`) gives

    u = u_r - R_E y + (Q_s e^{-tau s} + H) u,    R_E = Q Ds E / N                    (30)
    Q E / Du = Q_s + (a part with the poles p_k alone),  Q_s with the poles of Q   (31)
    H = L^{-1}{(Du - E)/Du} on 0 <= t < tau, 0 after (a finite impulse response)       (32)

every block stable: ``R_E`` and ``Q_s`` have the poles of ``Q``, the FIR none; the modes
cancelled in the loop are the roots of ``E``.  ``H`` is finite only because Q meets the
interpolation ``Q(p_k) = e^{p_k tau}`` (Eq. 28): the exponential polynomial
``L^{-1}{(c + d e^{-tau s})/(s - p)}`` then vanishes after ``tau``.  For a stable plant
``Du = E = 1``, ``H = 0``, ``Q_s = Q`` and (30) is Fig. 1.
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np
from scipy.linalg import expm, solve_sylvester

from .lti import series_realization
from .plant import DelayPlant

__all__ = ["StableForm", "stable_form", "stable_q", "plant_fir", "fir_response", "stable_part",
           "fir_applied", "fir_moments", "held_weights", "linear_weights"]


@dataclass(frozen=True, eq=False)
class StableForm:
    """The blocks of Eq. (30) for one Q on one nominal plant.

    Attributes
    ----------
    q_s : control.TransferFunction
        ``Q_s`` of Eq. (31) (:func:`stable_part`), driven by ``u`` delayed by ``tau``;
        strictly proper, with the poles of Q.
    r_e_factors : tuple
        The factors of ``R_E = Q Ds E / N``, built as ``Q Pn^{-1}`` is, with ``E`` in place of
        ``Du`` (driven by ``y``).
    fir : control.TransferFunction
        ``(Du - E)/Du``: its impulse response on ``[0, tau)`` is the FIR ``h`` of Eq. (32).
    delay : float
        ``tau``, the length of the FIR and the delay of ``Q_s``.
    """

    q_s: control.TransferFunction
    r_e_factors: tuple
    fir: control.TransferFunction
    delay: float


def stable_part(a: np.ndarray, b: np.ndarray, fir: control.TransferFunction) -> np.ndarray:
    """The input column of ``Q_s`` (Eq. 31) for every ``Q = C (sI - A)^{-1} b + D`` sharing
    ``(A, b)``: ``Q E/Du = Q_s + (poles at the p_k only)`` with ``Q_s = C (sI - A)^{-1}
    (b + X g) + D``.

    With ``(F, g, h)`` a realization of ``E/Du - 1 = -fir``, the series ``Q (E/Du - 1)`` has
    the block-triangular state matrix ``[[A, b h], [0, F]]``; ``x + X xi`` with
    ``A X - X F = b h`` (a Sylvester equation, unique since ``A`` is stable and ``F`` has the
    unstable poles) decouples it into ``C (sI - A)^{-1} X g``, the part with the poles of Q,
    and a part with those of ``F`` alone.  One solve for any multiplicity, no root of Q.

    Parameters
    ----------
    a, b : numpy.ndarray
        Q's state matrix (stable) and input column ``(n,)``.
    fir : control.TransferFunction
        ``(Du - E)/Du``.

    Returns
    -------
    numpy.ndarray
        ``b + X g``, ``(n,)``.

    Examples
    --------
    ``Q = 1/(s + 2)``, ``Du = s - 1``, ``E = s + 1``: ``Q E/Du = (1/3)/(s + 2) + (2/3)/(s - 1)``:

    >>> fir = control.tf([-2.0], [1.0, -1.0])
    >>> np.round(stable_part(np.array([[-2.0]]), np.array([1.0]), fir), 12).tolist()
    [0.333333333333]
    """
    f, g, h = _realization(fir)   # of -fir: (F, -g, h)
    x = solve_sylvester(a, -f, np.outer(b, h))
    return b - x @ g


def plant_fir(plant: DelayPlant) -> control.TransferFunction | None:
    """``(Du - E)/Du`` of ``plant`` (Eq. 32's ``h`` is its impulse response on
    ``[0, tau)``); None for a stable plant (no pole at the origin or in the open right
    half-plane).

    Parameters
    ----------
    plant : DelayPlant
        The nominal plant.

    Returns
    -------
    control.TransferFunction or None
        Strictly proper, with the unstable poles.
    """
    du = plant.unstable_den
    if du.size == 1:
        return None
    return control.tf(np.polysub(du, plant.reflected_den)[1:], du)


def _realization(fir: control.TransferFunction) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(A, b, c)`` of the strictly proper ``fir``, ``b`` and ``c`` as vectors."""
    sys = control.ss(fir)
    return np.asarray(sys.A), np.asarray(sys.B)[:, 0], np.asarray(sys.C)[0]


def fir_applied(signal: np.ndarray, fir: control.TransferFunction, delay: float,
                dt: float) -> np.ndarray:
    """``int_0^tau h(v) x(t_k - v) dv`` on a grid of step ``dt`` for ``x`` linear between
    its samples (:func:`linear_weights`), zero before the start.

    Parameters
    ----------
    signal : numpy.ndarray
        ``x`` on the grid.
    fir : control.TransferFunction
        ``(Du - E)/Du``.
    delay : float
        ``tau``.
    dt : float
        The grid's step.

    Returns
    -------
    numpy.ndarray
        On the same grid.
    """
    return np.convolve(signal, linear_weights(fir, delay, dt))[:signal.size]


def stable_form(plant: DelayPlant, q_factors: tuple,
                r_e_factors: tuple) -> StableForm | None:
    """Eq. (30)-(32) for ``Q`` (its factors) on ``plant``; None for a stable plant (Fig. 1 is
    then internally stable as it stands).

    Parameters
    ----------
    plant : DelayPlant
        The nominal plant.
    q_factors : tuple
        The factors of Q, which meets Eq. (28).
    r_e_factors : tuple
        The factors of ``R_E`` (:meth:`dobsyn.loop.QFilter.from_structure` builds them).

    Returns
    -------
    StableForm or None
        The blocks.
    """
    fir = plant_fir(plant)
    if fir is None:
        return None
    return StableForm(stable_q(q_factors, fir), tuple(r_e_factors), fir, plant.delay)


def stable_q(q_factors: tuple, fir: control.TransferFunction) -> control.TransferFunction:
    """``Q_s`` of Eq. (31) for the Q whose factors are ``q_factors`` (:func:`stable_part` on
    their series realization): ``Q E/Du`` without its principal parts at the unstable poles.
    Linear in Q for a fixed denominator.

    Parameters
    ----------
    q_factors : tuple
        The factors of Q (stable).
    fir : control.TransferFunction
        ``(Du - E)/Du`` (:func:`plant_fir`).

    Returns
    -------
    control.TransferFunction
        ``Q_s``, with the poles of Q.

    Examples
    --------
    ``Q = 1/(s + 2)``, ``Du = s - 1``, ``E = s + 1``: ``Q_s = (1/3)/(s + 2)``:

    >>> q_s = stable_q((control.tf([1.0], [1.0, 2.0]),), control.tf([-2.0], [1.0, -1.0]))
    >>> np.round(q_s.num[0][0], 12).tolist(), q_s.den[0][0].tolist()
    ([0.333333333333], [1.0, 2.0])
    """
    a, b, c, d = series_realization(q_factors)
    q_s = control.ss2tf(a, stable_part(a, b[:, 0], fir)[:, None], c, d)
    return control.tf(q_s.num[0][0], q_s.den[0][0])


def fir_response(fir: control.TransferFunction, delay: float, w: np.ndarray) -> np.ndarray:
    """``H(jw) = int_0^tau h(t) e^{-jw t} dt`` of the FIR of Eq. (32), exactly: with ``h = c
    e^{F t} g`` (a realization of ``fir``), ``H(s) = c (sI - F)^{-1} (I - e^{(F - sI) tau}) g``.

    Parameters
    ----------
    fir : control.TransferFunction
        ``(Du - E)/Du``.
    delay : float
        ``tau``.
    w : numpy.ndarray
        Frequencies.

    Returns
    -------
    numpy.ndarray
        Complex, on ``w``.
    """
    f, g, c = _realization(fir)
    tail = expm(f * delay) @ g
    eye = np.eye(f.shape[0])
    out = []
    for x in np.atleast_1d(np.asarray(w, float)):
        s = 1j * x
        out.append(c @ np.linalg.solve(s * eye - f, g - np.exp(-s * delay) * tail))
    return np.array(out)


def _moment_step(fir: control.TransferFunction) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(A, b, c)`` of ``fir`` (controllable form) and the generator of ``z = (x, t x, g0,
    g1)``: ``x' = A x``, ``(t x)' = x + A (t x)``, ``g0' = c x``, ``g1' = c (t x)``, from
    ``x(0) = b``: ``g0(t) = int_0^t h``, ``g1(t) = int_0^t v h(v) dv``."""
    a, b, c = _realization(fir)
    n = a.shape[0]
    m = np.zeros((2 * n + 2, 2 * n + 2))
    m[:n, :n] = a
    m[n:2 * n, :n] = np.eye(n)
    m[n:2 * n, n:2 * n] = a
    m[2 * n, :n] = c
    m[2 * n + 1, n:2 * n] = c
    return m, b, c


def fir_moments(fir: control.TransferFunction, delay: float,
                h: float) -> tuple[np.ndarray, np.ndarray]:
    """``int h(v) dv`` and ``int (v - v_i) h(v) dv / h`` over each interval ``[v_i, v_{i+1}]``
    of ``[0, delay]``, ``v_i = i h`` (the last one cut at ``delay``): exact, one matrix
    exponential per interval length (each interval restarted from the state at its start, so
    no moment is a difference of large sums).

    Parameters
    ----------
    fir : control.TransferFunction
        Strictly proper; ``h`` its impulse response.
    delay : float
        The FIR's length, ``> 0``.
    h : float
        The step.

    Returns
    -------
    m0, m1 : numpy.ndarray
        The two moments per interval.
    """
    gen, b, _ = _moment_step(fir)
    n = b.size
    whole = int(np.floor(delay / h * (1 + 1e-12)))
    rest = delay - whole * h
    lengths = [h] * whole + ([rest] if rest > 1e-12 * h else [])
    steps = {ln: expm(gen * ln) for ln in set(lengths)}
    x = b.copy()
    m0, m1 = np.zeros(len(lengths)), np.zeros(len(lengths))
    for i, ln in enumerate(lengths):
        z = steps[ln] @ np.concatenate([x, np.zeros(n + 2)])
        m0[i], m1[i], x = z[2 * n], z[2 * n + 1] / h, z[:n]
    return m0, m1


def held_weights(fir: control.TransferFunction, delay: float, ts: float) -> np.ndarray:
    """``w_i = int_{i ts}^{(i+1) ts} h`` (the last cut at ``delay``): the FIR of Eq. (32) on a
    command held over each sample, ``int_0^tau h(v) u(t_j - v) dv = sum_i w_i u_{j-1-i}``.

    Parameters
    ----------
    fir : control.TransferFunction
        ``(Du - E)/Du``.
    delay : float
        ``tau``.
    ts : float
        The sample time.

    Returns
    -------
    numpy.ndarray
        The weights, oldest last.
    """
    return fir_moments(fir, delay, ts)[0]


def linear_weights(fir: control.TransferFunction, delay: float, dt: float) -> np.ndarray:
    """``a_i``: the FIR of Eq. (32) on a command linear between the grid's points,
    ``int_0^tau h(v) u(t_k - v) dv = sum_i a_i u_{k-i}`` (``a_0`` on the new command).

    Parameters
    ----------
    fir : control.TransferFunction
        ``(Du - E)/Du``.
    delay : float
        ``tau``.
    dt : float
        The grid's step.

    Returns
    -------
    numpy.ndarray
        ``a_0 .. a_M``.
    """
    m0, m1 = fir_moments(fir, delay, dt)
    a = np.zeros(m0.size + 1)
    a[:-1] += m0 - m1      # the weight (1 - (v - v_i)/dt) of u at v_i
    a[1:] += m1            # (v - v_i)/dt of u at v_{i+1}
    return a
