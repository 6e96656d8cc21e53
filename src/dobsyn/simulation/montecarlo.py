"""Streaming Monte Carlo: chunks of members built, simulated and reduced to their metrics
where they run (a process pool, a dask cluster), so that neither the trajectories nor the
parameter sets of a million members exist in one place."""

from __future__ import annotations

import math
from concurrent.futures import Executor
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..errors import InputError
from ..loop import LoopFilters
from ..progress import progress_bar
from ..scenario import Scenario
from .accuracy import Accuracy, accurate_scenario
from .assemble import simulate_members
from .metrics import METRIC_KEYS, metric_records, metrics_summary, run_metrics
from .runs import members_per_run, target_response, with_exact_stability

if TYPE_CHECKING:
    from ..family import PlantFamily
    from ..spec import Spec

__all__ = ["MonteCarloResult", "monte_carlo"]


@dataclass(frozen=True)
class MonteCarloResult:
    """Metrics of a Monte Carlo run, without its trajectories (:func:`monte_carlo`).

    Attributes
    ----------
    param_names : tuple of str
        The family's parameter names.
    params : numpy.ndarray
        (S, len(param_names)) each member's parameters (nominal first, then corners, then
        draws).
    metrics : dict
        Each key of :func:`~dobsyn.simulation.metrics.run_metrics` -> array over the
        members; ``settling_time`` is NaN where the run never settled.
    accuracy : Accuracy or None
        The step-doubling error estimate.

    Examples
    --------
    A fixed-form DOB on ``e^{-0.5 s}/(s + 1)`` with +-10 % gain and delay, run on the nominal,
    the corners and 6 random members, the metrics in chunks of 4 (the same for any chunking):

    >>> import control, dobsyn
    >>> spec = dobsyn.Spec.from_tf(control.tf([1.0], [1.0, 1.0]), 0.5, engine="fixed")
    >>> lf = dobsyn.LoopFilters.from_design(dobsyn.design(spec))
    >>> mc = dobsyn.monte_carlo(lf, spec, samples=6, seed=1, chunk=4)
    >>> mc.param_names, mc.params.shape, mc.summary()["fraction_stable"]
    (('delay_offset', 'gain_factor'), (11, 2), 1.0)
    >>> bool((dobsyn.monte_carlo(lf, spec, samples=6, seed=1).metrics["iae"]
    ...       == mc.metrics["iae"]).all())
    True
    """

    param_names: tuple
    params: np.ndarray
    metrics: dict
    accuracy: Accuracy | None = None

    def summary(self) -> dict:
        """:func:`metrics_summary` of the members (as :meth:`SimulationResult.summary`)."""
        return metrics_summary(self.metrics)

    def to_records(self) -> list[dict]:
        """One ``{"params": ..., "metrics": ...}`` per member (simulation.json's samples)."""
        return metric_records(self.metrics, [dict(zip(self.param_names, row, strict=False))
                                             for row in self.params.tolist()])




def _run_params(family: PlantFamily, prefix: list, lo: int, hi: int, seed: int) -> list[dict]:
    """Runs ``lo..hi-1`` of :func:`family_run_params`: the ``prefix`` (nominal, corners), then
    the seeded draws, made from their indices (:meth:`~dobsyn.family.PlantFamily.sample_rows`)."""
    P = len(prefix)
    draws = family.sample_rows(max(lo - P, 0), hi - max(lo, P), seed) if hi > P else []
    return list(prefix[lo:min(hi, P)]) + draws


def _metric_chunk(family: PlantFamily, prefix: list, lo: int, hi: int, seed: int, names: tuple,
                  filters: LoopFilters, sc: Scenario, target: np.ndarray,
                  parallel: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Members ``lo..hi-1`` made from their indices here (on the worker), simulated, and
    reduced to their metrics and parameters; neither the trajectories nor the parent's list
    of a million parameter sets exist."""
    rows = _run_params(family, prefix, lo, hi, seed)
    plants = family.members(rows)
    y, u = simulate_members(plants, filters, sc, lo, parallel=parallel)
    m = with_exact_stability(run_metrics(sc.time(), y, target, u, sc.disturbance_start),
                             filters, family.nominal, plants)
    values = np.array([[p.get(k, math.nan) for k in names] for p in rows]).reshape(len(rows),
                                                                                len(names))
    return np.column_stack([m[k] for k in METRIC_KEYS]).astype(float), values


def monte_carlo(filters: LoopFilters, spec: Spec, samples: int | None = None,
                seed: int | None = None,
                executor: Executor | None = None, chunk: int = 1000,
                progress: bool = False) -> MonteCarloResult:
    """:func:`run_simulation`'s members and metrics, streamed: each chunk of ``chunk``
    members is built, simulated and reduced to its metrics where it runs (``executor``, any
    ``concurrent.futures.Executor``: a process pool, or ``dask.distributed.Client(...)
    .get_executor()`` for a cluster), and only the metrics come back, as chunks complete.
    Member i's parameters and noise stream do not depend on the chunking or the number of
    workers, so neither do the results.

    Parameters
    ----------
    filters, spec, samples, seed
        As :func:`run_simulation`.
    executor : concurrent.futures.Executor, optional
        Where the chunks run; in-process on all cores when None.
    chunk : int, optional
        Members per task.
    progress : bool, optional
        As :func:`run_simulation`.

    Returns
    -------
    MonteCarloResult
        Parameters and metrics as arrays, nominal first.

    Raises
    ------
    InputError
        When ``samples`` or ``chunk`` is below 1.

    Examples
    --------
    The worst-case IAE of a fixed-form DOB over 20 members of the assumed family
    (+-10 % gain and delay), simulated with exact delays:

    >>> import control, dobsyn
    >>> spec = dobsyn.Spec.from_tf(control.tf([1.0], [1.0, 1.0]), 0.5, engine="fixed")
    >>> d = dobsyn.design(spec)
    >>> mc = dobsyn.monte_carlo(dobsyn.LoopFilters.from_design(d), spec, samples=20, seed=0)
    >>> len(mc.metrics["iae"]), bool(mc.summary()["worst_iae"] >= mc.summary()["nominal_iae"])
    (25, True)
    """
    from concurrent.futures import as_completed

    if samples is not None and samples < 1:
        raise InputError("--samples", f"must be >= 1, got {samples}")
    if chunk < 1:
        raise InputError("--chunk", f"must be >= 1, got {chunk}")
    fam = spec.family()
    sc = spec.simulation
    draw_seed = sc.seed if seed is None else seed
    # seeded draws as in family_run_params (none for an explicit family or no intervals)
    n = 0 if (fam.explicit or not fam.names) else (sc.samples if samples is None else samples)
    prefix = [dict(fam.nominal_params)] + fam.corner_params()
    names = tuple(sorted(prefix[0])) if prefix[0] else ()
    S = len(prefix) + n        # the run list of family_run_params, never built here
    sc, accuracy = accurate_scenario(filters, fam.nominal, sc)
    target = target_response(filters, fam.nominal, sc)
    out = np.empty((S, len(METRIC_KEYS)))
    values = np.empty((S, len(names)))
    chunk = min(chunk, members_per_run(sc))   # a chunk's trajectories within the budget
    slices = [slice(i, min(i + chunk, S)) for i in range(0, S, chunk)]
    def task(s: slice) -> tuple:
        return (fam, prefix, s.start, s.stop, draw_seed, names, filters, sc, target)
    with progress_bar(S, "Monte Carlo", progress, unit="plant") as bar:
        if executor is None:
            for s in slices:
                out[s], values[s] = _metric_chunk(fam, prefix, s.start, s.stop, draw_seed, names,
                                                  filters, sc, target, parallel=True)
                bar.update(s.stop - s.start)
        else:
            futs = {executor.submit(_metric_chunk, *task(s)): s for s in slices}
            for f in as_completed(futs):
                s = futs[f]
                out[s], values[s] = f.result()
                bar.update(s.stop - s.start)
    metrics = {k: out[:, j] for j, k in enumerate(METRIC_KEYS)}
    metrics["stable"] = metrics["stable"].astype(bool)
    return MonteCarloResult(names, values, metrics, accuracy)
