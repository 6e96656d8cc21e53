"""The interpolation at the origin an integrating plant's Q must meet (docs/method.md Eq. 28).

With ``m`` poles of ``Pn`` at the origin, the nominal load response
``Pn e^{-tau s} (1 - Q e^{-tau s})`` is stable and leaves no offset after a step load only
when ``1 - Q e^{-tau s} = O(s^{m+1})``, that is when ``Q`` agrees with ``e^{tau s}`` to order
``m`` at ``s = 0``:

    Q^{(j)}(0) = tau^j,   j = 0 .. m                                                (28)

An engine's filter ``Q0`` (``Q0(0) = 1``) is brought to it by one biproper factor,

    Phi(s) = (1 + b_1 s + ... + b_m s^m) / (lag s + 1)^m,
    1 + b_1 s + ... + b_m s^m = [ e^{tau s} (lag s + 1)^m / Q0(s) ]_m               (34)

(``[.]_m`` the Taylor polynomial of order ``m``), so that ``Q0 Phi = e^{tau s} + O(s^{m+1})``.
For ``Q0 = 1/(lam s + 1)`` on ``K e^{-tau s}/s`` with ``lag = lam`` this is the filter of
Zhong and Normey-Rico (IEE Proc. Control Theory Appl. 149(4), 2002),
``Q = ((2 lam + tau) s + 1)/(lam s + 1)^2``. ``Phi`` keeps the relative degree of ``Q0``.
"""

from __future__ import annotations

import math

import control
import numpy as np

from .plant import DelayPlant

__all__ = ["taylor", "delay_taylor", "lag_power", "shifted", "series_at", "target_series",
           "nodes", "conditions",
           "interpolation_factor", "interpolation_error"]


def taylor(num: np.ndarray, den: np.ndarray, order: int) -> np.ndarray:
    """The Taylor coefficients at ``s = 0`` of ``num(s)/den(s)`` up to ``s^order``.

    Parameters
    ----------
    num, den : numpy.ndarray
        Polynomials, descending powers of s; ``den(0) != 0``.
    order : int
        The highest power kept.

    Returns
    -------
    numpy.ndarray
        ``c_0 .. c_order``, ascending powers (series division).

    Examples
    --------
    ``1/(1 - s) = 1 + s + s^2 + ...``:

    >>> taylor(np.array([1.0]), np.array([-1.0, 1.0]), 3).tolist()
    [1.0, 1.0, 1.0, 1.0]
    """
    return _ascending_ratio(np.asarray(num, float)[::-1], np.asarray(den, float)[::-1],
                            order).real


def delay_taylor(tau: float, m: int) -> np.ndarray:
    """``tau^j / j!`` for ``j = 0 .. m``: the Taylor coefficients of ``e^{tau s}`` at 0, which
    Q's must equal (Eq. 28).

    Parameters
    ----------
    tau : float
        The delay.
    m : int
        The highest power.

    Returns
    -------
    numpy.ndarray
        Ascending coefficients.
    """
    return np.array([tau ** j / math.factorial(j) for j in range(m + 1)])


def lag_power(lag: float, m: int) -> np.ndarray:
    """``(lag s + 1)^m``, descending powers: the denominator of Eq. 34's and Eq. 35's factor.

    Parameters
    ----------
    lag : float
        The time constant.
    m : int
        The power.

    Returns
    -------
    numpy.ndarray
        The polynomial.
    """
    return np.poly(np.full(m, -1.0 / lag)) * lag ** m


def shifted(poly: np.ndarray, at: complex) -> np.ndarray:
    """The coefficients of ``poly(at + x)`` in ascending powers of ``x``: ``poly^(k)(at)/k!``.

    Parameters
    ----------
    poly : numpy.ndarray
        A polynomial, descending powers.
    at : complex
        The point expanded about.

    Returns
    -------
    numpy.ndarray
        Complex, ascending.

    Examples
    --------
    ``s^2`` about 1 is ``1 + 2 x + x^2``:

    >>> shifted(np.array([1.0, 0.0, 0.0]), 1.0).real.tolist()
    [1.0, 2.0, 1.0]
    """
    poly = np.asarray(poly, complex)
    out, d = [], poly
    for k in range(poly.size):
        out.append(np.polyval(d, at) / math.factorial(k))
        d = np.polyder(d) if d.size > 1 else np.zeros(1)
    return np.array(out, complex)


def series_at(factors: tuple | list, order: int, at: complex) -> np.ndarray:
    """The Taylor coefficients at ``at`` of the product of ``factors``.

    Parameters
    ----------
    factors : sequence of control.TransferFunction
        The factors, each finite at ``at``.
    order : int
        The highest power kept.
    at : complex
        The point.

    Returns
    -------
    numpy.ndarray
        Complex, ascending powers of ``s - at``.
    """
    out = np.zeros(order + 1, complex)
    out[0] = 1.0
    for f in factors:
        num, den = shifted(f.num[0][0], at), shifted(f.den[0][0], at)
        out = np.convolve(out, _ascending_ratio(num, den, order))[:order + 1]
    return out


def _ascending_ratio(a: np.ndarray, b: np.ndarray, order: int) -> np.ndarray:
    """``a/b`` as a power series to ``order``, both given in ascending powers, ``b[0] != 0``."""
    a = np.concatenate([a, np.zeros(order + 1)])[:order + 1]
    b = np.concatenate([b, np.zeros(order + 1)])[:order + 1]
    c = np.zeros(order + 1, complex)
    for k in range(order + 1):
        c[k] = (a[k] - np.dot(b[1:k + 1], c[k - 1::-1][:k])) / b[0]
    return c


def nodes(plant: DelayPlant) -> list[tuple[complex, int]]:
    """The points where Eq. (28) binds and the highest derivative there: ``(0, m)`` for ``m``
    integrators (``(0, 0)``, ``Q(0) = 1``, without), and ``(p, m_p - 1)`` for each unstable
    pole ``p`` of multiplicity ``m_p`` (one of each conjugate pair, the upper).

    Parameters
    ----------
    plant : DelayPlant
        The nominal plant.

    Returns
    -------
    list of (complex, int)
        The nodes.
    """
    out = [(0j, plant.integrators)]
    for p in plant.unstable_poles:
        if p.imag < 0:
            continue
        for i, (q, k) in enumerate(out):
            if abs(q - p) <= 1e-6 * (1 + abs(p)):
                out[i] = (q, k + 1)
                break
        else:
            out.append((complex(p), 0))
    return out


def conditions(plant: DelayPlant) -> int:
    """The conditions of Eq. (28) beyond ``Q(0) = 1``: the integrators plus the unstable
    poles (the degree of :func:`interpolation_factor`'s numerator)."""
    return plant.integrators + plant.unstable_poles.size


def target_series(tau: float, at: complex, order: int) -> np.ndarray:
    """The Taylor coefficients of ``e^{tau s}`` at ``at``, ``e^{at tau} tau^j/j!``: what
    Q's must equal there (Eq. 28).

    Parameters
    ----------
    tau : float
        The delay.
    at : complex
        The node.
    order : int
        The highest power.

    Returns
    -------
    numpy.ndarray
        Complex, ascending.
    """
    return np.exp(at * tau) * delay_taylor(tau, order)


def interpolation_factor(plant: DelayPlant, q0_factors: tuple | list,
                         lag: float) -> control.TransferFunction:
    """``Phi`` of Eq. (34): the biproper factor that makes ``Q0 Phi`` meet Eq. (28) at the
    plant's poles at the origin and in the right half-plane; 1 for a stable plant.

    Its numerator ``n(s) = 1 + b_1 s + .. + b_n s^n`` (``n`` the :func:`conditions`) is the
    Hermite interpolant of ``g = e^{tau s} (lag s + 1)^n / Q0`` at the :func:`nodes`: ``n``
    agrees with ``g`` to order ``m`` at the origin (``[g]_m`` of Eq. 34) and to order
    ``m_p - 1`` at each unstable pole, so that ``Q0 Phi = e^{tau s}`` there to the orders of
    Eq. (28); one real linear solve (a confluent Vandermonde system).

    Parameters
    ----------
    plant : DelayPlant
        The nominal plant (its :attr:`~dobsyn.plant.DelayPlant.integrators`,
        :attr:`~dobsyn.plant.DelayPlant.unstable_poles` and delay).
    q0_factors : sequence of control.TransferFunction
        The factors of ``Q0`` (``Q0(0) = 1``).
    lag : float
        The time constant of Phi's poles, ``> 0``.

    Returns
    -------
    control.TransferFunction
        ``Phi``.

    Examples
    --------
    The filter of Zhong and Normey-Rico for ``e^{-5 s}/s``, ``lam = 2``: Phi turns
    ``1/(2 s + 1)`` into ``(9 s + 1)/(2 s + 1)^2``:

    >>> import control, dobsyn
    >>> p = dobsyn.DelayPlant.from_tf(control.tf([1.0], [1.0, 0.0]), 5.0)
    >>> phi = interpolation_factor(p, [control.tf([1.0], [2.0, 1.0])], 2.0)
    >>> phi.num[0][0].tolist(), phi.den[0][0].tolist()
    ([9.0, 1.0], [2.0, 1.0])

    On ``e^{-0.4 s}/(s - 1)`` with ``Q0 = 1/(lam s + 1)``: ``b_1 = (lam + 1)^2 e^{0.4} - 1``,
    the form ``(beta s + 1)/(lam s + 1)^2`` of docs/method.md 15.1:

    >>> r = dobsyn.DelayPlant.from_tf(control.tf([1.0], [1.0, -1.0]), 0.4)
    >>> phi = interpolation_factor(r, [control.tf([1.0], [0.5, 1.0])], 0.5)
    >>> round(float(phi.num[0][0][0]), 6), round(1.5 ** 2 * float(np.exp(0.4)) - 1, 6)
    (2.356606, 2.356606)
    """
    n = conditions(plant)
    if n == 0:
        return control.tf([1.0], [1.0])
    lag_poly = lag_power(lag, n)
    rows, rhs = [], []
    powers = np.arange(n + 1)
    for at, order in nodes(plant):
        # g's Taylor coefficients at the node: e^{tau s} (lag s + 1)^n / Q0
        lag_at = shifted(lag_poly, at)
        g = np.convolve(target_series(plant.delay, at, order), lag_at)[:order + 1]
        g = np.convolve(g, _ascending_ratio(np.ones(1), series_at(q0_factors, order, at),
                                            order))[:order + 1]
        for j in range(order + 1):   # x^j of n(at + x) = sum_i b_i C(i, j) at^(i - j)
            row = np.array([math.comb(int(i), j) * at ** (int(i) - j) if i >= j else 0.0
                            for i in powers], complex)
            parts = ((np.real, np.imag) if at.imag else (np.real,))
            for part in parts:
                rows.append(part(row))
                rhs.append(part(g[j]))
    b = np.linalg.solve(np.array(rows), np.array(rhs))     # b[0] = 1: g(0) = 1
    return control.tf(b[::-1], lag_poly)


def interpolation_error(plant: DelayPlant, q_factors: tuple | list) -> float:
    """``max |Q^{(j)}(p) - tau^j e^{p tau}| / j!`` over the :func:`nodes` ``p`` and their
    orders, each relative to ``1 + |tau^j e^{p tau}|/j!``: how far ``Q`` is from Eq. (28) at
    the plant's poles at the origin and in the right half-plane (``j = 0`` alone at the
    origin, ``|Q(0) - 1|``, for a stable plant).

    Parameters
    ----------
    plant : DelayPlant
        The nominal plant.
    q_factors : sequence of control.TransferFunction
        The factors of Q.

    Returns
    -------
    float
        The largest relative error.
    """
    worst = 0.0
    for at, order in nodes(plant):
        target = target_series(plant.delay, at, order)
        miss = np.abs(series_at(q_factors, order, at) - target) / (1.0 + np.abs(target))
        worst = max(worst, float(np.max(miss)))
    return worst
