"""Runs of the loop over many members: in chunks on an executor, within the memory budget,
with metrics; over a design's family (:func:`run_simulation`, :func:`simulate`), and the
worst-case IAE every tuned method is ranked by (:func:`worst_iae`)."""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Executor
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ..certificates import members_stable
from ..errors import InputError
from ..loop import LoopFilters, QFilter
from ..plant import DelayPlant
from ..progress import progress_bar
from ..scenario import HORIZON_DOUBLINGS, SETTLED, Scenario, next_horizon, settles
from ..threads import one_blas_thread
from .accuracy import Accuracy, accurate_scenario
from .assemble import simulate_members
from .metrics import metric_records, metrics_summary, run_metrics

if TYPE_CHECKING:
    import pandas as pd

    from ..spec import Spec

__all__ = ["SimulationResult", "MEMORY_SHARE", "FIGURE_POINTS", "target_response",
           "memory_budget", "trajectory_bytes", "members_per_run", "decimated",
           "simulate_thinned", "simulate_batch", "family_run_params", "run_simulation",
           "with_exact_stability",
           "simulate", "worst_iae", "settled_worst_iae", "Settling", "late_fraction",
           "horizons", "searching_worst_iae", "searching_settled", "SCREENED", "GROWTH"]

#: most of the machine's memory the trajectories of one run may hold
MEMORY_SHARE = 0.25
#: samples a trajectory kept for figures is thinned to (:func:`decimated`)
FIGURE_POINTS = 5000


@dataclass(frozen=True)
class SimulationResult:
    """Trajectories and metrics of runs of the loop (:func:`simulate_batch`,
    :func:`run_simulation`).

    Attributes
    ----------
    t : numpy.ndarray
        (N,) sample times.
    y : numpy.ndarray
        (S, N) plant output, one row per run.
    u : numpy.ndarray
        (S, N) applied command.
    y_target : numpy.ndarray
        (N,) the nominal loop's reference response (``A f e^{-taun s} r``).
    params : list of mapping
        Each run's member parameters (nominal first, then corners, then draws).
    metrics : dict
        Key of :data:`~dobsyn.simulation.metrics.METRIC_KEYS` -> array over the runs
        (:func:`~dobsyn.simulation.metrics.run_metrics`).
    accuracy : Accuracy or None
        The step-doubling error estimate (set by :func:`run_simulation`).

    Examples
    --------
    >>> import dobsyn
    >>> spec = dobsyn.loads_config('[plant]\\nnum = [1.0]\\nden = [1.0, 1.0]\\ndelay = 0.5\\n'
    ...                            '[design]\\nengine = "hinf"')
    >>> d = dobsyn.design(spec)
    >>> r = dobsyn.run_simulation(dobsyn.LoopFilters.from_design(d), spec, samples=2)
    >>> sorted(r.summary())[:3], float(r.t[0]), bool(r.t[-1] == spec.simulation.t_final)
    (['first_diverged_at', 'fraction_stable', 'mean_iae'], 0.0, True)
    """

    t: np.ndarray
    y: np.ndarray
    u: np.ndarray
    y_target: np.ndarray
    params: list[Mapping[str, float]]
    metrics: dict
    accuracy: Accuracy | None = None

    def summary(self) -> dict:
        """:func:`metrics_summary` of the runs."""
        return metrics_summary(self.metrics)

    def to_records(self) -> list[dict]:
        """:func:`metric_records`: one ``{"params", "metrics"}`` per run."""
        return metric_records(self.metrics, self.params)

    def to_frame(self, kind: str = "metrics") -> pd.DataFrame:
        """The runs as a pandas DataFrame.

        Parameters
        ----------
        kind : {"metrics", "trajectories"}
            ``metrics``: one row per run, its member's parameters then its metrics;
            ``trajectories``: indexed by time, the columns ``(signal, run)`` for the output
            ``y``, the command ``u`` and the target ``y_target``.

        Returns
        -------
        pandas.DataFrame
            The table.
        """
        import pandas as pd
        if kind == "metrics":
            return pd.DataFrame([{**r["params"], **r["metrics"]} for r in self.to_records()])
        if kind != "trajectories":
            raise InputError("kind", f"must be metrics or trajectories, got {kind!r}")
        cols = {("y", k): row for k, row in enumerate(self.y)}
        cols.update({("u", k): row for k, row in enumerate(self.u)})
        cols[("y_target", 0)] = self.y_target
        return pd.DataFrame(cols, index=pd.Index(self.t, name="t"))

    def __str__(self) -> str:
        """The summary of the runs, one figure a line."""
        return "\n".join(f"{k:<16}{'n/a' if v is None else f'{v:.4g}'}"
                         for k, v in self.summary().items())

    def _repr_html_(self) -> str:
        """The summary and the step's accuracy as a table, for notebooks."""
        import html
        rows = [(k, "n/a" if v is None else f"{v:.4g}") for k, v in self.summary().items()]
        if self.accuracy is not None:
            rows.append(("dt (s), estimated error", f"{self.accuracy.dt:.3g}, "
                         f"{self.accuracy.estimated_error:.2g}"))
        cells = "".join(f"<tr><td>{html.escape(k)}</td><td>{html.escape(v)}</td></tr>"
                        for k, v in rows)
        return f"<table><tr><th>simulation</th><th>value</th></tr>{cells}</table>"


def target_response(filters: LoopFilters, nominal: DelayPlant, sc: Scenario) -> np.ndarray:
    """The nominal loop's response to the reference alone (no disturbance, no noise).

    For a DOB nominally ``M = 1`` and this is ``Pn e^{-taun s} F r = A f e^{-taun s} r``;
    for a feedback controller it is ``T r``.  Simulated by the same engine.

    Parameters
    ----------
    filters : LoopFilters
        The loop's filters.
    nominal : DelayPlant
        The nominal plant.
    sc : Scenario
        The scenario (its reference signals).

    Returns
    -------
    numpy.ndarray
        ``(steps + 1,)``; zeros without a reference.
    """
    if not sc.reference:   # a loop at rest stays at rest: nothing to simulate
        return np.zeros(sc.steps + 1)
    quiet = dataclasses.replace(sc, disturbance=(), noise_std=0.0)
    return simulate_members([nominal], filters, quiet)[0][0]


def memory_budget() -> int:
    """:data:`MEMORY_SHARE` of this machine's physical memory, in bytes.

    Returns
    -------
    int
        Bytes.
    """
    try:
        total = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):   # no sysconf: assume 8 GiB
        total = 8 << 30
    return int(MEMORY_SHARE * total)


def trajectory_bytes(members: int, sc: Scenario) -> int:
    """What the trajectories of ``members`` runs of ``sc`` hold: ``y`` and ``u`` (and the
    noise samples, when there is noise) in float64 over ``sc.steps + 1`` samples.

    Parameters
    ----------
    members : int
        Runs.
    sc : Scenario
        Horizon, step and noise.

    Returns
    -------
    int
        Bytes.
    """
    return members * (sc.steps + 1) * 8 * (3 if sc.noise_std > 0 else 2)


def _require_memory(members: int, sc: Scenario) -> None:
    """Refuse, before allocating, a run whose trajectories exceed :func:`memory_budget`."""
    need, budget = trajectory_bytes(members, sc), memory_budget()
    if need > budget:
        raise InputError("simulation", f"{members} members x {sc.steps + 1} steps need "
                         f"{need / 2 ** 30:.1f} GiB of trajectories, over the "
                         f"{budget / 2 ** 30:.1f} GiB budget ({MEMORY_SHARE:.0%} of this "
                         "machine's memory): fewer samples, a larger dt or a shorter t_final "
                         "(dobsyn simulate without --save-trajectories keeps metrics only)")


def members_per_run(sc: Scenario) -> int:
    """How many members one run of ``sc`` may hold within a quarter of the memory budget (a
    metrics-only caller runs its members in groups of this size).

    Parameters
    ----------
    sc : Scenario
        Horizon, step and noise.

    Returns
    -------
    int
        Members, at least 1.
    """
    return max(1, memory_budget() // (4 * trajectory_bytes(1, sc)))


def decimated(res: SimulationResult, points: int = FIGURE_POINTS) -> SimulationResult:
    """``res`` with its trajectories thinned to at most about ``points`` samples (metrics,
    computed on the full run, unchanged): what a figure needs of a long run.

    Parameters
    ----------
    res : SimulationResult
        A simulation.
    points : int, optional
        Samples kept.

    Returns
    -------
    SimulationResult
        The same result, every k-th sample of ``t``, ``y``, ``u`` and ``y_target``.
    """
    k = -(-res.t.size // points)
    if k <= 1:
        return res
    return dataclasses.replace(res, t=res.t[::k], y=res.y[:, ::k], u=res.u[:, ::k],
                               y_target=res.y_target[::k])


def simulate_thinned(filters: LoopFilters, nominal: DelayPlant, plants: Sequence[DelayPlant],
                     scenario: Scenario, params: Sequence[Mapping[str, float]] | None = None,
                     points: int = FIGURE_POINTS) -> SimulationResult:
    """:func:`simulate_batch` in groups of :func:`members_per_run`, each group's trajectories
    :func:`decimated` before the next runs: the metrics of the full runs and figure-sized
    trajectories of any number of members within the memory budget.

    Parameters
    ----------
    filters, nominal, plants, scenario, params
        As :func:`simulate_batch`.
    points : int, optional
        Samples kept per trajectory.

    Returns
    -------
    SimulationResult
        Metrics of every run, trajectories thinned to about ``points`` samples.
    """
    n, S = members_per_run(scenario), len(plants)
    params = list(params or [{}] * S)
    parts = [decimated(simulate_batch(filters, nominal, plants[i:i + n], scenario,
                                      params[i:i + n]), points) for i in range(0, S, n)]
    if len(parts) == 1:
        return parts[0]
    first = parts[0]
    return dataclasses.replace(
        first, y=np.concatenate([p.y for p in parts]), u=np.concatenate([p.u for p in parts]),
        params=params, metrics={k: np.concatenate([p.metrics[k] for p in parts])
                                for k in first.metrics})


def simulate_batch(filters: LoopFilters, nominal: DelayPlant, plants: Sequence[DelayPlant],
                   scenario: Scenario, params: Sequence[Mapping[str, float]] | None = None,
                   executor: Executor | None = None, chunk: int = 1000,
                   progress: bool = False) -> SimulationResult:
    """Simulate every plant in the DOB loop; metrics on ``e = y - y_target``.

    ``y_target`` is the nominal loop's response to the reference alone, so ``e`` holds the
    disturbance response plus the model-mismatch error.  Member i's noise comes from the stream
    ``SeedSequence([noise_seed, i])``, so it is the same whatever the chunking or the
    executor.  ``executor`` (any ``concurrent.futures.Executor``) receives chunks of
    ``chunk`` members, each run single-threaded there (the executor is the parallelism);
    in-process, members run on all cores.

    Parameters
    ----------
    filters : LoopFilters
        Q, Q Pn^{-1} (as factors), the prefilter and taun.
    nominal : DelayPlant
        The nominal plant (for ``y_target``).
    plants : sequence of DelayPlant
        The members simulated.
    scenario : Scenario
        Horizon, step, signals, noise and limits.
    params : sequence of mapping, optional
        The members' parameters, kept in the result.
    executor : concurrent.futures.Executor, optional
        Where chunks run.
    chunk : int, optional
        Members per chunk.
    progress : bool, optional
        Show a progress bar (:mod:`dobsyn.progress`).

    Returns
    -------
    SimulationResult
        Trajectories and metrics.

    Examples
    --------
    The fixed-form DOB of ``e^{-0.5 s}/(2 s + 1)`` on the family's two corners, a unit load at
    t = 1 (exact delays, one kernel call):

    >>> import control, dobsyn
    >>> from dobsyn.synthesis.fixed import fixed_form
    >>> p = dobsyn.DelayPlant.from_tf(control.tf([1.0], [2.0, 1.0]), 0.5)
    >>> qf = fixed_form(p, 0.5, [p]).qfilter   # Q = 1/(0.5 s + 1)
    >>> fam = dobsyn.Spec.from_tf(control.tf([1.0], [2.0, 1.0]), 0.5).family()
    >>> sc = dobsyn.Scenario(t_final=20.0, dt=0.01,
    ...                      disturbance=(dobsyn.Signal("step", time=1.0, value=1.0),))
    >>> r = dobsyn.simulate_batch(dobsyn.LoopFilters.from_qfilter(qf), p,
    ...                           fam.members(fam.corner_params()), sc)
    >>> r.y.shape, r.summary()["fraction_stable"]
    ((4, 2001), 1.0)
    """
    sc = scenario
    S = len(plants)
    _require_memory(S, sc)
    slices = [slice(i, min(i + chunk, S)) for i in range(0, S, chunk)]
    with progress_bar(S, "simulate", progress, unit="plant") as bar:
        if executor is None:
            parts = []
            for s in slices:
                parts.append(simulate_members(plants[s], filters, sc, s.start, parallel=True))
                bar.update(s.stop - s.start)
        else:
            futs = [executor.submit(simulate_members, list(plants[s]), filters, sc, s.start)
                    for s in slices]
            parts = []
            for s, f in zip(slices, futs, strict=False):
                parts.append(f.result())
                bar.update(s.stop - s.start)
    y = parts[0][0] if len(parts) == 1 else np.concatenate([p[0] for p in parts])
    u = parts[0][1] if len(parts) == 1 else np.concatenate([p[1] for p in parts])
    t = sc.time()
    target = target_response(filters, nominal, sc)
    metrics = run_metrics(t, y, target, u, sc.disturbance_start)
    return SimulationResult(t, y, u, target, list(params or [{}] * S), metrics)


def family_run_params(spec: Spec, samples: int | None = None, seed: int | None = None
                      ) -> list[dict]:
    """Nominal first, then the interval corners, then ``samples`` seeded uniform draws.

    Parameters
    ----------
    spec : Spec
        The problem (family and ``[simulation]`` samples and seed).
    samples : int, optional
        Draws (default ``[simulation] samples``).
    seed : int, optional
        Seed of the draws (default ``[simulation] seed``).

    Returns
    -------
    list of dict
        One parameter mapping per run.
    """
    fam = spec.family()
    sc = spec.simulation
    n = sc.samples if samples is None else samples
    return ([dict(fam.nominal_params)] + fam.corner_params()
            + fam.sample_params(n, seed=sc.seed if seed is None else seed))


@one_blas_thread
def run_simulation(filters: LoopFilters, spec: Spec, samples: int | None = None,
                   seed: int | None = None, executor: Executor | None = None,
                   progress: bool = False) -> SimulationResult:
    """Simulate ``spec.simulation`` over the family of ``spec`` (see :func:`family_run_params`).

    Parameters
    ----------
    filters : LoopFilters
        Q, Q Pn^{-1} (as factors), the prefilter and taun.
    spec : Spec
        The family and the ``[simulation]`` scenario.
    samples, seed : int, optional
        Random members besides nominal and corners, and their seed.
    executor : concurrent.futures.Executor, optional
        Where chunks of members run.
    progress : bool, optional
        Show a progress bar (:mod:`dobsyn.progress`).

    Returns
    -------
    SimulationResult
        Trajectories and metrics, nominal first.

    Raises
    ------
    InputError
        When ``samples < 1``.

    Examples
    --------
    The design's loop on the nominal, the four corners and 8 seeded draws, exact delays:

    >>> import dobsyn
    >>> spec = dobsyn.loads_config('[plant]\\nnum = [1.0]\\nden = [1.0, 1.0]\\ndelay = 0.5\\n'
    ...                            '[design]\\nengine = "hinf"')
    >>> d = dobsyn.design(spec)
    >>> r = dobsyn.run_simulation(dobsyn.LoopFilters.from_design(d), spec, samples=8)
    >>> r.y.shape[0], r.summary()["fraction_stable"]
    (13, 1.0)
    """
    if samples is not None and samples < 1:
        raise InputError("--samples", f"must be >= 1, got {samples}")
    fam = spec.family()
    params = family_run_params(spec, samples, seed)
    plants = fam.members(params)
    chunk = max(64, -(-len(plants) // 10)) if progress else 1000  # ~10 progress updates
    sc, accuracy = accurate_scenario(filters, fam.nominal, spec.simulation)
    res = simulate_batch(filters, fam.nominal, plants, sc, params,
                         executor=executor, chunk=chunk, progress=progress)
    return dataclasses.replace(res, accuracy=accuracy,
                               metrics=with_exact_stability(res.metrics, filters, fam.nominal,
                                                            plants))


def with_exact_stability(metrics: Mapping[str, np.ndarray], filters: LoopFilters,
                         nominal: DelayPlant, plants: Sequence[DelayPlant]) -> dict:
    """``metrics`` whose ``stable`` is also each member's exact-delay Nyquist verdict where
    ``filters`` carry the design's Q (:func:`~dobsyn.certificates.members_stable`): a loop
    whose growth is too slow for the horizon to show is unstable all the same (its
    ``diverged_at`` stays inf: it has not left its bound).  A run that has settled
    (``late_peak`` at most :data:`~dobsyn.scenario.SETTLED` of its peak, as the settling
    certificate judges) keeps its trajectory's verdict: a growing mode would have to start
    a thousand times below the response it grows in.

    Parameters
    ----------
    metrics : mapping of str to numpy.ndarray
        :func:`~dobsyn.simulation.metrics.run_metrics` arrays, one entry per member.
    filters : LoopFilters
        The loop simulated (its ``qfilter`` None: the trajectories' verdict alone).
    nominal : DelayPlant
        The nominal plant.
    plants : sequence of DelayPlant
        The members, in the order of the metrics.

    Returns
    -------
    dict
        The metrics, ``stable`` and-ed with the Nyquist verdict.
    """
    out = dict(metrics)
    stable = np.array(out["stable"], bool)
    open_ = np.flatnonzero(stable & ~(np.asarray(out["late_peak"])
                                      <= SETTLED * np.asarray(out["peak"])))
    if filters.qfilter is not None and open_.size:
        stable[open_] = members_stable(filters.qfilter, nominal, [plants[int(i)] for i in open_])
        out["stable"] = stable
    return out


def simulate(design: Any, samples: int | None = None, seed: int | None = None,
             executor: Executor | None = None, progress: bool = False) -> SimulationResult:
    """Simulate a :class:`~dobsyn.design.Design` over its family and scenario.

    Parameters
    ----------
    design : Design
        A design (from :func:`dobsyn.design` or :func:`dobsyn.load_design`).
    samples, seed, executor, progress
        As :func:`run_simulation`.

    Returns
    -------
    SimulationResult
        As :func:`run_simulation`.

    Examples
    --------
    The nominal, the four corners and three seeded draws of an H-infinity design's family,
    every one stable:

    >>> import control, dobsyn
    >>> d = dobsyn.design(dobsyn.Spec.from_tf(control.tf([1.0], [1.0, 1.0]), 0.5,
    ...                                       engine="hinf"))
    >>> r = dobsyn.simulate(d, samples=3)
    >>> r.y.shape[0], r.summary()["fraction_stable"]
    (8, 1.0)
    """
    return run_simulation(LoopFilters.from_design(design), design.spec, samples, seed,
                          executor, progress)


@dataclass(frozen=True)
class Settling:
    """The worst-case IAE of a loop judged to the end of its response
    (:func:`settled_worst_iae`, docs/method.md Eq. 25).

    Attributes
    ----------
    worst_iae : float
        ``max_p IAE_p`` over the whole settled horizon; inf when a run is not finite.
    horizon : float
        The horizon it was judged on (the scenario's, doubled while a run had not settled).
    late_fraction : float
        ``max_p late_peak_p / peak_p``: the largest ``|e|`` over the second half of the time
        after the first event, as a fraction of the run's peak (0 for a run without error).
    doublings : int
        How many times the horizon was doubled.
    judged : bool
        Whether settling applies to the scenario (:func:`dobsyn.scenario.settles`: no noise,
        steps and held arrays only); when False the horizon is the scenario's.
    exceeded : bool
        Whether the judgment stopped early because ``worst_iae`` on ``horizon`` already
        passed the bound it was asked about (``above`` of :func:`settled_worst_iae`): the
        settled figure is larger still, since an IAE only grows with the horizon.
    growing : bool
        Whether the judgment stopped because a run's error grows without bound: its peak,
        at the end of the horizon, rose :data:`GROWTH` fold over the last doubling (an
        unstable loop, which no longer horizon settles).
    iae : tuple of float
        Each member's IAE on ``horizon``, in the order simulated (empty when a run was not
        finite).
    """

    worst_iae: float
    horizon: float
    late_fraction: float
    doublings: int
    judged: bool
    exceeded: bool = False
    growing: bool = False
    iae: tuple[float, ...] = ()

    @property
    def settled(self) -> bool:
        """Every run within :data:`~dobsyn.scenario.SETTLED` of rest over the second half."""
        return (not self.judged) or self.late_fraction <= SETTLED


#: a run whose peak error, reached in the second half of the horizon, rises this many times
#: over one doubling grows without bound: a stable loop's error rises at most linearly once
#: its transient is over (twice the peak on twice the horizon), an unstable loop's
#: exponentially
GROWTH = 10.0


def _growing(m: Mapping[str, np.ndarray], before: np.ndarray | None) -> bool:
    """Whether a run's peak is at the end (its late peak) and :data:`GROWTH` times its peak
    on the shorter horizon ``before``."""
    if before is None:
        return False
    peak, late = np.asarray(m["peak"]), np.asarray(m["late_peak"])
    return bool(np.any((late >= peak) & (peak > GROWTH * before) & (before > 0)))


def late_fraction(metrics: Mapping[str, np.ndarray]) -> float:
    """``max late_peak / peak`` over the finite runs (0 for a run without error): the
    settling figure of :class:`Settling`.

    Parameters
    ----------
    metrics : mapping of str to numpy.ndarray
        :func:`~dobsyn.simulation.metrics.run_metrics` arrays (``peak``, ``late_peak``).

    Returns
    -------
    float
        The largest fraction; 0 when no run is finite.
    """
    peak, late = np.asarray(metrics["peak"]), np.asarray(metrics["late_peak"])
    ok = np.isfinite(peak) & np.isfinite(late)
    frac = np.where(ok & (peak > 0), late / np.where(peak > 0, peak, 1.0), 0.0)
    return float(np.max(frac, initial=0.0))


def horizons(scenario: Scenario, doublings: int = HORIZON_DOUBLINGS) -> list[Scenario]:
    """The horizons :func:`settled_worst_iae` may judge ``scenario`` on: it, then each
    :func:`~dobsyn.scenario.doubled` one that :func:`~dobsyn.scenario.next_horizon` allows
    (at most ``doublings``, within :data:`~dobsyn.scenario.SETTLE_STEPS` steps), in order.

    Parameters
    ----------
    scenario : Scenario
        The first horizon.
    doublings : int, optional
        The most times the horizon is doubled.

    Returns
    -------
    list of Scenario
        One entry for a scenario that does not settle (:func:`~dobsyn.scenario.settles`).
    """
    out = [scenario]
    while (nxt := next_horizon(out[-1], float("inf"), len(out) - 1)) is not None \
            and len(out) <= doublings:
        out.append(nxt)
    return out


def settled_worst_iae(filters: LoopFilters | QFilter, nominal: DelayPlant,
                      members: Sequence[DelayPlant], scenario: Scenario,
                      doublings: int = HORIZON_DOUBLINGS, start: int = 0,
                      above: float = float("inf")) -> Settling:
    """Worst IAE of ``y`` over ``members``, the horizon doubled (:func:`~dobsyn.scenario.
    doubled`) until on every member ``|e|`` over the second half of the time after the first
    event stays at or below :data:`~dobsyn.scenario.SETTLED` of its peak (docs/method.md
    Eq. 25): a loop whose error outlasts the window is judged on all of it, not on the part
    the window shows.  At most ``doublings`` times, and not past
    :data:`~dobsyn.scenario.SETTLE_STEPS` steps a run; a scenario that does not settle
    (noise, ramps, sines) is judged on its own horizon.

    A run on a horizon is the start of the run on a longer one (the same steps, the same
    signals), so the first run goes to the ``start``-th doubling at once and every shorter
    horizon is judged on its start: the result is the same for every ``start``, and a search
    that passes the doublings its last candidate needed (:func:`searching_worst_iae`) runs
    each candidate once instead of once per horizon.  An IAE only grows with the horizon, so
    a search that needs to know only whether a candidate beats ``above`` stops at the first
    horizon whose worst IAE passes it (``Settling.exceeded``).

    Parameters
    ----------
    filters : LoopFilters or QFilter
        The loop's filters; a Q filter alone is its DOB loop without a prefilter.
    nominal : DelayPlant
        The nominal plant (the reference response).
    members : sequence of DelayPlant
        The plants simulated.
    scenario : Scenario
        The first horizon, the step and the signals.
    doublings : int, optional
        The most times the horizon is doubled.
    start : int, optional
        The doublings of the first run (a guess; it changes the cost, not the result).
    above : float, optional
        Stop as soon as the worst IAE on a horizon passes this bound.

    Returns
    -------
    Settling
        The worst IAE, the horizon it was judged on and the late fraction there.
    """
    if isinstance(filters, QFilter):
        filters = LoopFilters.from_qfilter(filters)
    judged, chain = settles(scenario), horizons(scenario, doublings)
    judged_to = 0   # horizons before this one are judged (not settled, finite)
    before = None   # the members' peaks on the last horizon judged
    for last in range(min(max(start, 0), len(chain) - 1), len(chain)):
        longest = chain[last]
        n = members_per_run(longest)   # metrics only: a long run in groups that fit
        runs = [simulate_batch(filters, nominal, members[i:i + n], longest)
                for i in range(0, len(members), n)]
        for k in range(judged_to, last + 1):
            sc = chain[k]
            parts = [_upto(r, sc) for r in runs]
            m = {key: np.concatenate([p[key] for p in parts]) for key in ("iae", "peak",
                                                                           "late_peak")}
            if not np.all(np.isfinite(m["iae"])):
                return Settling(float("inf"), sc.t_final, float("inf"), k, judged)
            late, worst = late_fraction(m), float(np.max(m["iae"]))
            growing = judged and _growing(m, before)
            if k == len(chain) - 1 or late <= SETTLED or worst > above or growing:
                return Settling(worst, sc.t_final, late, k, judged,
                                exceeded=late > SETTLED and worst > above, growing=growing,
                                iae=tuple(float(v) for v in m["iae"]))
            before = np.asarray(m["peak"])
        judged_to = last + 1
    raise AssertionError("unreachable")


def _upto(res: SimulationResult, sc: Scenario) -> Mapping[str, np.ndarray]:
    """The metrics of ``res`` (a run on a horizon at least ``sc``'s) on ``sc``'s horizon."""
    if sc.steps + 1 == res.t.size:
        return res.metrics
    return run_metrics(res.t, res.y, res.y_target, res.u, sc.disturbance_start,
                       upto=sc.steps + 1)


#: members a search's bounded call judges a candidate on first (:func:`searching_settled`)
SCREENED = 3


def searching_settled(nominal: DelayPlant, members: Sequence[DelayPlant],
                      scenario: Scenario) -> Callable[..., Settling]:
    """:func:`settled_worst_iae` for a search over one loop's knobs: each call's first run
    goes to the horizon the previous call settled on (``start``), since neighboring
    candidates settle alike; the judgments are :func:`settled_worst_iae`'s.  A call
    ``judge(filters, above)`` may stop as soon as the worst IAE is known to pass ``above``
    and return a judgment whose ``worst_iae`` is a lower bound of it that passes ``above``
    (a scan that compares with its best so far needs no more).

    Such a call first judges the candidate on the :data:`SCREENED` members of the largest
    IAE in the last call that judged them all (the members that bind, alike for neighboring
    candidates): the worst IAE of a subset, on a horizon no longer than the whole family's
    settled one, is a lower bound of the family's, so when it passes ``above`` that is the
    answer; else every member is judged.  The decisions are those of judging every member.
    ``judge(filters, screened=True)`` returns the screened judgment alone, that lower bound
    (the whole family's before any call has judged them all).

    Parameters
    ----------
    nominal : DelayPlant
        The nominal plant.
    members : sequence of DelayPlant
        The plants simulated.
    scenario : Scenario
        The first horizon, the step and the signals.

    Returns
    -------
    callable
        ``judge(filters, above=inf, screened=False) -> Settling``.
    """
    last = 0
    binding: list[DelayPlant] = []   # the members of the largest IAE, last judged on all

    def judge(filters: LoopFilters | QFilter, above: float = float("inf"),
              screened: bool = False) -> Settling:
        nonlocal last, binding
        if isinstance(filters, QFilter):
            filters = LoopFilters.from_qfilter(filters)
        if (screened or np.isfinite(above)) and binding:
            s = settled_worst_iae(filters, nominal, binding, scenario, start=last, above=above)
            if screened or s.worst_iae > above:
                return s
        s = settled_worst_iae(filters, nominal, members, scenario, start=last, above=above)
        last = s.doublings
        if len(s.iae) == len(members) > 2 * SCREENED:
            binding = [members[i] for i in np.argsort(s.iae)[::-1][:SCREENED]]
        return s
    return judge


def searching_worst_iae(nominal: DelayPlant, members: Sequence[DelayPlant],
                        scenario: Scenario) -> Callable[..., float]:
    """:func:`worst_iae` for a search over one loop's knobs: the ``worst_iae`` of
    :func:`searching_settled`'s judgments (a bounded call may return a lower bound that
    passes its bound).

    Parameters
    ----------
    nominal : DelayPlant
        The nominal plant.
    members : sequence of DelayPlant
        The plants simulated.
    scenario : Scenario
        The first horizon, the step and the signals.

    Returns
    -------
    callable
        ``cost(filters, above=inf) -> float``.
    """
    judge = searching_settled(nominal, members, scenario)

    def cost(filters: LoopFilters | QFilter, above: float = float("inf")) -> float:
        return judge(filters, above).worst_iae
    return cost


def worst_iae(filters: LoopFilters | QFilter, nominal: DelayPlant,
              members: Sequence[DelayPlant], scenario: Scenario) -> float:
    """Worst IAE of ``y`` over ``members``, judged to the end of the response
    (:func:`settled_worst_iae`: the horizon doubled until every run has settled); inf when
    one is not finite.  Stability is not judged here (an exact-delay Nyquist decides it).
    The cost every tuned method and the default design are ranked by.

    Parameters
    ----------
    filters : LoopFilters or QFilter
        The loop's filters; a Q filter alone is its DOB loop without a prefilter.
    nominal : DelayPlant
        The nominal plant (the reference response).
    members : sequence of DelayPlant
        The plants simulated.
    scenario : Scenario
        The first horizon, the step and the signals.

    Returns
    -------
    float
        ``max_p IAE_p``, inf when any run is not finite.
    """
    return settled_worst_iae(filters, nominal, members, scenario).worst_iae
