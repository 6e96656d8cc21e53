"""Responses of rational blocks to sampled inputs, by their exact discretizations and one
compiled recursion: held inputs (zero-order hold, exact for steps) and inputs linear between
the samples (first-order hold, as ``scipy.signal.lsim`` interpolates, without its Python
loop over the samples)."""

from __future__ import annotations

import control
import numba
import numpy as np

from .lti import discretize_foh, expm_blocks, ss_realization

__all__ = ["zoh_response", "foh_response"]


@numba.njit(cache=True)
def _run_lti(phi: np.ndarray, g0: np.ndarray, g1: np.ndarray, c: np.ndarray, d: float,
             x: np.ndarray) -> np.ndarray:
    """x+ = phi x + g0 v_k + g1 v_{k+1},  y_k = c x_k + d v_k  for one input sequence."""
    n = phi.shape[0]
    st, nxt = np.zeros(n), np.zeros(n)
    out = np.empty_like(x)
    out[0] = d * x[0]
    for k in range(x.size - 1):
        acc = d * x[k + 1]
        for a in range(n):
            s_ = g0[a] * x[k] + g1[a] * x[k + 1]
            for b in range(n):
                s_ += phi[a, b] * st[b]
            nxt[a] = s_
            acc += c[a] * s_
        st, nxt = nxt, st   # (a slice copy compiles numba's shape-error message: 4 s)
        out[k + 1] = acc
    return out


def zoh_response(abcd: tuple, x: np.ndarray, dt: float) -> np.ndarray:
    """The response, from rest, of ``(A, B, C, D)`` to ``x`` held on each step.

    ``x_{k+1} = e^{A dt} x_k + int_0^dt e^{As} ds B u_k`` (exact for a staircase input).

    Parameters
    ----------
    abcd : tuple of numpy.ndarray
        The block's ``(A, B, C, D)``, SISO.
    x : numpy.ndarray
        Input samples on a uniform grid of step ``dt``.
    dt : float
        The step.

    Returns
    -------
    numpy.ndarray
        The output at the samples.
    """
    a, b, c, d = abcd
    if a.shape[0] == 0:
        return d[0, 0] * x
    phi, gam, _ = expm_blocks(a, b, dt)
    return _respond(phi, gam, np.zeros_like(gam), c, d, x)


def foh_response(sys: control.LTI, x: np.ndarray, dt: float) -> np.ndarray:
    """The response, from rest, of a proper SISO transfer function to samples ``x`` taken
    linear between the samples (first-order hold).

    ``x_{k+1} = Phi x_k + G0 u_k + G1 u_{k+1}`` (:func:`dobsyn.lti.discretize_foh`, exact
    for a piecewise-linear input).

    Parameters
    ----------
    sys : control.TransferFunction
        Proper, SISO.
    x : numpy.ndarray
        Input samples on a uniform grid of step ``dt``.
    dt : float
        The step.

    Returns
    -------
    numpy.ndarray
        The output at the samples.

    Examples
    --------
    A first-order lag driven by a ramp, against its closed form ``t - 1 + e^{-t}``:

    >>> import control, numpy as np
    >>> t = np.linspace(0.0, 5.0, 501)
    >>> y = foh_response(control.tf([1.0], [1.0, 1.0]), t, 0.01)
    >>> bool(np.max(np.abs(y - (t - 1 + np.exp(-t)))) < 1e-12)
    True
    """
    a, b, c, d = ss_realization(sys)
    if a.shape[0] == 0:
        return d[0, 0] * x
    phi, g0, g1 = discretize_foh(a, b, dt)
    return _respond(phi, g0, g1, c, d, x)


def _respond(phi: np.ndarray, g0: np.ndarray, g1: np.ndarray, c: np.ndarray, d: np.ndarray,
             x: np.ndarray) -> np.ndarray:
    """:func:`_run_lti` on a SISO step's matrices, as the compiled loop takes them (every
    array contiguous: a view of another layout would compile the loop a second time)."""
    return _run_lti(np.ascontiguousarray(phi), g0[:, 0].copy(), g1[:, 0].copy(), c[0].copy(),
                    float(d[0, 0]), np.ascontiguousarray(x, dtype=float))
