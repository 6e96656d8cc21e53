"""The exact response of a model with a fractional dead time to sampled data.

Output-error identification simulates the model on the data's own grid, with the input
held between samples as the controller held it (zero-order hold) or linear between them
(``foh``), and the dead time exact (docs/method.md section 14):

    y(t_k) = C x(t_k),   x' = A x + B v(t),   v(t) = u(t - tau) - u0.

The delayed input changes only at the instants ``t_j + tau``; merged with the sample
instants they cut time into segments on which ``v`` is constant (ZOH) or linear (FOH), so
each segment is one exact step ``x+ = Phi(h) x + G0(h) v_start + G1(h) v_end``
(:func:`dobsyn.lti.expm_blocks`, Van Loan 1978).  No rounding of the delay to a sample.
"""

from __future__ import annotations

import numba
import numpy as np

from ..lti import companion_realizations, expm_blocks

__all__ = ["merged_grid", "response", "HOLDS"]

#: Input reconstructions between samples.
HOLDS = ("zoh", "foh")

#: Two instants closer than this fraction of the median sample interval are one instant.
MERGE_TOL = 1e-9


def merged_grid(t: np.ndarray, delay: float) -> tuple[np.ndarray, np.ndarray]:
    """The sample instants and the switching instants ``t_j + delay`` inside the record.

    Parameters
    ----------
    t : numpy.ndarray
        Increasing sample times.
    delay : float
        Dead time, in the unit of ``t``.

    Returns
    -------
    grid : numpy.ndarray
        Sorted instants, near-duplicates (``MERGE_TOL``) merged.
    at_samples : numpy.ndarray of int
        Index in ``grid`` of each sample instant.
    """
    tol = MERGE_TOL * float(np.median(np.diff(t)))
    switches = t + delay
    switches = switches[(switches > t[0] + tol) & (switches < t[-1] - tol)]
    near = np.abs(t[np.clip(np.searchsorted(t, switches), 0, t.size - 1)] - switches) <= tol
    near |= np.abs(t[np.clip(np.searchsorted(t, switches) - 1, 0, t.size - 1)] - switches) <= tol
    grid = np.concatenate([t, switches[~near]])
    order = np.argsort(grid, kind="stable")
    grid = grid[order]
    at_samples = np.flatnonzero(order < t.size)
    return grid, at_samples


def _delayed_input(t: np.ndarray, v: np.ndarray, grid: np.ndarray, delay: float, hold: str
                   ) -> np.ndarray:
    """``v(tau - delay)`` at the grid instants: the value held from the last sample (ZOH)
    or interpolated (FOH); zero before the record (the test starts at rest)."""
    s = grid - delay
    if hold == "foh":
        return np.interp(s, t, v, left=0.0, right=v[-1])
    tol = MERGE_TOL * float(np.median(np.diff(t)))
    j = np.searchsorted(t, s + tol, side="right") - 1
    return np.where(j >= 0, v[np.maximum(j, 0)], 0.0)


@numba.njit(cache=True, nogil=True)
def _propagate(phi: np.ndarray, g0: np.ndarray, g1: np.ndarray, c: np.ndarray,  # pragma: no cover
               kind: np.ndarray, v: np.ndarray, at_samples: np.ndarray) -> np.ndarray:
    """x_{i+1} = Phi_i x_i + G0_i v_i + G1_i v_{i+1} over the segments, C x at the samples."""
    n = phi.shape[1]
    x = np.zeros(n)
    xn = np.zeros(n)
    y = np.zeros(at_samples.size)
    k = 1   # y(t_0) = 0: at rest
    for i in range(kind.size):
        s = kind[i]
        for a in range(n):
            acc = g0[s, a] * v[i] + g1[s, a] * v[i + 1]
            for b in range(n):
                acc += phi[s, a, b] * x[b]
            xn[a] = acc
        for a in range(n):
            x[a] = xn[a]
        if k < at_samples.size and at_samples[k] == i + 1:
            acc = 0.0
            for a in range(n):
                acc += c[a] * x[a]
            y[k] = acc
            k += 1
    return y


def response(num: np.ndarray, den: np.ndarray, delay: float, t: np.ndarray, v: np.ndarray,
             hold: str = "zoh") -> np.ndarray:
    """Exact response at the samples of ``num/den e^{-delay s}`` to ``v`` (input minus its
    value at rest), the system at rest at ``t[0]``.

    Parameters
    ----------
    num, den : numpy.ndarray
        Strictly proper transfer function, descending powers of s.
    delay : float
        Dead time >= 0, in the unit of ``t``.
    t : numpy.ndarray
        Increasing sample times (uniform or not).
    v : numpy.ndarray
        Input deviation at the samples.
    hold : {"zoh", "foh"}
        How the input goes between samples.

    Returns
    -------
    numpy.ndarray
        Output deviation at the samples.

    Examples
    --------
    A unit step through ``1/(s + 1)`` delayed by half a sample:

    >>> import numpy as np
    >>> t = np.arange(4.0)
    >>> y = response(np.array([1.0]), np.array([1.0, 1.0]), 0.5, t, np.ones(4))
    >>> bool(np.allclose(y, [0.0, 1 - np.exp(-0.5), 1 - np.exp(-1.5), 1 - np.exp(-2.5)]))
    True
    """
    h, kind, vg, at_samples = (_uniform_segments if _is_uniform(t) else _segments)(
        t, v, delay, hold)
    a, b, c, _ = companion_realizations(np.atleast_2d(num), np.atleast_2d(den))
    n = a.shape[-1]
    phi, gam, lam = expm_blocks(np.broadcast_to(a[0], (h.size, n, n)),
                                np.broadcast_to(b[0], (h.size, n, 1)), h)
    if hold == "foh":
        g0, g1 = (gam - lam)[..., 0], lam[..., 0]
    else:
        g0, g1 = gam[..., 0], np.zeros((h.size, n))
    return _propagate(np.ascontiguousarray(phi), np.ascontiguousarray(g0),
                      np.ascontiguousarray(g1), np.ascontiguousarray(c[0, 0]),
                      kind, vg, at_samples)


def _is_uniform(t: np.ndarray) -> bool:
    d = np.diff(t)
    return bool(np.ptp(d) <= 1e-9 * d[0])


def _segments(t: np.ndarray, v: np.ndarray, delay: float, hold: str
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Any grid: the merged instants, one exponential per distinct segment length."""
    grid, at_samples = merged_grid(t, delay)
    vg = _delayed_input(t, v, grid, delay, hold)
    h = np.diff(grid)
    key = np.round(h / (MERGE_TOL * float(np.median(h)))).astype(np.int64)
    _, first, kind = np.unique(key, return_index=True, return_inverse=True)
    return h[first], kind.astype(np.int64), vg, at_samples.astype(np.int64)


def _uniform_segments(t: np.ndarray, v: np.ndarray, delay: float, hold: str
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Uniform grid, ``delay = (m + f) dt``: each sample interval is cut once, at ``f dt``,
    into the same two segments, and the delayed input at the cuts is read by index."""
    dt = float(t[1] - t[0])
    n = t.size
    ratio = delay / dt
    m = int(np.floor(ratio + 1e-9))
    f = ratio - m
    vpad = np.concatenate([np.zeros(m + 2), v])   # vpad[k + m + 2] = v[k], zero before
    k = np.arange(n)
    if f < 1e-9:   # the switches fall on samples: v[k - m] from t_k on
        return np.array([dt]), np.zeros(n - 1, np.int64), vpad[k + 2], k.astype(np.int64)
    before, at_cut = vpad[k + 1], vpad[k + 2]   # v[k - m - 1] and v[k - m]
    on_sample = (before + (1 - f) * (at_cut - before)) if hold == "foh" else before
    vg = np.empty(2 * n - 1)
    vg[0::2], vg[1::2] = on_sample, at_cut[:-1]
    kind = np.zeros(2 * n - 2, np.int64)
    kind[1::2] = 1
    return np.array([f * dt, (1 - f) * dt]), kind, vg, 2 * k.astype(np.int64)
