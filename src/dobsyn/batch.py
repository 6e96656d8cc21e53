"""Fleet design: many configurations designed (and optionally compared and exported) in
parallel, one bad or infeasible configuration never stopping the others.

::

    configs --> [ worker: load_config -> design -> (compare) -> (export) ] --> row per config
                 local worker processes, or a dask.distributed cluster      |
                                                                            v
                                  DIR/<name>/design.json ...   DIR/fleet.json, fleet.csv, fleet.png

Each configuration's outputs go to its own folder, written by the worker (atomically, like
every dobsyn output); the fleet table is written by the caller once every row is in.  A
row's ``status`` is ``ok``, ``bad_input`` (exit status 2 of the single command),
``infeasible`` (3) or ``error`` (a bug: the message says which exception), never a crash of
the batch.  Results do not depend on the number of workers: each design is deterministic.
"""

from __future__ import annotations

import csv
import io
import multiprocessing
import os
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .errors import InfeasibleError, InputError
from .files import jsonable, write_figure_atomic, write_json_atomic, write_text_atomic
from .outputs import write_document
from .threads import design_threads

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["FleetRow", "design_one", "worker_threads", "run_batch", "fleet_csv",
           "fleet_figure", "summary", "exit_status", "STATUSES"]

STATUSES = ("ok", "bad_input", "infeasible", "error")


@dataclass(frozen=True)
class FleetRow:
    """One configuration of a batch (a row of ``fleet.json`` and ``fleet.csv``).

    Attributes
    ----------
    config : str
        The configuration file.
    status : str
        One of :data:`STATUSES`.
    message : str
        The error or the limit, in one line.
    folder : str or None
        Where its outputs are.
    plant : str or None
        The nominal plant, as text.
    rhp_zeros : str or None
        Its RHP zeros, as text.
    delay : float or None
        Its nominal delay.
    engine : str or None
        The engine that won.
    bandwidth : float or None
        |1 - Q'| = 1/sqrt 2, rad/s.
    rs_margin : float or None
        Family worst |Delta_p Q'| (members).
    noise_gain : float or None
        ||Q Pn^-1||_inf.
    worst_iae : float or None
        The default design's objective over the family.
    limits : str or None
        The limiting constraint(s).
    best_baseline : str or None
        With --compare: the best other method.
    best_baseline_iae : float or None
        That method's worst-case IAE.
    elapsed_s : float
        Seconds for this row.
    """

    config: str
    status: str
    message: str = ""
    folder: str | None = None
    plant: str | None = None
    rhp_zeros: str | None = None
    delay: float | None = None
    engine: str | None = None
    bandwidth: float | None = None
    rs_margin: float | None = None
    noise_gain: float | None = None
    worst_iae: float | None = None
    limits: str | None = None
    best_baseline: str | None = None
    best_baseline_iae: float | None = None
    elapsed_s: float = 0.0

    def to_dict(self) -> dict:
        """fleet.json's row, non-finite numbers as null."""
        return jsonable(asdict(self))


def _names(configs: Sequence[str]) -> list[str]:
    """One folder name per config: the file stem, made unique by its position if repeated."""
    stems = [Path(c).stem for c in configs]
    return [s if stems.count(s) == 1 else f"{s}-{i + 1}" for i, s in enumerate(stems)]


def worker_threads(workers: int | None, cluster: bool, cores: int | None = None) -> int:
    """The threads each design of a batch may use: one on a cluster (its workers fill their
    machines' cores), else this machine's cores over the local workers.  More would only
    take turns with the other workers' threads on the same cores: the same results, a few
    per cent more time a design (:mod:`dobsyn.threads`).

    Parameters
    ----------
    workers : int or None
        Local worker processes (None: one a core).
    cluster : bool
        Whether the designs run on a Dask cluster.
    cores : int, optional
        This machine's cores; default ``os.cpu_count()``.

    Returns
    -------
    int
        At least 1.

    Examples
    --------
    >>> worker_threads(None, False, 2), worker_threads(1, False, 2), worker_threads(1, True, 8)
    (1, 2, 1)
    """
    cores = cores or os.cpu_count() or 1
    return 1 if cluster else max(1, cores // (workers or cores))


def design_one(config: str, folder: str, compare: bool = False,
               export_ts: float | None = None, threads: int | None = None) -> FleetRow:
    """Design one configuration into ``folder`` (design.json; comparison.json with
    ``compare``; dob.json, dob.h, dob.c with ``export_ts``) and return its row.  Never
    raises for a bad or infeasible configuration: the row says what happened.

    Parameters
    ----------
    config : str
        Path of the TOML configuration.
    folder : str
        Output folder of this configuration.
    compare : bool, optional
        Also run :func:`dobsyn.compare.compare` (no fronts).
    export_ts : float, optional
        Also discretize and export at this sample time.
    threads : int, optional
        The most threads the design may use (:func:`~dobsyn.threads.design_threads`); the
        same results, less CPU time where the workers already fill the cores.

    Returns
    -------
    FleetRow
        Status (``ok``, ``bad_input``, ``infeasible``, ``error``), message and figures.
    """
    with design_threads(threads):
        return _design_one(config, folder, compare, export_ts)


def _design_one(config: str, folder: str, compare: bool, export_ts: float | None) -> FleetRow:
    """:func:`design_one`, under its thread limit."""
    from .config import load_config
    from .design import design
    from .objective import objective_scenario
    from .simulation import worst_iae

    t0 = time.perf_counter()
    out = Path(folder)
    try:
        spec = load_config(config)
        d = design(spec)
        failures = d.failures()
        if failures:
            raise InfeasibleError("design does not pass its certificates: " + "; ".join(failures))
        write_json_atomic(out / "design.json", d.to_dict())
        c = d.certificates
        value = (d.selection["objective_value"] if d.selection else
                 worst_iae(d.qfilter, d.plant, spec.family().members(), objective_scenario(spec)))
        extra = {}
        if compare:
            from .compare import best_baseline
            from .compare import compare as run_compare
            cmp = run_compare(d, tradeoff=False)
            write_document(out, "comparison.json", cmp.to_dict())
            best, _ = best_baseline(cmp.methods)
            if best is not None:
                extra = {"best_baseline": best["name"], "best_baseline_iae": best["worst_iae"]}
        if export_ts is not None:
            from .digital import DiscreteDOB
            from .export import write_export
            write_export(DiscreteDOB.from_design(d, export_ts), out)
        zeros = ", ".join(f"{z.real:.4g}{z.imag:+.4g}j" if z.imag else f"{z.real:.4g}"
                          for z in d.plant.rhp_zeros) or "none"
        return FleetRow(config, "ok", "", str(out), d.plant.summary(d.time_unit), zeros,
                        d.plant.delay,
                        d.engine, c.disturbance_bandwidth, c.family_worst_rs, c.noise_gain,
                        float(value), d.limit_statement(), elapsed_s=time.perf_counter() - t0,
                        **extra)
    except InputError as e:
        return FleetRow(config, "bad_input", str(e), elapsed_s=time.perf_counter() - t0)
    except InfeasibleError as e:
        return FleetRow(config, "infeasible", str(e), elapsed_s=time.perf_counter() - t0)
    except Exception as e:   # a bug: recorded, the batch goes on
        return FleetRow(config, "error", f"{type(e).__name__}: {e}",
                        elapsed_s=time.perf_counter() - t0)


def run_batch(configs: Sequence[str], out: str | Path, scheduler: str | None = None,
              workers: int | None = None, compare: bool = False,
              export_ts: float | None = None, client: Any = None, progress: bool = False
              ) -> list[FleetRow]:
    """Design every configuration in parallel; write ``out/fleet.json``, ``fleet.csv`` and
    ``fleet.png``; return the rows in the order of ``configs``.

    Parallelism: a ``dask.distributed.Client`` (given as ``client``, or connected to the
    ``scheduler`` address, e.g. ``tcp://host:8786``), else ``workers`` local processes
    (default: the CPU count).  Each design runs on the worker's share of the cores (one
    thread for a cluster's task, the CPU count over ``workers`` locally,
    :func:`~dobsyn.threads.design_threads`).  The configurations must be readable by the
    workers (a path on a shared file system, for a remote cluster).

    Parameters
    ----------
    configs : sequence of str
        Configuration paths.
    out : str or pathlib.Path
        Output folder: one sub-folder per configuration and the fleet files.
    scheduler : str, optional
        Address of a Dask scheduler.
    workers : int, optional
        Local worker processes.
    compare : bool, optional
        Compare each design with the baselines.
    export_ts : float, optional
        Export each design at this sample time.
    client : dask.distributed.Client, optional
        An open client (used instead of ``scheduler``).
    progress : bool, optional
        Print a line per finished configuration.

    Returns
    -------
    list of FleetRow
        In the order of ``configs``.
    """
    out = Path(out)
    configs = [str(Path(c).resolve()) for c in configs]
    folders = [str(out / n) for n in _names(configs)]
    share = worker_threads(workers, client is not None or scheduler is not None)
    args = [(c, f, compare, export_ts, share) for c, f in zip(configs, folders, strict=False)]
    rows: list[FleetRow | None] = [None] * len(args)

    def done(i: int, row: FleetRow) -> None:
        rows[i] = row
        if progress:
            n = sum(r is not None for r in rows)
            print(f"  [{n}/{len(rows)}] {Path(row.config).name}: {row.status}"
                  + (f" ({row.message})" if row.message else ""), flush=True)

    if client is None and scheduler is not None:
        from dask.distributed import Client
        with Client(scheduler) as c:
            return run_batch(configs, out, None, None, compare, export_ts, c, progress)
    if client is not None:
        from dask.distributed import as_completed as dask_completed
        futs = {client.submit(design_one, *a, pure=False): i for i, a in enumerate(args)}
        for f in dask_completed(futs):
            done(futs[f], f.result())
    else:
        # spawned, not forked: the parent may hold numba's or BLAS's threads
        with ProcessPoolExecutor(max_workers=workers,
                                 mp_context=multiprocessing.get_context("spawn")) as pool:
            futs = {pool.submit(design_one, *a): i for i, a in enumerate(args)}
            for f in as_completed(futs):
                done(futs[f], f.result())
    finished = [r for r in rows if r is not None]   # every one: each future is waited for
    write_json_atomic(out / "fleet.json", [r.to_dict() for r in finished])
    write_text_atomic(out / "fleet.csv", fleet_csv(finished))
    write_figure_atomic(fleet_figure(finished), out / "fleet.png")
    return finished


def fleet_csv(rows: Sequence[FleetRow]) -> str:
    """The fleet table as CSV, one header line, the columns of :class:`FleetRow`.

    Parameters
    ----------
    rows : sequence of FleetRow
        The fleet's rows, in the order of the configurations.

    Returns
    -------
    str
        CSV text.
    """
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    names = [f.name for f in fields(FleetRow)]
    w.writerow(names)
    for r in rows:
        d = r.to_dict()
        w.writerow(["" if d[n] is None else d[n] for n in names])
    return buf.getvalue()


def fleet_figure(rows: Sequence[FleetRow]) -> Figure:
    """Worst-case IAE of every designed loop against its delay, colored by the limit that
    stops it; failed configurations listed in the title.

    Parameters
    ----------
    rows : sequence of FleetRow
        The rows; those without a design are listed in the title.

    Returns
    -------
    matplotlib.figure.Figure
        The figure.
    """
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    # (limits, delay, worst IAE, name) of each designed row (design_one fills them together)
    ok = [(r.limits or "", max(r.delay, 1e-6), r.worst_iae, Path(r.config).stem) for r in rows
          if r.status == "ok" and r.delay is not None and r.worst_iae is not None]
    for lim in sorted({p[0] for p in ok}):
        sel = [p for p in ok if p[0] == lim]
        ax.plot([p[1] for p in sel], [p[2] for p in sel], "o", label=lim)
        for _, delay, iae, name in sel:
            ax.annotate(name, (delay, iae), fontsize=7)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("nominal delay (in each loop's time unit)")
    ax.set_ylabel("worst-case IAE over the family")
    bad = len(rows) - len(ok)
    ax.set_title(f"{len(ok)} loops designed" + (f", {bad} not (see fleet.json)" if bad else ""))
    ax.grid(True, which="both", alpha=0.3)
    if ok:
        ax.legend(fontsize=7)
    fig.tight_layout()
    plt.close(fig)
    return fig


def summary(rows: Sequence[FleetRow]) -> str:
    """One line: how many configurations ended in each status, and the range of worst-case IAE.

    Parameters
    ----------
    rows : sequence of FleetRow
        The rows of one batch.

    Returns
    -------
    str
        E.g. ``"5 ok, 1 bad_input; worst-case IAE 0.3 to 1.2"``.
    """
    counts = {s: sum(r.status == s for r in rows) for s in STATUSES}
    iae = [r.worst_iae for r in rows if r.worst_iae is not None]
    return (", ".join(f"{n} {s}" for s, n in counts.items() if n) +
            (f"; worst-case IAE {np.min(iae):.4g} to {np.max(iae):.4g}" if iae else ""))


def exit_status(rows: Sequence[FleetRow]) -> int:
    """0 when every configuration was designed; else the single commands' status of the worst
    row: 1 for an internal error, 3 for an infeasible, 2 for a bad configuration.

    Parameters
    ----------
    rows : sequence of FleetRow
        Every configuration's row.

    Returns
    -------
    int
        The exit status of ``dobsyn batch``.
    """
    statuses = {r.status for r in rows}
    for status, code in (("error", 1), ("infeasible", 3), ("bad_input", 2)):
        if status in statuses:
            return code
    return 0
