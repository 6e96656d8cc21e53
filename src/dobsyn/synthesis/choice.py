"""Engine "best": the candidates (H-infinity, fixed form, FSP, convex IAE optimum), each
made under the user's limits, and the choice of the one with the least worst-case IAE over
the family (docs/method.md sections 3, 11-13).

The candidates run concurrently (:data:`CANDIDATE_THREADS`); each is ranked on
:func:`~dobsyn.objective.objective_scenario` and held to the limits on the verification
members by :func:`meets_limits`.
"""

from __future__ import annotations

import dataclasses
import threading
from collections.abc import Callable, Sequence
from functools import partial
from typing import Any

import control
import numpy as np

from ..errors import InfeasibleError
from ..family import envelope, with_measured_points
from ..helper import UNAVAILABLE, helper, started_helper
from ..loop import QFilter
from ..lti import characteristic_band, frequency_grid
from ..objective import objective_scenario, tuning_cost, tuning_step
from ..options import LIMIT_TOL, MS_TOL, OPTIMIZER_MARGIN, DesignSpec
from ..plant import DelayPlant
from ..progress import Stopwatch
from ..search import least_cost_upward, limit_slack, optimize
from ..simulation import Settling, searching_settled
from ..spec import Spec
from ..threads import thread_limit
from .convex import AUTO_BASIS, ConvexResult, convex_dob
from .fixed import (
    LIMIT_GRID_POINTS,
    FixedResult,
    admissible,
    fixed_form,
    lead_form,
    limit_figures,
    smallest_admissible_lam,
)
from .fsp import FspResult, best_fsp
from .hinf import hinf_dob

__all__ = ["best_candidate", "best_fixed_form", "convex_candidate", "fsp_candidate",
           "meets_limits", "limit_grid", "start_helper", "CANDIDATE_THREADS",
           "LARGER_BASIS_WITHIN", "LEAD_ITERATIONS"]

LEAD_ITERATIONS = 60  #: COBYLA evaluations per run of the lead-lag refinement
#: engine "best" tries the next basis size only while the convex optimum is within this
#: factor of the best other candidate's worst-case IAE
LARGER_BASIS_WITHIN = 1.25


def convex_candidate(spec: Spec, plant: DelayPlant, members: Sequence[DelayPlant],
                     objective: str, basis_size: int | None = None) -> ConvexResult:
    """The convex engine (docs/method.md section 11) on ``spec``'s options with
    ``objective`` and ``basis_size``, its "iae" objective on :func:`objective_scenario`.

    Parameters
    ----------
    spec : Spec
        The configuration (its design options).
    plant : DelayPlant
        The nominal plant.
    members : sequence of DelayPlant
        The members its robust-stability constraint holds on.
    objective : str
        "iae" or "bandwidth" (:attr:`~dobsyn.options.DesignSpec.objective`).
    basis_size : int, optional
        Laguerre functions; default the spec's.

    Returns
    -------
    ConvexResult
        The optimum and its solver record.
    """
    opts = dataclasses.replace(spec.design, objective=objective)
    if basis_size is not None:
        opts = dataclasses.replace(opts, basis_size=basis_size)
    return convex_dob(plant, members, opts, scenario=objective_scenario(spec),
                      time_unit=spec.time_unit)


def best_fixed_form(spec: Spec, plant: DelayPlant, fitted_on: list[DelayPlant],
                    members: list[DelayPlant],
                    judge: Callable[..., Settling] | None = None) -> FixedResult:
    """Engine "fixed": ``A/(lam s + 1)^rho`` with the least worst-case IAE over ``fitted_on``
    in :func:`objective_scenario`, scanned upward from the fastest lam whose limit figures on
    ``members`` meet every limit (docs/method.md section 12); then the same with a lead-lag
    (:func:`~dobsyn.synthesis.fixed.lead_form`), its three time constants optimized from
    that lam for the tuning cost under the same limits (COBYLA,
    :func:`~dobsyn.search.optimize`), the lag kept at or above the tuning step (a faster
    one is resolved by no step of the tuning simulation, and the optimizer would exploit
    that error); the better of the two on the objective.

    Parameters
    ----------
    spec : Spec
        The configuration (limits, objective scenario).
    plant : DelayPlant
        The nominal plant.
    fitted_on : list of DelayPlant
        The members the IAE is taken over (nominal, corners, draws).
    members : list of DelayPlant
        The verification members the limits are held on.
    judge : callable, optional
        ``judge(qf, above, screened)``, the objective's judgment over ``fitted_on``
        (:func:`~dobsyn.simulation.searching_settled`); the engine chooser passes its own,
        which remembers each Q's, so the winner of the scan is not simulated again.  The
        scan compares the screened judgments (the members that bind) and confirms the least
        on every member (:func:`~dobsyn.search.least_cost_upward`'s ``bound``).

    Returns
    -------
    FixedResult
        The form with the least worst-case IAE, with its lead-lag when that is better.
    """
    d = spec.design
    search = judge or searching_settled(plant, fitted_on, objective_scenario(spec))
    def objective(f: FixedResult, above: float = np.inf) -> float:
        return search(f.qfilter, above).worst_iae
    f0 = smallest_admissible_lam(plant, members, d.rs_target, d.noise_gain, d.ms)
    best, best_cost = least_cost_upward(
        lambda lam: fixed_form(plant, lam, members), objective, f0.lam, f0,
        ok=lambda f: admissible(f, d.rs_target, d.noise_gain, d.ms),
        bound=lambda f: search(f.qfilter, screened=True).worst_iae)
    if plant.relative_degree < 1:   # Q biproper: no lead-lag keeps the relative degree
        return best
    w, env = limit_grid(plant, members)
    step = tuning_step(spec)
    def make(k: np.ndarray) -> FixedResult:
        return lead_form(plant, k[0], k[1], k[2], members, w, env)
    # a margin under each limit: COBYLA ends on the active one, checked here on a grid and
    # by the certificates on a refined one
    def slack(f: FixedResult) -> np.ndarray:
        assert f.lead is not None   # lead_form's
        return np.append(_slack(d, [f.rs_margin, f.noise_gain, f.sensitivity_peak])
                                    - OPTIMIZER_MARGIN, np.log(f.lead[1] / step))
    tuned = tuning_cost(spec)
    start = max(step, 0.5 * best.lam)   # R = 1: the plain form, admissible
    lead, _ = optimize(make, np.log([best.lam, start, start]), slack, lambda f: tuned(f.qfilter),
                       iterations=LEAD_ITERATIONS)
    return lead if lead.lead is not None and objective(lead) < best_cost else best


def limit_grid(plant: DelayPlant, members: Sequence[DelayPlant]
               ) -> tuple[np.ndarray, np.ndarray]:
    """The grid of the knob searches' limit checks and the members' envelope on it (once:
    the knobs move Q, not the members).

    Parameters
    ----------
    plant : DelayPlant
        The nominal plant (its characteristic band).
    members : sequence of DelayPlant
        The verification members (their measured frequencies join the grid).

    Returns
    -------
    w : numpy.ndarray
        Frequencies, rad per unit of the model's time.
    env : numpy.ndarray
        ``max_p |Delta_p(jw)|`` on ``w``.
    """
    w = with_measured_points(frequency_grid(characteristic_band(plant), LIMIT_GRID_POINTS),
                             members)
    return w, envelope(plant, members, w)


def _slack(d: DesignSpec, figures: Sequence[float]) -> np.ndarray:
    """``log(limit/figure)`` of (RS margin, noise gain, sensitivity peak), >= 0 when admissible."""
    return limit_slack(figures, [d.rs_target, d.noise_gain, d.ms])


def meets_limits(plant: DelayPlant, qf: QFilter, members: Sequence[DelayPlant],
                 d: DesignSpec) -> tuple[bool, dict]:
    """The default engine's test of a candidate: on every verification member
    ``max_w |Delta_p Q'| <= rs_target`` and ``||Q Pn^-1|| <= noise_gain`` (within
    :data:`~dobsyn.options.LIMIT_TOL`), and ``max_w |1 - Q'| <= ms`` (within
    :data:`~dobsyn.options.MS_TOL`), the figures of
    :func:`~dobsyn.synthesis.fixed.limit_figures`.

    Parameters
    ----------
    plant : DelayPlant
        The nominal plant.
    qf : QFilter
        The candidate.
    members : sequence of DelayPlant
        The verification members.
    d : DesignSpec
        The limits.

    Returns
    -------
    ok : bool
        Whether every limit holds.
    figures : dict
        ``{"rs_margin", "noise_gain", "sensitivity_peak"}``.
    """
    r = limit_figures(plant, qf, members)
    ok = (r["rs_margin"] <= d.rs_target * (1 + LIMIT_TOL)
          and r["noise_gain"] <= d.noise_gain * (1 + LIMIT_TOL)
          and r["sensitivity_peak"] <= d.ms * (1 + MS_TOL))
    return ok, r


#: threads the default design's candidates run on: the simulator's kernels and Clarabel
#: release the GIL, the rest takes turns (measured on the process example: the candidates
#: in 3.3 s on two threads against 3.9 s one after another, 2.5 s with one thread's jobs in
#: the helper process)
CANDIDATE_THREADS = 2


def _caught(job: Callable[[], Any], failures: tuple = (InfeasibleError,)
            ) -> tuple[Any, str | None]:
    """``(job(), None)``, or ``(None, why)`` when the candidate cannot be made: it raised
    one of ``failures`` (infeasible; for a convex program also its solver's numerical
    failure, a missing candidate rather than a failed design)."""
    try:
        return job(), None
    except failures as e:
        return None, str(e)


def _concurrently(jobs: dict[str, tuple], clock: Stopwatch,
                  elsewhere: Sequence[str] = ()) -> dict[str, tuple[Any, str | None]]:
    """Every job of ``jobs`` (name -> (callable, failures)) :func:`_caught`, on
    :data:`CANDIDATE_THREADS` threads (at most :func:`~dobsyn.threads.thread_limit`; in this
    thread when that is one), taken in order (the longest first), each timed on ``clock``
    under its name; each is deterministic and independent of the others, so the results are
    those of running them one after another.

    With two threads, the :mod:`~dobsyn.helper` process (:func:`start_helper`) takes the
    jobs named in ``elsewhere`` (picklable ones) in turn with one thread of this process,
    which waits for it to be ready while such a job is left and runs any the helper
    cannot."""
    from concurrent.futures import ThreadPoolExecutor

    threads = clock.threads = thread_limit(CANDIDATE_THREADS)

    def timed(name: str, job: Callable[[], Any], *failures: tuple) -> tuple[Any, str | None]:
        with clock(name):
            return _caught(job, *failures)
    if threads == 1:   # one after another, in this thread
        return {name: timed(name, *job) for name, job in jobs.items()}
    aide = started_helper()
    waiting, taking = list(jobs), threading.Lock()

    def ready() -> bool:   # the helper, once a job it may take is left
        while aide is not None and aide.process.poll() is None:
            with taking:
                if not any(n in elsewhere for n in waiting):
                    return False
            if aide.ready(wait=0.05):
                return True
        return False

    def take(remote: bool) -> str | None:
        with taking:
            name = next((n for n in waiting if not remote or n in elsewhere), None)
            if name is not None:
                waiting.remove(name)
            return name

    def work(remote: bool) -> dict[str, tuple[Any, str | None]]:
        done: dict[str, tuple[Any, str | None]] = {}
        if remote and not ready():
            return done   # every job taken, or the helper gone: this thread's part is done
        while (name := take(remote)) is not None:
            with clock(name):
                out: Any = (aide.run(partial(_caught, *jobs[name])) if remote and aide is not None
                       else UNAVAILABLE)
                done[name] = _caught(*jobs[name]) if out is UNAVAILABLE else out
        return done
    sides = [False] * (threads - 1 if aide else threads) + ([True] if aide else [])
    with ThreadPoolExecutor(len(sides), thread_name_prefix="dobsyn-candidate") as pool:
        parts = [pool.submit(work, remote) for remote in sides]
        done = {name: r for part in parts for name, r in part.result().items()}
    return {name: done[name] for name in jobs}


def start_helper() -> None:
    """Start this process's :mod:`~dobsyn.helper` (when a design may use two threads and
    none runs), so that it imports its modules while the design fits W_T; the first
    design's candidates then use it too."""
    if thread_limit(CANDIDATE_THREADS) > 1:
        helper((__name__,))


def fsp_candidate(spec: Spec, plant: DelayPlant,
                  members: Sequence[DelayPlant]) -> FspResult | None:
    """The FSP candidate of engine "best": its two time constants optimized for the tuning
    cost under the limits on ``members`` (:func:`~dobsyn.synthesis.fsp.best_fsp`).

    Parameters
    ----------
    spec : Spec
        The configuration (limits, tuning cost).
    plant : DelayPlant
        The nominal plant.
    members : sequence of DelayPlant
        The verification members the limits are held on.

    Returns
    -------
    FspResult or None
        The tuned predictor; None for a plant without delay or relative degree (no
        predictor to make).

    Raises
    ------
    InfeasibleError
        When no start of the search meets the limits.
    """
    if plant.relative_degree < 1 or plant.delay_free:
        return None
    d = spec.design
    w, env = limit_grid(plant, members)

    def slack(r: FspResult) -> np.ndarray:
        f = limit_figures(plant, r.qfilter, members, w, env)
        return _slack(d, [f["rs_margin"], f["noise_gain"], f["sensitivity_peak"]]) \
            - OPTIMIZER_MARGIN
    tuned = tuning_cost(spec)
    fsp, _ = best_fsp(plant, slack, lambda r, above=np.inf: tuned(r.qfilter, above))
    if fsp is None:
        raise InfeasibleError("no filter time constants on the start grid meet the limits")
    return fsp


def _better_basis(convex: list, cost: Callable[..., float],
                  admissible: Callable[[QFilter], tuple[bool, dict]]) -> Any:
    """Of the convex optima on each basis size, the admissible one of least cost, else the
    one of least cost (the first on a tie); a later one is judged only against the best so
    far (``cost(q, above)`` may stop once it passes it: a nominal optimum on more functions
    can be far worse on the family, and proving how much worse costs the longest runs of
    the design)."""
    best = convex[0]
    for r in convex[1:]:
        ok, best_ok = admissible(r.qfilter)[0], admissible(best.qfilter)[0]
        if (ok and not best_ok) or (ok == best_ok and
                                    cost(r.qfilter, cost(best.qfilter)) < cost(best.qfilter)):
            best = r
    return best


def _remembered(judge: Callable[..., Settling]) -> tuple[Callable[..., Settling], dict]:
    """``judge(qf, above, screened)`` (:func:`~dobsyn.simulation.searching_settled`) computed
    once a Q: each candidate, and the fixed form's scan winner, simulated once (a bounded
    judgment, above ``above``, and a screened one are not kept).  Returns the judge and the
    judgments kept, ``id(Q) -> (Q, Settling)`` (Q kept so that its id is not reused)."""
    seen: dict[int, tuple[QFilter, Settling]] = {}

    def judged(qf: QFilter, above: float = np.inf, screened: bool = False) -> Settling:
        if id(qf) not in seen:
            s = judge(qf, above, screened)
            if screened or s.worst_iae > above:
                return s
            seen[id(qf)] = (qf, s)
        return seen[id(qf)][1]
    return judged, seen


def best_candidate(spec: Spec, plant: DelayPlant, w_t: control.TransferFunction,
                   fitted_on: list[DelayPlant], members: list[DelayPlant],
                   tick: Callable[[str], None] = lambda what: None,
                   unstepped: dict[str, Any] | None = None,
                   clock: Stopwatch | None = None,
                   settled: dict[str, Settling] | None = None) -> tuple[Any, dict]:
    """Engine "best": the least worst-case IAE over the fitted members (nominal, corners,
    draws) in :func:`objective_scenario` among the candidates that keep, on every
    verification member, ``|Delta_p Q'| <= rs_target``, ``|Q Pn^-1| <= noise_gain`` and
    ``|1 - Q'| <= ms``:

    * ``hinf``: the source's H-infinity design (docs/method.md section 3);
    * ``fixed``: ``A/(lam s + 1)^rho`` from the fastest admissible lam upward in steps of
      :data:`~dobsyn.search.KNOB_STEP`, the best of the scan (docs/method.md section 12);
    * ``fsp``: the filtered Smith predictor, which is a DOB (docs/method.md section 12, Eq.
      20), its two time constants optimized for the same cost under the same limits;
    * ``convex_iae``: the nominal-IAE optimum of the convex engine (section 11), on each
      basis size of "auto" (:data:`~dobsyn.synthesis.convex.AUTO_BASIS`), the better one; the
      larger basis only while the smaller one's optimum is within
      :data:`LARGER_BASIS_WITHIN` of the best other candidate.

    So the result is never worse, on this measure, than the best fixed form or the
    H-infinity design under the same limits.

    Parameters
    ----------
    spec : Spec
        The configuration.
    plant : DelayPlant
        The nominal plant.
    w_t : control.TransferFunction
        The uncertainty weight of the H-infinity candidate.
    fitted_on : list of DelayPlant
        The members the worst-case IAE is taken over.
    members : list of DelayPlant
        The verification members the limits are held on.
    tick : callable, optional
        ``tick(what)`` after each candidate (a progress bar).
    unstepped : dict, optional
        Holds (or receives) the H-infinity and convex candidates of a design of the same
        spec at a coarser time step: the first does not depend on the step, and the convex
        program's IAE grid is a whole multiple of the coarser step, so of the finer one
        (:meth:`~dobsyn.synthesis.convex._ConvexProgram.iae_grid`).
    clock : Stopwatch, optional
        Receives each candidate's seconds (on its own thread), the candidates' together
        and the choice's.
    settled : dict, optional
        Receives, under ``"chosen"``, the chosen Q's judgment to the end of its response
        (the design's settling certificate: the same Q, members and scenario).

    Returns
    -------
    result : SynthesisResult
        The chosen candidate's engine record.
    selection : dict
        ``objective``, ``objective_value``, ``chosen``, ``members``, ``candidates`` (one
        row per candidate: feasibility, worst IAE, limit figures, Q's order, a note) and
        ``statement``.

    Raises
    ------
    InfeasibleError
        When no candidate meets every limit.
    """
    clock = clock or Stopwatch()
    d = spec.design
    judged, seen = _remembered(searching_settled(plant, fitted_on, objective_scenario(spec)))

    def cost(qf: QFilter, above: float = np.inf) -> float:
        with clock("choice"):
            return judged(qf, above).worst_iae
    cands: list[tuple[str, Any]] = []   # (engine, its result: every one has .qfilter)

    checked: dict[int, tuple] = {}   # id(Q) -> (Q, meets_limits): each candidate once

    def admissible(qf: QFilter) -> tuple[bool, dict]:
        if id(qf) not in checked:
            with clock("choice"):
                checked[id(qf)] = (qf, meets_limits(plant, qf, members, d))
        return checked[id(qf)][1]

    sizes = AUTO_BASIS if d.basis_size is None else (d.basis_size,)
    solver = (InfeasibleError, ValueError, ArithmeticError)
    unstepped = {} if unstepped is None else unstepped
    # the larger bases' optima on a spare thread too: whether one is needed is known only
    # when the others are judged, and one after another it ran alone on one core (nearly
    # every suite plant solves both); unneeded, it is not used
    ahead = {f"convex_iae {n}": n for n in sizes[1:] if f"convex_iae {n}" not in unstepped} \
        if thread_limit(CANDIDATE_THREADS) > 1 else {}
    with clock("candidates"):
        done = _concurrently({   # the longest first; all but the first travel
            "fixed": (partial(best_fixed_form, spec, plant, fitted_on, members, judged),),
            **{name: (partial(convex_candidate, spec, plant, members, "iae", n), solver)
               for name, n in ahead.items()},
            "fsp": (partial(fsp_candidate, spec, plant, members),),
            **({} if f"convex_iae {sizes[0]}" in unstepped else {"convex_iae": (
                partial(convex_candidate, spec, plant, members, "iae", sizes[0]), solver)}),
            **({} if "hinf" in unstepped else {"hinf": (
                partial(hinf_dob, plant, w_t, d, spec.time_unit),)})},
            clock, elsewhere=("fsp", "convex_iae", "hinf", *ahead))
    unstepped.update({name: done.pop(name) for name in ahead})
    done["hinf"] = unstepped.setdefault("hinf", done.get("hinf"))
    notes: list[dict[str, Any]] = []
    for name in ("hinf", "fixed", "fsp"):
        res, why = done[name]
        if why is not None:
            notes.append({"name": name, "feasible": False, "note": why})
        elif res is not None:   # None: no predictor for this plant
            cands.append((name, res))
        tick(name)
    others = [cost(r.qfilter) for _, r in cands if admissible(r.qfilter)[0]]
    first, why = unstepped.setdefault(f"convex_iae {sizes[0]}", done.get("convex_iae"))
    convex: list[ConvexResult] = [] if first is None else [first]
    tick(f"convex_iae ({sizes[0]} functions)")
    for n in sizes[1:]:
        # a larger basis costs several solves: worth it only while the convex optimum is in
        # the running (the nominal optimum on more functions is not always better on the family)
        if convex and others and cost(convex[-1].qfilter) > LARGER_BASIS_WITHIN * min(others):
            break
        if f"convex_iae {n}" not in unstepped:
            with clock("convex_iae"):
                unstepped[f"convex_iae {n}"] = _caught(
                    partial(convex_candidate, spec, plant, members, "iae", n), solver)
        res, why = unstepped[f"convex_iae {n}"]
        convex += [] if res is None else [res]
        tick(f"convex_iae ({n} functions)")
    if convex:
        cands.append(("convex_iae", _better_basis(convex, cost, admissible)))
    else:
        notes.append({"name": "convex_iae", "feasible": False,
                      "note": " ".join((why or "").split())[:200]})
    table, chosen = list(notes), None
    for name, res in cands:
        ok, fig = admissible(res.qfilter)
        value = cost(res.qfilter)
        miss = [k for k, v, b in (("rs_target", fig["rs_margin"], d.rs_target),
                                  ("noise_gain", fig["noise_gain"], d.noise_gain),
                                  ("ms", fig["sensitivity_peak"], d.ms)) if v > b * (1 + MS_TOL)]
        note = ("misses " + ", ".join(miss)) if miss else (
            "" if np.isfinite(value) else "a member's IAE is not finite")
        table.append({"name": name, "feasible": ok, "worst_iae": value, **fig,
                      "q_order": res.qfilter.order, "note": note})
        if ok and np.isfinite(value) and (chosen is None or value < chosen[2]):
            chosen = (name, res, value)
    if chosen is None:
        raise InfeasibleError("no candidate meets every limit: " + "; ".join(
            f"{t['name']}: {t['note']}" for t in table))
    name, res, value = chosen
    if settled is not None:
        settled["chosen"] = seen[id(res.qfilter)][1]
    rest = [t for t in table if t["name"] != name and t.get("worst_iae") is not None]
    statement = f"{name} (worst-case IAE {value:.4g}" + "".join(
        f", {t['name']} {t['worst_iae']:.4g}" + ("" if t["feasible"] else " (misses a limit)")
        for t in rest) + ")"
    return res, {"objective": "worst_iae", "objective_value": value, "chosen": name,
                 "members": len(fitted_on), "candidates": table, "statement": statement}

