"""The default design against every baseline on seeded random plants no one tuned for.

    python benchmarks/random_plants.py [--plants 8] [--seed 2026] [--samples 5]

Draws inverse-response plants with dead time, ``K (1 - z s)/((T1 s + 1)(T2 s + 1)) e^{-tau s}``
(``T1`` log-uniform in [0.2, 10] s, ``T2/T1`` in [0.05, 1], ``z/T1`` in [0.05, 1], ``tau/T1`` in
[0.05, 2], ``K`` in [0.5, 2]), each with the default family (+-10 % gain and delay) and limits,
and runs :func:`suite.run` on each: ``dobsyn.design`` at defaults, then ``dobsyn.compare`` with
every baseline tuned to the same limits.  Prints the per-plant ratio of the default design's
worst IAE to the best baseline's (below 1: dobsyn wins) and how many it wins.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import suite  # noqa: E402


def draw(rng: np.random.Generator) -> dict:
    t1 = float(np.exp(rng.uniform(np.log(0.2), np.log(10.0))))
    return {"K": float(rng.uniform(0.5, 2.0)), "T1": t1, "T2": t1 * float(rng.uniform(0.05, 1.0)),
            "z": t1 * float(rng.uniform(0.05, 1.0)), "tau": t1 * float(rng.uniform(0.05, 2.0))}


def config(p: dict) -> str:
    return ('[plant]\nmodel = "K*(1 - z*s)/((T1*s + 1)*(T2*s + 1))"\ndelay = "tau"\n'
            "[plant.nominal]\n" + "".join(f"{k} = {v:.6g}\n" for k, v in p.items()))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plants", type=int, default=8)
    ap.add_argument("--seed", type=int, default=2026)
    ap.add_argument("--samples", type=int, default=5)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    t0 = time.perf_counter()
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.plants):
            p = draw(rng)
            path = Path(tmp) / f"random_{i}.toml"
            path.write_text(config(p), encoding="utf-8")
            name = f"random_{i}"
            try:
                r = suite.run(name, path, args.samples)
            except suite.dobsyn.DobsynError as e:
                print(f"{name}: {e}", flush=True)
                continue
            results.append(r)
            print(f"{name} K={p['K']:.3g} z={p['z']:.3g} T1={p['T1']:.3g} T2={p['T2']:.3g} "
                  f"tau={p['tau']:.3g}: {r['engine']:7s} ratio {suite._f(r['ratio'], '.3f')} "
                  f"({r['best_baseline']}) {r['elapsed_s']:.0f} s", flush=True)
    print(suite.table(results))
    ratios = [r["ratio"] for r in results if r["ratio"] is not None]
    wins = sum(1 for x in ratios if suite.at_or_below(x))
    print(f"dobsyn at or below the best baseline on {wins} of {len(results)} random plants "
          f"(median ratio {np.median(ratios):.3f}, worst {max(ratios):.3f}); "
          f"{time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
