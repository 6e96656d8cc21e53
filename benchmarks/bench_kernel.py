"""Benchmark: the simulator kernel's work per member-step and its first-use compile time,
for this source tree and, with ``--against``, another one (an older checkout's ``src``), in
figures that do not depend on how busy the machine is.

Wall-clock timings of the kernel on a shared 2-core VM vary by +-40 % from one run to the next,
more than a change to the kernel moves them; the number of instructions it executes does not.
Each tree runs the rotary arm's DOB loop (docs/method.md section 7; 32 members, 2 s at
dt = 1 ms, step and periodic disturbance) twice under valgrind's callgrind, counting only
inside numba's dispatcher (the compiled functions, not the Python around them), and reports
instructions per member-step; then, with an empty numba cache, the seconds spent compiling
the simulator's kernels during one default design of the same plant (numba's compile
events, the kernels' own, nested calls inside).  Needs valgrind (``apt install valgrind``).

Instructions are not the whole cost: a reference count numba leaves in the time loop is a
few instructions and an indirect call to NRT_incref or NRT_decref (an atomic add) that costs
tens of cycles.  The kernel of 2026-12-17 executed as many instructions as the single
function before the split and ran 18 % slower for about 84 such calls a step, so the
benchmark also reports the indirect calls per member-step (callgrind's branch simulation).

    python benchmarks/bench_kernel.py [--against /path/to/old/src]
"""

from __future__ import annotations

import argparse
import os
import pickle
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

MEMBERS, T_FINAL, DT, RUNS = 32, 2.0, 1e-3, 2
KERNELS = ("block_loop", "digital_block_loop", "_block_loop", "_run_lti", "_metrics_kernel")


def make_case(path: Path) -> None:
    """The rotary design's filters, nominal and members, pickled for the child runs."""
    import dobsyn
    from dobsyn.examples import example_path
    from dobsyn.loop import LoopFilters
    spec = dobsyn.load_config(example_path("rotary"))
    d = dobsyn.design(spec)
    fam = spec.family()
    members = fam.members(fam.sample_params(MEMBERS, seed=1))
    path.write_bytes(pickle.dumps((LoopFilters.from_design(d), d.plant, members)))


def _simulate_batch():
    try:
        from dobsyn.simulation import simulate_batch
    except ImportError:   # a tree from before dobsyn.simulation
        from dobsyn.simulate import simulate_batch
    return simulate_batch


def child_count(case: Path, flag: Path, go: Path) -> None:
    """Runs under callgrind: warm up, signal, wait for instrumentation, run RUNS times."""
    from dobsyn.scenario import Scenario, Signal
    simulate_batch = _simulate_batch()
    filters, plant, members = pickle.loads(case.read_bytes())
    sc = Scenario(t_final=T_FINAL, dt=DT,
                  disturbance=(Signal("step", time=0.1, value=0.2),
                               Signal("sine", time=0.2, amplitude=0.2, frequency=1.5)))
    simulate_batch(filters, plant, members, sc)
    flag.touch()
    while not go.exists():
        time.sleep(0.2)
    for _ in range(RUNS):
        simulate_batch(filters, plant, members, sc)


def child_compile() -> None:
    """Runs with an empty cache: prints the seconds the simulator's kernels took to compile."""
    from numba.core import event

    import dobsyn
    from dobsyn.examples import example_path
    spent: dict[str, float] = {}
    started: dict[tuple, float] = {}

    def key(ev):
        return id(ev.data["dispatcher"]), str(ev.data["args"])

    class Listener(event.Listener):
        def on_start(self, ev):
            started[key(ev)] = time.perf_counter()

        def on_end(self, ev):
            name = ev.data["dispatcher"].py_func.__name__
            elapsed = time.perf_counter() - started.pop(key(ev))
            if name in KERNELS:
                spent[name] = spent.get(name, 0.0) + elapsed

    with event.install_listener("numba:compile", Listener()):
        dobsyn.design(dobsyn.load_config(example_path("rotary")))
    print(sum(spent.values()))


def count(src: str, case: Path) -> tuple[float, float]:
    """Instructions and indirect calls per member-step of ``src``'s kernel."""
    with tempfile.TemporaryDirectory() as tmp:
        flag, go, out = Path(tmp, "ready"), Path(tmp, "go"), Path(tmp, "callgrind.out")
        env = dict(os.environ, PYTHONPATH=src, NUMBA_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
        proc = subprocess.Popen(
            ["valgrind", "--tool=callgrind", "--branch-sim=yes", "--instr-atstart=no",
             "--collect-atstart=no", "--toggle-collect=Dispatcher_call*",
             f"--callgrind-out-file={out}",
             sys.executable, __file__, "--child-count", str(case), str(flag), str(go)],
            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        while not flag.exists():
            if proc.poll() is not None:
                raise SystemExit(f"the run under valgrind failed:\n{proc.stderr.read()}")
            time.sleep(0.5)
        subprocess.run(["callgrind_control", "-i", "on", str(proc.pid)], check=True,
                       stdout=subprocess.DEVNULL)
        go.touch()
        err = proc.communicate()[1]
        names = next(x for x in err.splitlines() if "Events" in x).split(":")[-1].split()
        counts = next(x for x in err.splitlines() if "Collected" in x).split(":")[-1].split()
        got = dict(zip(names, map(int, counts), strict=True))
        steps = RUNS * MEMBERS * round(T_FINAL / DT)
        return got["Ir"] / steps, got["Bi"] / steps


def compile_seconds(src: str) -> float:
    """First-use compile time of ``src``'s kernels (an empty numba cache)."""
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, PYTHONPATH=src, NUMBA_CACHE_DIR=cache, OPENBLAS_NUM_THREADS="1")
        out = subprocess.run([sys.executable, __file__, "--child-compile"], env=env,
                             check=True, capture_output=True, text=True).stdout
        return float(out.split()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--against", help="another tree's src folder, measured the same way")
    ap.add_argument("--child-count", nargs=3, help=argparse.SUPPRESS)
    ap.add_argument("--child-compile", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child_count:
        child_count(*map(Path, args.child_count))
        return
    if args.child_compile:
        child_compile()
        return
    if shutil.which("valgrind") is None or shutil.which("callgrind_control") is None:
        raise SystemExit("bench_kernel.py needs valgrind (apt install valgrind)")
    trees = {"this tree": str(Path(__file__).resolve().parents[1] / "src")}
    if args.against:
        trees["--against"] = str(Path(args.against).resolve())
    with tempfile.TemporaryDirectory() as tmp:
        case = Path(tmp, "case.pkl")
        make_case(case)
        figures = {name: (count(src, case), compile_seconds(src)) for name, src in trees.items()}
    for name, ((ins, calls), comp) in figures.items():
        print(f"{name:10s} {ins:7.1f} instructions and {calls:5.2f} indirect calls per "
              f"member-step, kernels compiled in {comp:5.2f} s")
    if args.against:
        ((a, _), ca), ((b, _), cb) = figures.values()
        print(f"ratio (this tree / --against): instructions {a / b:.3f}, compile time "
              f"{ca / cb:.2f}")


if __name__ == "__main__":
    main()
