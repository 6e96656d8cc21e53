"""Every block of the loop discretized, and the kernel's records assembled.

The plants (:class:`PlantBank`: members of one order discretized together, FOH and split
ZOH), the shared filters (block diagonal, by their nonzero rows), the exogenous inputs split
into a staircase (exact by the split ZOH) and a smooth part (FOH), the measurement noise
(one seeded stream per member) and the implicit step's terms; then
:func:`dobsyn.simulation.kernel.run`.
"""

from __future__ import annotations

import functools
import math
import threading
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..loop import LoopFilters
from ..lsim import foh_response, zoh_response
from ..lti import (
    block_diagonal,
    companion_realizations,
    discretize_foh,
    discretize_zoh_split,
    expm_blocks,
    series_block_diagonal,
    split_delay,
    ss_realization,
)
from ..plant import DelayPlant
from ..scenario import Scenario, Signal, evaluate
from ..stable_form import held_weights, linear_weights
from .kernel import (
    DigitalQ,
    DigitalQp,
    Implicit,
    Inputs,
    Mode,
    Plants,
    QPath,
    QpPath,
    SharedMatrix,
    run,
)

__all__ = ["PlantBank", "simulate_members", "member_noise", "implicit_terms", "block_steps"]


def _require(ok: bool, what: str, delay: float, h: float) -> None:
    if not ok:
        raise InputError("simulation.dt", f"{what} {delay:g} is shorter than dt = {h:g}: "
                         "the sampled command would act on the same sample's output "
                         + ("(reduce dt)" if delay > 0 else
                            "(no dt fixes a delay-free biproper plant: simulate the "
                            "continuous DOB, without sample_time)"))


@dataclass(frozen=True)
class PlantBank:
    """Discretized members padded to a common order: x+ = Phi x + sum_i G[:, i] v_i.
    Read-only: :func:`_bank` shares it between the runs that simulate the same members.

    Attributes
    ----------
    phi : numpy.ndarray
        (S, n, n) the step matrices.
    g : numpy.ndarray
        (S, 4, n): the FOH columns G0, G1, then the split-ZOH columns Ga, Gb.
    c : numpy.ndarray
        (S, n) the output rows.
    d : numpy.ndarray
        (S,) the direct terms.
    """

    phi: np.ndarray
    g: np.ndarray
    c: np.ndarray
    d: np.ndarray

    @classmethod
    def build(cls, plants: Sequence[DelayPlant], dt: float, frac: np.ndarray) -> PlantBank:
        """The members' exact ZOH discretizations at ``dt`` with the fractional delays ``frac``
        (cached by coefficients)."""
        return _bank(tuple((tuple(p.num), tuple(p.den)) for p in plants), float(dt),
                     tuple(float(f) for f in frac))


@functools.lru_cache(maxsize=16)
def _bank(members: tuple, dt: float, frac: tuple) -> PlantBank:
    """The bank of ``members`` (``(num, den)`` tuples), members of one order discretized
    together (one batched exponential per hold); cached, because a tuning run simulates the
    same members for every candidate filter (hundreds of times)."""
    S = len(members)
    orders = np.array([len(den) - 1 for _, den in members])
    n = max(1, int(orders.max()))
    phi, g, c, d = np.zeros((S, n, n)), np.zeros((S, 4, n)), np.zeros((S, n)), np.zeros(S)
    fractions = np.asarray(frac)
    for k in np.unique(orders):
        idx = np.flatnonzero(orders == k)
        num = np.array([np.r_[np.zeros(k + 1 - len(members[i][0])), members[i][0]] for i in idx])
        den = np.array([members[i][1] for i in idx])
        if k == 0:
            d[idx] = num[:, 0] / den[:, 0]
            continue
        a, b, cc, dd = companion_realizations(num, den)
        phi[idx, :k, :k], g0, g1 = discretize_foh(a, b, dt)
        _, ga, gb = discretize_zoh_split(a, b, dt, fractions[idx])
        g[idx, :, :k] = np.stack([g0[..., 0], g1[..., 0], ga[..., 0], gb[..., 0]], axis=1)
        c[idx, :k], d[idx] = cc[:, 0], dd[:, 0, 0]
    for x in (phi, g, c, d):
        x.setflags(write=False)
    return PlantBank(phi, g, c, d)


@dataclass(frozen=True)
class _Signals:
    """Exogenous inputs split into a staircase (steps: exact by a split ZOH) and a smooth
    part (FOH), sampled on the grid; ``*_stair[k]`` is the value on [t_k, t_{k+1})."""

    d_stair: np.ndarray
    d_smooth: np.ndarray
    ur_stair: np.ndarray    # D_F * (steps of r)
    ur_smooth: np.ndarray   # the rest of F r

    @classmethod
    def build(cls, filters: LoopFilters, sc: Scenario) -> _Signals:
        t = sc.time()
        def steps(sigs: Sequence[Signal]) -> np.ndarray:
            return evaluate([s for s in sigs if s.type == "step"], t)
        def rest(sigs: Sequence[Signal]) -> np.ndarray:
            return evaluate([s for s in sigs if s.type != "step"], t)
        a, b, c, d = ss_realization(filters.prefilter)
        r_stair = steps(sc.reference)
        dF = float(d[0, 0])
        # strictly proper part of F driven by the steps: exact ZOH; the rest of r: FOH
        sp = zoh_response((a, b, c, np.zeros_like(d)), r_stair, sc.dt)
        ur_smooth = sp + foh_response(filters.prefilter, rest(sc.reference), sc.dt)
        return cls(steps(sc.disturbance), rest(sc.disturbance), dF * r_stair, ur_smooth)


def shared_matrix(phi: np.ndarray, sizes: np.ndarray) -> SharedMatrix:
    """``phi`` within its diagonal blocks (:func:`dobsyn.lti.block_diagonal`) row by row:
    row ``a``'s entries at ``start[a]:start[a + 1]``.

    Parameters
    ----------
    phi : numpy.ndarray
        Square, block diagonal.
    sizes : numpy.ndarray
        Its block sizes.

    Returns
    -------
    SharedMatrix
        ``(start, col, val)``.
    """
    ends = np.cumsum(sizes)
    starts = ends - sizes
    cols: list[int] = []
    vals: list[float] = []
    ptr = [0]
    for lo, hi in zip(starts, ends, strict=False):
        for a in range(lo, hi):
            cols.extend(range(lo, hi))
            vals.extend(phi[a, lo:hi])
            ptr.append(len(cols))
    return SharedMatrix(np.array(ptr, np.int64), np.array(cols, np.int64), np.array(vals, float))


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


def simulate_members(plants: Sequence[DelayPlant], filters: LoopFilters, sc: Scenario,
                     first: int = 0, parallel: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Discretize every block and run the compiled loop over ``plants``.

    The command is ``u = u_stair + u_cont``: ``u_stair`` (the prefilter's jump at reference
    steps) is exogenous and enters each block by the split ZOH, exactly; ``u_cont`` is
    continuous and enters by FOH.  With saturation the split is not linear, so the
    clipped command enters by FOH whole (O(dt) at its jumps).

    Parameters
    ----------
    plants : sequence of DelayPlant
        The members.
    filters : LoopFilters
        The loop's filters.
    sc : Scenario
        Step, horizon, signals, limits, digital mode.
    first : int, optional
        Index of the first member (its noise stream, :func:`member_noise`).
    parallel : bool, optional
        On all of numba's threads.

    Returns
    -------
    y : numpy.ndarray
        (members, steps + 1) plant outputs.
    u : numpy.ndarray
        (members, steps + 1) applied commands.
    """
    dt, N = sc.dt, sc.steps
    digital = sc.sample_time is not None
    saturating = math.isfinite(sc.u_min) or math.isfinite(sc.u_max)
    noise = member_noise(sc, first, len(plants)) if sc.noise_std > 0 else np.zeros((0, 0))
    ex = _Signals.build(filters, sc)
    m_p, f_p = split_delay(np.array([p.delay for p in plants]), dt)
    mq, fq = (v[0] for v in split_delay(np.array([filters.delay]), dt))
    bank = PlantBank.build(plants, dt, f_p)
    S = len(plants)
    if sc.sample_time is not None:
        from ..digital import discretize  # the deployed DiscreteDOB's filters, in state space
        _require(bool(np.all((m_p >= 1) | (bank.d == 0))), "the delay of a biproper plant",
                 min(p.delay for p in plants), dt)
        every = int(round(sc.sample_time / dt))
        dd = discretize(filters, every * dt)
        phi, g, c, sizes = block_diagonal(dd.q_ss[0], np.hstack(dd.q_ss[1:3]), dd.q_ss[3])
        dq = DigitalQ(shared_matrix(phi, sizes), _col(g[:, :1]), _col(g[:, 1:]), c[0].copy(),
                      int(dd.q_ss[4]), dd.fir_weights)
        a, b, c, sizes = block_diagonal(dd.qp_ss[0], dd.qp_ss[1], dd.qp_ss[2])
        dqp = DigitalQp(shared_matrix(a, sizes), _col(b), c[0].copy(), float(dd.qp_ss[3][0, 0]),
                        every)
        filt: tuple = (dq, dqp)
        imp = Implicit(np.zeros((bank.c.shape[1], S)), np.zeros(S), np.zeros(0), np.zeros(S))
    else:
        qp, pp, fir0 = _recent_filters(filters, dt, int(mq), float(fq))
        filt = (qp, pp)
        imp = implicit_terms(bank, m_p, f_p, qp, pp, fir0)
    members = Plants(np.ascontiguousarray(bank.phi.transpose(1, 2, 0)),
                     np.ascontiguousarray(bank.g.transpose(1, 2, 0)),
                     np.ascontiguousarray(bank.c.T), bank.d, m_p.astype(np.int64), f_p)
    ur_smooth = ex.ur_smooth
    if filters.fir is not None and not (saturating or digital):
        # the FIR of the stable realisation on the staircase the loop keeps outside U: held
        ur_smooth = ur_smooth + np.convolve(np.concatenate([[0.0], ex.ur_stair]),
                                            held_weights(filters.fir, filters.delay, dt))[:N + 1]
    inp = Inputs(ex.d_stair + (0.0 if (saturating or digital) else ex.ur_stair), ex.d_smooth,
                 np.zeros(N + 1) if saturating else ex.ur_stair, ex.ur_stair, ur_smooth,
                 noise)
    mode = Mode(float(sc.u_min), float(sc.u_max), saturating, digital)
    y, u = np.zeros((S, N + 1)), np.zeros((S, N + 1))
    run(y, u, members, imp, filt, inp, mode, parallel)
    return y, u


def _col(v: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(v[:, 0])


_recent = threading.local()   # this thread's last (key, filters, their steps at dt)


def _recent_filters(filters: LoopFilters, dt: float, mq: int, fq: float) -> tuple:
    """:func:`_continuous_filters`, kept for the next run of the same filters at the same dt
    on this thread (a judgment's screened members then the rest, its longer horizons, its
    groups of members: each run otherwise built them again, more time than a search's kernel
    takes).  The kernel only reads them."""
    key = (id(filters), dt, mq, fq)
    last = getattr(_recent, "entry", None)
    if last is None or last[0] != key or last[1] is not filters:
        last = _recent.entry = (key, filters, _continuous_filters(filters, dt, mq, fq))
    return last[2]


def _continuous_filters(filters: LoopFilters, dt: float, mq: int, fq: float) -> tuple:
    """The continuous DOB's filters at dt, block diagonal (a step costs ``sum n_i^2``, not
    ``n^2``): ``Q e^{-taun s}`` (FOH and split ZOH at the fraction ``fq`` of its delay)
    and ``Q Pn^-1`` (FOH), and the FIR of a stable realisation on the command's history
    (:func:`dobsyn.stable_form.linear_weights`): ``(qp, pp, a_0)``."""
    qa, qb, qc, _, q_sizes = series_block_diagonal(filters.q_factors)
    q_phi, q_g0, q_g1, q_ga, q_gb = block_steps(qa, qb, q_sizes, dt, fq)
    fir = (linear_weights(filters.fir, filters.delay, dt) if filters.fir is not None
           else np.zeros(1))
    qp = QPath(shared_matrix(q_phi, q_sizes), _col(q_g0), _col(q_g1), _col(q_ga), _col(q_gb),
               qc[0].copy(), mq, fq, np.ascontiguousarray(fir[1:]))
    a2, b2, c2, d2, p_sizes = series_block_diagonal(filters.q_over_pn_factors)
    p_phi, p_g0, p_g1, _, _ = block_steps(a2, b2, p_sizes, dt, None)
    return qp, QpPath(shared_matrix(p_phi, p_sizes), _col(p_g0), _col(p_g1), c2[0].copy(),
                      float(d2[0, 0])), float(fir[0])


def block_steps(a: np.ndarray, b: np.ndarray, sizes: np.ndarray, h: float,
                f: float | None) -> tuple[np.ndarray, ...]:
    """The FOH step ``(Phi, G0, G1)`` (:func:`~dobsyn.lti.discretize_foh`) and the split-ZOH
    columns ``(Ga, Gb)`` at the fraction ``f`` of the step
    (:func:`~dobsyn.lti.discretize_zoh_split`; those of ``f = 0`` for None) of a block-diagonal
    ``(a, b)``, block by block: the exponential of a block-diagonal matrix is block diagonal
    with the blocks' exponentials, so each block's is taken alone, one batched exponential
    per block size (of small matrices, instead of one of the whole); at ``f = 0`` the split
    ZOH is the FOH's own ``Gam``.

    Parameters
    ----------
    a, b : numpy.ndarray
        ``(n, n)`` block diagonal and ``(n, 1)``.
    sizes : numpy.ndarray
        The block sizes (:func:`~dobsyn.lti.block_diagonal`).
    h : float
        The step.
    f : float or None
        The fraction of the step at which a delayed input switches.

    Returns
    -------
    tuple of numpy.ndarray
        ``(Phi, G0, G1, Ga, Gb)``.
    """
    n = a.shape[0]
    phi, g0, g1 = np.zeros((n, n)), np.zeros((n, 1)), np.zeros((n, 1))
    ga, gb = np.zeros((n, 1)), np.zeros((n, 1))
    ends = np.cumsum(sizes)
    starts = ends - sizes
    for k in np.unique(sizes):
        at = [(int(s), int(e)) for s, e in zip(starts, ends, strict=True) if e - s == k]
        aa = np.stack([a[s:e, s:e] for s, e in at])
        bb = np.stack([b[s:e] for s, e in at])
        p, gam, lam = expm_blocks(aa, bb, h)
        if f:
            p1, gam1, _ = expm_blocks(aa, bb, f * h)
            p2, gam2, _ = expm_blocks(aa, bb, (1 - f) * h)
            split = p2 @ gam1, gam2
        else:
            split = np.zeros_like(gam), gam
        for j, (s, e) in enumerate(at):
            phi[s:e, s:e] = p[j]
            g0[s:e], g1[s:e] = gam[j] - lam[j], lam[j]
            ga[s:e], gb[s:e] = split[0][j], split[1][j]
    return phi, g0, g1, ga, gb


def implicit_terms(bank: PlantBank, m_p: np.ndarray, f_p: np.ndarray, qp: QPath,
                   pp: QpPath, fir0: float = 0.0) -> Implicit:
    """How the new command u_{k+1} enters one FOH step when a delay is below dt.

    The plant input at ``t_{k+1} - tau`` is ``(1 - f) u_{k+1} + f u_k`` when ``tau = f dt``
    (m = 0), so u_{k+1} adds ``(1 - f) G1 u_{k+1}`` to the plant state and ``zy u_{k+1}``,
    ``zy = (1 - f)(c G1 + d)``, to y; likewise ``(1 - fq) G1_Q`` to the state of
    ``Q e^{-taun s}``; y then enters ``Q Pn^{-1}`` through its ``G1`` and ``d``.  The
    estimate is ``u = v + beta u`` with ``beta = (1 - fq) c_Q G1_Q - (c_2 G1_2 + d_2) zy``;
    ``1 - beta = 0`` is an algebraic loop without a solution (a biproper plant and filter
    without delay whose loop gain at infinity is -1), refused as bad input.

    Parameters
    ----------
    bank : PlantBank
        The members.
    m_p, f_p : numpy.ndarray
        Whole steps and fraction of each member's delay.
    qp, pp : QPath, QpPath
        The continuous DOB's filters at dt.
    fir0 : float, optional
        ``a_0``, the stable realisation's FIR weight on the new command.

    Returns
    -------
    Implicit
        ``zp`` (states x members), ``zy``, ``zq``, ``beta``.
    """
    direct = (m_p == 0).astype(float) * (1.0 - f_p)
    zp = direct[:, None] * bank.g[:, 1, :]
    zy = direct * (np.einsum("sn,sn->s", bank.c, bank.g[:, 1, :]) + bank.d)
    zq = (1.0 - qp.f) * qp.g1 if qp.m == 0 else np.zeros_like(qp.g1)
    beta = float(qp.c @ zq) - (float(pp.c @ pp.g1) + pp.d) * zy
    if np.any(np.abs(1.0 - beta - fir0) < 1e-9):
        raise InputError("plant.delay", "the loop without delay is algebraic and ill-posed "
                         "(1 + loop gain at infinity = 0)")
    return Implicit(np.ascontiguousarray(zp.T), zy, np.ascontiguousarray(zq),
                    np.ascontiguousarray(beta), fir0)
