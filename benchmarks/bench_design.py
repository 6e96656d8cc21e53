"""How long the default design takes: this tree against another commit, side by side.

    python benchmarks/bench_design.py [--before REF] [--repeats N] [--fleet] [--write] [PLANT ...]

For each tree (this one, and REF checked out in a temporary git worktree) a fresh
interpreter imports dobsyn from that tree's ``src``, designs the process example once to
compile and warm the simulator, then designs every plant of benchmarks/suite/ and the shipped
examples at defaults (engine "best") and prints, per plant, the wall time, the chosen engine
and the worst-case IAE it was chosen on.  The trees alternate (before, after, before, ...)
``--repeats`` times and each plant keeps its least time, so both see the same machine.  A
design's choices must not change with its speed: the script says where the engine or the
worst-case IAE (beyond 0.5 %) differ.

Then the first design in a fresh environment: a new interpreter with an empty numba cache
designs the process example (imports, compilation and the design) against the same design
warm, and again in a second new interpreter on the cache the first wrote (an environment
installed by the README's command, whose ``dobsyn demo`` compiles the kernels); with
``--fleet``, the loops an hour ``dobsyn batch`` designs over the same configurations on
two local worker processes and on a Dask cluster of two local workers.
``--write`` puts the table in docs/design.md (between the ``bench_design`` markers).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
DOCS = ROOT / "docs" / "design.md"
sys.path.insert(0, str(HERE))

from doc_markers import write_between  # noqa: E402

#: the worst-case IAE of a design may move by this much between trees and count as the same
SAME_IAE = 5e-3

WORKER = r"""
import json, sys, time
from pathlib import Path
import dobsyn
from dobsyn.examples import example_path
suite = Path(sys.argv[1])
paths = {p.stem: p for p in sorted(suite.glob("*.toml"))}
paths.update({n: example_path(n) for n in ("process", "rotary")})
names = sys.argv[2:] or list(paths)
dobsyn.design(dobsyn.load_config(paths["process"]))   # compile and warm
for n in names:
    spec = dobsyn.load_config(paths[n])
    t0 = time.perf_counter()
    d = dobsyn.design(spec)
    s = time.perf_counter() - t0
    sel = d.selection or {}
    print(json.dumps({"plant": n, "seconds": s, "engine": d.engine,
                      "worst_iae": sel.get("objective_value"),
                      "stages": getattr(d, "stages", None)}), flush=True)
"""

COLD = r"""
import time
t0 = time.perf_counter()
import dobsyn
from dobsyn.examples import example_path
spec = dobsyn.load_config(example_path("process"))
dobsyn.design(spec)
cold = time.perf_counter() - t0
t1 = time.perf_counter()
dobsyn.design(spec)
print(cold, time.perf_counter() - t1)
"""


FLEET = r"""
import sys, tempfile, time
from pathlib import Path
from dobsyn.batch import run_batch
from dobsyn.examples import example_path
configs = sorted(str(p) for p in Path(sys.argv[1]).glob("*.toml"))
configs += [str(example_path(n)) for n in ("process", "rotary")]
def rate(**kw):
    with tempfile.TemporaryDirectory() as out:
        t0 = time.perf_counter()
        rows = run_batch(configs, out, **kw)
        s = time.perf_counter() - t0
    assert all(r.status == "ok" for r in rows), [r.message for r in rows if r.status != "ok"]
    return len(rows) / s * 3600.0
local = rate(workers=2)
from dask.distributed import Client, LocalCluster
with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                  dashboard_address=None) as cluster, Client(cluster) as client:
    dask = rate(client=client)
print(local, dask)
"""


def _env(src: Path, cache: str | None = None) -> dict:
    env = {**os.environ, "PYTHONPATH": str(src)}
    if cache is not None:
        env["NUMBA_CACHE_DIR"] = cache
    return env


def run_tree(src: Path, names: list[str]) -> dict[str, dict]:
    """Every plant's design in a fresh interpreter on ``src`` (warm): plant -> record."""
    out = subprocess.run([sys.executable, "-c", WORKER, str(HERE / "suite"), *names],
                         env=_env(src), capture_output=True, text=True, check=True).stdout
    return {r["plant"]: r for r in map(json.loads, out.splitlines())}


def first_design(src: Path) -> tuple[float, float, float]:
    """(seconds from a new interpreter with an empty numba cache to the process example's
    design, the same from a second new interpreter on the cache the first wrote, the same
    design warm: the least of the two interpreters' second designs)."""
    with tempfile.TemporaryDirectory() as cache:
        runs = [subprocess.run([sys.executable, "-c", COLD], env=_env(src, cache),
                               capture_output=True, text=True, check=True).stdout.split()
                for _ in range(2)]
    (empty, warm1), (cached, warm2) = [map(float, r) for r in runs]
    return empty, cached, min(warm1, warm2)


def fleet(src: Path) -> tuple[float, float]:
    """Loops an hour through ``run_batch`` on the suite's and the shipped examples'
    configurations: two local worker processes, and a Dask cluster of two local workers of
    one thread each."""
    out = subprocess.run([sys.executable, "-c", FLEET, str(HERE / "suite")], env=_env(src),
                         capture_output=True, text=True, check=True).stdout
    local, dask = map(float, out.split()[-2:])
    return local, dask


def _worktree(ref: str, where: Path) -> Path:
    subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(where), ref],
                   check=True, capture_output=True)
    return where / "src"


def compare_runs(trees: dict[str, Path], names: list[str], repeats: int) -> dict[str, dict]:
    """tree -> plant -> the record of its least time over ``repeats`` alternating runs."""
    best: dict[str, dict] = {t: {} for t in trees}
    for _ in range(repeats):
        for tree, src in trees.items():
            for plant, r in run_tree(src, names).items():
                if plant not in best[tree] or r["seconds"] < best[tree][plant]["seconds"]:
                    best[tree][plant] = r
    return best


def table(best: dict[str, dict], cold: dict[str, tuple[float, float, float]],
          fleets: dict[str, tuple[float, float]]) -> str:
    trees = list(best)
    plants = list(best[trees[-1]])
    head = "| plant | " + " | ".join(f"{t} (s)" for t in trees) + (
        " | ratio | engine | worst-case IAE | same choice |" if len(trees) > 1
        else " | engine | worst-case IAE |")
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for p in plants:
        rows = [best[t][p] for t in trees]
        now = rows[-1]
        cells = [f"{r['seconds']:.2f}" for r in rows]
        if len(trees) > 1:
            was = rows[0]
            same = (was["engine"] == now["engine"] and _close(was["worst_iae"], now["worst_iae"]))
            cells += [f"{now['seconds'] / was['seconds']:.2f}", now["engine"],
                      _iae(now["worst_iae"]), "yes" if same else
                      f"NO (was {was['engine']} {_iae(was['worst_iae'])})"]
        else:
            cells += [now["engine"], _iae(now["worst_iae"])]
        lines.append(f"| {p} | " + " | ".join(cells) + " |")
    for t in trees:
        times = [best[t][p]["seconds"] for p in plants]
        c, k, w = cold[t]
        lines.append(f"\n{t}: median {statistics.median(times):.2f} s, worst "
                     f"{max(times):.2f} s ({max(plants, key=lambda p: best[t][p]['seconds'])}),"
                     f" total {sum(times):.1f} s; first design in a fresh environment "
                     f"{c:.1f} s against {w:.1f} s warm (+{c - w:.1f} s), {k:.1f} s "
                     f"(+{k - w:.1f} s) in a new process once the kernels are cached"
                     + ("" if t not in fleets else "; fleet {:.0f} loops an hour on two local "
                        "workers, {:.0f} on a Dask cluster of two".format(*fleets[t])))
    return "\n".join(lines)


def _close(a, b) -> bool:
    if a is None or b is None:
        return a is b
    return abs(a - b) <= SAME_IAE * abs(a)


def _iae(x) -> str:
    return "-" if x is None else f"{x:.4g}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("plants", nargs="*")
    ap.add_argument("--before", help="a git commit to compare with (checked out aside)")
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--write", action="store_true", help="write docs/design.md's table")
    ap.add_argument("--fleet", action="store_true",
                    help="also the fleet's loops an hour (dobsyn batch, local and Dask)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        trees = {}
        if args.before:
            trees[f"before ({args.before})"] = _worktree(args.before, Path(tmp) / "before")
        trees["this tree"] = ROOT / "src"
        try:
            t0 = time.perf_counter()
            best = compare_runs(trees, args.plants, args.repeats)
            cold = {t: first_design(src) for t, src in trees.items()}
            fleets = {t: fleet(src) for t, src in trees.items()} if args.fleet else {}
            text = table(best, cold, fleets) + (
                f"\n\n(measured in {time.perf_counter() - t0:.0f} s on {os.cpu_count()} cores)")
        finally:
            if args.before:
                subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force",
                                str(Path(tmp) / "before")], check=False, capture_output=True)
    print(text)
    if args.write:
        write_between(DOCS, "bench_design", text)


if __name__ == "__main__":
    main()
