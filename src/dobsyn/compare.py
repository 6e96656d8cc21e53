"""Side-by-side comparison of the H-infinity DOB with the baselines on the same family.

Every method is simulated on the same members (nominal, corners, seeded draws) and the same
``[simulation]`` scenario.  Rows: ``dobsyn`` (the design given, ``"default": true``), the
source's H-infinity design ``hinf_dob``, the convex bandwidth optimum ``convex_dob``, and the
baselines, each fixed form tuned (baselines.tune) to the user's limits: RS target, noise-gain
bound and sensitivity peak ``ms``.  The RS margin of every row is measured the same way,
``max_w max_p |Delta_p| |T|`` over the design's verification members.  Trade-off curves sweep
each method's knob: the noise-gain bound of the two designs, the allpass lam, the PID tau_c,
each point giving (noise gain, worst-case IAE).
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from . import baselines as bl
from .errors import InfeasibleError
from .loop import LoopFilters
from .objective import tuning_cost
from .progress import progress_bar, ticker
from .reduction import unstable_first_order
from .scenario import HORIZON_DOUBLINGS, next_horizon
from .search import SCAN_POINTS
from .simulation import (
    Accuracy,
    SimulationResult,
    accurate_scenario,
    family_run_params,
    late_fraction,
    simulate_thinned,
)
from .threads import one_blas_thread
from .units import rate

if TYPE_CHECKING:
    import pandas as pd

    from .design_result import Design
    from .plant import DelayPlant
    from .scenario import Scenario

__all__ = ["Comparison", "MethodRow", "compare", "markdown_table", "markdown_rows",
           "table_cells", "html_table", "BASELINES", "best_baseline", "ranked", "tuning_text"]

#: the methods engineers use today, each tuned at its best to the user's limits (the source's
#: H-infinity design and the convex optimum are dobsyn's own engines, not baselines)
BASELINES = ("pid", "simc_pid", "fsp", "allpass_dob", "conventional_dob")


@dataclass(frozen=True)
class MethodRow(Mapping):
    """One method of the comparison: its limit figures (:class:`dobsyn.baselines.Method`)
    and what its simulation over the members gave (None where it was not simulated).

    A read-only mapping with the keys of comparison.json's ``methods`` entries, so
    ``row.worst_iae`` and ``row["worst_iae"]`` are the same figure.

    Attributes
    ----------
    name : str
        The method's name.
    default : bool
        The design dobsyn gives by default.
    tuning : dict
        Its knobs.
    internally_stable : bool
        As :class:`dobsyn.baselines.Method`.
    robust_stability_margin : float or None
        Its RS figure.
    noise_gain : float or None
        ``max_w |u/n|``.
    sensitivity_peak : float or None
        ``max_w |S|``.
    note : str
        Why it was not simulated, or a remark.
    worst_iae : float or None
        Worst IAE over the stable members.
    mean_iae : float or None
        Mean IAE over the stable members.
    nominal_iae : float or None
        The nominal member's IAE.
    worst_peak : float or None
        Worst peak deviation after the disturbance.
    control_rms : float or None
        Mean over the members of the command's RMS.
    fraction_stable : float or None
        Stable members / members.
    """

    name: str
    default: bool
    tuning: dict
    internally_stable: bool
    robust_stability_margin: float | None
    noise_gain: float | None
    sensitivity_peak: float | None
    note: str
    worst_iae: float | None = None
    mean_iae: float | None = None
    nominal_iae: float | None = None
    worst_peak: float | None = None
    control_rms: float | None = None
    fraction_stable: float | None = None

    def __getitem__(self, key: str) -> Any:
        if key not in _ROW_KEYS:
            raise KeyError(key)
        return getattr(self, key)

    def __iter__(self) -> Iterator[str]:
        return iter(_ROW_KEYS)

    def __len__(self) -> int:
        return len(_ROW_KEYS)

    def to_dict(self) -> dict:
        """The comparison.json entry."""
        return {k: getattr(self, k) for k in _ROW_KEYS}

    def __repr__(self) -> str:
        figures = ", ".join(f"{k}={getattr(self, k):.4g}" for k in
                            ("worst_iae", "noise_gain", "robust_stability_margin")
                            if getattr(self, k) is not None)
        return f"MethodRow({self.name!r}{', default' if self.default else ''}, {figures})"


_ROW_KEYS = tuple(f.name for f in dataclasses.fields(MethodRow))


@dataclass(frozen=True)
class Comparison:
    """Every method's row, fronts and simulations on the design's family (:func:`compare`).

    Attributes
    ----------
    methods : list[MethodRow]
        One row per method, dobsyn's first.
    tradeoff : dict[str, list[dict]]
        Name -> [{knob, noise_gain, worst_iae}].
    results : dict[str, SimulationResult]
        Name -> simulation (not serialized).
    rs_margin : float
        The RS target every method was tuned to.
    noise_limit : float
        The noise-gain bound.
    optimality_gap : dict or None
        H-infinity against the convex optimum.
    accuracy : Accuracy or None
        The step every method was simulated at.

    Examples
    --------
    :func:`compare` makes one; its rows read as a table, a DataFrame or one by one.  Two
    rows written by hand here (a comparison tunes every baseline, which takes seconds):

    >>> from dobsyn.compare import Comparison, MethodRow, best_baseline
    >>> rows = [MethodRow("dobsyn", True, {"engine": "hinf"}, True, 1.0, 10.0, 1.6, "",
    ...                   worst_iae=0.32),
    ...         MethodRow("pid", False, {"kp": 0.8, "ki": 0.5}, True, 1.0, 9.0, 1.7, "",
    ...                   worst_iae=0.61)]
    >>> c = Comparison(rows, tradeoff={}, results={}, rs_margin=1.0, noise_limit=10.0)
    >>> c.methods[1]
    MethodRow('pid', worst_iae=0.61, noise_gain=9, robust_stability_margin=1)
    >>> best, ratio = best_baseline(c.methods)
    >>> best.name, round(ratio, 3)
    ('pid', 0.525)
    >>> c.to_frame()["worst_iae"].to_dict()
    {'dobsyn': 0.32, 'pid': 0.61}
    """

    methods: list[MethodRow]
    tradeoff: dict[str, list[dict]]
    results: dict[str, SimulationResult]
    rs_margin: float
    noise_limit: float
    optimality_gap: dict | None = None
    accuracy: Accuracy | None = None

    def _repr_html_(self) -> str:
        """The comparison table, best worst-case IAE first, the default row marked, and how
        it compares with the best baseline, for notebooks."""
        import html
        best, ratio = best_baseline(self.methods)
        line = ("" if ratio is None or best is None else
                f"<p>default design's worst-case IAE / best baseline "
                f"({html.escape(best['name'])}): {ratio:.3f}</p>")
        return line + html_table(table_cells(self.methods))

    def to_frame(self) -> pd.DataFrame:
        """The methods as a pandas DataFrame indexed by name, best worst-case IAE first: the
        columns of comparison.json's ``methods`` entries, the tuning as text.

        Returns
        -------
        pandas.DataFrame
            One row per method.
        """
        import pandas as pd
        rows = [dict(m.to_dict(), tuning=tuning_text(m.tuning)) for m in ranked(self.methods)]
        return pd.DataFrame(rows).set_index("name")

    def __str__(self) -> str:
        """The comparison table as text (:func:`table_cells`)."""
        import pandas as pd
        cells = table_cells(self.methods)
        return pd.DataFrame(cells[1:], columns=cells[0]).to_string(index=False)

    def to_dict(self) -> dict:
        """comparison.json's content."""
        return {"rs_margin": self.rs_margin, "noise_limit": self.noise_limit,
                "accuracy": None if self.accuracy is None else self.accuracy.to_dict(),
                "methods": [m.to_dict() for m in self.methods], "tradeoff": self.tradeoff,
                "optimality_gap": self.optimality_gap}


def _metrics(m: bl.Method, res: SimulationResult | None) -> MethodRow:
    row = MethodRow(**m.to_dict())
    if res is None:
        return row
    s = res.summary()
    return dataclasses.replace(row, worst_iae=s["worst_iae"], mean_iae=s["mean_iae"],
                               nominal_iae=s["nominal_iae"], worst_peak=s["worst_peak"],
                               control_rms=float(np.mean(res.metrics["u_rms"])),
                               fraction_stable=s["fraction_stable"])


def _engine_design(design: Design, engine: str) -> tuple[Design | None, str]:
    """The design of ``engine`` on the same spec (limits, family): ``design`` itself when it
    was made by that engine, else a new one.  Returns (design, "") or (None, why not)."""
    from .design import design as redesign
    spec = design.spec
    if spec.design.engine == engine or (engine == "hinf" and design.engine == "hinf"
                                        and not spec.design.fixed):
        return design, ""   # engine "best" chose the H-infinity design: the same Q
    try:
        return redesign(dataclasses.replace(spec, design=dataclasses.replace(
            spec.design, engine=engine, objective="bandwidth"))), ""
    except (InfeasibleError, ValueError, ArithmeticError) as e:   # solver failures too
        return None, f"{engine} engine failed: {' '.join(str(e).split())[:200]}"


def optimality_gap(hinf: Design, convex: Design) -> dict:
    """Bandwidths (|1 - Q'| = 1/sqrt 2) of the H-infinity design and the convex optimum."""
    hb = hinf.certificates.disturbance_bandwidth
    cb = convex.certificates.disturbance_bandwidth
    return {"hinf_bandwidth": hb, "convex_bandwidth": cb,
            "ratio": cb / hb if hb and cb else None,
            "statement": f"H-infinity bandwidth {hb:.3g} {rate(hinf.time_unit)}, convex optimum "
                         f"{cb:.3g} {rate(hinf.time_unit)} at "
                         f"the same RS target ({hinf.spec.design.rs_target:g}) and noise gain "
                         f"({hinf.spec.design.noise_gain:g}); the convex RS constraint holds on "
                         f"the {convex.certificates.family_members_checked} sampled members, the "
                         "H-infinity one on the fitted W_T"}


def _detuned_simc(plant: DelayPlant, env: np.ndarray, scale: float, tau_c: float) -> bl.Method:
    """SIMC at ``tau_c`` with its integral time times ``scale``, uncertified (a tuning step)."""
    return bl.simc_pid(plant, tau_c, env, None, scale)


def _scan(plant: DelayPlant) -> int:
    """Knobs a tuning scans when its bracket's top fails: on an unstable plant the limits
    hold on a window of knobs (:func:`~dobsyn.search.smallest_passing`), elsewhere above one."""
    return SCAN_POINTS if plant.unstable_poles.size else 0


MAX_TI_SCALE = 64   #: longest SIMC integral time tried on an unstable plant, x 4 (tau_c + theta)


def _pid_baselines(plant: DelayPlant, env: np.ndarray, members: Sequence[DelayPlant],
                   limits: bl.Limits, cost: Callable[..., float],
                   iterations: int = bl.OPTIMIZER_ITERATIONS) -> tuple[bl.Method, bl.Method]:
    """``simc_pid`` (the SIMC rules at their best admissible tau_c) and ``pid`` (optimized
    from it, :func:`dobsyn.baselines.optimal_pid`)."""
    if plant.unstable_poles.size and unstable_first_order(plant) is None:
        why = "SIMC's rules are defined for one real unstable pole"
        return (bl.failed_method("simc_pid", why),
                bl.failed_method("pid", f"no admissible start: {why}"))
    rules = bl.simc_rules(plant, 1.0)
    # a delay-free first-order plant has theta = 0: tau_c then scales with the lag
    ref = max(rules["theta"], 1e-2 * (rules["tau1"] if np.isfinite(rules["tau1"])
                                      else rules["tau_D"]))   # an integrator: its lag
    scale = 1.0
    scan = _scan(plant)
    simc, ok = bl.tune(lambda tc: bl.simc_pid(plant, tc, env, None), 1e-3 * ref, 1e3 * ref,
                       limits, cost, scan=scan)
    while not ok and plant.unstable_poles.size and scale < MAX_TI_SCALE:
        # an unstable plant: SIMC's tau_I = 4 (tau_c + theta) may hold no limit; a longer one
        # (less phase lag at crossover) is the detuning the literature applies
        scale *= 2
        simc, ok = bl.tune(functools.partial(_detuned_simc, plant, env, scale), 1e-3 * ref,
                           1e3 * ref, limits, cost, scan=scan)
    simc = bl.simc_pid(plant, simc.tuning["tau_c"], env, members, scale)
    if not ok or not simc.internally_stable:
        why = simc.note if ok else f"no tau_c meets {limits.statement()}"
        start = bl.unstable_pid_start(plant, env, limits) if plant.unstable_poles.size else None
        pid = (bl.failed_method("pid", f"no admissible start: {why}") if start is None else
               bl.optimal_pid(plant, start, env, members, limits, cost, iterations)[0])
        return bl.failed_method("simc_pid", why), pid
    return simc, bl.optimal_pid(plant, simc, env, members, limits, cost, iterations)[0]


def _baselines(design: Design, members: Sequence[DelayPlant], env: np.ndarray,
               limits: bl.Limits, cost: Callable[..., float],
               tick: Callable[[str], None] = lambda what: None) -> list[bl.Method]:
    """The fixed-form, PID and FSP baselines, each tuned to the user's limits on the same
    RS measure and to the least worst-case IAE (:func:`dobsyn.objective.tuning_cost`);
    ``tick(name)`` after each."""
    plant, f = design.plant, design.prefilter.f
    lam_lo, lam_hi = 1e-3 / plant.fastest_scale, 1e4 / plant.fastest_scale
    out = []
    for make in (lambda lam: bl.conventional_dob(plant, lam, env, f),
                 lambda lam: bl.allpass_dob(plant, lam, env, f)):
        m, ok = bl.tune(make, lam_lo, lam_hi, limits, cost, scan=_scan(plant))
        if not ok and m.internally_stable:   # not simulated: it would break a limit
            m = bl.failed_method(m.name, f"no lam meets {limits.statement()}")
        out.append(m)
        tick(m.name)
    out.append(bl.no_dob(plant, f))
    out += _pid_baselines(plant, env, members, limits, cost)
    tick("pid")
    out.append(bl.optimal_fsp(plant, env, limits, cost)[0])
    tick("fsp")
    return out


@one_blas_thread
def compare(design: Design, samples: int | None = None, seed: int | None = None,
            tradeoff: bool = True, progress: bool = False) -> Comparison:
    """Run every method of :data:`dobsyn.baselines.METHOD_NAMES` on the design's family.

    Every baseline is tuned to the design's limits (RS target on the members, noise gain,
    sensitivity peak) for the least worst-case IAE of the objective scenario, then every
    admissible method is simulated on the same members (nominal, corners, seeded draws) and
    the ``[simulation]`` scenario (docs/method.md section 12).

    Parameters
    ----------
    design : Design
        The default design (its spec, family and limits).
    samples : int, optional
        Seeded draws besides the nominal and corners (default ``[simulation] samples``).
    seed : int, optional
        Seed of the draws.
    tradeoff : bool, optional
        Also compute each method's front at :data:`FRONT_NOISE` x the noise bound.
    progress : bool, optional
        Show a progress bar (:mod:`dobsyn.progress`).

    Returns
    -------
    Comparison
        Rows (:class:`MethodRow`), fronts, simulations and the optimality gap.

    Examples
    --------
    Every method tuned to the design's limits on the same members; the rows come sorted,
    the default design marked:

    >>> import control, dobsyn
    >>> from dobsyn.compare import compare
    >>> d = dobsyn.design(dobsyn.Spec.from_tf(control.tf([1.0], [1.0, 1.0]), 0.5,
    ...                                       engine="hinf"))
    >>> c = compare(d, samples=1, tradeoff=False)
    >>> {"dobsyn", "pid", "fsp", "simc_pid"} <= {m.name for m in c.methods}
    True
    >>> [m.name for m in c.methods if m.default]
    ['dobsyn']
    """
    from .spec import verification_members

    spec = design.spec
    fam = spec.family()
    params = family_run_params(spec, samples, seed)
    members = fam.members(params)
    d = spec.design
    limits = bl.Limits(d.rs_target, d.noise_gain, d.ms)
    cost = tuning_cost(spec)
    # one robustness measure for every row: the members' envelope max_p |Delta_p|
    env = bl.member_envelope(design.plant, verification_members(spec))
    steps = 2 + 4 + len(bl.METHOD_NAMES) + (len(FRONTS) if tradeoff else 0)
    with progress_bar(steps, "compare", progress) as bar:
        return _compare(design, params, members, limits, cost, env, tradeoff, ticker(bar))


#: the methods with a front, in the order they are computed
FRONTS = ("dobsyn", "hinf_dob", "allpass_dob", "pid", "fsp")


def _said_past(m: bl.Method, limits: bl.Limits) -> bl.Method:
    """An engine's own design is simulated as its engine made it; a limit it passes is said
    in its note."""
    past = limits.exceeded(m)
    if not (m.internally_stable and past):
        return m
    return dataclasses.replace(m, note="not held to your limits by its engine: "
                               + "; ".join(past))


def _compare(design: Design, params: list[dict], members: list[DelayPlant], limits: bl.Limits,
             cost: Callable[..., float], env: np.ndarray, tradeoff: bool,
             tick: Callable[[str], None]) -> Comparison:
    """:func:`compare` once its members, limits, cost and envelope are set; ``tick(what)``
    after each step."""
    spec = design.spec
    fam = spec.family()
    # one step for every method: the default design's, halved until the tolerance holds
    sc, accuracy = accurate_scenario(LoopFilters.from_design(design), fam.nominal,
                                     spec.simulation)
    seed_design, seed_failure = _engine_design(design, "hinf")
    tick("hinf_dob")
    convex, convex_failure = _engine_design(design, "convex")
    tick("convex_dob")
    methods = [bl.hinf_method(design, "dobsyn", env, default=True),
               bl.hinf_method(seed_design, "hinf_dob", env) if seed_design is not None
               else bl.failed_method("hinf_dob", seed_failure),
               bl.hinf_method(convex, "convex_dob", env) if convex is not None
               else bl.failed_method("convex_dob", convex_failure)]
    methods = [_said_past(m, limits) for m in methods]
    methods += _baselines(design, members, env, limits, cost, tick)
    results, sc = _settled_runs(methods, fam.nominal, members, sc, params, tick)
    rows = [_metrics(m, results.get(m.name)) for m in methods]

    def sim(m: bl.Method) -> SimulationResult:
        return simulate_thinned(m.filters, fam.nominal, members, sc, params)
    curves = (_fronts(design, seed_design, methods, rows, env, members, limits, cost, sim, tick)
              if tradeoff else {})
    return Comparison(rows, curves, results, limits.rs_target, limits.noise_gain,
                      optimality_gap(seed_design, convex)
                      if convex is not None and seed_design is not None else None, accuracy)


def _settled_runs(methods: Sequence[bl.Method], nominal: DelayPlant,
                  members: Sequence[DelayPlant], sc: Scenario, params: list[dict],
                  tick: Callable[[str], None]) -> tuple[dict, Any]:
    """Every internally stable method on the same members and one horizon, in groups within
    the memory budget (figures need no more than FIGURE_POINTS samples of each run); the
    horizon doubled for all while one method's error has not settled on a stable run
    (docs/method.md Eq. 25), where dobsyn chose it.  A method that does not reject a step
    load (``no_dob``: its error keeps the plant's offset) settles on no horizon and does not
    set it.  Returns (name -> result, scenario)."""
    rests = {m.name for m in methods if m.rejects_steps}
    for k in range(HORIZON_DOUBLINGS + 1):
        results = {}
        for m in methods:
            if m.internally_stable:
                results[m.name] = simulate_thinned(m.filters, nominal, members, sc, params)
            if k == 0:
                tick(f"simulated {m.name}")
        late = max((late_fraction({key: r.metrics[key][r.metrics["stable"]]
                                   for key in ("peak", "late_peak")})
                    for name, r in results.items() if name in rests), default=0.0)
        nxt = None if sc.horizon_reason == "given" else next_horizon(sc, late, k)
        if nxt is None:
            break
        sc = nxt
    return results, sc


FRONT_NOISE = (0.5, 2.0)   #: the fronts' noise-gain bounds, as multiples of the user's
FRONT_ITERATIONS = 60      #: optimizer evaluations per front point of ``pid`` and ``fsp``


def _fronts(design: Design, seed_design: Design | None, methods: Sequence[bl.Method],
            rows: Sequence[MethodRow], env: np.ndarray, members: Sequence[DelayPlant],
            limits: bl.Limits, cost: Callable[..., float],
            sim: Callable[[bl.Method], SimulationResult],
            tick: Callable[[str], None] = lambda what: None) -> dict[str, list[dict]]:
    """Each method's front: its worst IAE (same members, same scenario) when tuned at the
    noise-gain bounds :data:`FRONT_NOISE` x the user's, the RS target and ms unchanged.
    The default design's front re-runs the engine that made it (not every candidate)."""
    from .design import design as redesign
    def worst(m: bl.Method) -> float:
        return sim(m).summary()["worst_iae"]
    by_name = {m.name: (m, r) for m, r in zip(methods, rows, strict=False)}
    curves: dict[str, list[dict]] = {}

    def front(name: str, at_limit: Callable[[bl.Limits], bl.Method]) -> None:
        m, row = by_name[name]
        if not m.internally_stable:
            return
        pts = [{"knob": limits.noise_gain, "noise_gain": m.noise_gain,
                "worst_iae": row["worst_iae"]}]
        for k in FRONT_NOISE:
            lim = dataclasses.replace(limits, noise_gain=limits.noise_gain * k)
            try:
                mk = at_limit(lim)
            except InfeasibleError:
                continue
            if lim.met(mk) and mk.internally_stable:
                pts.append({"knob": lim.noise_gain, "noise_gain": mk.noise_gain,
                            "worst_iae": worst(mk)})
        curves[name] = sorted(pts, key=lambda p: p["noise_gain"])

    def engine_at(base: Design, name: str) -> Callable[[bl.Limits], bl.Method]:
        d = base.spec.design
        engine = base.engine
        if engine == "fsp":   # engine "best" chose the predictor: its front is the FSP's
            return lambda lim: dataclasses.replace(
                bl.optimal_fsp(base.plant, env, lim, cost, FRONT_ITERATIONS)[0], name=name)
        objective = "iae" if engine == "convex" and d.engine == "best" else d.objective

        def at(lim: bl.Limits) -> bl.Method:
            sp = dataclasses.replace(base.spec, design=dataclasses.replace(
                d, noise_gain=lim.noise_gain, engine=engine, objective=objective))
            return bl.hinf_method(redesign(sp), name, env)
        return at

    plant, f = design.plant, design.prefilter.f
    lam = by_name["allpass_dob"][0].tuning.get("lam", 1.0)
    tuned_at = {   # name -> (the method tuned at given limits), one entry per FRONTS name
        "dobsyn": engine_at(design, "dobsyn"),
        # engine "best" chose the H-infinity design: its front is the dobsyn one
        "hinf_dob": (engine_at(seed_design, "hinf_dob")
                     if seed_design is not None and seed_design is not design else None),
        "allpass_dob": lambda lim: bl.tune(lambda x: bl.allpass_dob(plant, x, env, f),
                                           lam / 100, lam * 100, lim, cost,
                                           scan=_scan(plant))[0],
        "pid": lambda lim: _pid_baselines(plant, env, members, lim, cost, FRONT_ITERATIONS)[1],
        "fsp": lambda lim: bl.optimal_fsp(plant, env, lim, cost, FRONT_ITERATIONS)[0],
    }
    for name in FRONTS:
        at_limit = tuned_at[name]
        if at_limit is not None:
            front(name, at_limit)
        tick(f"front {name}")
    return curves


def _fmt(x: float | bool | None, spec: str = ".4g") -> str:
    if x is None:
        return "-"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if np.isnan(x):
        return "-"
    return format(x, spec) if np.isfinite(x) else "inf"


def best_baseline(methods: Sequence[Mapping]) -> tuple[Mapping | None, float | None]:
    """The baseline (:data:`BASELINES`) with the least worst-case IAE, and the default
    design's worst-case IAE over it.

    Parameters
    ----------
    methods : sequence of mapping
        :class:`MethodRow` objects or the entries of a comparison.json.

    Returns
    -------
    best : mapping or None
        The best simulated baseline row (None when no baseline was simulated).
    ratio : float or None
        The default row's worst-case IAE over ``best``'s (None when either is missing).
    """
    rows = {m["name"]: m for m in methods}
    base = [rows[b] for b in BASELINES if b in rows and rows[b]["worst_iae"] is not None]
    best = min(base, key=lambda m: m["worst_iae"]) if base else None
    ours = rows["dobsyn"]["worst_iae"] if "dobsyn" in rows else None
    return best, (ours / best["worst_iae"] if best is not None and ours is not None else None)


def ranked(methods: Sequence) -> list:
    """The methods, best worst-case IAE first, the unsimulated ones last.

    Parameters
    ----------
    methods : sequence of mapping
        :class:`MethodRow` objects or the entries of a comparison.json.

    Returns
    -------
    list
        The same rows, sorted.
    """
    return sorted(methods, key=lambda m: (m["worst_iae"] is None, m["worst_iae"] or 0.0))


def tuning_text(tuning: Mapping) -> str:
    """A method's knobs as ``k=v, ...`` (floats to three figures).

    Parameters
    ----------
    tuning : mapping
        Knob -> value.

    Returns
    -------
    str
        The text.
    """
    return ", ".join(f"{k}={_fmt(v, '.3g') if isinstance(v, float) else v}"
                     for k, v in tuning.items())


def table_cells(methods: Sequence[Mapping]) -> list[list[str]]:
    """The comparison table as cells: the header, then one row per method, best worst-case
    IAE first (unsimulated methods last); the default design's name ends in "(default)".

    Parameters
    ----------
    methods : sequence of mapping
        :class:`MethodRow` objects or the entries of a comparison.json.

    Returns
    -------
    list of list of str
        The header row and the method rows.
    """
    head = ["method", "internally stable", "RS margin", "noise gain", "Ms", "worst IAE",
            "mean IAE", "worst peak", "control RMS", "tuning", "note"]
    rows = [head]
    for m in ranked(methods):
        tuning = tuning_text(m["tuning"])
        rows.append([m["name"] + (" (default)" if m.get("default") else ""),
                     _fmt(m["internally_stable"]), _fmt(m["robust_stability_margin"], ".3f"),
                     _fmt(m["noise_gain"], ".3g"), _fmt(m.get("sensitivity_peak"), ".3g"),
                     _fmt(m["worst_iae"]), _fmt(m["mean_iae"]), _fmt(m["worst_peak"]),
                     _fmt(m["control_rms"]), tuning, m["note"]])
    return rows


def html_table(cells: list[list[str]]) -> str:
    """Rows of cells as an HTML table (in a horizontally scrolling box), the first row the
    header, a row whose first cell ends in "(default)" marked ``class="default"``.

    Parameters
    ----------
    cells : list of list of str
        :func:`table_cells` or any header-first rows.

    Returns
    -------
    str
        The HTML, cells escaped.
    """
    import html
    out = []
    for i, row in enumerate(cells):
        tag = "th" if i == 0 else "td"
        cls = ' class="default"' if i and row[0].endswith("(default)") else ""
        out.append(f"<tr{cls}>" + "".join(f"<{tag}>{html.escape(c)}</{tag}>" for c in row)
                   + "</tr>")
    return '<div class="scroll"><table>' + "".join(out) + "</table></div>"


def markdown_rows(methods: Sequence[Mapping], columns: Sequence[str] | None = None
                  ) -> list[str]:
    """:func:`table_cells` as Markdown table lines (header, separator, one per method).

    Parameters
    ----------
    methods : sequence of mapping
        :class:`MethodRow` objects or the entries of a comparison.json.
    columns : sequence of str, optional
        The header names to keep, in this order (default every column).

    Returns
    -------
    list of str
        Header, separator and one line per method.
    """
    cells = table_cells(methods)
    keep = [cells[0].index(c) for c in columns] if columns else range(len(cells[0]))
    def line(row: Sequence[str]) -> str:
        return "| " + " | ".join(row[i].replace("|", "\\|") for i in keep) + " |"
    return [line(cells[0]), "|" + "---|" * len(keep)] + [line(r) for r in cells[1:]]


def markdown_table(c: Comparison) -> str:
    """The comparison as a Markdown table, best worst-case IAE first among simulated methods.

    Parameters
    ----------
    c : Comparison
        The comparison.

    Returns
    -------
    str
        The table, newline-terminated.
    """
    return "\n".join(markdown_rows(c.methods)) + "\n"
