"""Exact-delay time simulation of the DOB loop over a plant family (docs/method.md Fig. 1).

::

    r -> [F] -u_r->(+)- u -[sat]- ua ->(+ d)-> [e^{-tau s}] -> [P] --y-->(+ n)-- y_m
                    ^ -                                                      |
                    |            +--[Q e^{-taun s}]<-- ua                    |
                    +-- dhat <--(-)                                          |
                                 +--[Q Pn^{-1}] <----------------------------+

Delays are buffers of the sampled history, read at ``t - tau`` with the fractional part
handled exactly for the hold in use; no Padé anywhere.  Rational blocks are advanced by
their exact discretisations:

* continuous DOB (default): every block's input is taken piecewise linear between the
  samples (first-order hold, exact for piecewise-linear inputs, error O(dt^2) otherwise);
* digital DOB (``sample_time`` Ts, a multiple of dt): the filters of
  :class:`dobsyn.digital.DiscreteDOB` (Q e^{-taun s} step-invariant with the fractional
  delay exact, Q Pn^{-1} by Tustin prewarped at the DOB bandwidth, fast modes of R
  residualised); the plant sees the held command (zero-order hold split exactly at the
  fractional delay) plus the disturbance (first-order hold).

A delay below dt (zero included) makes a step implicit in the new command; it is solved
exactly, the loop being linear in it (:func:`_implicit_terms`).  All members advance
together in arrays of shape (members, states).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import os
from collections.abc import Mapping, Sequence
from concurrent.futures import Executor
from dataclasses import dataclass

import numba
import numpy as np

if "NUMBA_THREADING_LAYER" not in os.environ:
    # GNU OpenMP aborts any process forked after it ran (ProcessPoolExecutor on Linux)
    numba.config.THREADING_LAYER = "forksafe"

from .errors import InputError
from .loop import LoopFilters
from .lti import (
    block_diagonal,
    companion_realizations,
    discretize_foh,
    discretize_zoh_split,
    expm_blocks,
    series_realization,
    split_delay,
    ss_realization,
)
from .plant import DelayPlant
from .progress import progress_bar
from .scenario import Scenario, evaluate

__all__ = ["SimulationResult", "MonteCarloResult", "monte_carlo", "simulate_batch",
           "simulate", "worst_iae", "run_simulation", "family_run_params", "run_metrics",
           "metrics_summary", "metric_records", "member_noise", "METRIC_KEYS", "Accuracy",
           "estimate_error", "accurate_scenario", "MAX_HALVINGS", "MEMORY_SHARE",
           "memory_budget", "trajectory_bytes", "members_per_run", "decimated",
           "simulate_thinned"]

#: most of the machine's memory the trajectories of one run may hold
MEMORY_SHARE = 0.25
#: samples a trajectory kept for figures is thinned to (:func:`decimated`)
FIGURE_POINTS = 5000

#: the per-run metrics, in the order of the compiled metrics kernel's columns
METRIC_KEYS = ("iae", "ise", "peak", "settling_time", "u_rms", "u_peak", "stable")


# ------------------------------------------------------------------------ signals
# --------------------------------------------------------------- discretisations
# ---------------------------------------------------------------- loop filters
@dataclass(frozen=True)
class SimulationResult:
    t: np.ndarray
    y: np.ndarray              #: (S, N) plant output
    u: np.ndarray              #: (S, N) applied command
    y_target: np.ndarray       #: (N,) nominal loop's reference response (A f e^{-taun s} r)
    params: list[dict]
    metrics: dict              #: key of METRIC_KEYS -> array over the runs (run_metrics)
    accuracy: Accuracy | None = None   #: the step-doubling error estimate (run_simulation)

    def summary(self) -> dict:
        """:func:`metrics_summary` of the runs."""
        return metrics_summary(self.metrics)

    def to_records(self) -> list[dict]:
        """:func:`metric_records`: one ``{"params", "metrics"}`` per run."""
        return metric_records(self.metrics, self.params)

    def _repr_html_(self) -> str:
        """The summary and the step's accuracy as a table, for notebooks."""
        import html
        rows = [(k, "n/a" if v is None else f"{v:.4g}") for k, v in self.summary().items()]
        if self.accuracy is not None:
            rows.append(("dt (s), estimated error", f"{self.accuracy.dt:.3g}, "
                         f"{self.accuracy.estimated_error:.2g}"))
        cells = "".join(f"<tr><td>{html.escape(k)}</td><td>{html.escape(v)}</td></tr>"
                        for k, v in rows)
        return f"<table><tr><th>simulation</th><th>value</th></tr>{cells}</table>"


# ---------------------------------------------------------------------- engine
def _require(ok: bool, what: str, delay: float, h: float) -> None:
    if not ok:
        raise InputError("simulation.dt", f"{what} {delay:g} s is shorter than dt = {h:g} s: "
                         "the sampled command would act on the same sample's output "
                         + ("(reduce dt)" if delay > 0 else
                            "(no dt fixes a delay-free biproper plant: simulate the "
                            "continuous DOB, without sample_time)"))


@dataclass(frozen=True)
class _PlantBank:
    """Discretised members padded to a common order: x+ = Phi x + sum_i G[:, i] v_i.
    Read-only: :func:`_bank` shares it between the runs that simulate the same members."""

    phi: np.ndarray   # (S, n, n)
    g: np.ndarray     # (S, 4, n): FOH (G0, G1) then ZOH split (Ga, Gb)
    c: np.ndarray     # (S, n)
    d: np.ndarray     # (S,)

    @classmethod
    def build(cls, plants: Sequence[DelayPlant], dt: float, frac: np.ndarray) -> _PlantBank:
        return _bank(tuple((tuple(p.num), tuple(p.den)) for p in plants), float(dt),
                     tuple(float(f) for f in frac))


@functools.lru_cache(maxsize=16)
def _bank(members: tuple, dt: float, frac: tuple) -> _PlantBank:
    """The bank of ``members`` (``(num, den)`` tuples), members of one order discretised
    together (one batched exponential per hold); cached, because a tuning run simulates the
    same members for every candidate filter (hundreds of times)."""
    S = len(members)
    orders = np.array([len(den) - 1 for _, den in members])
    n = max(1, int(orders.max()))
    phi, g, c, d = np.zeros((S, n, n)), np.zeros((S, 4, n)), np.zeros((S, n)), np.zeros(S)
    frac = np.asarray(frac)
    for k in np.unique(orders):
        idx = np.flatnonzero(orders == k)
        num = np.array([np.r_[np.zeros(k + 1 - len(members[i][0])), members[i][0]] for i in idx])
        den = np.array([members[i][1] for i in idx])
        if k == 0:
            d[idx] = num[:, 0] / den[:, 0]
            continue
        a, b, cc, dd = companion_realizations(num, den)
        phi[idx, :k, :k], g0, g1 = discretize_foh(a, b, dt)
        _, ga, gb = discretize_zoh_split(a, b, dt, frac[idx])
        g[idx, :, :k] = np.stack([g0[..., 0], g1[..., 0], ga[..., 0], gb[..., 0]], axis=1)
        c[idx, :k], d[idx] = cc[:, 0], dd[:, 0, 0]
    for x in (phi, g, c, d):
        x.setflags(write=False)
    return _PlantBank(phi, g, c, d)


@dataclass(frozen=True)
class _Exogenous:
    """Exogenous inputs split into a staircase (steps: exact by a split ZOH) and a smooth
    part (FOH), sampled on the grid; ``*_stair[k]`` is the value on [t_k, t_{k+1})."""

    d_stair: np.ndarray
    d_smooth: np.ndarray
    ur_stair: np.ndarray    # D_F * (steps of r)
    ur_smooth: np.ndarray   # the rest of F r

    @classmethod
    def build(cls, filters: LoopFilters, sc: Scenario) -> _Exogenous:
        t = sc.time()
        def steps(sigs):
            return evaluate([s for s in sigs if s.type == "step"], t)
        def rest(sigs):
            return evaluate([s for s in sigs if s.type != "step"], t)
        a, b, c, d = ss_realization(filters.prefilter)
        r_stair = steps(sc.reference)
        dF = float(d[0, 0])
        # strictly proper part of F driven by the steps: exact ZOH; the rest of r: FOH
        sp = _zoh_filter((a, b, c, np.zeros_like(d)), r_stair, sc.dt)
        ur_smooth = sp + _foh_filter(filters.prefilter, rest(sc.reference), sc.dt)
        return cls(steps(sc.disturbance), rest(sc.disturbance), dF * r_stair, ur_smooth)


def _rows(phi: np.ndarray, sizes: np.ndarray) -> tuple:
    """``phi`` within its diagonal blocks (:func:`dobsyn.lti.block_diagonal`) row by row:
    ``(start, column, value)``, row ``a``'s entries at ``start[a]:start[a + 1]``."""
    ends = np.cumsum(sizes)
    starts = ends - sizes
    cols, vals, ptr = [], [], [0]
    for lo, hi in zip(starts, ends, strict=False):
        for a in range(lo, hi):
            cols.extend(range(lo, hi))
            vals.extend(phi[a, lo:hi])
            ptr.append(len(cols))
    return np.array(ptr, np.int64), np.array(cols, np.int64), np.array(vals, float)


@numba.njit(inline="always")
def _shared_step(xn, start, col, val, x):
    """x = xn + mat x over a block of members, ``mat`` shared and given by its nonzero rows
    ``(start, col, val)`` (:func:`_rows`); ``xn`` holds the input terms, left as scratch."""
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
    """q1 = c1 x1 (Q e^{-taun s} u) and q2 = c2 x2 + d2 ym (Q Pn^-1 y_m), per member."""
    for j in range(ym.size):
        q1[j] = 0.0
        q2[j] = d2 * ym[j]
    for a in range(c1.size):
        for j in range(ym.size):
            q1[j] += c1[a] * x1[a, j]
    for a in range(c2.size):
        for j in range(ym.size):
            q2[j] += c2[a] * x2[a, j]


@numba.njit(cache=True, nogil=True, fastmath={"reassoc", "contract", "arcp"})
def _block_loop(i0, i1, y_out, u_out, bank, q_path, qp_path, digital_q, digital_qp, exo,
                limits, implicit):
    """Members i0..i1-1 step by step (the loop of the module docstring), the member axis
    innermost so that every state update is a vector operation over the block.  The
    arguments are tuples, one per block of the loop (built by :func:`_simulate_chunk`):

    * ``bank``: the plants, member axis last: ``(phiT, gT, cT, dp, m_p, f_p)``;
    * ``q_path``: ``Q e^{-taun s}`` at dt, FOH and split ZOH: ``(q_phi, q_g0, q_g1, q_ga,
      q_gb, qc, mq, fq)``;
    * ``qp_path``: ``Q Pn^-1`` at dt, FOH: ``(p_phi, p_g0, p_g1, c2, d2)``;
    * ``digital_q``, ``digital_qp``: the deployed filters at Ts: ``(qd_phi, qd_ga, qd_gb,
      mq_ts)`` and ``(a2d, b2d, c2d, d2d, r_every)``;
    * ``exo``: the exogenous inputs ``(w_stair, w_smooth, q_stair, ur_stair, ur_smooth,
      noise)``, ``noise`` of shape (0, 0) without noise;
    * ``limits``: ``(u_min, u_max, saturating, digital)``;
    * ``implicit``: ``(zpT, zy, zq, beta)``.

    The shared filters' matrices are given by their nonzero rows (:func:`_rows`).  The
    members' data are first copied into block-local arrays: the time loop then indexes from
    zero and takes no array views (each view is an atomic reference count, contended when
    the threads share the array; profiled at a third of the loop's time).

    A delay below dt makes the first-order-hold step implicit: the new command u_{k+1}
    enters the new states linearly (plant ``zpT``, output ``zy``, Q path ``zq``), so the
    step is taken with u_{k+1} = 0, the command solved from ``u = v + beta u`` and the
    states corrected (:func:`_implicit_terms`)."""
    phiT, gT, cT, dp, m_p, f_p = bank
    q_phi, q_g0, q_g1, q_ga, q_gb, qc, mq, fq = q_path
    p_phi, p_g0, p_g1, c2, d2 = qp_path
    qd_phi, qd_ga, qd_gb, mq_ts = digital_q
    a2d, b2d, c2d, d2d, r_every = digital_qp
    w_stair, w_smooth, q_stair, ur_stair, ur_smooth, noise = exo
    u_min, u_max, saturating, digital = limits
    zpT, zy, zq, beta = implicit
    N1 = ur_stair.size
    noisy = noise.shape[0] > 0   # else no noise, and no (members, steps) array of zeros
    N = N1 - 1
    B = i1 - i0
    n, n1, n2 = phiT.shape[0], q_phi[0].size - 1, p_phi[0].size - 1
    phi, g, c, z = np.empty((n, n, B)), np.empty((4, n, B)), np.empty((n, B)), np.empty((n, B))
    dl, zyl, gain, fl = np.empty(B), np.empty(B), np.empty(B), np.empty(B)
    ml = np.empty(B, np.int64)
    implicit_any, m_max = False, mq
    for j in range(B):
        for a in range(n):
            for b_ in range(n):
                phi[a, b_, j] = phiT[a, b_, i0 + j]
            for i in range(4):
                g[i, a, j] = gT[i, a, i0 + j]
            c[a, j], z[a, j] = cT[a, i0 + j], zpT[a, i0 + j]
        dl[j], zyl[j], ml[j], fl[j] = dp[i0 + j], zy[i0 + j], m_p[i0 + j], f_p[i0 + j]
        gain[j] = 1.0 / (1.0 - beta[i0 + j])
        implicit_any = implicit_any or beta[i0 + j] != 0.0 or zy[i0 + j] != 0.0
        m_max = max(m_max, ml[j])
    xp, xn = np.zeros((n, B)), np.zeros((n, B))
    x1, x1n = np.zeros((n1, B)), np.zeros((n1, B))
    x2, x2n = np.zeros((n2, B)), np.zeros((n2, B))
    # u_cont (continuous) or the held command (digital): a ring of the last L steps, as
    # far back as the delays read (row i & mask holds step i)
    L = 4
    while L < m_max + 4:
        L *= 2
    mask = L - 1
    U = np.zeros((L, B))
    u_off = np.zeros(N1) if (digital or saturating) else ur_stair
    uc = np.zeros((N // max(r_every, 1) + 2, B))
    e0, e1, ea, eb, v1 = np.zeros(B), np.zeros(B), np.zeros(B), np.zeros(B), np.zeros(B)
    ym, ym_prev, q1, q2 = np.zeros(B), np.zeros(B), np.zeros(B), np.zeros(B)
    yk = np.zeros(B)
    for j in range(B):
        ym_prev[j] = noise[i0 + j, 0] if noisy else 0.0
    if digital:
        for j in range(B):
            U[0, j] = min(max(ur_stair[0] + ur_smooth[0] - d2d * ym_prev[j], u_min), u_max)
            uc[0, j] = U[0, j]
        for a in range(n1):
            for j in range(B):
                x1[a, j] = qd_gb[a] * (uc[0, j] if mq_ts == 0 else 0.0)
        for a in range(n2):
            for j in range(B):
                x2[a, j] = b2d[a] * ym_prev[j]
    else:
        for j in range(B):
            v = ur_smooth[0] - d2 * ym_prev[j]
            U[0, j] = min(max(v + ur_stair[0], u_min), u_max) if saturating else v
    for j in range(B):
        y_out[i0 + j, 0] = 0.0
        u_out[i0 + j, 0] = U[0, j] + u_off[0]
    for k in range(N):
        kk = (k + 1) & mask
        for j in range(B):
            U[kk, j] = 0.0   # step k + 1, not yet known (read as 0 by an implicit step)
        # plant inputs at the delayed times, per member (delays differ)
        for j in range(B):
            m, f = ml[j], fl[j]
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
        for a in range(n):
            for j in range(B):
                xn[a, j] = (g[0, a, j] * e0[j] + g[1, a, j] * e1[j] + g[2, a, j] * ea[j]
                            + g[3, a, j] * eb[j])
            for b_ in range(n):
                for j in range(B):
                    xn[a, j] += phi[a, b_, j] * xp[b_, j]   # per-member matrices
        for j in range(B):
            yk[j] = dl[j] * v1[j]
        for a in range(n):
            for j in range(B):
                xp[a, j] = xn[a, j]
                yk[j] += c[a, j] * xn[a, j]
        for j in range(B):
            ym[j] = yk[j] + (noise[i0 + j, k + 1] if noisy else 0.0)
        if digital:
            if (k + 1) % r_every == 0:
                jc = (k + 1) // r_every
                jj = jc - mq_ts
                _estimate(q1, q2, qc, x1, c2d, x2, d2d, ym)
                for j in range(B):
                    uj = min(max(ur_stair[k + 1] + ur_smooth[k + 1] - (q2[j] - q1[j]), u_min),
                             u_max)
                    uc[jc, j] = uj
                    U[kk, j] = uj
                for a in range(n1):
                    for j in range(B):
                        x1n[a, j] = (qd_ga[a] * (uc[jj - 1, j] if jj >= 1 else 0.0)
                                     + qd_gb[a] * (uc[jj, j] if jj >= 0 else 0.0))
                for a in range(n2):
                    for j in range(B):
                        x2n[a, j] = b2d[a] * ym[j]
                _shared_step(x1n, qd_phi[0], qd_phi[1], qd_phi[2], x1)
                _shared_step(x2n, a2d[0], a2d[1], a2d[2], x2)
            else:
                for j in range(B):
                    U[kk, j] = U[k & mask, j]
        else:
            kq = k - mq
            qo = q_stair[kq - 1] if kq >= 1 else 0.0
            qn = q_stair[kq] if kq >= 0 else 0.0
            # Q's input at the nominal delay, interpolated in the command history: rows
            # before the start read as zero through their weights (no branch per member)
            w_m = 1.0 if kq >= 1 else 0.0
            w_0 = 1.0 if kq >= 0 else 0.0
            w_p = 1.0 if kq >= -1 else 0.0
            r_m, r_0, r_p = max(kq - 1, 0) & mask, max(kq, 0) & mask, max(kq + 1, 0) & mask
            for a in range(n1):
                base, h0, h1 = q_ga[a] * qo + q_gb[a] * qn, q_g0[a], q_g1[a]
                for j in range(B):
                    u_0 = w_0 * U[r_0, j]
                    x1n[a, j] = (base + h0 * ((1 - fq) * u_0 + fq * w_m * U[r_m, j])
                                 + h1 * ((1 - fq) * w_p * U[r_p, j] + fq * u_0))
            for a in range(n2):
                for j in range(B):
                    x2n[a, j] = p_g0[a] * ym_prev[j] + p_g1[a] * ym[j]
            _shared_step(x1n, q_phi[0], q_phi[1], q_phi[2], x1)
            _shared_step(x2n, p_phi[0], p_phi[1], p_phi[2], x2)
            _estimate(q1, q2, qc, x1, c2, x2, d2, ym)
            for j in range(B):
                v = ur_smooth[k + 1] - (q2[j] - q1[j])
                if saturating:
                    U[kk, j] = min(max((v + ur_stair[k + 1]) * gain[j], u_min), u_max)
                else:
                    U[kk, j] = v * gain[j]
            if implicit_any:
                for j in range(B):
                    uj = U[kk, j]
                    dy = zyl[j] * uj
                    yk[j] += dy
                    ym[j] += dy
                    for a in range(n):
                        xp[a, j] += z[a, j] * uj
                    for a in range(n1):
                        x1[a, j] += zq[a] * uj
                    for a in range(n2):
                        x2[a, j] += p_g1[a] * dy
        for j in range(B):
            ym_prev[j] = ym[j]
            y_out[i0 + j, k + 1] = yk[j]
            u_out[i0 + j, k + 1] = U[kk, j] + u_off[k + 1]


_BLOCK = 32  # members advanced together (vector width x a few)
METRICS_BLOCK = 256   #: runs per metrics task


def _on_threads(task, S: int, block: int, parallel: bool = True) -> None:
    """``task(lo, hi)`` over ``range(S)`` in blocks of ``block`` rows, on
    ``NUMBA_NUM_THREADS`` threads when ``parallel`` (the compiled kernels release the GIL and
    write disjoint rows), else in this thread.  Threads over blocks instead of a ``prange``
    keep one compiled kernel, whose arguments can be tuples, and compile faster."""
    starts = range(0, S, block)
    threads = min(numba.config.NUMBA_NUM_THREADS, len(starts)) if parallel else 1
    if threads <= 1:
        task(0, S)
        return
    from concurrent.futures import ThreadPoolExecutor
    with ThreadPoolExecutor(threads) as pool:
        list(pool.map(lambda lo: task(lo, min(S, lo + block)), starts))


def _run(y: np.ndarray, u: np.ndarray, args: tuple, parallel: bool) -> None:
    """Fill ``y`` and ``u`` (members x steps), :data:`_BLOCK` members per call of the kernel
    (called from Python: a compiled caller would have LLVM inline and optimise the kernel
    a second time, 2 s of the first-use compilation)."""
    def task(lo, hi):
        for i0 in range(lo, hi, _BLOCK):
            _block_loop(i0, min(hi, i0 + _BLOCK), y, u, *args)
    _on_threads(task, y.shape[0], _BLOCK, parallel)


def member_noise(sc: Scenario, first: int, count: int) -> np.ndarray:
    """Measurement noise of members first..first+count-1: one seeded stream per member
    (``SeedSequence([noise_seed, i])``), so the same whatever the chunking.

    Parameters
    ----------
    sc : Scenario
        Its ``noise_std``, ``noise_seed`` and steps.
    first : int
        Index of the first member.
    count : int
        Members.

    Returns
    -------
    numpy.ndarray
        ``(count, steps + 1)``; zeros without noise.
    """
    out = np.zeros((count, sc.steps + 1))
    if sc.noise_std > 0:
        for j in range(count):
            rng = np.random.default_rng(np.random.SeedSequence([sc.noise_seed, first + j]))
            out[j] = sc.noise_std * rng.standard_normal(sc.steps + 1)
    return out


def _simulate_chunk(plants: Sequence[DelayPlant], filters: LoopFilters, sc: Scenario,
                    first: int = 0, parallel: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Discretise every block and run the compiled loop; returns y, u (S, N + 1).

    The command is ``u = u_stair + u_cont``: ``u_stair`` (the prefilter's jump at reference
    steps) is exogenous and enters each block by the split ZOH, exactly; ``u_cont`` is
    continuous and enters by FOH.  With saturation the split is not linear, so the
    clipped command enters by FOH whole (O(dt) at its jumps).
    """
    dt, N = sc.dt, sc.steps
    digital = sc.sample_time is not None
    saturating = math.isfinite(sc.u_min) or math.isfinite(sc.u_max)
    noise = member_noise(sc, first, len(plants)) if sc.noise_std > 0 else np.zeros((0, 0))
    ex = _Exogenous.build(filters, sc)
    m_p, f_p = split_delay(np.array([p.delay for p in plants]), dt)
    mq, fq = (v[0] for v in split_delay(np.array([filters.delay]), dt))
    bank = _PlantBank.build(plants, dt, f_p)
    if digital:
        from .digital import discretize  # the deployed DiscreteDOB's filters, in state space
        _require(bool(np.all((m_p >= 1) | (bank.d == 0))), "the delay of a biproper plant",
                 min(p.delay for p in plants), dt)
        r_every = int(round(sc.sample_time / dt))
        dd = discretize(filters, r_every * dt)
        filters = dd.continuous   # fast modes of R residualised as deployed
        qd_phi, qd_g, qd_c, qd_sizes = block_diagonal(dd.q_ss[0], np.hstack(dd.q_ss[1:3]),
                                                      dd.q_ss[3])
        qd_ga, qd_gb, mq_ts = qd_g[:, :1], qd_g[:, 1:], dd.q_ss[4]
        a2d, b2d, c2d, qp_sizes = block_diagonal(*dd.qp_ss[:3])
        d2d = dd.qp_ss[3]
    else:
        r_every, mq_ts = 1, 0
    # the filters every member shares, block diagonal: a step costs sum n_i^2, not n^2
    qa, qb, qc, q_sizes = block_diagonal(*series_realization(filters.q_factors)[:3])
    q_phi, q_g0, q_g1 = discretize_foh(qa, qb, dt)
    _, q_ga, q_gb = discretize_zoh_split(qa, qb, dt, fq)
    a2, b2, c2, d2 = series_realization(filters.q_over_pn_factors)
    a2, b2, c2, p_sizes = block_diagonal(a2, b2, c2)
    p_phi, p_g0, p_g1 = discretize_foh(a2, b2, dt)
    if digital:   # the deployed filters' state and output replace the continuous ones
        qc = qd_c
    else:   # unused placeholders of the right shapes
        qd_phi, qd_ga, qd_gb, qd_sizes = q_phi, q_ga, q_gb, q_sizes
        a2d, b2d, c2d, d2d, qp_sizes = p_phi, p_g0, c2, d2, p_sizes
    if digital:
        zp, zy, zq, beta = np.zeros_like(bank.c), np.zeros(len(plants)), np.zeros(qa.shape[0]), \
            np.zeros(len(plants))
    else:
        zp, zy, zq, beta = _implicit_terms(bank, m_p, f_p, int(mq), float(fq), qc[0], q_g1[:, 0],
                                           c2[0], p_g1[:, 0], float(d2[0, 0]))
    stair_u = np.zeros(N + 1) if saturating else ex.ur_stair
    def col(v):
        return np.ascontiguousarray(v[:, 0])
    y, u = np.zeros((len(plants), N + 1)), np.zeros((len(plants), N + 1))
    bank_t = (np.ascontiguousarray(bank.phi.transpose(1, 2, 0)),
              np.ascontiguousarray(bank.g.transpose(1, 2, 0)), np.ascontiguousarray(bank.c.T),
              bank.d, m_p.astype(np.int64), f_p)
    q_path = (_rows(q_phi, q_sizes), col(q_g0), col(q_g1), col(q_ga), col(q_gb), qc[0].copy(),
              int(mq), float(fq))
    qp_path = (_rows(p_phi, p_sizes), col(p_g0), col(p_g1), c2[0].copy(), float(d2[0, 0]))
    digital_q = (_rows(qd_phi, qd_sizes), col(qd_ga), col(qd_gb), int(mq_ts))
    digital_qp = (_rows(a2d, qp_sizes), col(b2d), c2d[0].copy(), float(d2d[0, 0]),
                  int(r_every))
    exo = (ex.d_stair + (0.0 if (saturating or digital) else ex.ur_stair), ex.d_smooth,
           stair_u, ex.ur_stair, ex.ur_smooth, noise)
    limits = (float(sc.u_min), float(sc.u_max), saturating, digital)
    implicit = (np.ascontiguousarray(zp.T), zy, zq, beta)
    _run(y, u, (bank_t, q_path, qp_path, digital_q, digital_qp, exo, limits, implicit), parallel)
    return y, u


def _implicit_terms(bank: _PlantBank, m_p, f_p, mq: int, fq: float, qc, q_g1, c2, p_g1, d2):
    """How the new command u_{k+1} enters one FOH step when a delay is below dt.

    The plant input at ``t_{k+1} - tau`` is ``(1 - f) u_{k+1} + f u_k`` when ``tau = f dt``
    (m = 0), so u_{k+1} adds ``(1 - f) G1 u_{k+1}`` to the plant state and ``zy u_{k+1}``,
    ``zy = (1 - f)(c G1 + d)``, to y; likewise ``(1 - fq) G1_Q`` to the state of
    ``Q e^{-taun s}``; y then enters ``Q Pn^{-1}`` through its ``G1`` and ``d``.  The
    estimate is ``u = v + beta u`` with ``beta = (1 - fq) c_Q G1_Q - (c_2 G1_2 + d_2) zy``;
    ``1 - beta = 0`` is an algebraic loop without a solution (a biproper plant and filter
    without delay whose loop gain at infinity is -1), refused as bad input.
    """
    direct = (m_p == 0).astype(float) * (1.0 - f_p)
    zp = direct[:, None] * bank.g[:, 1, :]
    zy = direct * (np.einsum("sn,sn->s", bank.c, bank.g[:, 1, :]) + bank.d)
    zq = (1.0 - fq) * q_g1 if mq == 0 else np.zeros_like(q_g1)
    beta = float(qc @ zq) - (float(c2 @ p_g1) + d2) * zy
    if np.any(np.abs(1.0 - beta) < 1e-9):
        raise InputError("plant.delay", "the loop without delay is algebraic and ill-posed "
                         "(1 + loop gain at infinity = 0)")
    return zp, zy, np.ascontiguousarray(zq), np.ascontiguousarray(beta)


@numba.njit(cache=True)
def _run_lti(phi, g0, g1, c, d, x):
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
        st[:] = nxt
        out[k + 1] = acc
    return out


def _zoh_filter(abcd, x: np.ndarray, dt: float) -> np.ndarray:
    """Response of a continuous block to x held constant on each step (exact for steps)."""
    a, b, c, d = abcd
    if a.shape[0] == 0:
        return d[0, 0] * x
    phi, gam, _ = expm_blocks(a, b, dt)
    return _run_lti(phi, gam[:, 0].copy(), np.zeros(a.shape[0]), c[0].copy(), float(d[0, 0]), x)


def _foh_filter(sys, x: np.ndarray, dt: float) -> np.ndarray:
    """Response of a continuous block to samples x taken piecewise linear (FOH)."""
    a, b, c, d = ss_realization(sys)
    if a.shape[0] == 0:
        return d[0, 0] * x
    phi, g0, g1 = discretize_foh(a, b, dt)
    return _run_lti(phi, g0[:, 0].copy(), g1[:, 0].copy(), c[0].copy(), float(d[0, 0]), x)


# --------------------------------------------------------------------- metrics
@numba.njit(cache=True, nogil=True)
def _metrics_kernel(t, y, target, u, t_dist, band, out, lo, hi):
    """One pass per run lo..hi-1 over e = y - target and u into ``out`` (columns iae, ise,
    peak, settle, u_rms, u_peak, stable, finite; as in :func:`run_metrics`)."""
    N1 = y.shape[1]
    n5 = max(N1 // 5, 1)
    for i in range(lo, hi):
        iae = ise = peak = usq = upk = emax = last = before = 0.0
        finite = True
        prev = 0.0
        for k in range(N1):
            e = abs(y[i, k] - target[k])
            uk = abs(u[i, k])
            if not (np.isfinite(e) and np.isfinite(uk)):
                finite = False
                break
            if k > 0:
                h = t[k] - t[k - 1]
                iae += 0.5 * h * (e + prev)
                ise += 0.5 * h * (e * e + prev * prev)
            prev = e
            usq += uk * uk
            upk = max(upk, uk)
            emax = max(emax, e)
            if t[k] >= t_dist:
                peak = max(peak, e)
            if k >= N1 - n5:
                last = max(last, e)
            elif k >= N1 - 2 * n5:
                before = max(before, e)
        settle = -1.0    # -1: did not settle by the end
        if finite:
            settle = 0.0
            for k in range(N1 - 1, -1, -1):
                if t[k] < t_dist:
                    break
                if abs(y[i, k] - target[k]) > band * peak:
                    settle = t[k + 1] - t_dist if k < N1 - 1 else -1.0
                    break
        out[i, 0], out[i, 1], out[i, 2], out[i, 3] = iae, ise, peak, settle
        out[i, 4], out[i, 5] = np.sqrt(usq / N1), upk
        out[i, 6] = 1.0 if (finite and emax < 1e6 and last <= 2 * before + 1e-9) else 0.0
        out[i, 7] = 1.0 if finite else 0.0


def run_metrics(t: np.ndarray, y: np.ndarray, target: np.ndarray, u: np.ndarray,
                t_dist: float, settle_band: float = 0.05) -> dict[str, np.ndarray]:
    """Metrics per run from ``e = y - target`` and the applied command ``u`` (rows = runs),
    one array per key of :data:`METRIC_KEYS`:

    * ``iae = int |e| dt``, ``ise = int e^2 dt`` (trapezoid) over the whole run;
    * ``peak = max |e|`` for t >= t_dist (first disturbance onset);
    * ``settling_time``: from t_dist until |e| last leaves ``settle_band * peak``
      (NaN if it is still outside at the end);
    * ``u_rms``, ``u_peak`` of the applied command;
    * ``stable``: finite, |e| < 1e6, and the last fifth of the run no larger than twice
      the fifth before it (bounded and not growing).

    Every figure but ``stable`` is inf on a run that left the finite numbers.

    Parameters
    ----------
    t : numpy.ndarray
        Times, shape (N,).
    y : numpy.ndarray
        Outputs, one row per run.
    target : numpy.ndarray
        The reference response, shape (N,).
    u : numpy.ndarray
        Applied commands, one row per run.
    t_dist : float
        First disturbance onset in seconds.
    settle_band : float, optional
        Settling band as a fraction of the peak.

    Returns
    -------
    dict of str to numpy.ndarray
        One array over the runs per key of :data:`METRIC_KEYS`.
    """
    y, u = np.atleast_2d(y), np.atleast_2d(u)
    t, target = np.asarray(t, float), np.asarray(target, float)
    m = np.zeros((y.shape[0], 8))
    _on_threads(lambda lo, hi: _metrics_kernel(t, y, target, u, float(t_dist), float(settle_band),
                                               m, lo, hi), y.shape[0], METRICS_BLOCK)
    finite = m[:, 7] > 0
    out = {k: np.where(finite, m[:, j], np.inf) for j, k in enumerate(METRIC_KEYS[:-1])}
    out["settling_time"] = np.where(m[:, 3] < 0, np.nan, m[:, 3])
    out["stable"] = m[:, 6] > 0
    return out


def metrics_summary(metrics: Mapping[str, np.ndarray]) -> dict:
    """Samples, fraction stable, worst / mean IAE and worst peak over the stable runs, and
    the nominal (first) run's IAE.

    Parameters
    ----------
    metrics : mapping of str to numpy.ndarray
        :func:`run_metrics` arrays, the nominal run first.

    Returns
    -------
    dict
        ``samples``, ``fraction_stable``, ``worst_iae``, ``mean_iae``, ``nominal_iae``,
        ``worst_peak`` (None where no run is stable).
    """
    iae, stable = metrics["iae"], metrics["stable"]
    ok = iae[stable]
    return {"samples": int(iae.size), "fraction_stable": float(np.mean(stable)),
            "worst_iae": float(ok.max()) if ok.size else None,
            "mean_iae": float(ok.mean()) if ok.size else None,
            "nominal_iae": float(iae[0]),
            "worst_peak": float(metrics["peak"][stable].max()) if ok.size else None}


def metric_records(metrics: Mapping[str, np.ndarray], params: Sequence[Mapping]) -> list[dict]:
    """One ``{"params": ..., "metrics": ...}`` per run (simulation.json's ``samples``);
    a settling time that never came is None.

    Parameters
    ----------
    metrics : mapping of str to numpy.ndarray
        :func:`run_metrics` arrays.
    params : sequence of mapping
        Each run's parameters.

    Returns
    -------
    list of dict
        Plain Python numbers, JSON-ready.
    """
    out = []
    for i, p in enumerate(params):
        m = {k: metrics[k][i].item() for k in METRIC_KEYS}
        m["settling_time"] = None if math.isnan(m["settling_time"]) else m["settling_time"]
        out.append({"params": dict(p), "metrics": m})
    return out


# ------------------------------------------------------------------------ batch
def target_response(filters: LoopFilters, nominal: DelayPlant, sc: Scenario) -> np.ndarray:
    """The nominal loop's response to the reference alone (no disturbance, no noise).

    For a DOB nominally ``M = 1`` and this is ``Pn e^{-taun s} F r = A f e^{-taun s} r``;
    for a feedback controller it is ``T r``.  Simulated by the same engine.
    """
    if not sc.reference:   # a loop at rest stays at rest: nothing to simulate
        return np.zeros(sc.steps + 1)
    quiet = dataclasses.replace(sc, disturbance=(), noise_std=0.0)
    return _simulate_chunk([nominal], filters, quiet)[0][0]


def memory_budget() -> int:
    """:data:`MEMORY_SHARE` of this machine's physical memory, in bytes.

    Returns
    -------
    int
        Bytes.
    """
    try:
        total = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):   # no sysconf: assume 8 GiB
        total = 8 << 30
    return int(MEMORY_SHARE * total)


def trajectory_bytes(members: int, sc: Scenario) -> int:
    """What the trajectories of ``members`` runs of ``sc`` hold: ``y`` and ``u`` (and the
    noise samples, when there is noise) in float64 over ``sc.steps + 1`` samples.

    Parameters
    ----------
    members : int
        Runs.
    sc : Scenario
        Horizon, step and noise.

    Returns
    -------
    int
        Bytes.
    """
    return members * (sc.steps + 1) * 8 * (3 if sc.noise_std > 0 else 2)


def _require_memory(members: int, sc: Scenario) -> None:
    """Refuse, before allocating, a run whose trajectories exceed :func:`memory_budget`."""
    need, budget = trajectory_bytes(members, sc), memory_budget()
    if need > budget:
        raise InputError("simulation", f"{members} members x {sc.steps + 1} steps need "
                         f"{need / 2 ** 30:.1f} GiB of trajectories, over the "
                         f"{budget / 2 ** 30:.1f} GiB budget ({MEMORY_SHARE:.0%} of this "
                         "machine's memory): fewer samples, a larger dt or a shorter t_final "
                         "(dobsyn simulate without --save-trajectories keeps metrics only)")


def members_per_run(sc: Scenario) -> int:
    """How many members one run of ``sc`` may hold within a quarter of the memory budget (a
    metrics-only caller runs its members in groups of this size).

    Parameters
    ----------
    sc : Scenario
        Horizon, step and noise.

    Returns
    -------
    int
        Members, at least 1.
    """
    return max(1, memory_budget() // (4 * trajectory_bytes(1, sc)))


def decimated(res: SimulationResult, points: int = FIGURE_POINTS) -> SimulationResult:
    """``res`` with its trajectories thinned to at most about ``points`` samples (metrics,
    computed on the full run, unchanged): what a figure needs of a long run.

    Parameters
    ----------
    res : SimulationResult
        A simulation.
    points : int, optional
        Samples kept.

    Returns
    -------
    SimulationResult
        The same result, every k-th sample of ``t``, ``y``, ``u`` and ``y_target``.
    """
    k = -(-res.t.size // points)
    if k <= 1:
        return res
    return dataclasses.replace(res, t=res.t[::k], y=res.y[:, ::k], u=res.u[:, ::k],
                               y_target=res.y_target[::k])


def simulate_thinned(filters: LoopFilters, nominal: DelayPlant, plants: Sequence[DelayPlant],
                     scenario: Scenario, params: Sequence[Mapping[str, float]] | None = None,
                     points: int = FIGURE_POINTS) -> SimulationResult:
    """:func:`simulate_batch` in groups of :func:`members_per_run`, each group's trajectories
    :func:`decimated` before the next runs: the metrics of the full runs and figure-sized
    trajectories of any number of members within the memory budget.

    Parameters
    ----------
    filters, nominal, plants, scenario, params
        As :func:`simulate_batch`.
    points : int, optional
        Samples kept per trajectory.

    Returns
    -------
    SimulationResult
        Metrics of every run, trajectories thinned to about ``points`` samples.
    """
    n, S = members_per_run(scenario), len(plants)
    params = list(params or [{}] * S)
    parts = [decimated(simulate_batch(filters, nominal, plants[i:i + n], scenario,
                                      params[i:i + n]), points) for i in range(0, S, n)]
    if len(parts) == 1:
        return parts[0]
    first = parts[0]
    return dataclasses.replace(
        first, y=np.concatenate([p.y for p in parts]), u=np.concatenate([p.u for p in parts]),
        params=params, metrics={k: np.concatenate([p.metrics[k] for p in parts])
                                for k in first.metrics})


def simulate_batch(filters: LoopFilters, nominal: DelayPlant, plants: Sequence[DelayPlant],
                   scenario: Scenario, params: Sequence[Mapping[str, float]] | None = None,
                   executor: Executor | None = None, chunk: int = 1000,
                   progress: bool = False) -> SimulationResult:
    """Simulate every plant in the DOB loop; metrics on ``e = y - y_target``.

    ``y_target`` is the nominal loop's response to the reference alone, so ``e`` holds the
    disturbance response plus the model-mismatch error.  Member i's noise comes from the stream
    ``SeedSequence([noise_seed, i])``, so it is the same whatever the chunking or the
    executor.  ``executor`` (any ``concurrent.futures.Executor``) receives chunks of
    ``chunk`` members, each run single-threaded there (the executor is the parallelism);
    in-process, members run on all cores.

    Parameters
    ----------
    filters : LoopFilters
        Q, Q Pn^{-1} (as factors), the prefilter and taun.
    nominal : DelayPlant
        The nominal plant (for ``y_target``).
    plants : sequence of DelayPlant
        The members simulated.
    scenario : Scenario
        Horizon, step, signals, noise and limits.
    params : sequence of mapping, optional
        The members' parameters, kept in the result.
    executor : concurrent.futures.Executor, optional
        Where chunks run.
    chunk : int, optional
        Members per chunk.
    progress : bool, optional
        Show a progress bar (:mod:`dobsyn.progress`).

    Returns
    -------
    SimulationResult
        Trajectories and metrics.
    """
    sc = scenario
    S = len(plants)
    _require_memory(S, sc)
    slices = [slice(i, min(i + chunk, S)) for i in range(0, S, chunk)]
    with progress_bar(S, "simulate", progress, unit="plant") as bar:
        if executor is None:
            parts = []
            for s in slices:
                parts.append(_simulate_chunk(plants[s], filters, sc, s.start, parallel=True))
                bar.update(s.stop - s.start)
        else:
            futs = [executor.submit(_simulate_chunk, list(plants[s]), filters, sc, s.start)
                    for s in slices]
            parts = []
            for s, f in zip(slices, futs, strict=False):
                parts.append(f.result())
                bar.update(s.stop - s.start)
    y = parts[0][0] if len(parts) == 1 else np.concatenate([p[0] for p in parts])
    u = parts[0][1] if len(parts) == 1 else np.concatenate([p[1] for p in parts])
    t = sc.time()
    target = target_response(filters, nominal, sc)
    metrics = run_metrics(t, y, target, u, sc.disturbance_start)
    return SimulationResult(t, y, u, target, list(params or [{}] * S), metrics)


def family_run_params(spec, samples: int | None = None, seed: int | None = None) -> list[dict]:
    """Nominal first, then the interval corners, then ``samples`` seeded uniform draws.

    Parameters
    ----------
    spec : Spec
        The problem (family and ``[simulation]`` samples and seed).
    samples : int, optional
        Draws (default ``[simulation] samples``).
    seed : int, optional
        Seed of the draws (default ``[simulation] seed``).

    Returns
    -------
    list of dict
        One parameter mapping per run.
    """
    fam = spec.family()
    sc = spec.simulation
    n = sc.samples if samples is None else samples
    return ([dict(fam.nominal_params)] + fam.corner_params()
            + fam.sample_params(n, seed=sc.seed if seed is None else seed))


@dataclass(frozen=True)
class Accuracy:
    """The estimated error of a simulation (:func:`estimate_error`), and what was asked.

    Attributes
    ----------
    dt : float
        The step simulated with.
    estimated_error : float
        ``max_t |y_dt - y|`` of the nominal loop over its peak ``|y|``, estimated.
    tolerance : float or None
        ``[simulation] tolerance``, if given.
    halvings : int
        How many times dt was halved to meet it.
    """

    dt: float
    estimated_error: float
    tolerance: float | None = None
    halvings: int = 0

    @property
    def met(self) -> bool | None:
        """Whether the estimate is within the tolerance (None when none was asked)."""
        return None if self.tolerance is None else self.estimated_error <= self.tolerance

    def to_dict(self) -> dict:
        """simulation.json's ``accuracy``."""
        return {"dt": self.dt, "estimated_error": self.estimated_error,
                "tolerance": self.tolerance, "met": self.met, "halvings": self.halvings,
                "method": "step doubling on the nominal loop (Richardson, error O(dt^2))"}


MAX_HALVINGS = 6   #: at most dt/64 when a tolerance asks for more accuracy


def estimate_error(filters: LoopFilters, nominal: DelayPlant, sc: Scenario) -> float:
    """Relative error of the nominal loop's output at ``sc.dt``, by step doubling.

    The rational blocks are advanced exactly for inputs linear between samples, so the
    error of a smooth run is ``C dt^2`` (first-order hold; the delays are exact).  With
    ``y_h`` the output at step h, ``y_dt - y_{dt/2} = (3/4) C dt^2`` on the common samples,
    hence ``err(dt) ~ (4/3) max |y_dt - y_{dt/2}|`` (Richardson extrapolation).  The noise
    is left out: its samples are a model of the sensor, not a numerical error.

    Parameters
    ----------
    filters : LoopFilters
        The loop's filters.
    nominal : DelayPlant
        The plant of the estimate.
    sc : Scenario
        The scenario (dt, horizon, signals, digital mode, limits).

    Returns
    -------
    float
        The estimated ``max |y_dt - y| / max |y|``; 0 for a zero response.

    References
    ----------
    L. F. Richardson, "The deferred approach to the limit", Phil. Trans. R. Soc. A 226, 1927.
    """
    return _richardson(_nominal_output(filters, nominal, sc, sc.dt),
                       _nominal_output(filters, nominal, sc, sc.dt / 2))


def _nominal_output(filters: LoopFilters, nominal: DelayPlant, sc: Scenario, dt: float):
    """The nominal loop's output in ``sc`` at step ``dt``, noise off."""
    return _simulate_chunk([nominal], filters, dataclasses.replace(sc, noise_std=0.0, dt=dt))[0][0]


def _richardson(coarse: np.ndarray, fine: np.ndarray) -> float:
    """``(4/3) max |coarse - fine| / max |fine|`` on the common samples (fine at half the step)."""
    fine = fine[::2]
    n = min(coarse.size, fine.size)
    peak = float(np.max(np.abs(fine[:n])))
    return 4.0 / 3.0 * float(np.max(np.abs(coarse[:n] - fine[:n]))) / peak if peak > 0 else 0.0


def accurate_scenario(filters: LoopFilters, nominal: DelayPlant, sc: Scenario
                      ) -> tuple[Scenario, Accuracy]:
    """``sc`` with dt halved until :func:`estimate_error` meets ``sc.tolerance`` (at most
    :data:`MAX_HALVINGS` times); without a tolerance, ``sc`` and its estimate.

    Parameters
    ----------
    filters : LoopFilters
        The loop's filters.
    nominal : DelayPlant
        The nominal plant.
    sc : Scenario
        The scenario; ``sc.tolerance`` the asked relative accuracy.

    Returns
    -------
    scenario : Scenario
        The scenario to simulate (its dt the accepted step).
    accuracy : Accuracy
        The estimate at that step.
    """
    coarse = _nominal_output(filters, nominal, sc, sc.dt)
    fine = _nominal_output(filters, nominal, sc, sc.dt / 2)
    err, k = _richardson(coarse, fine), 0
    while sc.tolerance is not None and err > sc.tolerance and k < MAX_HALVINGS:
        # the last fine run is the next coarse one
        sc = dataclasses.replace(sc, dt=sc.dt / 2)
        coarse, fine = fine, _nominal_output(filters, nominal, sc, sc.dt / 2)
        err, k = _richardson(coarse, fine), k + 1
    return sc, Accuracy(sc.dt, err, sc.tolerance, k)


def run_simulation(filters: LoopFilters, spec, samples: int | None = None,
                   seed: int | None = None, executor: Executor | None = None,
                   progress: bool = False) -> SimulationResult:
    """Simulate ``spec.simulation`` over the family of ``spec`` (see :func:`family_run_params`).

    Parameters
    ----------
    filters : LoopFilters
        Q, Q Pn^{-1} (as factors), the prefilter and taun.
    spec : Spec
        The family and the ``[simulation]`` scenario.
    samples, seed : int, optional
        Random members besides nominal and corners, and their seed.
    executor : concurrent.futures.Executor, optional
        Where chunks of members run.
    progress : bool, optional
        Show a progress bar (:mod:`dobsyn.progress`).

    Returns
    -------
    SimulationResult
        Trajectories and metrics, nominal first.

    Raises
    ------
    InputError
        When ``samples < 1``.
    """
    if samples is not None and samples < 1:
        raise InputError("--samples", f"must be >= 1, got {samples}")
    fam = spec.family()
    params = family_run_params(spec, samples, seed)
    plants = fam.members(params)
    chunk = max(64, -(-len(plants) // 10)) if progress else 1000  # ~10 progress updates
    sc, accuracy = accurate_scenario(filters, fam.nominal, spec.simulation)
    res = simulate_batch(filters, fam.nominal, plants, sc, params,
                         executor=executor, chunk=chunk, progress=progress)
    return dataclasses.replace(res, accuracy=accuracy)


def simulate(design, samples: int | None = None, seed: int | None = None,
             executor: Executor | None = None, progress: bool = False) -> SimulationResult:
    """Simulate a :class:`~dobsyn.design.Design` over its family and scenario.

    Parameters
    ----------
    design : Design
        A design (from :func:`dobsyn.design` or :func:`dobsyn.load_design`).
    samples, seed, executor, progress
        As :func:`run_simulation`.

    Returns
    -------
    SimulationResult
        As :func:`run_simulation`.
    """
    return run_simulation(LoopFilters.from_design(design), design.spec, samples, seed,
                          executor, progress)


def worst_iae(filters: LoopFilters, nominal: DelayPlant, members: Sequence[DelayPlant],
              scenario: Scenario) -> float:
    """Worst IAE of ``y`` over ``members`` in ``scenario`` (exact-delay simulation); inf when
    one is not finite.  Stability is not judged here (a short horizon can end while a
    response still rises): an exact-delay Nyquist decides it.  The cost every tuned method
    and the default design are ranked by.

    Parameters
    ----------
    filters : LoopFilters
        The loop's filters.
    nominal : DelayPlant
        The nominal plant (the reference response).
    members : sequence of DelayPlant
        The plants simulated.
    scenario : Scenario
        Horizon, step and signals.

    Returns
    -------
    float
        ``max_p IAE_p``, inf when any run is not finite.
    """
    n = members_per_run(scenario)   # metrics only: a long run in groups that fit
    iae = np.concatenate([simulate_batch(filters, nominal, members[i:i + n], scenario)
                          .metrics["iae"] for i in range(0, len(members), n)])
    return float(np.max(iae)) if np.all(np.isfinite(iae)) else float("inf")


# ------------------------------------------------------------- streaming Monte Carlo
@dataclass(frozen=True)
class MonteCarloResult:
    """Metrics of a Monte Carlo run, without its trajectories (:func:`monte_carlo`).

    ``metrics`` maps each key of :func:`run_metrics` to an array over the members (nominal
    first, then corners, then draws); ``settling_time`` is NaN where the run never settled."""

    param_names: tuple
    params: np.ndarray          #: (S, len(param_names))
    metrics: dict
    accuracy: Accuracy | None = None   #: the step-doubling error estimate

    def summary(self) -> dict:
        """:func:`metrics_summary` of the members (as :meth:`SimulationResult.summary`)."""
        return metrics_summary(self.metrics)

    def to_records(self) -> list[dict]:
        """One ``{"params": ..., "metrics": ...}`` per member (simulation.json's samples)."""
        return metric_records(self.metrics, [dict(zip(self.param_names, row, strict=False))
                                             for row in self.params.tolist()])




def _run_params(family, prefix: list, lo: int, hi: int, seed: int) -> list[dict]:
    """Runs ``lo..hi-1`` of :func:`family_run_params`: the ``prefix`` (nominal, corners), then
    the seeded draws, made from their indices (:meth:`~dobsyn.family.PlantFamily.sample_rows`)."""
    P = len(prefix)
    draws = family.sample_rows(max(lo - P, 0), hi - max(lo, P), seed) if hi > P else []
    return list(prefix[lo:min(hi, P)]) + draws


def _metric_chunk(family, prefix: list, lo: int, hi: int, seed: int, names: tuple,
                  filters: LoopFilters, sc: Scenario, target: np.ndarray,
                  parallel: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Members ``lo..hi-1`` made from their indices here (on the worker), simulated, and
    reduced to their metrics and parameters; neither the trajectories nor the parent's list
    of a million parameter sets exist."""
    rows = _run_params(family, prefix, lo, hi, seed)
    y, u = _simulate_chunk(family.members(rows), filters, sc, lo, parallel=parallel)
    m = run_metrics(sc.time(), y, target, u, sc.disturbance_start)
    values = np.array([[p.get(k, math.nan) for k in names] for p in rows]).reshape(len(rows),
                                                                                len(names))
    return np.column_stack([m[k] for k in METRIC_KEYS]).astype(float), values


def monte_carlo(filters: LoopFilters, spec, samples: int | None = None, seed: int | None = None,
                executor: Executor | None = None, chunk: int = 1000,
                progress: bool = False) -> MonteCarloResult:
    """:func:`run_simulation`'s members and metrics, streamed: each chunk of ``chunk``
    members is built, simulated and reduced to its metrics where it runs (``executor``, any
    ``concurrent.futures.Executor``: a process pool, or ``dask.distributed.Client(...)
    .get_executor()`` for a cluster), and only the metrics come back, as chunks complete.
    Member i's parameters and noise stream do not depend on the chunking or the number of
    workers, so neither do the results.

    Parameters
    ----------
    filters, spec, samples, seed, progress
        As :func:`run_simulation`.
    executor : concurrent.futures.Executor, optional
        Where the chunks run; in-process on all cores when None.
    chunk : int, optional
        Members per task.

    Returns
    -------
    MonteCarloResult
        Parameters and metrics as arrays, nominal first.

    Raises
    ------
    InputError
        When ``samples`` or ``chunk`` is below 1.
    """
    from concurrent.futures import as_completed

    if samples is not None and samples < 1:
        raise InputError("--samples", f"must be >= 1, got {samples}")
    if chunk < 1:
        raise InputError("--chunk", f"must be >= 1, got {chunk}")
    fam = spec.family()
    sc = spec.simulation
    draw_seed = sc.seed if seed is None else seed
    # seeded draws as in family_run_params (none for an explicit family or no intervals)
    n = 0 if (fam.explicit or not fam.names) else (sc.samples if samples is None else samples)
    prefix = [dict(fam.nominal_params)] + fam.corner_params()
    names = tuple(sorted(prefix[0])) if prefix[0] else ()
    S = len(prefix) + n        # the run list of family_run_params, never built here
    sc, accuracy = accurate_scenario(filters, fam.nominal, sc)
    target = target_response(filters, fam.nominal, sc)
    out = np.empty((S, len(METRIC_KEYS)))
    values = np.empty((S, len(names)))
    chunk = min(chunk, members_per_run(sc))   # a chunk's trajectories within the budget
    slices = [slice(i, min(i + chunk, S)) for i in range(0, S, chunk)]
    def task(s):
        return (fam, prefix, s.start, s.stop, draw_seed, names, filters, sc, target)
    with progress_bar(S, "Monte Carlo", progress, unit="plant") as bar:
        if executor is None:
            for s in slices:
                out[s], values[s] = _metric_chunk(*task(s), parallel=True)
                bar.update(s.stop - s.start)
        else:
            futs = {executor.submit(_metric_chunk, *task(s)): s for s in slices}
            for f in as_completed(futs):
                s = futs[f]
                out[s], values[s] = f.result()
                bar.update(s.stop - s.start)
    metrics = {k: out[:, j] for j, k in enumerate(METRIC_KEYS)}
    metrics["stable"] = metrics["stable"].astype(bool)
    return MonteCarloResult(names, values, metrics, accuracy)
