"""Benchmark: convex-engine solve time against basis size and grid size.

Process plant (docs/method.md section 7), objective "bandwidth" at a fixed bandwidth constraint
(one second-order-cone program per row, Clarabel), and the whole design (bisection,
reduction, dense-grid checks) next to the H-infinity engine in the same process.

    python benchmarks/bench_convex.py
"""

from __future__ import annotations

import dataclasses
import time

import dobsyn
from dobsyn.examples import example_path
from dobsyn.options import DesignSpec
from dobsyn.spec import verification_members
from dobsyn.synthesis.convex import _Problem


def main():
    spec = dobsyn.load_config(example_path("process"))
    members = verification_members(spec)
    plant = spec.family().nominal
    print(f"process plant, {len(members)} members; one SOCP at wb = 0.5 rad/s")
    print(" basis  grid   solve s   objective")
    for n in (4, 8, 12, 16, 24):
        for g in (200, 400, 800):
            prob = _Problem(plant, members, DesignSpec(basis_size=n, grid_points=g))
            t0 = time.perf_counter()
            _, val = prob.solve(0.5)
            print(f"{n:6d} {g:5d} {time.perf_counter() - t0:9.3f}   {val:.4f}")
    t0 = time.perf_counter()
    h = dobsyn.design(spec)
    th = time.perf_counter() - t0
    t0 = time.perf_counter()
    convex = dataclasses.replace(spec.design, engine="convex")
    c = dobsyn.design(dataclasses.replace(spec, design=convex))
    tc = time.perf_counter() - t0
    print(f"whole design: H-infinity {th:.2f} s "
          f"(bandwidth {h.certificates.disturbance_bandwidth:.3g} "
          f"rad/s), convex {tc:.2f} s ({c.synthesis.solves} solves, bandwidth "
          f"{c.certificates.disturbance_bandwidth:.3g} rad/s); ratio {tc / th:.1f}x")


if __name__ == "__main__":
    main()
