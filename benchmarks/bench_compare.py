"""Benchmark: the time of the default design and of ``dobsyn compare`` on each shipped example.

What a user waits for: ``dobsyn design`` (engine "best": every candidate, certificates) and
then ``dobsyn compare`` (every baseline tuned to the limits, simulated on the same members,
and the fronts), in the same process, each against its target (10 s, 30 s on a 2-core
machine), and the comparison's cost over the design's (what the fair baselines add).  Run on
both examples (the default), it writes their comparison tables into docs/comparison.md.

    python benchmarks/bench_compare.py [EXAMPLE ...]
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from doc_markers import write_between  # noqa: E402

import dobsyn  # noqa: E402
from dobsyn.compare import best_baseline, compare, markdown_rows  # noqa: E402
from dobsyn.examples import example_path  # noqa: E402

DESIGN_TARGET, COMPARE_TARGET = 10.0, 30.0   #: seconds (issue 11)
EXAMPLES = ("process", "rotary")
DOCS = Path(__file__).resolve().parents[1] / "docs" / "comparison.md"
COLUMNS = ("method", "RS margin", "noise gain", "Ms", "worst IAE", "mean IAE", "note")


def doc_section(name: str, design, c, t_design: float, t_compare: float) -> str:
    """One example's part of docs/comparison.md: what was run, the verdict, the table."""
    best, ratio = best_baseline(c.methods)
    chosen = (design.selection or {}).get("chosen", design.engine)
    verdict = (f"the default design ({chosen}) is {100 * abs(1 - ratio):.1f} % "
               f"{'below' if ratio <= 1 else 'above'} the best baseline ({best['name']}) in "
               "worst-case IAE" if ratio is not None else "no baseline simulated")
    return "\n".join([f"`dobsyn compare --example {name}`: design {t_design:.1f} s, compare "
                      f"{t_compare:.1f} s; {verdict}.", "", *markdown_rows(c.methods, COLUMNS),
                      ""])


def main(names):
    # a first design compiles the simulator (its tuning simulates): not a design's cost
    dobsyn.design(dobsyn.load_config(example_path("process")))
    print(" example   design s (target)   compare s (target)   compare/design   default worst IAE")
    sections = []
    for name in names:
        spec = dobsyn.load_config(example_path(name))
        t0 = time.perf_counter()
        d = dobsyn.design(spec)
        t1 = time.perf_counter()
        c = compare(d)
        t2 = time.perf_counter()
        row = next(m for m in c.methods if m.get("default"))
        print(f" {name:8s}  {t1 - t0:6.1f} ({DESIGN_TARGET:.0f})        "
              f"{t2 - t1:6.1f} ({COMPARE_TARGET:.0f})"
              f"          {(t2 - t1) / (t1 - t0):5.2f}x          {row['worst_iae']:.4g}")
        sections.append(doc_section(name, d, c, t1 - t0, t2 - t1))
    if tuple(names) == EXAMPLES:
        write_between(DOCS, "bench_compare", "\n".join(sections).rstrip())
        print(f"wrote {DOCS}")


if __name__ == "__main__":
    main(sys.argv[1:] or list(EXAMPLES))
