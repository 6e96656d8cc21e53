"""Gain margins of a loop from its exact frequency response (docs/method.md section 15.5).

A loop ``1 + k L`` changes stability only where ``1 + k L(jw) = 0`` for a real gain ``k``,
that is where ``L(jw)`` crosses the negative real axis, at ``k = -1/L(jw)``. The gain margins
are the nearest such gains below and above 1: the loop of a stable plant with integral
action has only the upper one (the lower is 0), a loop around an integrator or an unstable
pole has both, since too little gain loses it as well.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .lti import frequency_grid

__all__ = ["gain_margins", "crossing_gains", "K_MAX"]


#: crossing gains above this are not located (a delay's phase wraps L round the origin
#: ever closer at high frequency: each wrap is a crossing at a gain no loop is run at)
K_MAX = 1e4
#: regula falsi steps on each bracket of the grid (the grid's brackets are narrow)
BRACKET_STEPS = 5


def crossing_gains(loop: Callable[[np.ndarray], np.ndarray], band: tuple[float, float],
                   points: int = 3000, k_max: float = K_MAX,
                   values: np.ndarray | None = None) -> np.ndarray:
    """The gains ``k = -1/L(jw)`` up to ``k_max`` where ``L(jw)`` crosses the negative real
    axis on ``band`` (each sign change of ``Im L`` on a logarithmic grid, located by the
    regula falsi on every bracket at once).

    Parameters
    ----------
    loop : callable
        Vectorised ``w -> L(jw)``, finite on the band.
    band : tuple of float
        ``(w_min, w_max)``.
    points : int, optional
        Grid size.
    k_max : float, optional
        The largest gain located (:data:`K_MAX`).
    values : numpy.ndarray, optional
        ``L`` on the grid when already known (a family's loops share their filter's part).

    Returns
    -------
    numpy.ndarray
        The crossing gains, increasing.
    """
    w = frequency_grid(band, points)
    lw = loop(w) if values is None else values
    im = lw.imag
    near = np.maximum(np.abs(lw[:-1]), np.abs(lw[1:])) >= 0.5 / k_max
    i = np.flatnonzero((np.sign(im[:-1]) * np.sign(im[1:]) < 0) & near)
    a, b, fa, fb = w[i], w[i + 1], im[i], im[i + 1]
    for _ in range(BRACKET_STEPS):   # regula falsi (a grid's bracket is nearly linear)
        x = _secant(a, b, fa, fb)
        fx = loop(x).imag if x.size else x
        moves_a = np.sign(fx) == np.sign(fa)
        a, fa, b, fb = (np.where(moves_a, x, a), np.where(moves_a, fx, fa),
                        np.where(moves_a, b, x), np.where(moves_a, fb, fx))
    x = _secant(a, b, fa, fb)
    re = loop(x).real if x.size else np.zeros(0)
    k = -1.0 / re[re < 0]
    return np.sort(k[k <= k_max])


def _secant(a: np.ndarray, b: np.ndarray, fa: np.ndarray, fb: np.ndarray) -> np.ndarray:
    """Where the chord through ``(a, fa)``, ``(b, fb)`` crosses 0 (the midpoint if flat)."""
    flat = fb == fa
    return np.where(flat, 0.5 * (a + b), b - fb * (b - a) / np.where(flat, 1.0, fb - fa))


def gain_margins(loop: Callable[[np.ndarray], np.ndarray], band: tuple[float, float],
                 points: int = 3000, values: np.ndarray | None = None) -> tuple[float, float]:
    """The lower and upper gain margins: the largest crossing gain below 1 (0 when there is
    none) and the smallest above 1 (infinity when there is none), :func:`crossing_gains`.

    Parameters
    ----------
    loop, band, points, values
        As :func:`crossing_gains` (gains up to :data:`K_MAX`).

    Returns
    -------
    lower : float
        ``k`` below which the loop is lost, ``<= 1``.
    upper : float
        ``k`` above which it is lost, ``>= 1``.

    Examples
    --------
    ``L = 2/((s + 1)^3)`` crosses the negative real axis at ``w = sqrt 3``, ``L = -1/4``: an
    upper gain margin of 4 and no lower one.

    >>> lo, hi = gain_margins(lambda w: 2 / (1j * w + 1) ** 3, (1e-2, 1e2))
    >>> lo, round(hi, 6)
    (0.0, 4.0)
    """
    k = crossing_gains(loop, band, points, values=values)
    below, above = k[k < 1.0], k[k > 1.0]
    return (float(below.max()) if below.size else 0.0,
            float(above.min()) if above.size else float("inf"))
