"""Benchmark: exact-delay batch simulation against the python-control baseline.

Runs, in one process, the rotary flexible-arm example (docs/method.md section 7): N family
members (default 1000), 20 s at dt = 1 ms, step plus periodic input disturbance.  The
baseline is what a python-control user would write: for each plant, the DOB loop as a
state-space interconnection with Pade(5) delays, then ``control.forced_response``; it is
timed per plant on a few members (median) and scaled to N.  Prints wall times for the first
run (all-in) and the marginal cost (the median of three further runs on new members), the
ratios, the loop's flop count against the time it takes, and how far the Pade(5) baseline
is from the exact-delay trajectory.

    python benchmarks/bench_simulate.py [--members 1000] [--baseline-members 8] [--t-final 20]
"""

from __future__ import annotations

import argparse
import time
import warnings

import control
import numba
import numpy as np

import dobsyn
from dobsyn.examples import example_path
from dobsyn.loop import LoopFilters
from dobsyn.lti import block_diagonal, series_realization
from dobsyn.scenario import Scenario, Signal
from dobsyn.simulation import simulate_batch


def pade_loop(plant, design, order=5):
    """y/d of the DOB loop with Pade delays: Pd / (1 + Pd QPn/(1 - Qd))."""
    pd = control.ss(plant.tf) * control.ss(control.tf(*control.pade(plant.delay, order)))
    qd = control.ss(design.q) * control.ss(control.tf(*control.pade(design.plant.delay, order)))
    one = control.ss(control.tf([1.0], [1.0]))
    c_dob = control.ss(design.q_over_pn) * control.feedback(one, qd, sign=1)
    return control.feedback(pd, c_dob)


def flops_per_member_step(n: int, nnz1: int, n1: int, nnz2: int, n2: int) -> int:
    """Multiply-adds of one member's step of the continuous loop, counted from the kernel
    (``simulation.kernel.block_loop``), 2 flops each: the plant's ``Phi x + G [e0 e1 ea eb]`` and
    output (dense per member, ``2n^2 + 10n + 2``), Q e^{-taun s}'s FOH step with its delayed,
    interpolated input (``2 nnz1 + 14 n1``, ``nnz1`` the entries of its block-diagonal Phi),
    Q Pn^-1's (``2 nnz2 + 6 n2``), the estimate ``c_Q x1 - c_2 x2 - d_2 y``
    (``2 n1 + 2 n2 + 2``) and the delay-buffer interpolations (about 30)."""
    return 2 * n * n + 10 * n + 2 + 2 * nnz1 + 16 * n1 + 2 * nnz2 + 8 * n2 + 32


def filter_size(factors) -> tuple[int, int]:
    """(entries of the block-diagonal step matrix, states) of a filter as the kernel runs it."""
    a, b, c, _ = series_realization(factors)
    sizes = block_diagonal(a, b, c)[3]
    return int(np.sum(sizes ** 2)), a.shape[0]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--members", type=int, default=1000)
    ap.add_argument("--baseline-members", type=int, default=8)
    ap.add_argument("--t-final", type=float, default=20.0)
    ap.add_argument("--dt", type=float, default=1e-3)
    args = ap.parse_args()

    spec = dobsyn.load_config(example_path("rotary"))
    t0 = time.perf_counter()
    d = dobsyn.design(spec)
    print(f"design (rotary)            {time.perf_counter() - t0:8.2f} s")
    fam = spec.family()
    sc = Scenario(t_final=args.t_final, dt=args.dt,
                  disturbance=(Signal("step", time=1.0, value=0.2),
                               Signal("sine", time=2.0, amplitude=0.2, frequency=1.5)))
    filters = LoopFilters.from_design(d)
    simulate_batch(filters, d.plant, fam.members(fam.sample_params(2, seed=9)),
                   Scenario(t_final=0.1, dt=args.dt))   # compile / load the kernels first

    t0 = time.perf_counter()
    plants = fam.members(fam.sample_params(args.members, seed=1))
    t_build = time.perf_counter() - t0
    t0 = time.perf_counter()
    res = simulate_batch(filters, d.plant, plants, sc)
    t_sim = time.perf_counter() - t0
    ours = t_build + t_sim
    print(f"dobsyn: build {args.members} members  {t_build:8.2f} s")
    print(f"dobsyn: simulate            {t_sim:8.2f} s   "
          f"({1e6 * t_sim / args.members:.0f} us/plant)")
    print(f"dobsyn: total (first run)   {ours:8.2f} s   "
          f"({100 * res.summary()['fraction_stable']:.0f} % stable)")
    # the marginal cost: the same work again on new members, once the process has its memory
    # (the first touch of the 2 x 160 MB of trajectories costs about 0.7 s on this VM)
    del res
    reps = []
    for seed in (2, 3, 4):
        t0 = time.perf_counter()
        more = fam.members(fam.sample_params(args.members, seed=seed))
        res = simulate_batch(filters, d.plant, more, sc)
        reps.append(time.perf_counter() - t0)
        del res
    marginal = float(np.median(reps))
    print(f"dobsyn: marginal, median of 3 further runs (build + simulate) {marginal:8.2f} s   "
          f"({1e6 * marginal / args.members:.0f} us/plant)")
    n = max(p.order for p in plants)
    nnz1, n1 = filter_size(filters.q_factors)
    nnz2, n2 = filter_size(filters.q_over_pn_factors)
    flops = flops_per_member_step(n, nnz1, n1, nnz2, n2)
    steps = args.members * sc.steps
    print(f"loop: {n} + {n1} + {n2} states ({nnz1} + {nnz2} entries in the filters' block-diagonal "
          f"steps), {flops} flops per member-step; marginal {1e9 * marginal / steps:.0f} ns per "
          f"member-step, {flops * steps / marginal / 1e9:.2f} GFLOP/s "
          f"on {numba.config.NUMBA_NUM_THREADS} threads")

    nb = min(args.baseline_members, args.members)
    t = sc.time()
    dist = sum(s(t) for s in sc.disturbance)
    per_plant, errs = [], []
    y_exact = simulate_batch(filters, d.plant, plants[:nb], sc).y
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for i in range(nb):
            t0 = time.perf_counter()
            loop = pade_loop(plants[i], d)
            y = control.forced_response(loop, t, dist).outputs
            per_plant.append(time.perf_counter() - t0)
            errs.append(np.max(np.abs(y - y_exact[i])) / np.max(np.abs(y_exact[i])))
    t_base = float(np.median(per_plant)) * args.members
    print(f"python-control Pade(5) forced_response, median of {nb} plants, scaled to "
          f"{args.members}: {t_base:8.2f} s")
    print(f"ratio (baseline / dobsyn), marginal cost: {t_base / marginal:6.1f}x   "
          f"(first run all-in: {t_base / ours:.1f}x; simulate only: {t_base / t_sim:.1f}x)")
    print(f"Pade(5) baseline deviation from exact delay: max {max(errs):.2e} of peak |y|")


if __name__ == "__main__":
    main()
