"""The compiled time loop: members advanced together, one stage of the loop at a time.

One step ``t_k -> t_{k+1}`` of the loop of :mod:`dobsyn.simulation` for a block of members,
the member axis innermost so that every state update is a vector operation over the block:

1. :func:`_delayed_inputs`: each plant's input at ``t - tau_p``, from the command history;
2. :func:`_plant_step`: the plants' exact discretization over the step;
3. :func:`_continuous_dob`, or :func:`_digital_sample` at each sample instant (``sample_time``
   set; the command held between samples): the DOB's estimate and the new command;
4. :func:`_implicit_correction`: a delay below dt makes the step implicit in the new command,
   corrected here exactly.

The stages run every step are inlined into :func:`block_loop` (the continuous DOB) and
:func:`digital_block_loop` (the deployed one), compiled each at its first use; their
inputs are the records below, built by :mod:`dobsyn.simulation.assemble`.  Each stage reads
the arrays it needs out of its records once, before its loops over the members.
"""

from __future__ import annotations

import os
from typing import NamedTuple

import numba
import numpy as np

if "NUMBA_THREADING_LAYER" not in os.environ:
    # GNU OpenMP aborts any process forked after it ran (ProcessPoolExecutor on Linux)
    numba.config.THREADING_LAYER = "forksafe"  # type: ignore[attr-defined]

__all__ = ["Plants", "SharedMatrix", "QPath", "QpPath", "DigitalQ", "DigitalQp", "Inputs",
           "Mode", "Implicit", "block_loop", "digital_block_loop", "run", "on_threads", "BLOCK"]

BLOCK = 32            #: members advanced together by one kernel call (vector width x a few)


class Plants(NamedTuple):
    """The members' exact discretizations, member axis last: ``x+ = Phi x + G0 e0 + G1 e1 +
    Ga ea + Gb eb``, ``y = c x + d v`` (FOH ``G0, G1`` of the smooth input, split ZOH
    ``Ga, Gb`` of the staircase, docs/method.md section 7).

    Attributes
    ----------
    phi : numpy.ndarray
        (n, n, S) the step matrices.
    g : numpy.ndarray
        (4, n, S): the input columns G0, G1, Ga, Gb.
    c : numpy.ndarray
        (n, S) the output rows.
    d : numpy.ndarray
        (S,) the direct terms.
    m : numpy.ndarray
        (S,) int64: whole steps of each delay.
    f : numpy.ndarray
        (S,): its fraction of a step.
    """

    phi: np.ndarray
    g: np.ndarray
    c: np.ndarray
    d: np.ndarray
    m: np.ndarray
    f: np.ndarray


class SharedMatrix(NamedTuple):
    """A matrix every member shares, by its nonzero rows within its diagonal blocks: row
    ``a``'s entries are ``val[start[a]:start[a + 1]]`` in columns ``col[...]``.

    Attributes
    ----------
    start : numpy.ndarray
        Row a's entries begin at start[a].
    col : numpy.ndarray
        Their columns.
    val : numpy.ndarray
        Their values.
    """

    start: np.ndarray
    col: np.ndarray
    val: np.ndarray


class QPath(NamedTuple):
    """``Q e^{-taun s}`` at dt, driven by the command: FOH and split ZOH.

    Attributes
    ----------
    phi : SharedMatrix
        The step matrix.
    g0 : numpy.ndarray
        FOH input column of the sample at the step's start.
    g1 : numpy.ndarray
        FOH input column of the sample at its end.
    ga : numpy.ndarray
        Split-ZOH column of the old staircase value.
    gb : numpy.ndarray
        Split-ZOH column of the new one.
    c : numpy.ndarray
        Output row.
    m : int
        Whole steps of taun.
    f : float
        Its fraction of a step.
    """

    phi: SharedMatrix
    g0: np.ndarray
    g1: np.ndarray
    ga: np.ndarray
    gb: np.ndarray
    c: np.ndarray
    m: int
    f: float


class QpPath(NamedTuple):
    """``Q Pn^-1`` at dt, driven by the measurement: FOH.

    Attributes
    ----------
    phi : SharedMatrix
        The step matrix.
    g0 : numpy.ndarray
        FOH input column of the sample at the step's start.
    g1 : numpy.ndarray
        FOH input column of the sample at its end.
    c : numpy.ndarray
        Output row.
    d : float
        Direct term.
    """

    phi: SharedMatrix
    g0: np.ndarray
    g1: np.ndarray
    c: np.ndarray
    d: float


class DigitalQ(NamedTuple):
    """The deployed ``Q e^{-taun s}`` at Ts: step invariant with the fractional delay
    split, ``m`` whole samples of delay.

    Attributes
    ----------
    phi : SharedMatrix
        The step matrix.
    ga : numpy.ndarray
        Split-ZOH column of the old staircase value.
    gb : numpy.ndarray
        Split-ZOH column of the new one.
    c : numpy.ndarray
        Output row.
    m : int
        Whole samples of delay.
    """

    phi: SharedMatrix
    ga: np.ndarray
    gb: np.ndarray
    c: np.ndarray
    m: int


class DigitalQp(NamedTuple):
    """The deployed ``Q Pn^-1`` at Ts (Tustin), sampled every ``every`` steps of dt.

    Attributes
    ----------
    a : SharedMatrix
        The step matrix.
    b : numpy.ndarray
        Input column.
    c : numpy.ndarray
        Output row.
    d : float
        Direct term.
    every : int
        Steps of dt per sample.
    """

    a: SharedMatrix
    b: np.ndarray
    c: np.ndarray
    d: float
    every: int


class Inputs(NamedTuple):
    """The exogenous inputs on the grid; ``*_stair[k]`` holds on ``[t_k, t_{k+1})``.

    Attributes
    ----------
    w_stair : numpy.ndarray
        Staircase at the plant input (disturbance steps, command steps).
    w_smooth : numpy.ndarray
        The rest of the disturbance (FOH).
    q_stair : numpy.ndarray
        The command's staircase as Q e^{-taun s} sees it.
    ur_stair : numpy.ndarray
        The prefilter's jumps at reference steps.
    ur_smooth : numpy.ndarray
        The rest of F r.
    noise : numpy.ndarray
        (S, N + 1) measurement noise, (0, 0) without.
    """

    w_stair: np.ndarray
    w_smooth: np.ndarray
    q_stair: np.ndarray
    ur_stair: np.ndarray
    ur_smooth: np.ndarray
    noise: np.ndarray


class Mode(NamedTuple):
    """Command limits and which DOB runs.

    Attributes
    ----------
    u_min, u_max : float
        The command's limits (infinite when unlimited).
    saturating : bool
        Whether either is finite.
    digital : bool
        The deployed (sampled) DOB runs, else the continuous one.
    """

    u_min: float
    u_max: float
    saturating: bool
    digital: bool


class Implicit(NamedTuple):
    """How the new command enters a step when a delay is below dt
    (:func:`dobsyn.simulation.assemble.implicit_terms`).

    Attributes
    ----------
    zp : numpy.ndarray
        (n, S) into the plant state.
    zy : numpy.ndarray
        (S,) into y.
    zq : numpy.ndarray
        Into the Q path's state.
    beta : numpy.ndarray
        (S,) u = v + beta u.
    """

    zp: np.ndarray
    zy: np.ndarray
    zq: np.ndarray
    beta: np.ndarray


class _Block(NamedTuple):
    """Block-local copies of the members' data: the time loop then indexes from zero and
    takes no array views (each view is an atomic reference count, contended when the
    threads share an array; profiled at a third of the loop's time).

    Attributes
    ----------
    phi : numpy.ndarray
        The step matrix.
    g : numpy.ndarray
        g.
    c : numpy.ndarray
        Output row.
    z : numpy.ndarray
        z.
    d : numpy.ndarray
        Direct term.
    zy : numpy.ndarray
        zy.
    gain : numpy.ndarray
        1/(1 - beta)
    f : numpy.ndarray
        f.
    m : numpy.ndarray
        m.
    """

    phi: np.ndarray
    g: np.ndarray
    c: np.ndarray
    z: np.ndarray
    d: np.ndarray
    zy: np.ndarray
    gain: np.ndarray
    f: np.ndarray
    m: np.ndarray


class _Drive(NamedTuple):
    """One step's plant inputs per member: staircase ``ea`` (old), ``eb`` (new), smooth
    ``e0, e1`` at the step's ends, ``v1`` the input at its end (for the direct term).

    Attributes
    ----------
    ea : numpy.ndarray
        ea.
    eb : numpy.ndarray
        eb.
    e0 : numpy.ndarray
        e0.
    e1 : numpy.ndarray
        e1.
    v1 : numpy.ndarray
        v1.
    """

    ea: np.ndarray
    eb: np.ndarray
    e0: np.ndarray
    e1: np.ndarray
    v1: np.ndarray


def block_of(p: Plants, imp: Implicit, i0: int, i1: int) -> _Block:
    """Members ``i0..i1-1``'s data copied into arrays of their own, member axis last, in
    NumPy before the compiled call (a compiled copy added a second of first-use
    compilation).

    Parameters
    ----------
    p : Plants
        All members.
    imp : Implicit
        The implicit step's terms.
    i0, i1 : int
        The block.

    Returns
    -------
    _Block
        The block's copies, with the command gain ``1/(1 - beta)``.
    """
    s = slice(i0, i1)
    return _Block(p.phi[:, :, s].copy(), p.g[:, :, s].copy(), p.c[:, s].copy(),
                  imp.zp[:, s].copy(), p.d[s].copy(), imp.zy[s].copy(),
                  1.0 / (1.0 - imp.beta[s]), p.f[s].copy(), p.m[s].copy())


@numba.njit(inline="always")
def _shared_step(xn, mat, x):
    """``x = xn + mat x`` over a block of members, ``mat`` a :class:`SharedMatrix`; ``xn``
    holds the input terms, left as scratch."""
    start, col, val = mat
    for a in range(start.size - 1):
        for p in range(start[a], start[a + 1]):
            w, c = val[p], col[p]
            for j in range(x.shape[1]):
                xn[a, j] += w * x[c, j]
    for a in range(start.size - 1):
        for j in range(x.shape[1]):
            x[a, j] = xn[a, j]


@numba.njit(inline="always")
def _estimate(q1, q2, c1, x1, c2, x2, d2, ym):
    """``q1 = c1 x1`` (Q e^{-taun s} u) and ``q2 = c2 x2 + d2 ym`` (Q Pn^-1 y_m), per member;
    the disturbance estimate is ``q2 - q1``."""
    for j in range(ym.size):
        q1[j] = 0.0
        q2[j] = d2 * ym[j]
    for a in range(c1.size):
        for j in range(ym.size):
            q1[j] += c1[a] * x1[a, j]
    for a in range(c2.size):
        for j in range(ym.size):
            q2[j] += c2[a] * x2[a, j]


@numba.njit(inline="always")
def _delayed_inputs(k, b, inp, U, mask, digital, e):
    """Each plant's input over ``[t_k - tau_p, t_{k+1} - tau_p]``, ``tau_p = (m + f) dt``:
    the staircase ``w_stair`` and (digital) the held command enter by the split ZOH at the
    fraction f; the smooth parts (and the continuous command) are interpolated linearly at
    ``t - tau_p``, ``(1 - f) v_{k-m} + f v_{k-m-1}``; rows before the start read as zero."""
    ea, eb, e0, e1, v1 = e
    w_stair, w_smooth, ms, fs = inp.w_stair, inp.w_smooth, b.m, b.f
    for j in range(ms.size):
        m, f = ms[j], fs[j]
        ks = k - m
        so = w_stair[ks - 1] if ks >= 1 else 0.0
        sn = w_stair[ks] if ks >= 0 else 0.0
        s0 = ((1 - f) * (w_smooth[ks] if ks >= 0 else 0.0)
              + f * (w_smooth[ks - 1] if ks >= 1 else 0.0))
        s1 = ((1 - f) * (w_smooth[ks + 1] if ks >= -1 else 0.0)
              + f * (w_smooth[ks] if ks >= 0 else 0.0))
        if digital:
            uo = U[(ks - 1) & mask, j] if ks >= 1 else 0.0
            un = U[ks & mask, j] if ks >= 0 else 0.0
            ea[j], eb[j], e0[j], e1[j] = so + uo, sn + un, s0, s1
            vv = un if f > 0 else (U[(ks + 1) & mask, j] if ks >= -1 else 0.0)
        else:
            u0 = U[ks & mask, j] if ks >= 0 else 0.0
            a0 = (1 - f) * u0 + f * (U[(ks - 1) & mask, j] if ks >= 1 else 0.0)
            a1 = (1 - f) * (U[(ks + 1) & mask, j] if ks >= -1 else 0.0) + f * u0
            ea[j], eb[j], e0[j], e1[j] = so, sn, s0 + a0, s1 + a1
            vv = a1
        v1[j] = vv + (sn if f > 0 else (w_stair[ks + 1] if ks >= -1 else 0.0)) + s1


@numba.njit(inline="always")
def _plant_step(b, e, xp, xn, yk):
    """``x_{k+1} = Phi x_k + G0 e0 + G1 e1 + Ga ea + Gb eb`` (per-member matrices) and
    ``y_{k+1} = c x_{k+1} + d v1``."""
    n, B = xp.shape
    ea, eb, e0, e1, v1 = e
    phi, g, c, d = b.phi, b.g, b.c, b.d
    for a in range(n):
        for j in range(B):
            xn[a, j] = (g[0, a, j] * e0[j] + g[1, a, j] * e1[j]
                        + g[2, a, j] * ea[j] + g[3, a, j] * eb[j])
        for c_ in range(n):
            for j in range(B):
                xn[a, j] += phi[a, c_, j] * xp[c_, j]
    for j in range(B):
        yk[j] = d[j] * v1[j]
    for a in range(n):
        for j in range(B):
            xp[a, j] = xn[a, j]
            yk[j] += c[a, j] * xn[a, j]


@numba.njit(nogil=True, fastmath={"reassoc", "contract", "arcp"})
def _digital_sample(k, kk, dq, dqp, mode, inp, ym, U, uc, x1, x1n, x2, x2n, q1, q2):
    """At a sample instant ``t_{k+1} = j Ts``: ``u_j = sat(F r - (Hqp y_m - Hq u))`` from
    the deployed filters' outputs, then their states advanced a sample (``Hq`` driven by the
    held command ``m`` samples back, split at the fractional delay).  Called once a sample,
    so not inlined (the kernel compiles faster)."""
    jc = (k + 1) // dqp.every
    jj = jc - dq.m
    _estimate(q1, q2, dq.c, x1, dqp.c, x2, dqp.d, ym)
    r, u_min, u_max = inp.ur_stair[k + 1] + inp.ur_smooth[k + 1], mode.u_min, mode.u_max
    for j in range(ym.size):
        uj = min(max(r - (q2[j] - q1[j]), u_min), u_max)
        uc[jc, j] = uj
        U[kk, j] = uj
    ga, gb, b2 = dq.ga, dq.gb, dqp.b
    for a in range(x1.shape[0]):
        for j in range(ym.size):
            x1n[a, j] = (ga[a] * (uc[jj - 1, j] if jj >= 1 else 0.0)
                         + gb[a] * (uc[jj, j] if jj >= 0 else 0.0))
    for a in range(x2.shape[0]):
        for j in range(ym.size):
            x2n[a, j] = b2[a] * ym[j]
    _shared_step(x1n, dq.phi, x1)
    _shared_step(x2n, dqp.a, x2)


@numba.njit(inline="always")
def _continuous_dob(k, kk, mask, qp, pp, mode, inp, b, ym, ym_prev, U, x1, x1n, x2, x2n,
                    q1, q2):
    """``Q e^{-taun s}`` advanced on the command at ``t - taun`` (interpolated in the
    history, its staircase by the split ZOH), ``Q Pn^-1`` on the measurement (FOH); the new
    command ``u = sat(F r - (q2 - q1))``, scaled by ``1/(1 - beta)`` (a delay below dt:
    :func:`_implicit_correction`)."""
    kq = k - qp.m
    fq = qp.f
    qo = inp.q_stair[kq - 1] if kq >= 1 else 0.0
    qn = inp.q_stair[kq] if kq >= 0 else 0.0
    # rows before the start read as zero through their weights (no branch per member)
    w_m = 1.0 if kq >= 1 else 0.0
    w_0 = 1.0 if kq >= 0 else 0.0
    w_p = 1.0 if kq >= -1 else 0.0
    r_m, r_0, r_p = max(kq - 1, 0) & mask, max(kq, 0) & mask, max(kq + 1, 0) & mask
    ga, gb, g0, g1 = qp.ga, qp.gb, qp.g0, qp.g1
    for a in range(x1.shape[0]):
        base, h0, h1 = ga[a] * qo + gb[a] * qn, g0[a], g1[a]
        for j in range(ym.size):
            u_0 = w_0 * U[r_0, j]
            x1n[a, j] = (base + h0 * ((1 - fq) * u_0 + fq * w_m * U[r_m, j])
                         + h1 * ((1 - fq) * w_p * U[r_p, j] + fq * u_0))
    p0, p1 = pp.g0, pp.g1
    for a in range(x2.shape[0]):
        for j in range(ym.size):
            x2n[a, j] = p0[a] * ym_prev[j] + p1[a] * ym[j]
    _shared_step(x1n, qp.phi, x1)
    _shared_step(x2n, pp.phi, x2)
    _estimate(q1, q2, qp.c, x1, pp.c, x2, pp.d, ym)
    rs, rst, gain = inp.ur_smooth[k + 1], inp.ur_stair[k + 1], b.gain
    u_min, u_max = mode.u_min, mode.u_max
    for j in range(ym.size):
        v = rs - (q2[j] - q1[j])
        if mode.saturating:
            U[kk, j] = min(max((v + rst) * gain[j], u_min), u_max)
        else:
            U[kk, j] = v * gain[j]


@numba.njit(inline="always")
def _implicit_correction(kk, b, imp, pp, U, yk, ym, xp, x1, x2):
    """The step was taken with ``u_{k+1} = 0``; the command now known enters the plant
    state (``zp``), its output (``zy``), Q's state (``zq``) and, through y, Q Pn^-1's
    (``G1``), linearly (:func:`dobsyn.simulation.assemble.implicit_terms`)."""
    zy, z, zq, g1 = b.zy, b.z, imp.zq, pp.g1
    for j in range(ym.size):
        uj = U[kk, j]
        dy = zy[j] * uj
        yk[j] += dy
        ym[j] += dy
        for a in range(xp.shape[0]):
            xp[a, j] += z[a, j] * uj
        for a in range(x1.shape[0]):
            x1[a, j] += zq[a] * uj
        for a in range(x2.shape[0]):
            x2[a, j] += g1[a] * dy


@numba.njit(inline="always")
def _ring(m_max, B):
    """The command history as a ring of the last L steps, as far back as the delays read
    (row ``i & mask`` holds step i): ``(mask, U)``."""
    L = 4
    while L < m_max + 4:
        L *= 2
    return L - 1, np.zeros((L, B))


@numba.njit(inline="always")
def _measure(k, i0, inp, noisy, yk, ym):
    """``y_m = y + n`` at ``t_{k+1}``."""
    noise = inp.noise
    for j in range(ym.size):
        ym[j] = yk[j] + (noise[i0 + j, k + 1] if noisy else 0.0)


@numba.njit(inline="always")
def _record(k, kk, i0, U, yk, ym, ym_prev, u_off, y_out, u_out):
    """Step k + 1's output and command into the members' rows."""
    for j in range(ym.size):
        ym_prev[j] = ym[j]
        y_out[i0 + j, k + 1] = yk[j]
        u_out[i0 + j, k + 1] = U[kk, j] + u_off[k + 1]


@numba.njit(inline="always")
def _start(i0, B, n, inp):
    """The block's state at rest and its working rows: ``(xp, xn, e, ym, ym_prev, yk,
    noisy)``, ``ym_prev`` the measurement at t = 0."""
    noisy = inp.noise.shape[0] > 0   # else no noise, and no (members, steps) array of zeros
    e = _Drive(np.zeros(B), np.zeros(B), np.zeros(B), np.zeros(B), np.zeros(B))
    ym_prev = np.zeros(B)
    for j in range(B):
        ym_prev[j] = inp.noise[i0 + j, 0] if noisy else 0.0
    return np.zeros((n, B)), np.zeros((n, B)), e, np.zeros(B), ym_prev, np.zeros(B), noisy


@numba.njit(cache=True, nogil=True, fastmath={"reassoc", "contract", "arcp"})
def block_loop(i0, i1, y_out, u_out, b, qp, pp, inp, mode, imp):
    """Members ``i0..i1-1`` with the continuous DOB over the whole horizon into rows of
    ``y_out`` and ``u_out`` (the stages of the module docstring, each step).

    Parameters
    ----------
    i0, i1 : int
        The block of members.
    y_out, u_out : numpy.ndarray
        (S, N + 1) outputs, written in rows i0..i1-1.
    b : _Block
        The block's members (:func:`block_of`).
    qp, pp : QPath, QpPath
        The DOB's filters at dt.
    inp : Inputs
        The exogenous inputs.
    mode : Mode
        Limits.
    imp : Implicit
        The implicit step's terms.
    """
    N = inp.ur_stair.size - 1
    B = i1 - i0
    implicit_any, m_max = False, qp.m
    for j in range(B):
        implicit_any = implicit_any or imp.beta[i0 + j] != 0.0 or imp.zy[i0 + j] != 0.0
        m_max = max(m_max, b.m[j])
    mask, U = _ring(m_max, B)
    xp, xn, e, ym, ym_prev, yk, noisy = _start(i0, B, b.phi.shape[0], inp)
    x1, x1n = np.zeros((qp.phi.start.size - 1, B)), np.zeros((qp.phi.start.size - 1, B))
    x2, x2n = np.zeros((pp.phi.start.size - 1, B)), np.zeros((pp.phi.start.size - 1, B))
    q1, q2 = np.zeros(B), np.zeros(B)
    u_off = np.zeros(N + 1) if mode.saturating else inp.ur_stair
    for j in range(B):
        v = inp.ur_smooth[0] - pp.d * ym_prev[j]
        U[0, j] = min(max(v + inp.ur_stair[0], mode.u_min), mode.u_max) \
            if mode.saturating else v
        y_out[i0 + j, 0] = 0.0
        u_out[i0 + j, 0] = U[0, j] + u_off[0]
    for k in range(N):
        kk = (k + 1) & mask
        for j in range(B):
            U[kk, j] = 0.0   # step k + 1, not yet known (read as 0 by an implicit step)
        _delayed_inputs(k, b, inp, U, mask, False, e)
        _plant_step(b, e, xp, xn, yk)
        _measure(k, i0, inp, noisy, yk, ym)
        _continuous_dob(k, kk, mask, qp, pp, mode, inp, b, ym, ym_prev, U, x1, x1n, x2,
                        x2n, q1, q2)
        if implicit_any:
            _implicit_correction(kk, b, imp, pp, U, yk, ym, xp, x1, x2)
        _record(k, kk, i0, U, yk, ym, ym_prev, u_off, y_out, u_out)


@numba.njit(cache=True, nogil=True, fastmath={"reassoc", "contract", "arcp"})
def digital_block_loop(i0, i1, y_out, u_out, b, dq, dqp, inp, mode):
    """Members ``i0..i1-1`` with the deployed (sampled) DOB over the whole horizon into rows
    of ``y_out`` and ``u_out``; a kernel of its own, compiled only when a sampled loop is
    simulated.

    Parameters
    ----------
    i0, i1 : int
        The block of members.
    y_out, u_out : numpy.ndarray
        (S, N + 1) outputs, written in rows i0..i1-1.
    b : _Block
        The block's members (:func:`block_of`).
    dq, dqp : DigitalQ, DigitalQp
        The deployed filters.
    inp : Inputs
        The exogenous inputs.
    mode : Mode
        Limits.
    """
    N = inp.ur_stair.size - 1
    B = i1 - i0
    m_max = 0
    for j in range(B):
        m_max = max(m_max, b.m[j])
    mask, U = _ring(m_max, B)
    xp, xn, e, ym, ym_prev, yk, noisy = _start(i0, B, b.phi.shape[0], inp)
    x1, x1n = np.zeros((dq.phi.start.size - 1, B)), np.zeros((dq.phi.start.size - 1, B))
    x2, x2n = np.zeros((dqp.a.start.size - 1, B)), np.zeros((dqp.a.start.size - 1, B))
    q1, q2 = np.zeros(B), np.zeros(B)
    u_off = np.zeros(N + 1)
    uc = np.zeros((N // dqp.every + 2, B))   # the command at each sample
    for j in range(B):   # the first sample: filters at rest, the command from y_m(0)
        U[0, j] = min(max(inp.ur_stair[0] + inp.ur_smooth[0] - dqp.d * ym_prev[j],
                          mode.u_min), mode.u_max)
        uc[0, j] = U[0, j]
        y_out[i0 + j, 0] = 0.0
        u_out[i0 + j, 0] = U[0, j]
    for a in range(x1.shape[0]):
        for j in range(B):
            x1[a, j] = dq.gb[a] * (uc[0, j] if dq.m == 0 else 0.0)
    for a in range(x2.shape[0]):
        for j in range(B):
            x2[a, j] = dqp.b[a] * ym_prev[j]
    for k in range(N):
        kk = (k + 1) & mask
        for j in range(B):
            U[kk, j] = 0.0   # step k + 1, not yet known (read as 0 by a delay-free plant)
        _delayed_inputs(k, b, inp, U, mask, True, e)
        _plant_step(b, e, xp, xn, yk)
        _measure(k, i0, inp, noisy, yk, ym)
        if (k + 1) % dqp.every == 0:
            _digital_sample(k, kk, dq, dqp, mode, inp, ym, U, uc, x1, x1n, x2, x2n, q1, q2)
        else:   # between samples the command is held
            for j in range(B):
                U[kk, j] = U[k & mask, j]
        _record(k, kk, i0, U, yk, ym, ym_prev, u_off, y_out, u_out)


def on_threads(task, S: int, block: int, parallel: bool = True) -> None:
    """``task(lo, hi)`` over ``range(S)`` in blocks of ``block`` rows, on numba's threads
    (``NUMBA_NUM_THREADS``) when ``parallel`` (the compiled kernels release the GIL and
    write disjoint rows), else in this thread.  Threads over blocks instead of a ``prange``
    keep one compiled kernel, whose arguments can be records, and compile faster.

    Parameters
    ----------
    task : callable
        ``task(lo, hi)``.
    S : int
        Rows.
    block : int
        Rows per task.
    parallel : bool, optional
        Use the threads.
    """
    starts = range(0, S, block)
    threads = min(numba.get_num_threads(), len(starts)) if parallel else 1
    if threads <= 1:
        task(0, S)
        return
    from concurrent.futures import ThreadPoolExecutor
    with ThreadPoolExecutor(threads) as pool:
        list(pool.map(lambda lo: task(lo, min(S, lo + block)), starts))


def run(y: np.ndarray, u: np.ndarray, plants: Plants, imp: Implicit, filters: tuple,
        inp: Inputs, mode: Mode, parallel: bool) -> None:
    """Fill ``y`` and ``u`` (members x steps), :data:`BLOCK` members per call of the kernel
    (called from Python: a compiled caller would have LLVM inline and optimize the kernel
    a second time, 2 s of the first-use compilation).

    Parameters
    ----------
    y, u : numpy.ndarray
        (S, N + 1) outputs.
    plants : Plants
        All the members (each block's copied by :func:`block_of`).
    imp : Implicit
        The implicit step's terms.
    filters : tuple
        ``(dq, dqp)``, the deployed filters, when ``mode.digital`` (:func:`digital_block_loop`),
        else ``(qp, pp)`` (:func:`block_loop`).
    inp : Inputs
        The exogenous inputs.
    mode : Mode
        Limits and DOB kind.
    parallel : bool
        On the threads (:func:`on_threads`).
    """
    kernel, rest = ((digital_block_loop, (*filters, inp, mode)) if mode.digital
                    else (block_loop, (*filters, inp, mode, imp)))

    def task(lo, hi):
        for i0 in range(lo, hi, BLOCK):
            i1 = min(hi, i0 + BLOCK)
            kernel(i0, i1, y, u, block_of(plants, imp, i0, i1), *rest)
    on_threads(task, y.shape[0], BLOCK, parallel)
