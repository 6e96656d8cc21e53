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

__all__ = ["taylor", "delay_taylor", "lag_power", "interpolation_factor",
           "interpolation_error"]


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
    a = np.zeros(order + 1)
    b = np.zeros(order + 1)
    na, nb = np.asarray(num, float)[::-1], np.asarray(den, float)[::-1]
    a[:min(order + 1, na.size)] = na[:order + 1]
    b[:min(order + 1, nb.size)] = nb[:order + 1]
    c = np.zeros(order + 1)
    for k in range(order + 1):
        c[k] = (a[k] - np.dot(b[1:k + 1], c[k - 1::-1][:k])) / b[0]
    return c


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


def _series(factors: tuple | list, order: int) -> np.ndarray:
    """The Taylor coefficients of the product of ``factors`` (transfer functions)."""
    out = np.zeros(order + 1)
    out[0] = 1.0
    for f in factors:
        out = np.convolve(out, taylor(f.num[0][0], f.den[0][0], order))[:order + 1]
    return out


def interpolation_factor(plant: DelayPlant, q0_factors: tuple | list,
                         lag: float) -> control.TransferFunction:
    """``Phi`` of Eq. (34): the biproper factor that makes ``Q0 Phi`` meet Eq. (28) at the
    plant's poles at the origin; 1 for a plant without them.

    Parameters
    ----------
    plant : DelayPlant
        The nominal plant (its :attr:`~dobsyn.plant.DelayPlant.integrators` and delay).
    q0_factors : sequence of control.TransferFunction
        The factors of ``Q0``.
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
    """
    m = plant.integrators
    if m == 0:
        return control.tf([1.0], [1.0])
    lag_poly = lag_power(lag, m)
    target = delay_taylor(plant.delay, m)
    q0 = _series(q0_factors, m)
    ratio = taylor(np.array([1.0]), q0[::-1], m)                # 1/Q0 to order m
    b = np.convolve(np.convolve(target, ratio)[:m + 1], lag_poly[::-1])[:m + 1]
    return control.tf(b[::-1], lag_poly)


def interpolation_error(plant: DelayPlant, q_factors: tuple | list) -> float:
    """``max_j |Q^{(j)}(0) - tau^j| / j!`` over ``j = 0 .. m``, relative to ``1 + tau^j/j!``:
    how far ``Q`` is from Eq. (28) at the plant's ``m`` poles at the origin (``j = 0`` alone,
    ``|Q(0) - 1|``, for a plant without them).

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
    m = plant.integrators
    target = delay_taylor(plant.delay, m)
    return float(np.max(np.abs(_series(q_factors, m) - target) / (1.0 + target)))
