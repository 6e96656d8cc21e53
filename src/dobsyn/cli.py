"""Command line: a thin layer over the public API.

Exit status: 0 success, 2 bad input (one line naming the field), 3 infeasible
specification or a design whose certificates fail, 1 internal error.
Nothing is written unless the command succeeds.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any, NoReturn, TextIO

import numpy as np

from .designfile import read_design
from .errors import DobsynError, InfeasibleError, InputError
from .examples import data_group, data_names, data_path, example_names, example_path
from .files import jsonable, write_json_atomic, write_npz_atomic, write_text_atomic
from .outputs import read_document, write_document
from .scenario import saturation_notes
from .units import rate

if TYPE_CHECKING:
    from collections.abc import Sequence

    from .compare import Comparison
    from .design_result import Design
    from .digital import DiscreteDOB
    from .identification import Experiment, FrdIdentification, Identification
    from .simulation import SimulationResult
    from .spec import Spec

# The engine (python-control, scipy.signal, numba: about 2 s to import) is imported in the
# commands that use it, after their input is checked: a usage error or a malformed
# design.json is answered at once.

__all__ = ["main"]


def _config_path(args: argparse.Namespace) -> Path:
    if args.example is not None:
        try:
            return example_path(args.example)
        except KeyError:
            raise InputError("--example", f"unknown example '{args.example}' "
                             f"(available: {', '.join(example_names())})") from None
    if args.config is None:
        raise InputError("CONFIG", "give a configuration file or --example NAME")
    return Path(args.config)


def _load_config(path: Path) -> Spec:
    from .config import load_config
    return load_config(path)


def _certified_design(spec: Spec) -> Design:
    from .design import design
    d = design(spec, progress=True)
    print(d.summary())
    failures = d.failures()
    if failures:
        raise InfeasibleError("design does not pass its certificates: " + "; ".join(failures))
    return d


def _assessed(d: Design, asked: bool) -> Design:
    """``d`` with how far it is from the best possible, when asked (--optimality)."""
    if not asked or d.optimality is not None:
        return d
    from .optimality import with_optimality
    d = with_optimality(d)
    assert d.optimality is not None   # with_optimality's
    print(f"optimality {d.optimality['statement']}")
    return d


def _cmd_design(args: argparse.Namespace) -> int:
    d = _assessed(_certified_design(_load_config(_config_path(args))), args.optimality)
    out = write_json_atomic(Path(args.out) / "design.json", d.to_dict())
    print(f"wrote {out}")
    if args.report:
        _report(Path(args.out), d, None, None)
    return 0


def _cmd_simulate(args: argparse.Namespace) -> int:
    spec = _load_config(_config_path(args))
    if args.samples is not None and args.samples < 1:
        raise InputError("--samples", f"must be >= 1, got {args.samples}")
    if args.chunk < 1:
        raise InputError("--chunk", f"must be >= 1, got {args.chunk}")
    if args.scheduler and (args.save_trajectories or args.report):
        raise InputError("--scheduler", "streams metrics only: it cannot be combined with "
                         "--save-trajectories or --report")
    out = Path(args.out)
    design_file = out / "design.json"
    new_design = None
    if design_file.exists():
        filters = read_design(design_file, spec).filters
        print(f"design     read from {design_file}")
    else:
        from .loop import LoopFilters
        new_design = _certified_design(spec)
        filters = LoopFilters.from_design(new_design)
    t0 = time.perf_counter()
    from .simulation import MonteCarloResult, SimulationResult, monte_carlo, run_simulation
    res: SimulationResult | MonteCarloResult
    if args.scheduler:   # streamed from the cluster's workers: metrics only come back
        from dask.distributed import Client

        with Client(args.scheduler) as client:
            res = monte_carlo(filters, spec, args.samples, args.seed, client.get_executor(),
                              args.chunk, progress=True)
    elif args.save_trajectories or args.report:   # the trajectories are asked for
        res = run_simulation(filters, spec, args.samples, args.seed, progress=True)
    else:   # metrics only, streamed chunk by chunk: 1e5 members fit in memory
        res = monte_carlo(filters, spec, args.samples, args.seed, None, args.chunk,
                          progress=True)
    samples = res.to_records()
    acc = res.accuracy
    assert acc is not None   # run_simulation and monte_carlo always estimate it
    elapsed = time.perf_counter() - t0
    names = spec.family().names
    summary = res.summary()
    doc = {"spec_fingerprint": spec.fingerprint(),
           "scenario": jsonable(dataclasses.asdict(spec.simulation)),
           "param_names": names, "summary": summary, "accuracy": acc.to_dict(),
           "samples": samples, "elapsed_s": elapsed}
    if new_design is not None:
        write_json_atomic(design_file, new_design.to_dict())
    write_document(out, "simulation.json", doc)
    if args.save_trajectories and isinstance(res, SimulationResult):
        write_npz_atomic(out / "trajectories.npz", t=res.t, y=res.y, u=res.u,
                         params=np.array([[p[k] for k in names] for p in res.params]).reshape(
                             len(res.params), len(names)),
                         param_names=np.array(names, dtype=str))
    print(f"simulated  {summary['samples']} plants in {elapsed:.2f} s: "
          f"{100 * summary['fraction_stable']:.1f} % stable, worst IAE "
          f"{_fmt(summary['worst_iae'])}, mean IAE {_fmt(summary['mean_iae'])}, "
          f"nominal IAE {_fmt(summary['nominal_iae'])}")
    if summary["unstable"]:
        print(f"unstable   {_unstable_line(summary, spec.time_unit)}")
    for line in saturation_notes(spec.family().nominal, spec.simulation):
        print(f"note       {line}")
    note = ""
    if acc.tolerance is not None:
        note = (f" (tolerance {acc.tolerance:g} met" + (f", dt halved {acc.halvings}x" if
                                                        acc.halvings else "") + ")" if acc.met
                else f" (tolerance {acc.tolerance:g} NOT met after {acc.halvings} halvings of dt)")
    print(f"accuracy   dt = {acc.dt:g} {spec.time_unit}, estimated error "
          f"{acc.estimated_error:.2g} of peak "
          f"|y|{note}")
    print(f"wrote {out / 'simulation.json'}")
    if args.report:
        from .design import load_design
        assert isinstance(res, SimulationResult)   # --report runs run_simulation (above)
        _report(out, new_design or load_design(design_file, spec), res, None)
    return 0


def _unstable_line(summary: dict, time_unit: str) -> str:
    """How many runs are unstable: those that left their bound, the first when, and those a
    growth too slow for the horizon kept within it (the loop's Nyquist count)."""
    from .simulation.metrics import DIVERGED
    parts = []
    left = summary["unstable"] - summary["still_bounded"]
    if left:
        parts.append(f"{left} diverge (the first left {DIVERGED:g}x its early peak at t = "
                     f"{summary['first_diverged_at']:.4g} {time_unit}; simulation.json's "
                     f"diverged_at for each)")
    if summary["still_bounded"]:
        parts.append(f"{summary['still_bounded']} still within it at the end, growing too "
                     f"slowly for the horizon (the exact-delay loop's Nyquist count)")
    return f"{summary['unstable']} of {summary['samples']} plants: " + "; ".join(parts)


def _write_comparison(out: Path, c: Comparison, d: Design) -> dict:
    from .compare import markdown_table
    from .files import write_figure_atomic, write_text_atomic
    from .report import envelope_figure, plt, tradeoff_figure

    for name, fig in (("tradeoff", tradeoff_figure(c.tradeoff, c.rs_margin)),
                      ("envelope", envelope_figure(c, d.time_unit, d.spec.signals[1]))):
        write_figure_atomic(fig, out / "figures" / f"{name}.png")
        plt.close(fig)
    write_text_atomic(out / "comparison.md", "# Comparison\n\n" + markdown_table(c)
                      + "\n![trade-off](figures/tradeoff.png)\n\n"
                      "![responses](figures/envelope.png)\n")
    return write_document(out, "comparison.json", c.to_dict())


def _reusable_design(design_file: Path, spec: Spec) -> Design | None:
    """The design in ``design_file`` when it was made from this very configuration text (read
    back, not re-synthesized), else None."""
    if not design_file.exists():
        return None
    try:
        doc = read_design(design_file, spec).document
    except InputError:
        return None
    if (spec.source is None or doc.get("config_toml") != spec.source
            or not doc["certificates"].get("passed")):
        return None
    print(f"design     read from {design_file}")
    from .design import load_design
    return load_design(design_file, spec)


def _cmd_compare(args: argparse.Namespace) -> int:
    from .compare import compare, markdown_table

    spec = _load_config(_config_path(args))
    if args.samples is not None and args.samples < 1:
        raise InputError("--samples", f"must be >= 1, got {args.samples}")
    out = Path(args.out)
    d = _reusable_design(out / "design.json", spec)
    fresh = d is None or (args.optimality and d.optimality is None)
    d = _assessed(d or _certified_design(spec), args.optimality)
    if fresh:
        write_json_atomic(out / "design.json", d.to_dict())
    c = compare(d, args.samples, args.seed, tradeoff=not args.no_tradeoff, progress=True)
    doc = _write_comparison(out, c, d)
    print(markdown_table(c))
    if args.report:
        _report(out, d, None, doc, c)
    print(f"wrote {out / 'comparison.json'}")
    return 0


def _report(out: Path, d: Design, sim: SimulationResult | None, comparison_doc: dict | None,
            comparison: Comparison | None = None) -> Path:
    from .report import write_report
    ident_doc = None
    toml = out / "identified.toml"
    if (out / "identification.json").exists() and toml.exists() and \
            _load_config(toml).fingerprint() == d.spec.fingerprint():
        ident_doc = read_document(out / "identification.json")
    path = write_report(out, d, sim, comparison_doc, comparison, ident_doc)
    print(f"report     {path}")
    return path


def _cmd_report(args: argparse.Namespace) -> int:
    """Rebuild the report of DIR from its design.json (read back, not re-synthesized) and
    what else is there."""
    out = Path(args.dir)
    design_file = out / "design.json"
    if not design_file.exists():
        raise InputError("DIR", f"{design_file} not found: run 'dobsyn design ... --out {out}'")
    from .design import load_design
    from .loop import LoopFilters
    from .simulation import run_simulation
    d = load_design(design_file)
    sim = run_simulation(LoopFilters.from_design(d), d.spec, samples=args.samples)
    comp = None
    if (out / "comparison.json").exists():
        comp = read_document(out / "comparison.json")
    _report(out, d, sim, comp)
    return 0


def _cmd_demo(args: argparse.Namespace) -> int:
    """Design + simulate + compare + report for the rotary flexible arm."""
    from .compare import best_baseline, compare
    from .loop import LoopFilters
    from .simulation import run_simulation

    t0 = time.perf_counter()
    spec = _load_config(example_path("rotary"))
    out = Path(args.out)
    print("[1/4] design (the best certified DOB for the rotary arm with camera delay)")
    d = _assessed(_certified_design(spec), True)
    print("[2/4] simulate the family with exact delays")
    sim = run_simulation(LoopFilters.from_design(d), spec, samples=args.samples, progress=True)
    print("[3/4] compare with the conventional, allpass, no-DOB and PID baselines")
    c = compare(d, samples=max(4, args.samples // 4), progress=True)
    write_json_atomic(out / "design.json", d.to_dict())
    doc = _write_comparison(out, c, d)
    print("[4/4] report")
    path = _report(out, d, sim, doc, c)
    rows = {m["name"]: m for m in c.methods}
    best = best_baseline(c.methods)[0]
    against = (f"against {best['worst_iae']:.4g} for the best baseline ({best['name']})"
               if best is not None else "no baseline simulated")
    print(f"{d.engine} design, bandwidth {d.certificates.disturbance_bandwidth:.3g} "
          f"{rate(d.time_unit)}, RS "
          f"margin {rows['dobsyn']['robust_stability_margin']:.3f}, worst-case IAE "
          f"{rows['dobsyn']['worst_iae']:.4g} {against}; {time.perf_counter() - t0:.0f} s")
    print(f"open {path}")
    return 0


def _fmt(x: float | None) -> str:
    return "n/a" if x is None else f"{x:.4g}"


def _cmd_export(args: argparse.Namespace) -> int:
    """Discretize a certified design at --ts, verify the sampled loop, write the filter."""
    path = Path(args.design)
    path = path / "design.json" if path.is_dir() else path
    stored = read_design(path)   # a malformed file is refused before the engine loads
    from .digital import DiscreteDOB, largest_sample_time
    from .export import write_export

    def make(ts: float) -> DiscreteDOB:
        return DiscreteDOB.from_file(path, ts, args.u_min, args.u_max, precision=args.precision)
    if args.ts is None:
        dob, statement = largest_sample_time(make, stored.spec.family().nominal,
                                             stored.continuous["disturbance_bandwidth"],
                                             stored.spec.time_unit)
        print(statement)
    else:
        dob = make(args.ts)
    if dob.realization_note:
        print(dob.realization_note)
    print(dob.certificates.summary(dob.time_unit))
    for f in write_export(dob, args.out, args.format):
        print(f"wrote {f}")
    return 0


def _cmd_batch(args: argparse.Namespace) -> int:
    """Design many configurations in parallel (local processes or a Dask cluster)."""
    from .batch import exit_status, run_batch, summary

    if args.workers is not None and args.workers < 1:
        raise InputError("--workers", f"must be >= 1, got {args.workers}")
    if args.export is not None and not args.export > 0:
        raise InputError("--export", f"sample time must be > 0, got {args.export}")
    missing = [c for c in args.configs if not Path(c).is_file()]
    if missing:
        raise InputError("CONFIGS", f"not a file: {missing[0]}")
    t0 = time.perf_counter()
    rows = run_batch(args.configs, args.out, args.scheduler, args.workers, args.compare,
                     args.export, progress=True)
    out = Path(args.out)
    print(f"batch      {summary(rows)} in {time.perf_counter() - t0:.1f} s")
    print(f"wrote {out / 'fleet.json'}, {out / 'fleet.csv'}, {out / 'fleet.png'}")
    return exit_status(rows)


def _cmd_identify(args: argparse.Namespace) -> int:
    """Step tests -> identified.toml (+ identification.json, a figure per record); with
    --design the design of that configuration follows."""
    from .identification import identify, is_frequency_file, read_record
    from .report import identification_figures

    columns = None
    if args.columns is not None:
        columns = tuple(c.strip() for c in args.columns.split(","))
        if len(columns) != 3 or not all(columns):
            raise InputError("--columns", f"must name three columns (time, input, output), "
                             f"got {args.columns!r}")
    table = {"sheet": args.sheet, "decimal": args.decimal,
             "delimiter": {"tab": "\t", "space": " "}.get(args.delimiter, args.delimiter)}
    options = dict(table, hold=args.hold, start=args.start, end=args.end,
                   time_unit=args.time_unit)
    steps = _steps_option(args.steps)
    files = list(args.files)
    if args.example is not None:
        try:
            files[:0] = [str(p) for p in data_group(args.example)]
        except KeyError:
            raise InputError("--example", f"unknown data set '{args.example}' (available: "
                             f"{', '.join(data_names())})") from None
    if not files:
        raise InputError("FILE", "give step-test or frequency-response CSV files or "
                         "--example NAME")
    sources, options = _sources(files, args, options)
    ident: Identification | FrdIdentification
    if sources is files and is_frequency_file(files[0], **table):
        ident = _identify_frequency(files, args, table)
    else:
        records = [e for f in sources for e in read_record(f, columns, steps=steps, **options)]
        validation = [e for f in args.validation or () for e in read_record(f, columns,
                                                                            **options)]
        if args.integrators:
            raise InputError("--integrators", "is for frequency responses; a step test of "
                             "an integrating process names its structure (--structure p0di "
                             "or p1di)")
        ident = identify(records, structure=args.structure, drift=args.drift,
                         validation=validation, bootstrap=args.bootstrap, seed=args.seed)
    print(ident.summary())
    out = Path(args.out)
    if steps is not None and hasattr(ident, "experiments"):
        for path in _steps_figures(out, sources, ident.experiments, columns, options):
            print(f"wrote {path}")
    for path in identification_figures(out, ident):
        print(f"wrote {path}")
    write_document(out, "identification.json", ident.to_dict())
    toml = write_text_atomic(out / "identified.toml", ident.to_toml())
    print(f"wrote {out / 'identification.json'}\nwrote {toml}")
    if args.design:
        d = _certified_design(_load_config(toml))
        print(f"wrote {write_json_atomic(out / 'design.json', d.to_dict())}")
        if args.report:
            _report(out, d, None, None)
    return 0


def _sources(files: list, args: argparse.Namespace, options: dict) -> tuple[list, dict]:
    """The files, or the history of an ``opc.tcp://`` server's ``--node`` tags as one table
    (then the reading options the server has already applied are dropped)."""
    from .identification.opcua import is_server, parse_nodes, read_history
    if is_server(files[0]):
        frame = read_history(files[0], parse_nodes(args.node), args.start, args.end)
        return [frame], {"hold": args.hold, "time_unit": args.time_unit}
    if args.node:
        raise InputError("--node", "names nodes of an OPC UA server: give its opc.tcp:// "
                         "address as the source")
    return files, options


def _steps_option(value: str | None) -> str | list[tuple[str | None, ...]] | None:
    """``--steps``: None, ``auto`` or ``[(start, end), ...]``."""
    if value is None or value.strip() == "auto":
        return None if value is None else "auto"
    windows = []
    for part in value.split(","):
        bounds = part.split("/")
        if len(bounds) != 2:
            raise InputError("--steps", f"must be auto or START/END windows separated by "
                             f"commas, got {part!r}")
        windows.append(tuple(b.strip() or None for b in bounds))
    return windows


def _steps_figures(out: Path, sources: Sequence[Any], records: Sequence[Experiment],
                   columns: Sequence[str | int] | None, options: dict) -> list[Path]:
    """figures/steps_<k>.png: each source's record with the experiments taken from it."""
    import matplotlib.pyplot as plt

    from .files import write_figure_atomic
    from .identification.recording import read_trace
    from .report import steps_figure
    paths = []
    for k, f in enumerate(sources):
        trace = read_trace(f, columns, **options)
        mine = [e for e in records if e.name.startswith(f"{trace.source} [")]
        fig = steps_figure(trace, mine)
        paths.append(write_figure_atomic(fig, out / "figures" / f"steps_{k}.png"))
        plt.close(fig)
    return paths


def _identify_frequency(files: Sequence[str], args: argparse.Namespace, table: dict
                        ) -> FrdIdentification:
    """Frequency-response files -> the nominal and one measured member each."""
    from .identification import identify_frd, is_frequency_file, read_frd
    kinds = [is_frequency_file(f, **table) for f in files]
    if not all(kinds):
        raise InputError(files[kinds.index(False)], "is a step test among frequency responses "
                         "(identify them apart)")
    order = args.order if args.order == "auto" else _order(args.order)
    return identify_frd([read_frd(f, args.time_unit, **table) for f in files], order=order,
                        between=args.between, integrators=args.integrators)


def _order(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        n = 0
    if not 1 <= n <= 20:
        raise InputError("--order", f"must be auto or an integer 1..20, got {text!r}")
    return n


def _cmd_examples(args: argparse.Namespace) -> int:
    for name in example_names():
        print(f"{name:16s} {example_path(name)}")
    from .identification import is_frequency_file
    for name in data_names():
        path = data_path(name)
        if is_frequency_file(path):
            group = name.rsplit("_", 1)[0]
            print(f"{name:16s} {path}  (frequency response: dobsyn identify --example {group})")
        else:
            print(f"{name:16s} {path}  (step test: dobsyn identify --example {name})")
    return 0


def _inputs(p: argparse.ArgumentParser, samples: bool = True, report: bool = True) -> None:
    """The arguments every family command shares."""
    p.add_argument("config", nargs="?", help="TOML configuration file")
    p.add_argument("--example", help="use a shipped example instead (see 'dobsyn examples')")
    p.add_argument("--out", default="out", help="output folder (default: out)")
    if samples:
        p.add_argument("--samples", type=int, help="random family members besides nominal and "
                       "corners (default: [simulation] samples)")
        p.add_argument("--seed", type=int, help="seed of the family draws")
    if report:
        p.add_argument("--report", action="store_true", help="also write DIR/report.html and .md")


def _optimality_flag(p: argparse.ArgumentParser) -> None:
    p.add_argument("--optimality", action="store_true", help="also find how far the design is "
                   "from the best possible: the least nominal IAE the convex program finds "
                   "under the same limits, and the dead-time floor (seconds to a minute)")


class _Parser(argparse.ArgumentParser):
    """Usage errors as one line and exit status 2, like every other bad input."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: {message} (see '{self.prog} --help')\n")


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="dobsyn", description=(
        "H-infinity optimal disturbance observers for stable, integrating and unstable plants "
        "with RHP zeros and dead time."))
    sub = p.add_subparsers(dest="command", required=True)
    d = sub.add_parser("design", help="design and certify a Q filter; writes DIR/design.json")
    _inputs(d, samples=False)
    _optimality_flag(d)
    d.set_defaults(func=_cmd_design)
    s = sub.add_parser("simulate", help="simulate the family with exact delays; writes "
                       "DIR/simulation.json (designs first unless DIR/design.json exists)")
    _inputs(s)
    s.add_argument("--save-trajectories", action="store_true",
                   help="also write DIR/trajectories.npz (t, y, u, params, param_names)")
    s.add_argument("--scheduler", help="address of a Dask scheduler (tcp://host:8786): the "
                   "members are simulated on its workers and only their metrics come back")
    s.add_argument("--chunk", type=int, default=1000, help="members per streamed task "
                   "(default 1000; the results do not depend on it)")
    s.set_defaults(func=_cmd_simulate)
    c = sub.add_parser("compare", help="the H-infinity DOB against conventional, allpass, "
                       "no-DOB and PID baselines on the same family; writes DIR/comparison.json")
    _inputs(c)
    c.add_argument("--no-tradeoff", action="store_true", help="skip the trade-off curves")
    _optimality_flag(c)
    c.set_defaults(func=_cmd_compare)
    r = sub.add_parser("report", help="write DIR/report.html and DIR/report.md from "
                       "DIR/design.json")
    r.add_argument("dir", help="folder holding design.json (and comparison.json if any)")
    r.add_argument("--samples", type=int, default=20, help="random members in the time responses")
    r.set_defaults(func=_cmd_report)
    m = sub.add_parser("demo", help="design, simulate, compare and report the rotary flexible arm")
    m.add_argument("--out", default="dobsyn-demo", help="output folder (default: dobsyn-demo)")
    m.add_argument("--samples", type=int, default=40, help="random family members simulated")
    m.set_defaults(func=_cmd_demo)
    x = sub.add_parser("export", help="discretize a design at sample time TS, certify the sampled "
                       "loop, write DIR/dob.json (and dob.h, dob.c)")
    x.add_argument("design", help="design.json written by 'dobsyn design' (or its folder)")
    x.add_argument("--ts", type=float, help="sample time, in the model's time unit (default: "
                   "the largest of the 1-2-5 series that keeps every sampled-loop certificate, "
                   "proposed and said)")
    x.add_argument("--out", default="out", help="output folder (default: out)")
    x.add_argument("--format", choices=("c", "st", "plcopen", "json"), default="c",
                   help="c: dob.h and dob.c (default); st: dob.st, an IEC 61131-3 FUNCTION_BLOCK; "
                   "plcopen: dob.xml, the same block in PLCopen XML; json: dob.json only "
                   "(written with every format)")
    x.add_argument("--precision", choices=("double", "single"), default="double",
                   help="the target's arithmetic: double (C double, LREAL; default) or single "
                   "(C float, REAL): coefficients rounded as stored and re-certified")
    x.add_argument("--u-min", type=float, help="actuator lower limit (default: [simulation] u_min)")
    x.add_argument("--u-max", type=float, help="actuator upper limit (default: [simulation] u_max)")
    x.set_defaults(func=_cmd_export)
    b = sub.add_parser("batch", help="design many configurations in parallel; writes DIR/<name>/ "
                       "per config and DIR/fleet.json, fleet.csv, fleet.png")
    b.add_argument("configs", nargs="+", metavar="CONFIGS", help="TOML configuration files")
    b.add_argument("--out", default="fleet", help="output folder (default: fleet)")
    b.add_argument("--scheduler", help="address of a Dask scheduler (tcp://host:8786); default: "
                   "local worker processes")
    b.add_argument("--workers", type=int, help="local worker processes (default: CPU count)")
    b.add_argument("--compare", action="store_true", help="also compare every design with the "
                   "baselines (DIR/<name>/comparison.json)")
    b.add_argument("--export", type=float, metavar="TS", help="also export every design at "
                   "sample time TS (DIR/<name>/dob.json, dob.h, dob.c)")
    b.set_defaults(func=_cmd_batch)
    i = sub.add_parser("identify", help="fit a process model with dead time to step tests, or "
                       "a nominal model and measured members to frequency responses; writes "
                       "DIR/identified.toml (a configuration), identification.json and a figure "
                       "per record")
    i.add_argument("files", nargs="*", metavar="FILE", help="CSV/TSV text (delimiter and "
                   "decimal mark detected), .xlsx or .parquet files with a header row (a step "
                   "test: time, input, output; a frequency response: frequency with re,im or "
                   "magnitude and phase, and an optional coherence, recognized by name and "
                   "unit); several files are several tests of one process")
    i.add_argument("--example", help="use a shipped data set (see 'dobsyn examples'; a name "
                   "stands for all its files NAME_*.csv)")
    i.add_argument("--order", default="auto", help="frequency responses: order of the fitted "
                   "models (default auto: by BIC)")
    i.add_argument("--integrators", type=int, choices=(0, 1, 2), default=0,
                   help="frequency responses: poles at the origin of the plant (a position, a "
                   "level: no band tells an integrator from a slow lag; default 0)")
    i.add_argument("--between", choices=("model", "linear"), default="model",
                   help="frequency responses: a member's response between measured points "
                   "(default model: its own fitted model through the points, with a bound)")
    i.add_argument("--out", default="out", help="output folder (default: out)")
    i.add_argument("--columns", help="time, input and output columns, by header name or "
                   "1-based position (default: t,u,y, else the first three)")
    i.add_argument("--sheet", help="the spreadsheet's sheet, by name or position (default: "
                   "the first)")
    i.add_argument("--delimiter", help="the text's delimiter: a character, tab or space "
                   "(default: detected)")
    i.add_argument("--decimal", choices=(".", ","), help="the text's decimal mark (default: "
                   "detected)")
    i.add_argument("--start", help="keep the record from this time: elapsed, or an ISO "
                   "timestamp when the record has them")
    i.add_argument("--end", help="keep the record up to this time (as --start)")
    i.add_argument("--steps", help="cut a long record into bump tests: auto (the input's "
                   "steps found, each from rest to settled; figures/steps_<k>.png shows them) "
                   "or windows START/END,START/END")
    i.add_argument("--node", action="append", metavar="ROLE=NODEID", help="with an "
                   "opc.tcp://HOST:PORT source: the input (u=ns=2;s=FIC101.OUT) and output "
                   "(y=...) nodes whose history is read between --start and --end (read-only)")
    i.add_argument("--time-unit", choices=("ms", "s", "min", "h"), help="the unit of elapsed time; "
                   "timestamps are converted to it (default s); frequency responses: the "
                   "model's, their frequencies converted to rad per it (default the "
                   "header's, Hz or rad/s meaning s)")
    i.add_argument("--hold", choices=("zoh", "foh"), default="zoh", help="the input between "
                   "samples: held (zoh, a controller output; default) or linear (foh)")
    i.add_argument("--structure", default="auto",
                   choices=("auto", "p1d", "p2d", "p2dz", "p3dz", "p0di", "p1di"),
                   help="model structure (default auto: p1d, p2d or p2dz on BIC and on what "
                   "the data resolves; p0di, p1di: an integrating process, when named)")
    i.add_argument("--drift", action="store_true", help="also fit a linear drift per record")
    i.add_argument("--bootstrap", type=int, default=0, metavar="N", help="intervals from N "
                   "bootstrap resamples of the residuals (default: Gauss-Newton covariance)")
    i.add_argument("--seed", type=int, default=0, help="seed of the bootstrap (default 0)")
    i.add_argument("--validation", nargs="+", metavar="FILE", help="records kept out of the "
                   "fit: their fit is reported and the family must contain them")
    i.add_argument("--design", action="store_true", help="continue into 'dobsyn design' of "
                   "DIR/identified.toml")
    i.add_argument("--report", action="store_true", help="with --design: also write the report")
    i.set_defaults(func=_cmd_identify)
    e = sub.add_parser("examples", help="list the shipped example configurations and step "
                       "tests")
    e.set_defaults(func=_cmd_examples)
    return p


class _ReaderMayLeave:
    """Standard output that a reader may close (``| head``, a pager quit early): each write
    is flushed at once, and once the pipe is broken the rest of the output is dropped while
    the command finishes its work, so that its folder is complete whatever reads the summary
    (a BrokenPipeError had ended ``dobsyn identify ... | head -1`` with exit 1 between its
    figures and identified.toml)."""

    def __init__(self, stream: TextIO) -> None:
        self.stream, self.gone = stream, False

    def write(self, text: str) -> int:
        if not self.gone:
            try:
                self.stream.write(text)
                self.stream.flush()
            except BrokenPipeError:
                self._leave()
        return len(text)

    def flush(self) -> None:
        self.write("")

    def _leave(self) -> None:
        self.gone = True
        if self.stream is sys.__stdout__ and sys.__stdout__ is not None:
            # the interpreter flushes fd 1 again at exit
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.__stdout__.fileno())
            os.close(devnull)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.stream, name)


def main(argv: list[str] | None = None) -> int:
    stdout, sys.stdout = sys.stdout, _ReaderMayLeave(sys.stdout)
    try:
        return _main(argv)
    finally:
        sys.stdout = stdout


def _main(argv: list[str] | None) -> int:
    try:
        args = _parser().parse_args(argv)
    except SystemExit as e:  # usage errors (status 2) and --help (0), already printed
        return int(e.code or 0)
    try:
        return args.func(args)
    except DobsynError as e:
        print(f"dobsyn: {e}", file=sys.stderr)
        return e.exit_status
    except KeyboardInterrupt:
        print("dobsyn: interrupted", file=sys.stderr)
        return 130
    except Exception as e:  # a bug, not bad input: one line unless asked for the traceback
        if os.environ.get("DOBSYN_DEBUG"):
            raise
        print(f"dobsyn: internal error: {type(e).__name__}: {e} (set DOBSYN_DEBUG=1 for a "
              "traceback)", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
