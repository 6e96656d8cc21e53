"""The compiled time loop: members advanced together, one stage of the loop at a time.

One step ``t_k -> t_{k+1}`` of the loop of :mod:`dobsyn.simulation` for a block of members,
the member axis innermost so that every state update is a vector operation over the block:

1. :func:`_delayed_inputs`: each plant's input at ``t - tau_p``, from the command history;
2. :func:`_plant_step`: the plants' exact discretization over the step;
3. the continuous DOB (:func:`_q_inputs` and :func:`_qp_inputs`, the filters' input terms;
   :func:`_shared_step` each; :func:`_estimate`; :func:`_command`), or
   :func:`_digital_sample` at each sample instant (``sample_time`` set; the command held
   between samples): the DOB's estimate and the new command;
4. :func:`_implicit_correction`: a delay below dt makes the step implicit in the new command,
   corrected here exactly.

The stages run every step are inlined into :func:`block_loop` (the continuous DOB) and
:func:`digital_block_loop` (the deployed one), compiled each at its first use.  Their
inputs are the records below, built by :mod:`dobsyn.simulation.assemble`; each kernel names
the records' arrays once, before its time loop, and hands the stages arrays (a record read
inside the loop left reference counts there that cost 18 % of the loop's time).
"""

from __future__ import annotations

import functools
import os
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any, NamedTuple

import numba
import numpy as np

from ..threads import thread_limit

if "NUMBA_THREADING_LAYER" not in os.environ:
    # GNU OpenMP aborts any process forked after it ran (ProcessPoolExecutor on Linux)
    numba.config.THREADING_LAYER = "forksafe"  # type: ignore[attr-defined]

__all__ = ["Plants", "SharedMatrix", "QPath", "QpPath", "DigitalQ", "DigitalQp", "Inputs",
           "Mode", "Implicit", "block_loop", "digital_block_loop", "run", "on_threads",
           "block_size", "BLOCK"]

#: the kernels' arrays (float64 or int64, as the records built in .assemble hold them)
Array = np.ndarray
BLOCK = 64            #: most members advanced together by one kernel call (:func:`block_size`)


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
    fir : numpy.ndarray
        ``a_1 .. a_M``: the FIR of the stable realisation on the command's history,
        ``sum_i a_i u_{k+1-i}`` (:func:`dobsyn.stable_form.linear_weights`; ``a_0`` is in the
        command gain); empty for Fig. 1.
    """

    phi: SharedMatrix
    g0: np.ndarray
    g1: np.ndarray
    ga: np.ndarray
    gb: np.ndarray
    c: np.ndarray
    m: int
    f: float
    fir: np.ndarray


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
    fir : numpy.ndarray
        ``w_0 .. w_{M-1}``: the FIR of the stable realisation on the held commands,
        ``sum_i w_i u_{j-1-i}`` (:func:`dobsyn.stable_form.held_weights`); empty for Fig. 1.
    """

    phi: SharedMatrix
    ga: np.ndarray
    gb: np.ndarray
    c: np.ndarray
    m: int
    fir: np.ndarray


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
    fir0 : float
        ``a_0`` of the FIR (:class:`QPath`): ``u = v + (beta + a_0) u``.
    """

    zp: np.ndarray
    zy: np.ndarray
    zq: np.ndarray
    beta: np.ndarray
    fir0: float = 0.0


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
        1/(1 - beta - a_0)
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
        The block's copies, with the command gain ``1/(1 - beta - a_0)``.
    """
    s = slice(i0, i1)
    return _Block(p.phi[:, :, s].copy(), p.g[:, :, s].copy(), p.c[:, s].copy(),
                  imp.zp[:, s].copy(), p.d[s].copy(), imp.zy[s].copy(),
                  1.0 / (1.0 - imp.beta[s] - imp.fir0), p.f[s].copy(), p.m[s].copy())


@numba.njit(inline="always")
def _shared_step(xn: Array, start: Array, col: Array, val: Array, x: Array) -> None:
    """``x = xn + M x`` over a block of members, ``M`` shared, by its nonzero rows
    ``(start, col, val)`` (:class:`SharedMatrix`); ``xn`` holds the input terms, left as
    scratch."""
    for a in range(start.size - 1):
        for p in range(start[a], start[a + 1]):
            w, c = val[p], col[p]
            for j in range(x.shape[1]):
                xn[a, j] += w * x[c, j]
    for a in range(start.size - 1):
        for j in range(x.shape[1]):
            x[a, j] = xn[a, j]


@numba.njit(inline="always")
def _estimate(q1: Array, q2: Array, c1: Array, x1: Array, c2: Array, x2: Array, d2: float,
              ym: Array) -> None:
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
def _fir(q1: Array, w: Array, start: int, U: Array, mask: int) -> None:
    """``q1 += sum_i w_i U[start - i]`` per member (the FIR of the stable realisation on the
    command's history; rows before the start are 0)."""
    for i in range(w.size):
        r = start - i
        if r < 0:
            break
        for j in range(q1.size):
            q1[j] += w[i] * U[r & mask, j]


@numba.njit(inline="always")
def _delayed_inputs(k: int, ms: Array, fs: Array, w_stair: Array, w_smooth: Array, U: Array,
                    mask: int, digital: bool, ea: Array, eb: Array, e0: Array, e1: Array,
                    v1: Array) -> None:
    """Each plant's input over ``[t_k - tau_p, t_{k+1} - tau_p]``, ``tau_p = (m + f) dt``:
    the staircase ``w_stair`` and (digital) the held command enter by the split ZOH at the
    fraction f; the smooth parts (and the continuous command) are interpolated linearly at
    ``t - tau_p``, ``(1 - f) v_{k-m} + f v_{k-m-1}``; rows before the start read as zero."""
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
def _plant_step(phi: Array, g: Array, c: Array, d: Array, ea: Array, eb: Array, e0: Array,
                e1: Array, v1: Array, xp: Array, xn: Array, yk: Array) -> None:
    """``x_{k+1} = Phi x_k + G0 e0 + G1 e1 + Ga ea + Gb eb`` (per-member matrices) and
    ``y_{k+1} = c x_{k+1} + d v1``."""
    n, B = xp.shape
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
def _digital_sample(k: int, kk: int, dq: DigitalQ, dqp: DigitalQp, mode: Mode, inp: Inputs,
                    ym: Array, U: Array, uc: Array, x1: Array, x1n: Array, x2: Array,
                    x2n: Array, q1: Array, q2: Array) -> None:
    """At a sample instant ``t_{k+1} = j Ts``: ``u_j = sat(F r - (Hqp y_m - Hq u))`` from
    the deployed filters' outputs, then their states advanced a sample (``Hq`` driven by the
    held command ``m`` samples back, split at the fractional delay).  Called once a sample,
    so not inlined (the kernel compiles faster)."""
    jc = (k + 1) // dqp.every
    jj = jc - dq.m
    _estimate(q1, q2, dq.c, x1, dqp.c, x2, dqp.d, ym)
    _fir(q1, dq.fir, jc - 1, uc, -1)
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
    _shared_step(x1n, dq.phi.start, dq.phi.col, dq.phi.val, x1)
    _shared_step(x2n, dqp.a.start, dqp.a.col, dqp.a.val, x2)


@numba.njit(inline="always")
def _q_inputs(k: int, mask: int, m: int, f: float, q_stair: Array, ga: Array, gb: Array,
              g0: Array, g1: Array, U: Array, x1n: Array) -> None:
    """The input terms of ``Q e^{-taun s}``'s step, ``taun = (m + f) dt``: its staircase
    ``q_stair`` by the split ZOH, the command at ``t - taun`` interpolated in the history
    (FOH); rows before the start read as zero through their weights (no branch per
    member)."""
    kq = k - m
    qo = q_stair[kq - 1] if kq >= 1 else 0.0
    qn = q_stair[kq] if kq >= 0 else 0.0
    w_m = 1.0 if kq >= 1 else 0.0
    w_0 = 1.0 if kq >= 0 else 0.0
    w_p = 1.0 if kq >= -1 else 0.0
    r_m, r_0, r_p = max(kq - 1, 0) & mask, max(kq, 0) & mask, max(kq + 1, 0) & mask
    for a in range(x1n.shape[0]):
        base, h0, h1 = ga[a] * qo + gb[a] * qn, g0[a], g1[a]
        for j in range(x1n.shape[1]):
            u_0 = w_0 * U[r_0, j]
            x1n[a, j] = (base + h0 * ((1 - f) * u_0 + f * w_m * U[r_m, j])
                         + h1 * ((1 - f) * w_p * U[r_p, j] + f * u_0))


@numba.njit(inline="always")
def _qp_inputs(g0: Array, g1: Array, ym_prev: Array, ym: Array, x2n: Array) -> None:
    """The input terms of ``Q Pn^-1``'s step: the measurement at both ends (FOH)."""
    for a in range(x2n.shape[0]):
        for j in range(ym.size):
            x2n[a, j] = g0[a] * ym_prev[j] + g1[a] * ym[j]


@numba.njit(inline="always")
def _command(kk: int, r_smooth: float, r_stair: float, gain: Array, u_min: float,
             u_max: float, saturating: bool, q1: Array, q2: Array, U: Array) -> None:
    """``u = sat(F r - (q2 - q1))``, scaled by ``1/(1 - beta)`` (a delay below dt:
    :func:`_implicit_correction`); without limits the staircase of F r is added after the
    loop (``u_off``)."""
    for j in range(q1.size):
        v = r_smooth - (q2[j] - q1[j])
        if saturating:
            U[kk, j] = min(max((v + r_stair) * gain[j], u_min), u_max)
        else:
            U[kk, j] = v * gain[j]


@numba.njit(inline="always")
def _implicit_correction(kk: int, zy: Array, z: Array, zq: Array, g1: Array, U: Array,
                         yk: Array, ym: Array, xp: Array, x1: Array, x2: Array) -> None:
    """The step was taken with ``u_{k+1} = 0``; the command now known enters the plant
    state (``z``), its output (``zy``), Q's state (``zq``) and, through y, Q Pn^-1's
    (``G1``), linearly (:func:`dobsyn.simulation.assemble.implicit_terms`)."""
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
def _ring(m_max: int, B: int) -> tuple[int, Array]:
    """The command history as a ring of the last L steps, as far back as the delays read
    (row ``i & mask`` holds step i): ``(mask, U)``."""
    L = 4
    while L < m_max + 4:
        L *= 2
    return L - 1, np.zeros((L, B))


@numba.njit(inline="always")
def _measure(k: int, i0: int, noise: Array, noisy: bool, yk: Array, ym: Array) -> None:
    """``y_m = y + n`` at ``t_{k+1}``."""
    for j in range(ym.size):
        ym[j] = yk[j] + (noise[i0 + j, k + 1] if noisy else 0.0)


@numba.njit(inline="always")
def _record(k: int, kk: int, i0: int, U: Array, yk: Array, ym: Array, ym_prev: Array,
            u_off: Array, y_out: Array, u_out: Array) -> None:
    """Step k + 1's output and command into the members' rows."""
    for j in range(ym.size):
        ym_prev[j] = ym[j]
        y_out[i0 + j, k + 1] = yk[j]
        u_out[i0 + j, k + 1] = U[kk, j] + u_off[k + 1]


@numba.njit(inline="always")
def _first_measurement(i0: int, B: int, noise: Array, noisy: bool) -> Array:
    """``y_m(0)``: the noise alone, the loop at rest."""
    ym_prev = np.zeros(B)
    for j in range(B):
        ym_prev[j] = noise[i0 + j, 0] if noisy else 0.0
    return ym_prev


@numba.njit(cache=True, nogil=True, fastmath={"reassoc", "contract", "arcp"})
def block_loop(i0: int, i1: int, y_out: Array, u_out: Array, b: _Block, qp: QPath,
               pp: QpPath, inp: Inputs, mode: Mode, imp: Implicit) -> None:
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
    phi, g, c, d, ms, fs, gain, zp, zy = b.phi, b.g, b.c, b.d, b.m, b.f, b.gain, b.z, b.zy
    q_start, q_col, q_val = qp.phi
    q_g0, q_g1, q_ga, q_gb, q_c, q_m, q_f = qp.g0, qp.g1, qp.ga, qp.gb, qp.c, qp.m, qp.f
    q_fir = qp.fir
    p_start, p_col, p_val = pp.phi
    p_g0, p_g1, p_c, p_d = pp.g0, pp.g1, pp.c, pp.d
    w_stair, w_smooth, q_stair = inp.w_stair, inp.w_smooth, inp.q_stair
    ur_stair, ur_smooth, noise = inp.ur_stair, inp.ur_smooth, inp.noise
    u_min, u_max, saturating, zq = mode.u_min, mode.u_max, mode.saturating, imp.zq
    N = ur_stair.size - 1
    B = i1 - i0
    noisy = noise.shape[0] > 0   # else no noise, and no (members, steps) array of zeros
    implicit_any, m_max = False, q_m
    for j in range(B):
        implicit_any = implicit_any or imp.beta[i0 + j] != 0.0 or imp.zy[i0 + j] != 0.0
        m_max = max(m_max, ms[j])
    mask, U = _ring(m_max, B)
    n, n1, n2 = phi.shape[0], q_start.size - 1, p_start.size - 1
    xp, xn = np.zeros((n, B)), np.zeros((n, B))
    x1, x1n, x2, x2n = np.zeros((n1, B)), np.zeros((n1, B)), np.zeros((n2, B)), np.zeros((n2, B))
    ea, eb, e0, e1, v1 = np.zeros(B), np.zeros(B), np.zeros(B), np.zeros(B), np.zeros(B)
    ym, yk, q1, q2 = np.zeros(B), np.zeros(B), np.zeros(B), np.zeros(B)
    ym_prev = _first_measurement(i0, B, noise, noisy)
    u_off = np.zeros(N + 1) if saturating else ur_stair
    for j in range(B):
        v = ur_smooth[0] - p_d * ym_prev[j]
        U[0, j] = min(max(v + ur_stair[0], u_min), u_max) if saturating else v
        y_out[i0 + j, 0] = 0.0
        u_out[i0 + j, 0] = U[0, j] + u_off[0]
    for k in range(N):
        kk = (k + 1) & mask
        for j in range(B):
            U[kk, j] = 0.0   # step k + 1, not yet known (read as 0 by an implicit step)
        _delayed_inputs(k, ms, fs, w_stair, w_smooth, U, mask, False, ea, eb, e0, e1, v1)
        _plant_step(phi, g, c, d, ea, eb, e0, e1, v1, xp, xn, yk)
        _measure(k, i0, noise, noisy, yk, ym)
        # the continuous DOB: both filters stepped, the estimate, the new command
        _q_inputs(k, mask, q_m, q_f, q_stair, q_ga, q_gb, q_g0, q_g1, U, x1n)
        _qp_inputs(p_g0, p_g1, ym_prev, ym, x2n)
        _shared_step(x1n, q_start, q_col, q_val, x1)
        _shared_step(x2n, p_start, p_col, p_val, x2)
        _estimate(q1, q2, q_c, x1, p_c, x2, p_d, ym)
        _fir(q1, q_fir, k, U, mask)
        _command(kk, ur_smooth[k + 1], ur_stair[k + 1], gain, u_min, u_max, saturating, q1,
                 q2, U)
        if implicit_any:
            _implicit_correction(kk, zy, zp, zq, p_g1, U, yk, ym, xp, x1, x2)
        _record(k, kk, i0, U, yk, ym, ym_prev, u_off, y_out, u_out)


@numba.njit(cache=True, nogil=True, fastmath={"reassoc", "contract", "arcp"})
def digital_block_loop(i0: int, i1: int, y_out: Array, u_out: Array, b: _Block, dq: DigitalQ,
                       dqp: DigitalQp, inp: Inputs, mode: Mode) -> None:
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
    phi, g, c, d, ms, fs = b.phi, b.g, b.c, b.d, b.m, b.f
    w_stair, w_smooth, noise = inp.w_stair, inp.w_smooth, inp.noise
    N = inp.ur_stair.size - 1
    B = i1 - i0
    noisy = noise.shape[0] > 0
    m_max, every = 0, dqp.every
    for j in range(B):
        m_max = max(m_max, ms[j])
    mask, U = _ring(m_max, B)
    n, n1, n2 = phi.shape[0], dq.phi.start.size - 1, dqp.a.start.size - 1
    xp, xn = np.zeros((n, B)), np.zeros((n, B))
    x1, x1n, x2, x2n = np.zeros((n1, B)), np.zeros((n1, B)), np.zeros((n2, B)), np.zeros((n2, B))
    ea, eb, e0, e1, v1 = np.zeros(B), np.zeros(B), np.zeros(B), np.zeros(B), np.zeros(B)
    ym, yk, q1, q2 = np.zeros(B), np.zeros(B), np.zeros(B), np.zeros(B)
    ym_prev = _first_measurement(i0, B, noise, noisy)
    u_off = np.zeros(N + 1)
    uc = np.zeros((N // every + 2, B))   # the command at each sample
    for j in range(B):   # the first sample: filters at rest, the command from y_m(0)
        U[0, j] = min(max(inp.ur_stair[0] + inp.ur_smooth[0] - dqp.d * ym_prev[j],
                          mode.u_min), mode.u_max)
        uc[0, j] = U[0, j]
        y_out[i0 + j, 0] = 0.0
        u_out[i0 + j, 0] = U[0, j]
    for a in range(n1):
        for j in range(B):
            x1[a, j] = dq.gb[a] * (uc[0, j] if dq.m == 0 else 0.0)
    for a in range(n2):
        for j in range(B):
            x2[a, j] = dqp.b[a] * ym_prev[j]
    for k in range(N):
        kk = (k + 1) & mask
        for j in range(B):
            U[kk, j] = 0.0   # step k + 1, not yet known (read as 0 by a delay-free plant)
        _delayed_inputs(k, ms, fs, w_stair, w_smooth, U, mask, True, ea, eb, e0, e1, v1)
        _plant_step(phi, g, c, d, ea, eb, e0, e1, v1, xp, xn, yk)
        _measure(k, i0, noise, noisy, yk, ym)
        if (k + 1) % every == 0:
            _digital_sample(k, kk, dq, dqp, mode, inp, ym, U, uc, x1, x1n, x2, x2n, q1, q2)
        else:   # between samples the command is held
            for j in range(B):
                U[kk, j] = U[k & mask, j]
        _record(k, kk, i0, U, yk, ym, ym_prev, u_off, y_out, u_out)


def on_threads(task: Callable[[int, int], None], S: int, block: int, parallel: bool = True
               ) -> None:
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
    threads = min(thread_limit(numba.get_num_threads()), len(starts)) if parallel else 1
    if threads <= 1:
        task(0, S)
        return
    list(_pool().map(lambda lo: task(lo, min(S, lo + block)), starts))


@functools.cache
def _pool() -> ThreadPoolExecutor:
    """The threads :func:`on_threads` runs on, started once (a pool a call cost 1.7 ms a
    run, more than the kernel on a search's few members); the tasks it runs never wait on
    it, so callers on several threads share it."""
    return ThreadPoolExecutor(numba.get_num_threads(), thread_name_prefix="dobsyn-kernel")


# a forked child (a user's process pool) inherits the pool but not its threads: it starts its own
os.register_at_fork(after_in_child=_pool.cache_clear)


def block_size(S: int, threads: int) -> int:
    """Members per kernel call: :data:`BLOCK`, or fewer when a batch of ``S`` would leave a
    thread idle (``S / threads`` rounded up to a multiple of 8, whole vectors).  A step's
    fixed work (the shared filters' rows, the loop's set-up) is spread over the block: on
    1000 rotary members with two threads, 64 members a call take about 13 % less time than
    32 (docs/simulation.md).

    Parameters
    ----------
    S : int
        Members in the batch.
    threads : int
        Threads that share it.

    Returns
    -------
    int
        At least 8, at most :data:`BLOCK`.

    Examples
    --------
    >>> block_size(1000, 2), block_size(73, 2), block_size(73, 1), block_size(3, 2)
    (64, 40, 64, 8)
    """
    even = -(-S // max(threads, 1))
    return max(8, min(BLOCK, -(-even // 8) * 8))


def run(y: np.ndarray, u: np.ndarray, plants: Plants, imp: Implicit, filters: tuple,
        inp: Inputs, mode: Mode, parallel: bool) -> None:
    """Fill ``y`` and ``u`` (members x steps), :func:`block_size` members per call of the
    kernel (called from Python: a compiled caller would have LLVM inline and optimize the
    kernel a second time, 2 s of the first-use compilation).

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
    rest: tuple[Any, ...]   # the two kernels take different filter records
    kernel, rest = ((digital_block_loop, (*filters, inp, mode)) if mode.digital
                    else (block_loop, (*filters, inp, mode, imp)))
    S = y.shape[0]
    block = block_size(S, thread_limit(numba.get_num_threads()) if parallel else 1)

    def task(lo: int, hi: int) -> None:
        for i0 in range(lo, hi, block):
            i1 = min(hi, i0 + block)
            kernel(i0, i1, y, u, block_of(plants, imp, i0, i1), *rest)
    on_threads(task, S, block, parallel)
