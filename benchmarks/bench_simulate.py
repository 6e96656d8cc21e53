"""Benchmark: exact-delay batch simulation against the python-control baseline.

Runs, in one process, the rotary flexible-arm example (docs/method.md section 7): N family
members (default 1000), 20 s at dt = 1 ms, step plus periodic input disturbance.  The
baseline is what a python-control user would write: for each plant, the DOB loop as a
state-space interconnection with Pade(5) delays, then ``control.forced_response``; it is
timed on a few members and scaled to N.  Prints wall times, the ratio, and how far the
Pade(5) baseline is from the exact-delay trajectory.

    python benchmarks/bench_simulate.py [--members 1000] [--baseline-members 5] [--t-final 20]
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
from dobsyn.scenario import Scenario, Signal
from dobsyn.simulate import simulate_batch


def pade_loop(plant, design, order=5):
    """y/d of the DOB loop with Pade delays: Pd / (1 + Pd QPn/(1 - Qd))."""
    pd = control.ss(plant.tf) * control.ss(control.tf(*control.pade(plant.delay, order)))
    qd = control.ss(design.q) * control.ss(control.tf(*control.pade(design.plant.delay, order)))
    c_dob = control.ss(design.q_over_pn) * control.feedback(control.ss(control.tf([1.0], [1.0])), qd, sign=1)
    return control.feedback(pd, c_dob)


def flops_per_member_step(n: int, n1: int, n2: int) -> int:
    """Multiply-adds of one member's step of the continuous loop, counted from the kernel
    (``simulate._block_loop``), 2 flops each: the plant's ``Phi x + G [e0 e1 ea eb]`` and
    output (dense per member, ``2n^2 + 10n + 2``), Q e^{-taun s}'s FOH step with its delayed,
    interpolated input (``2 n1^2 + 14 n1``), Q Pn^-1's (``2 n2^2 + 6 n2``), the estimate
    ``c_Q x1 - c_2 x2 - d_2 y`` (``2 n1 + 2 n2 + 2``) and the delay-buffer interpolations
    (about 30)."""
    return 2 * n * n + 10 * n + 2 + 2 * n1 * n1 + 16 * n1 + 2 * n2 * n2 + 8 * n2 + 32


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--members", type=int, default=1000)
    ap.add_argument("--baseline-members", type=int, default=5)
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
    print(f"dobsyn: simulate            {t_sim:8.2f} s   ({1e6 * t_sim / args.members:.0f} us/plant)")
    print(f"dobsyn: total               {ours:8.2f} s   "
          f"({100 * res.summary()['fraction_stable']:.0f} % stable)")
    from dobsyn.lti import series_realization
    n = max(p.order for p in plants)
    n1 = series_realization(filters.q_factors)[0].shape[0]
    n2 = series_realization(filters.q_over_pn_factors)[0].shape[0]
    flops = flops_per_member_step(n, n1, n2)
    steps = args.members * sc.steps
    print(f"loop: {n} + {n1} + {n2} states, {flops} flops per member-step; "
          f"{1e9 * t_sim / steps:.0f} ns per member-step, {flops * steps / t_sim / 1e9:.2f} GFLOP/s "
          f"on {numba.config.NUMBA_NUM_THREADS} threads")

    nb = min(args.baseline_members, args.members)
    t = sc.time()
    dist = sum(s(t) for s in sc.disturbance)
    t0 = time.perf_counter()
    errs = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for i in range(nb):
            loop = pade_loop(plants[i], d)
            y = control.forced_response(loop, t, dist).outputs
            errs.append(np.max(np.abs(y - res.y[i])) / np.max(np.abs(res.y[i])))
    t_base = (time.perf_counter() - t0) / nb * args.members
    print(f"python-control Pade(5) forced_response, {nb} plants scaled to {args.members}: "
          f"{t_base:8.2f} s")
    print(f"ratio (baseline / dobsyn total): {t_base / ours:6.1f}x   "
          f"(simulate only: {t_base / t_sim:.1f}x)")
    print(f"Pade(5) baseline deviation from exact delay: max {max(errs):.2e} of peak |y|")


if __name__ == "__main__":
    main()
