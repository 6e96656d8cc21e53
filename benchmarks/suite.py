"""The benchmark suite: every method on every plant of benchmarks/suite/ and the shipped examples.

    python benchmarks/suite.py [--samples N] [--out DIR] [PLANT ...]

For each plant: ``dobsyn.design`` at defaults (engine "best"), then ``dobsyn.compare`` (no
trade-off curves) on the nominal, the corners and N seeded draws of its family, with the
configured scenario (default: a unit step at the plant input).  Every baseline is tuned to the
same limits (RS target 0.8 on the members, noise gain 20, sensitivity peak 2).  Prints and
writes ``DIR/suite.md`` (the table), ``DIR/suite.json`` and ``DIR/suite.png`` (worst IAE of each
method relative to the default design, per plant).  The ratio column is the default design's
worst IAE over the best baseline's (the optimal pid, simc_pid, fsp, allpass_dob,
conventional_dob): below 1, dobsyn wins.  How far from the best possible: the default
design's nominal IAE (on the convex program's grid) against the best achievable under the
same limits and the dead-time floor (``dobsyn.optimality``).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
DOCS = HERE.parent / "docs" / "suite.md"
README = HERE.parent / "README.md"
sys.path.insert(0, str(HERE.parent / "src"))

from doc_markers import write_between  # noqa: E402

import dobsyn  # noqa: E402
from dobsyn.compare import BASELINES, best_baseline, compare  # noqa: E402
from dobsyn.examples import example_path  # noqa: E402
from dobsyn.optimality import assess  # noqa: E402

SHOWN = ("dobsyn", "hinf_dob", "convex_dob") + BASELINES


#: A ratio within this of 1 is a tie: when the FSP wins the design it is the same method as
#: the FSP baseline, tuned on the design's members instead of the comparison's (the two
#: optima differ by ~1e-7, far inside the simulation's 1e-3 accuracy)
TIE = 1e-6


def at_or_below(ratio) -> bool:
    """The default design is at or below the best baseline (a :data:`TIE` counts)."""
    return ratio is not None and ratio <= 1.0 + TIE


def plants() -> dict[str, Path]:
    out = {p.stem: p for p in sorted((HERE / "suite").glob("*.toml"))}
    out.update({name: example_path(name) for name in ("process", "rotary")})
    return out


def run(name: str, path: Path, samples: int) -> dict:
    t0 = time.perf_counter()
    spec = dobsyn.load_config(path)
    d = dobsyn.design(spec)
    c = compare(d, samples=samples, seed=0, tradeoff=False)
    rows = {m["name"]: dict(m) for m in c.methods}
    best, ratio = best_baseline(c.methods)
    return {"plant": name, "summary": d.plant.summary(), "engine": d.engine,
            "optimality": assess(d).to_dict(),
            "limits": d.limit_statement(), "rows": {k: rows[k] for k in SHOWN if k in rows},
            "best_baseline": best["name"] if best else None,
            "ratio": ratio,
            "elapsed_s": time.perf_counter() - t0}


def _f(x, fmt=".3g"):
    return "-" if x is None else format(x, fmt)


def table(results: list[dict]) -> str:
    head = ["| plant | dobsyn (engine) | worst IAE: dobsyn | hinf_dob | convex_dob | pid | "
            "simc_pid | fsp | allpass_dob | conventional_dob | nominal IAE dobsyn | best "
            "achievable nominal IAE | dead-time floor | nominal / best achievable | noise gain | "
            "RS margin | Ms | ratio to best baseline | limits |", "|" + "---|" * 19]
    lines = list(head)
    for r in results:
        rows = r["rows"]
        dob, opt = rows["dobsyn"], r["optimality"]
        def iae(k, rows=rows):
            return _f(rows.get(k, {}).get("worst_iae"), ".4g")
        lines.append(
            f"| {r['plant']} | {r['engine']} | {iae('dobsyn')} | {iae('hinf_dob')} | "
            f"{iae('convex_dob')} | {iae('pid')} | {iae('simc_pid')} | {iae('fsp')} | "
            f"{iae('allpass_dob')} | "
            f"{iae('conventional_dob')} | {_f(dob.get('nominal_iae'), '.4g')} | "
            f"{_f(opt['best_achievable_iae'], '.4g')} | {_f(opt['dead_time_floor_iae'], '.3g')} | "
            f"{_f(opt['ratio'], '.3f')} | "
            f"{_f(dob['noise_gain'])} | {_f(dob['robust_stability_margin'])} | "
            f"{_f(dob['sensitivity_peak'])} | {_f(r['ratio'], '.3f')} | {r['limits']} |")
    return "\n".join(lines) + "\n"


def figure(results: list[dict], path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    fig, ax = plt.subplots(figsize=(9, 4.5))
    x = np.arange(len(results))
    for k, name in enumerate(SHOWN[1:]):
        vals = [r["rows"].get(name, {}).get("worst_iae") for r in results]
        rel = [v / r["rows"]["dobsyn"]["worst_iae"] if v is not None else np.nan
               for v, r in zip(vals, results, strict=False)]
        ax.plot(x + 0.06 * (k - 3), rel, "o", label=name)
    ax.axhline(1.0, color="k", lw=1)
    ax.set_yscale("log")
    ax.set_xticks(x, [r["plant"] for r in results], rotation=60, ha="right", fontsize=8)
    ax.set_ylabel("worst IAE / dobsyn's (above 1: dobsyn better)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("plant", nargs="*", help="plant names (default: all)")
    ap.add_argument("--samples", type=int, default=5)
    ap.add_argument("--out", default=str(HERE / "suite-results"))
    args = ap.parse_args()
    known = plants()
    names = args.plant or list(known)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    results = []
    for name in names:
        try:
            r = run(name, known[name], args.samples)
        except dobsyn.DobsynError as e:
            print(f"{name}: {e}", flush=True)
            continue
        results.append(r)
        print(f"{name:16s} {r['engine']:7s} ratio {_f(r['ratio'], '.3f')} "
              f"({r['best_baseline']}) {r['elapsed_s']:.0f} s", flush=True)
    md = table(results)
    print(md)
    wins = sum(1 for r in results if at_or_below(r["ratio"]))
    print(f"dobsyn at or below the best baseline on {wins} of {len(results)} plants (a tie "
          f"within {TIE:g} counts); {time.perf_counter() - t0:.0f} s")
    (out / "suite.md").write_text(md, encoding="utf-8")
    (out / "suite.json").write_text(json.dumps(results, indent=1, default=float), encoding="utf-8")
    figure(results, out / "suite.png")
    if not args.plant:   # the whole suite: the table in the docs is this run's
        write_docs(results, time.perf_counter() - t0)
    return 0


def headline(results: list[dict]) -> str:
    """The README's short table: each plant's default design against its best baseline."""
    rows = ["| plant | dobsyn engine | dobsyn | best baseline | baseline | ratio |",
            "|---|---|---|---|---|---|"]
    for r in results:
        b, iae = r["best_baseline"], r["rows"]["dobsyn"]["worst_iae"]
        base = _f(r["rows"][b]["worst_iae"], ".4g") if b else "-"
        rows.append(f"| {r['plant']} | {r['engine']} | {_f(iae, '.4g')} | {b} | {base} | "
                    f"{_f(r['ratio'], '.3f')} |")
    return "\n".join(rows)


def write_docs(results: list[dict], elapsed: float, path: Path = DOCS,
               readme: Path = README) -> None:
    """docs/suite.md, the table of a whole-suite run, and the README's headline table
    between its ``suite:begin`` and ``suite:end`` markers: as measured, not typed by hand."""
    write_between(readme, "suite", headline(results))
    wins = sum(1 for r in results if at_or_below(r["ratio"]))
    text = ["# The benchmark suite, as last measured", "",
            "Written by `python benchmarks/suite.py` (all plants, 5 draws) from its results; "
            "what the suite is and how to read it: [comparison.md](comparison.md#the-benchmark-"
            "suite).", "",
            f"dobsyn at or below the best baseline on {wins} of {len(results)} plants (a ratio "
            f"within {TIE:g} of 1 is a tie); {elapsed:.0f} s on the 2-core CI machine.", "",
            table(results)]
    path.write_text("\n".join(text) + "\n", encoding="utf-8")


if __name__ == "__main__":
    sys.exit(main())
