"""The design pipeline and its result.

    Spec -> PlantFamily -> W_T (given, or fitted to the exact-delay envelope)
         -> Q (engine "best": the H-infinity, fixed-form and convex-IAE candidates, the one
            with the least worst-case IAE over the family within every limit; or one engine)
         -> IMC prefilter -> certificates

``design(spec)`` returns a frozen :class:`Design`; ``Design.to_dict()`` is its design.json
document, written and read back by :mod:`dobsyn.designfile`.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import control
import numpy as np

from .certificates import Certificates, certify
from .config import Spec, verification_members
from .designfile import design_document, read_design, spec_fingerprint
from .errors import InfeasibleError
from .family import PlantFamily, deltas, envelope, radii, with_measured_points
from .loop import LoopFilters, QFilter
from .lti import characteristic_band, frequency_grid
from .options import LIMIT_TOL, MS_TOL, OPTIMIZER_MARGIN, DesignSpec
from .plant import DelayPlant
from .prefilter import Prefilter, imc_prefilter
from .progress import progress_bar, ticker
from .scenario import SETTLED, settled_horizon
from .search import least_cost_upward, limit_slack, optimize
from .simulation import (
    Settling,
    accurate_scenario,
    estimate_error,
    searching_worst_iae,
    settled_worst_iae,
)
from .synthesis import SynthesisResult
from .synthesis.convex import AUTO_BASIS, ConvexResult, convex_dob
from .synthesis.fixed import (
    LIMIT_GRID_POINTS,
    FixedResult,
    fixed_form,
    lead_form,
    limit_figures,
    smallest_admissible_lam,
)
from .synthesis.fsp import best_fsp
from .synthesis.hinf import hinf_dob, order_limit
from .threads import one_blas_thread
from .weights import WeightFit, fit_uncertainty_weight, performance_weight

__all__ = ["Design", "Bound", "verdict_html", "design", "load_design",
           "uncertainty_weight", "meets_limits"]

FIT_POINTS, CHECK_POINTS = 300, 3000
ACTIVE = 0.95          #: a limit counts as active when the design reaches this fraction of it
LIMIT_WORDS_POINTS = 2000   #: frequency points :meth:`Design.limit_reasons` locates limits on


_WEIGHTS: dict = {}   # (family fingerprint, samples, seed, order) -> WeightFit


def _fitted_weight(spec: Spec, family: PlantFamily, fitted_on: list[DelayPlant]) -> WeightFit:
    """:func:`uncertainty_weight` of the spec's family, fitted once per family: a comparison
    redesigns the same family with other engines and noise bounds (the fit is deterministic,
    and a WeightFit is frozen)."""
    key = (spec_fingerprint(spec), spec.samples, spec.seed, spec.weight_order)
    if key not in _WEIGHTS:
        if len(_WEIGHTS) >= 32:
            _WEIGHTS.clear()
        _WEIGHTS[key] = uncertainty_weight(family, spec.weight_order, fitted_on)
    return _WEIGHTS[key]


def uncertainty_weight(family: PlantFamily, max_order: int = 4,
                       members: list[DelayPlant] | None = None) -> WeightFit:
    """Fit ``W_T`` over ``max_p |Delta_p(jw)|`` (exact delays) of every family member.

    Fitted on a 300-point grid, checked (and the gain raised if needed) on a
    3000-point grid over the same band (docs/method.md section 3).  ``members`` defaults to
    the family's nominal, corners and samples.

    Parameters
    ----------
    family : PlantFamily
        The plant family.
    max_order : int, optional
        Largest order of W_T tried.
    members : list of DelayPlant, optional
        The members the envelope is taken over.

    Returns
    -------
    WeightFit
        The fitted ``W_T`` and its fit figures.
    """
    members = family.members() if members is None else members
    band = characteristic_band(family.nominal)
    w, wd = (with_measured_points(frequency_grid(band, n), members)
             for n in (FIT_POINTS, CHECK_POINTS))
    plant = family.nominal
    return fit_uncertainty_weight(w, envelope(plant, members, w), wd,
                                  envelope(plant, members, wd), max_order)


@dataclass(frozen=True)
class Bound:
    """One limit of the user's and the figure a design is certified by against it.

    Attributes
    ----------
    name : str
        The limit's configuration key: ``rs_target``, ``noise_gain`` or ``ms``.
    figure : str
        What is measured, e.g. ``"||W_T Q||"`` or ``"family worst |Delta_p Q'| over 69
        members"``.
    value : float or None
        The figure (None when it cannot be computed: ``||W_T Q||`` of an unstable Q).
    limit : float
        The limit it must not exceed.
    tol : float
        Relative tolerance of the comparison (0: exact).
    """

    name: str
    figure: str
    value: float | None
    limit: float
    tol: float = 0.0

    @property
    def held(self) -> bool:
        """True when the figure is at or below the limit (within ``tol``)."""
        return self.value is not None and self.value <= self.limit * (1 + self.tol)

    def failure(self) -> str:
        """One line saying which figure exceeds which limit."""
        return f"{self.figure} = {_fmt(self.value)} > {self.name} {self.limit:.4g}"

    def statement(self) -> str:
        """``figure = value (name limit)``, for summaries and reports."""
        return f"{self.figure} = {_fmt(self.value)} ({self.name} {self.limit:.4g})"


def verdict_html(lines: list[str], passed: bool) -> str:
    """Verdict lines (:meth:`Design.verdict`, or the report's longer list) as the
    ``<section id="verdict">`` of the report and the notebook view: the first line as its
    heading, the others as a list, a green or red rule by ``passed``; styled inline, so it
    reads the same without the report's stylesheet.

    Parameters
    ----------
    lines : list of str
        The certification line first, then one line per finding.
    passed : bool
        Whether the design is certified.

    Returns
    -------
    str
        The HTML, text escaped.
    """
    import html
    color = "#1a7f37" if passed else "#b42318"
    items = "".join(f"<li>{html.escape(x)}</li>" for x in lines[1:])
    return (f'<section id="verdict" style="border-left:6px solid {color}">'
            f'<h2>{html.escape(lines[0])}</h2><ul>{items}</ul></section>')


@dataclass(frozen=True)
class Design:
    """A certified DOB design (see :func:`design`) and how it was made.

    Attributes
    ----------
    spec : Spec
        The problem it was designed for.
    plant : DelayPlant
        The nominal plant.
    qfilter : QFilter
        Q and ``Q Pn^-1`` as exact factors.
    uncertainty_weight : control.TransferFunction
        ``W_T``, fitted over the members or given.
    weight_fit : WeightFit or None
        How ``W_T`` was fitted (None when given).
    performance_weight : control.TransferFunction
        ``W_S`` at the design's bandwidth.
    prefilter : Prefilter
        The IMC reference prefilter.
    certificates : Certificates
        Every certificate, computed on the exact-delay loop.
    synthesis : SynthesisResult
        The engine's record: HinfResult, ConvexResult, FixedResult, FspResult or
        StoredSynthesis.
    elapsed : float
        Seconds the design took.
    selection : dict or None
        Engine "best": the candidates and the choice.
    optimality : dict or None
        How far from the best possible (:func:`dobsyn.optimality.assess`), when assessed.
    stages : dict or None
        Where ``elapsed`` went (:class:`_Stopwatch`): ``passes`` (2 when a step chosen by
        dobsyn proved too coarse and the design ran again), ``threads`` (the candidates run
        concurrently), then seconds per stage (``W_T fit``, each candidate on its own
        thread, ``candidates`` together, ``choice``, ``certificates``, ``step check``,
        ``settling``), summed over the passes; None for a design read from a file.
    """

    spec: Spec
    plant: DelayPlant
    qfilter: QFilter
    uncertainty_weight: control.TransferFunction
    weight_fit: WeightFit | None
    performance_weight: control.TransferFunction
    prefilter: Prefilter
    certificates: Certificates
    synthesis: SynthesisResult
    elapsed: float
    selection: dict | None = field(default=None, compare=False)
    optimality: dict | None = field(default=None, compare=False)
    stages: dict | None = field(default=None, compare=False)

    @property
    def q(self) -> control.TransferFunction:
        """Delay-free Q; the loop uses ``Q e^{-taun s}``."""
        return self.qfilter.q

    @property
    def q_over_pn(self) -> control.TransferFunction:
        return self.qfilter.q_over_pn

    @property
    def engine(self) -> str:
        """The engine whose Q this is: "hinf", "convex", "fixed" (the allpass fixed form) or
        "fsp" (the filtered Smith predictor, chosen by engine "best"): the name its synthesis
        record carries (:data:`dobsyn.engines.ENGINES`)."""
        return self.synthesis.engine

    @property
    def members(self) -> list[DelayPlant]:
        """The members the design is certified on (:func:`verification_members`: seeded, so
        a design read back by :func:`load_design` has the same ones)."""
        return verification_members(self.spec)

    @property
    def on_members(self) -> bool:
        """True when robust stability is required of the members themselves (engines "best",
        "convex" and "fixed"); engine "hinf" requires ``||W_T Q|| <= rs_target``."""
        return self.spec.design.engine != "hinf"

    def bounds(self) -> tuple[Bound, ...]:
        """The user's limits this design is held to, each against the figure its engine is
        certified by: robust stability on the members themselves (``max_p |Delta_p Q'|``,
        engines "best", "convex", "fixed") or through the fitted weight (``||W_T Q||``, engine
        "hinf"; a fixed bandwidth or user W_S only needs it below 1); the noise gain; the
        sensitivity peak where the engine holds it ("best", "fixed").

        Returns
        -------
        tuple of Bound
            ``rs_target``, ``noise_gain`` and, where held, ``ms``.
        """
        c, d = self.certificates, self.spec.design
        rs = 1.0 if d.fixed else d.rs_target
        out = [Bound("rs_target", f"family worst |Delta_p Q'| over {c.family_members_checked} "
                     "members", c.family_worst_rs, rs) if self.on_members else
               Bound("rs_target", "||W_T Q||", c.robust_stability_margin, rs),
               Bound("noise_gain", "||Q Pn^-1||", c.noise_gain, d.noise_gain, LIMIT_TOL)]
        if d.engine in ("best", "fixed"):
            out.append(Bound("ms", "sensitivity peak max |1 - Q'|", c.sensitivity_peak, d.ms,
                             MS_TOL))
        return tuple(out)

    def failures(self) -> list[str]:
        """What does not hold: the structural certificates (stability and properness of Q and
        Q Pn^-1, Q(0) = 1, the exact-delay Nyquist of every member), each of :meth:`bounds`,
        and the settling of the error (:attr:`settling`).

        Returns
        -------
        list of str
            One line per failure; empty when the design is certified.
        """
        out = self.certificates.failures(rs_target=np.inf, noise_gain=np.inf)
        out += [b.failure() for b in self.bounds() if not b.held and b.value is not None]
        s = self.settling
        if not s.settled:
            out.append(f"not settled: |e| over the second half of {s.horizon:.4g} s reaches "
                       f"{s.late_fraction:.3g} of its peak on a member (limit {SETTLED:g})")
        return out

    @functools.cached_property
    def settling(self) -> Settling:
        """The settling certificate (docs/method.md Eq. 25): Q over the family's members in
        the objective scenario (:func:`objective_scenario`), the horizon doubled until on
        every member ``|e|`` over the second half of the time after the disturbance stays at
        or below :data:`~dobsyn.scenario.SETTLED` of its peak; the worst-case IAE over that
        whole horizon (the figure the candidates were ranked by).

        Returns
        -------
        Settling
            The worst IAE, the horizon, the late fraction and whether it settled.
        """
        return settled_worst_iae(self.qfilter, self.plant, self.spec.family().members(),
                                 objective_scenario(self.spec))

    def _settling_statement(self) -> str:
        s = self.settling
        if not s.judged:
            return "not judged (noise, a ramp or a sine in the scenario: the error never rests)"
        return (f"|e| <= {s.late_fraction:.2g} of its peak over the second half of "
                f"{s.horizon:.4g} s on every member (limit {SETTLED:g}"
                + (f"; the horizon doubled {s.doublings}x" if s.doublings else "") + ")"
                + ("" if s.settled else ": NOT settled"))

    def limits(self) -> list[str]:
        """The user's limits the design reaches (within 5 %: the convex engine keeps 3 % off):
        ``rs_target``, ``noise_gain``, ``ms``, ``max_order``; empty when none binds (then the
        engine's own structure, its weights, Pade order or fixed form, stopped it)."""
        c, d = self.certificates, self.spec.design
        # an H-infinity Q is stopped by its own RS figure ||W_T Q||, whatever chose it
        rs = c.robust_stability_margin if self.engine == "hinf" else c.family_worst_rs
        out = []
        if rs is not None and rs >= ACTIVE * d.rs_target:
            out.append("rs_target")
        if c.noise_gain >= ACTIVE * d.noise_gain:
            out.append("noise_gain")
        if c.sensitivity_peak >= ACTIVE * d.ms:
            out.append("ms")
        if self.qfilter.order >= order_limit(d.max_order) and d.max_order is not None:
            out.append("max_order")
        return out

    def limit_reasons(self) -> list[str]:
        """What holds the design back, in words: for each limit of :meth:`limits`, where it
        binds (frequency, members), recomputed from Q on the verification members.

        Returns
        -------
        list of str
            One sentence per active limit (empty when none binds).
        """
        d, c = self.spec.design, self.certificates
        w = frequency_grid(characteristic_band(self.plant), LIMIT_WORDS_POINTS)
        qp = self.qfilter.q_prime(w)
        out = []
        for lim in self.limits():
            if lim == "rs_target" and self.engine == "hinf":
                out.append(f"More bandwidth would break the RS target: ||W_T Q|| = "
                           f"{c.robust_stability_margin:.3g} of {d.rs_target:g} (W_T fitted over "
                           "the members' |Delta_p|)")
            elif lim == "rs_target":
                rs = (np.abs(deltas(self.plant, self.members, w))
                      + radii(self.plant, self.members, w)) * np.abs(qp)
                peaks = np.max(rs, axis=1)
                k = int(np.argmax(peaks))
                near = int(np.sum(peaks >= ACTIVE * d.rs_target))
                at = w[np.argmax(rs[k])]
                out.append(f"More bandwidth would break the RS target on {near} of "
                           f"{len(self.members)} members: |Delta_p Q'| reaches {peaks[k]:.3g} "
                           f"of {d.rs_target:g} (member {k}, at {at:.3g} rad/s)")
            elif lim == "noise_gain":
                g = np.abs(self.qfilter.q_over_pn_resp(w))
                out.append(f"More bandwidth would raise the noise gain above its bound: "
                           f"|Q Pn^-1| reaches {c.noise_gain:.3g} of {d.noise_gain:g} (from "
                           f"{w[np.argmax(g)]:.3g} rad/s up)")
            elif lim == "ms":
                sens = np.abs(1 - qp)
                out.append(f"A faster Q would raise the sensitivity peak above its bound: "
                           f"|1 - Q'| reaches {c.sensitivity_peak:.3g} of {d.ms:g} (at "
                           f"{w[np.argmax(sens)]:.3g} rad/s)")
            else:
                out.append(f"Q has the most states allowed ({self.qfilter.order}, "
                           "design.max_order): a higher order could do better")
        return out

    def limit_statement(self) -> str:
        """One line for the summary and design.json: what stops the design."""
        lim = self.limits()
        if lim:
            return "limited by " + ", ".join(lim)
        why = {"hinf": "the H-infinity weights and Pade order",
               "fixed": "the fixed form's time constants (their least IAE is inside the limits)",
               "convex": "the basis", "fsp": "the predictor's structure"}[self.engine]
        return f"no user limit active: stopped by {why}"

    def verdict(self) -> list[str]:
        """The answer first, in words: certified or not (members checked, exact-delay
        Nyquist, each of :meth:`bounds` against its limit), then what holds the design back.

        Returns
        -------
        list of str
            The certification line, one line per bound and for the settling of the error,
            what holds the design back
            (:meth:`limit_reasons`, or the limit statement when no limit binds), and how far
            from the best possible when assessed.
        """
        c = self.certificates
        fails = self.failures()
        head = (f"Certified on the exact-delay loop: {c.family_members_checked} members "
                "checked, Nyquist all stable" if not fails else
                "NOT certified: " + "; ".join(fails))
        marks = [("held" if b.held else "EXCEEDED") + ": " + b.statement() for b in self.bounds()]
        if self.settling.judged:   # the settling certificate, docs/method.md Eq. 25
            marks.append(("held" if self.settling.settled else "EXCEEDED") + ": the error "
                         "settles, " + self._settling_statement())
        why = self.limit_statement()
        best = [self.optimality["statement"]] if self.optimality else []
        reasons = self.limit_reasons() or [why[:1].upper() + why[1:]]   # "IAE" stays upper
        return [head, *marks, *reasons, *best]

    def _repr_html_(self) -> str:
        """The verdict and the summary, for notebooks."""
        import html
        return (verdict_html(self.verdict(), self.passed)
                + f"<pre>{html.escape(self.summary())}</pre>")

    @functools.cached_property
    def time_grid(self) -> dict:
        """How the runs are timed and why (design.json ``time_grid``): the scenario's dt and
        horizon with the rule that chose each ("given" when configured; docs/method.md
        section 9), the design objective's horizon and tuning step, and the step-doubling
        estimate (docs/method.md Eq. 22) of this Q's objective run at dt against the
        tolerance (met, or simulate and compare halve dt until it is).

        Returns
        -------
        dict
            ``dt``, ``dt_reason``, ``t_final``, ``horizon_reason``, ``objective_horizon``,
            ``tuning_step``, ``estimated_error``, ``tolerance``, ``met``, and the settling
            certificate (:attr:`settling`): ``settled_horizon``, ``late_fraction``,
            ``settle_limit``, ``settled`` (None when the scenario cannot settle).
        """
        sc, obj = self.spec.simulation, objective_scenario(self.spec)
        err = estimate_error(LoopFilters.from_design(self), self.plant, obj)
        s = self.settling
        return {"dt": sc.dt, "dt_reason": sc.dt_reason, "t_final": sc.t_final,
                "horizon_reason": sc.horizon_reason, "objective_horizon": obj.t_final,
                "tuning_step": tuning_step(self.spec), "estimated_error": err,
                "tolerance": sc.tolerance,
                "met": None if sc.tolerance is None else bool(err <= sc.tolerance),
                "settled_horizon": s.horizon, "late_fraction": s.late_fraction,
                "settle_limit": SETTLED, "settled": s.settled if s.judged else None}

    def _time_statement(self) -> str:
        g = self.time_grid
        tol = "" if g["tolerance"] is None else (
            f" (tolerance {g['tolerance']:g}" + ("" if g["met"] else
                                                  ", not met: simulations halve dt") + ")")
        return (f"dt {g['dt']:.3g} s ({g['dt_reason']}), horizon {g['t_final']:.4g} s "
                f"({g['horizon_reason']}); error estimate {g['estimated_error']:.2g}{tol}")

    @property
    def passed(self) -> bool:
        return not self.failures()

    def to_dict(self) -> dict:
        """The design.json document (:func:`dobsyn.designfile.design_document`)."""
        return design_document(self)

    def _robust_statement(self) -> str:
        """The RS figure the design is held to against the target, the other one beside it
        marked as information (a W_T bound is no target for a design made without one)."""
        c, rs = self.certificates, self.bounds()[0]
        if self.on_members:
            return (f"family worst |Delta_p Q'| = {c.family_worst_rs:.3g} over "
                    f"{c.family_members_checked} members (target {rs.limit:g}); ||W_T Q|| = "
                    f"{_fmt(c.robust_stability_margin)} (fitted W_T, not a bound of this design)")
        return (f"||W_T Q|| = {_fmt(c.robust_stability_margin)} (target {rs.limit:g}); family "
                f"worst |Delta_p Q'| = {c.family_worst_rs:.3g} over {c.family_members_checked} "
                "members")

    def summary(self) -> str:
        c = self.certificates
        lines = [
            f"plant      {self.plant.summary()}",
            f"family     {self.spec.uncertainty_description()}",
            f"Q          order {self.qfilter.order} "
            f"(R {self.qfilter.q_factors[2].den[0][0].size - 1} "
            f"of {self.synthesis.full_order}), "
            + {"hinf": lambda s: f"H-infinity, Pade order {s.pade_order}, gamma {s.gamma:.3g}",
               "convex": lambda s: f"convex engine ({s.objective} {s.objective_value:.4g}, "
                                   f"{s.solves} solves, no Pade, no W_T)",
               "fixed": lambda s: f"fixed form A/(lam s + 1)^rho, lam = {s.lam:.4g} s" + (
                   f", lead-lag (alpha s + 1)/(gamma s + 1), alpha = {s.lead[0]:.4g} s, "
                   f"gamma = {s.lead[1]:.4g} s" if s.lead else ""),
               "fsp": lambda s: "filtered Smith predictor, PI primary and filter (Gr = 1/(tf s"
                                " + 1)^rho)"
               }[self.engine](self.synthesis),
            *([f"chosen     {self.selection['statement']}"] if self.selection else []),
            f"limits     {self.limit_statement()}",
            f"bandwidth  {_fmt(c.disturbance_bandwidth)} rad/s (|1 - Q'| = 1/sqrt 2); "
            f"nominal recovered up to {_fmt(c.recovery_bandwidth)} rad/s",
            f"robust     {self._robust_statement()}, Nyquist "
            + ("all stable" if c.family_all_stable
               else f"FAILS for {list(c.family_unstable_members)}"),
            f"noise      ||Q Pn^-1|| = {c.noise_gain:.4g} "
            f"(bound {self.spec.design.noise_statement}); "
            f"peak |1 - Q'| = {c.sensitivity_peak:.3g}",
            f"steps      {self._time_statement()}",
            f"settled    {self._settling_statement()}",
            f"time       {self._stage_statement()}",
        ]
        return "\n".join(lines)


    def _stage_statement(self) -> str:
        """``elapsed``, then where it went (:attr:`stages`)."""
        st = dict(self.stages or {})
        passes, threads = st.pop("passes", 1), st.pop("threads", 1)
        together = "candidates" in st
        own = ", ".join(f"{k} {st.pop(k):.2f}" for k in _CANDIDATES if together and k in st)
        parts = [f"{k} {v:.2f}" + (f" on {threads} threads ({own})" if k == "candidates" else "")
                 for k, v in st.items()]
        again = "; 2 passes: the step was refined" if passes > 1 else ""
        return f"{self.elapsed:.2f} s" + (f" ({'; '.join(parts)}{again})" if parts else "")


#: the candidates' stage names (:attr:`Design.stages`)
_CANDIDATES = ("hinf", "fixed", "fsp", "convex_iae")


def _fmt(x) -> str:
    return "n/a" if x is None else f"{x:.4g}"


@one_blas_thread
def design(spec: Spec, progress: bool = False) -> Design:
    """Run the whole pipeline of this module's docstring; certificates included.

    Raises :class:`~dobsyn.errors.InfeasibleError` when no Q meets the limits (naming the
    one that stops it).  A fixed ``design.bandwidth`` or a user ``W_S`` is an H-infinity
    design as asked, and its certificates say whether it holds (``Design.failures()``).

    Parameters
    ----------
    spec : Spec
        The configuration (family, limits, engine, scenario).
    progress : bool, optional
        Show a progress bar over the candidates and the certificates (:mod:`dobsyn.progress`).

    Returns
    -------
    Design
        Q, the weights, the prefilter, the certificates and how the design was chosen.

    Raises
    ------
    InfeasibleError
        When no Q meets the limits.

    References
    ----------
    docs/method.md sections 3 and 13.

    Examples
    --------
    The source's H-infinity design of ``e^{-0.5 s}/(s + 1)`` with the assumed +-10 % gain and
    delay, certified on its members with exact delays:

    >>> import control, dobsyn
    >>> spec = dobsyn.Spec.from_tf(control.tf([1.0], [1.0, 1.0]), 0.5, engine="hinf")
    >>> d = dobsyn.design(spec)
    >>> d.engine, d.passed
    ('hinf', True)
    >>> bool(d.certificates.robust_stability_margin <= spec.design.rs_target)
    True
    """
    best = spec.design.engine == "best" and not spec.design.fixed
    steps = 3 + len(AUTO_BASIS) + 2 if best else 2   # candidates, the choice, certificates
    t0, clock = time.perf_counter(), _Stopwatch()
    unstepped: dict[str, Any] = {}   # the parts that do not depend on the time step
    with progress_bar(steps, "design", progress) as bar:
        out = _design(spec, ticker(bar), unstepped, clock)
    with clock("step check"):
        refined = _refined_step(out)
    if refined is not None:
        clock.passes += 1
        with progress_bar(steps, "design (finer step)", progress) as bar:
            out = _design(refined, ticker(bar), unstepped, clock)
    with clock("settling"):
        out = _settled_horizon(out)
    return dataclasses.replace(out, elapsed=time.perf_counter() - t0, stages=clock.record())


class _Stopwatch:
    """Seconds per stage of a design, summed over its passes (``with clock("name"): ...``);
    the stages of the summary's ``time`` line and design.json's ``stage_seconds``."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}
        self.passes = 1

    @contextlib.contextmanager
    def __call__(self, name: str):
        t0 = time.perf_counter()
        try:
            yield
        finally:   # a stage's own thread adds its own key: no two threads add to one
            self.seconds[name] = self.seconds.get(name, 0.0) + time.perf_counter() - t0

    def record(self) -> dict:
        """``{"passes": n, "threads": CANDIDATE_THREADS, **seconds}``."""
        return {"passes": self.passes, "threads": CANDIDATE_THREADS, **self.seconds}


def _settled_horizon(d: Design) -> Design:
    """``d`` with its scenario's horizon raised to the one its error settles on
    (:attr:`Design.settling`), where dobsyn chose the horizon: every later simulation of the
    design (simulate, compare, the report's figures) then runs to the end of its response."""
    sc, s = d.spec.simulation, d.settling
    if sc.horizon_reason == "given" or s.horizon <= sc.t_final:
        return d
    spec = dataclasses.replace(d.spec, simulation=dataclasses.replace(
        sc, t_final=s.horizon, horizon_reason=f"{sc.horizon_reason}; doubled to "
        f"{s.horizon:.4g} s, where this design's error settles"))
    out = dataclasses.replace(d, spec=spec)
    out.__dict__["settling"] = s   # the same Q, members and objective: already judged
    return out


def _refined_step(d: Design) -> Spec | None:
    """A step chosen by dobsyn (not configured) that the design's own objective run does not
    meet the tolerance at (its Q is faster than the plant's time scales): the spec with dt
    halved until it does (:func:`~dobsyn.simulation.accurate_scenario`), to design again at;
    None when the step holds or was given."""
    sc = d.spec.simulation
    if sc.dt_reason == "given" or d.time_grid["met"] is not False:
        return None
    fine, acc = accurate_scenario(LoopFilters.from_design(d), d.plant, objective_scenario(d.spec))
    why = (f"{sc.dt_reason}, halved {acc.halvings}x for this design's Q "
           f"(error {acc.estimated_error:.2g})")
    return dataclasses.replace(d.spec, simulation=dataclasses.replace(sc, dt=fine.dt,
                                                                      dt_reason=why))


def _design(spec: Spec, tick, unstepped: dict[str, Any],
            clock: _Stopwatch | None = None) -> Design:
    """:func:`design`; ``tick(what)`` after each candidate and the certificates.
    ``unstepped`` keeps what a design at another time step of the same spec reuses: the
    fitted W_T and the H-infinity candidate (frequency-domain computations; a step chosen
    by dobsyn that proves too coarse for the designed Q makes :func:`design` run again).
    ``clock`` receives each stage's seconds."""
    t0, clock = time.perf_counter(), clock or _Stopwatch()
    family = spec.family()
    plant = family.nominal
    fitted_on = family.members()
    fit = None
    if spec.weight is None:
        if "fit" not in unstepped:
            with clock("W_T fit"):
                unstepped["fit"] = _fitted_weight(spec, family, fitted_on)
        fit = unstepped["fit"]
        w_t = fit.weight
    else:
        w_t = spec.weight
    d = spec.design
    members = verification_members(spec, fitted_on)
    selection = None
    engine = "hinf" if (d.engine == "best" and d.fixed) else d.engine
    if engine == "best":
        res, selection = _best(spec, plant, w_t, fitted_on, members, tick, unstepped, clock)
    elif engine == "convex":
        with clock("convex"):
            res = _convex(spec, plant, members, d.objective)
    elif engine == "fixed":
        with clock("fixed"):
            res = best_fixed_form(spec, plant, fitted_on, members)
    else:
        if "hinf" not in unstepped:
            with clock("hinf"):
                unstepped["hinf"] = (hinf_dob(plant, w_t, d), None)
        res = unstepped["hinf"][0]
    tick(engine)
    # ||W_T Q|| is reported for every engine (one schema); which RS figure is required
    # depends on the engine (Design.on_members)
    with clock("certificates"):
        cert = certify(res.qfilter, family, w_t, members, gamma=res.gamma,
                       pade_order=res.pade_order, pade_error=res.pade_error)
    tick("certificates")
    pre = imc_prefilter(plant, spec.prefilter_lambda, cert.disturbance_bandwidth)
    # W_S at the engine's bandwidth, else the design's (else the band's edge: a Q whose
    # |1 - Q'| never reaches the bandwidth level fails its Q(0) = 1 certificate anyway)
    wb = next((b for b in (res.wb, cert.disturbance_bandwidth) if b is not None),
              characteristic_band(plant)[0])
    ws = (d.performance_weight if d.performance_weight is not None else
          performance_weight(wb, d.ms, d.es, d.disturbance_frequencies, d.peak))
    return Design(spec, plant, res.qfilter, w_t, fit, ws, pre, cert, res,
                  time.perf_counter() - t0, selection)


@one_blas_thread
def load_design(path, spec: Spec | None = None) -> Design:
    """The :class:`Design` stored in a design.json, without re-running the synthesis.

    Q is rebuilt from its stored factors (``Q = A Gr R``, A from the plant), W_T, W_S and the
    prefilter from their coefficients; the certificates are recomputed from that Q on the
    same members (a check of the stored design, seconds, not a synthesis).  The file is
    checked by :func:`~dobsyn.designfile.read_design` (schema, keys, spec fingerprint).  Raises
    :class:`InputError` naming what is missing or malformed.

    Parameters
    ----------
    path : str or pathlib.Path
        A design.json written by ``dobsyn design`` (or :meth:`Design.to_dict`).
    spec : Spec, optional
        The configuration it must match; default the one stored in the file.

    Returns
    -------
    Design
        The design, certificates recomputed.

    Raises
    ------
    InputError
        When the file is unreadable, malformed or made for another family.
    """
    st = read_design(path, spec)
    spec, syn = st.spec, st.synthesis
    family = spec.family()
    fit = (WeightFit(st.uncertainty_weight, st.weight_fit_order, float("nan"), float("nan"))
           if st.weight_fit_order is not None else None)
    cert = certify(st.qfilter, family, st.uncertainty_weight,
                   verification_members(spec, family.members()),
                   gamma=syn.gamma, pade_order=syn.pade_order, pade_error=syn.pade_error)
    return Design(spec, family.nominal, st.qfilter, st.uncertainty_weight, fit,
                  st.performance_weight, imc_prefilter(family.nominal, st.prefilter_lambda),
                  cert, syn, st.elapsed, st.selection, st.optimality)


def _convex(spec: Spec, plant, members, objective: str, basis_size=None):
    """The convex engine on ``spec``'s options with ``objective`` (and ``basis_size``, if
    given), its "iae" objective on :func:`objective_scenario`."""
    opts = dataclasses.replace(spec.design, objective=objective)
    if basis_size is not None:
        opts = dataclasses.replace(opts, basis_size=basis_size)
    return convex_dob(plant, members, opts, scenario=objective_scenario(spec))


def objective_scenario(spec: Spec):
    """What the default design is judged on: the configured disturbances (default a unit
    step at the plant input), continuous DOB, no reference, no noise, no saturation, over
    the horizon or at least :data:`~dobsyn.scenario.SETTLE` response times (docs/method.md
    Eq. 23) past the last
    disturbance event (a horizon that ends right after a step would reward a slow Q)."""
    sc = spec.simulation
    plant = spec.model.build(spec.nominal)
    return dataclasses.replace(sc, reference=(), noise_std=0.0, sample_time=None,
                               u_min=-np.inf, u_max=np.inf,
                               t_final=settled_horizon(plant, sc.disturbance, sc.t_final))


TUNING_STEPS = 3000   #: time steps of the scenario knobs are tuned on (a coarser dt)
LEAD_ITERATIONS = 60  #: COBYLA evaluations per run of the lead-lag refinement
#: engine "best" tries the next basis size only while the convex optimum is within this
#: factor of the best other candidate's worst-case IAE
LARGER_BASIS_WITHIN = 1.25


def tuning_step(spec: Spec) -> float:
    """The step of the scenario knobs are tuned on: ``max(dt, horizon/TUNING_STEPS)``.

    Parameters
    ----------
    spec : Spec
        The configuration.

    Returns
    -------
    float
        Seconds.
    """
    sc = objective_scenario(spec)
    return max(sc.dt, sc.t_final / TUNING_STEPS)


def tuning_cost(spec: Spec):
    """The cost a method's knobs are tuned on (the FSP candidate here, every baseline of
    :func:`dobsyn.compare.compare`): the worst IAE of :func:`objective_scenario` over the
    family's nominal and corners (the worst member of a gain-and-delay family is a corner), at
    ``dt >= horizon/TUNING_STEPS``.  A function of a :class:`~dobsyn.loop.LoopFilters` holder
    (``.filters``) or a :class:`QFilter`, and of ``above``, a bound it may stop at once the
    cost passes it (:func:`~dobsyn.simulation.searching_worst_iae`); candidates are then
    ranked on the full objective."""
    sc = dataclasses.replace(objective_scenario(spec), dt=tuning_step(spec))
    fam = spec.family()
    on = [fam.nominal] + fam.members(fam.corner_params())
    search = searching_worst_iae(fam.nominal, on, sc)

    def cost(x, above: float = np.inf) -> float:
        return search(x if isinstance(x, QFilter) else x.filters, above)
    return cost


def best_fixed_form(spec: Spec, plant: DelayPlant, fitted_on: list[DelayPlant],
                    members: list[DelayPlant]) -> FixedResult:
    """Engine "fixed": ``A/(lam s + 1)^rho`` with the least worst-case IAE over ``fitted_on``
    in :func:`objective_scenario`, scanned upward from the fastest lam whose limit figures on
    ``members`` meet every limit (docs/method.md section 12); then the same with a lead-lag
    (:func:`~dobsyn.synthesis.fixed.lead_form`), its three time constants optimized from
    that lam for the tuning cost under the same limits (COBYLA,
    :func:`~dobsyn.search.optimize`), the lag kept at or above the tuning step (a faster
    one is resolved by no step of the tuning simulation, and the optimizer would exploit
    that error); the better of the two on the objective."""
    d = spec.design
    search = searching_worst_iae(plant, fitted_on, objective_scenario(spec))
    def objective(f, above=np.inf):
        return search(f.qfilter, above)
    f0 = smallest_admissible_lam(plant, members, d.rs_target, d.noise_gain, d.ms)
    best, best_cost = least_cost_upward(lambda lam: fixed_form(plant, lam, members), objective,
                                        f0.lam, f0)
    if plant.relative_degree < 1:   # Q biproper: no lead-lag keeps the relative degree
        return best
    w, env = _limit_grid(plant, members)
    step = tuning_step(spec)
    def make(k):
        return lead_form(plant, k[0], k[1], k[2], members, w, env)
    # a margin under each limit: COBYLA ends on the active one, checked here on a grid and
    # by the certificates on a refined one
    def slack(f):
        return np.append(_slack(d, [f.rs_margin, f.noise_gain, f.sensitivity_peak])
                                    - OPTIMIZER_MARGIN, np.log(f.lead[1] / step))
    tuned = tuning_cost(spec)
    start = max(step, 0.5 * best.lam)   # R = 1: the plain form, admissible
    lead, _ = optimize(make, np.log([best.lam, start, start]), slack, lambda f: tuned(f.qfilter),
                       iterations=LEAD_ITERATIONS)
    return lead if lead.lead is not None and objective(lead) < best_cost else best


def _limit_grid(plant: DelayPlant, members) -> tuple[np.ndarray, np.ndarray]:
    """The grid of the knob searches' limit checks and the members' envelope on it (once:
    the knobs move Q, not the members)."""
    w = with_measured_points(frequency_grid(characteristic_band(plant), LIMIT_GRID_POINTS),
                             members)
    return w, envelope(plant, members, w)


def _slack(d, figures) -> np.ndarray:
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
#: in 3.45 s on two threads against 5.11 s one after another)
CANDIDATE_THREADS = 2


def _caught(job, failures: tuple = (InfeasibleError,)) -> tuple[Any, str | None]:
    """``(job(), None)``, or ``(None, why)`` when the candidate cannot be made: it raised
    one of ``failures`` (infeasible; for a convex program also its solver's numerical
    failure, a missing candidate rather than a failed design)."""
    try:
        return job(), None
    except failures as e:
        return None, str(e)


def _concurrently(jobs: dict[str, tuple],
                  clock: _Stopwatch) -> dict[str, tuple[Any, str | None]]:
    """Every job of ``jobs`` (name -> (callable, failures)) :func:`_caught`, on
    :data:`CANDIDATE_THREADS` threads, submitted in order (the longest first), each timed
    on ``clock`` under its name; each is deterministic and independent of the others, so the
    results are those of running them one after another."""
    from concurrent.futures import ThreadPoolExecutor

    def timed(name, job, *failures):
        with clock(name):
            return _caught(job, *failures)
    with ThreadPoolExecutor(CANDIDATE_THREADS, thread_name_prefix="dobsyn-candidate") as pool:
        futures = {name: pool.submit(timed, name, *job) for name, job in jobs.items()}
        return {name: f.result() for name, f in futures.items()}


def _fsp_candidate(spec: Spec, plant: DelayPlant, members):
    """The FSP candidate of engine "best": its two time constants optimized for the tuning
    cost under the limits on ``members`` (:func:`~dobsyn.synthesis.fsp.best_fsp`); None
    for a plant without delay or relative degree (no predictor to make); raises
    :class:`InfeasibleError` when no start meets the limits."""
    if plant.relative_degree < 1 or plant.delay_free:
        return None
    d = spec.design
    w, env = _limit_grid(plant, members)

    def slack(r) -> np.ndarray:
        f = limit_figures(plant, r.qfilter, members, w, env)
        return _slack(d, [f["rs_margin"], f["noise_gain"], f["sensitivity_peak"]]) \
            - OPTIMIZER_MARGIN
    tuned = tuning_cost(spec)
    fsp, _ = best_fsp(plant, slack, lambda r: tuned(r.qfilter))
    if fsp is None:
        raise InfeasibleError("no filter time constants on the start grid meet the limits")
    return fsp


def _better_basis(convex: list, cost, admissible):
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


def _best(spec: Spec, plant: DelayPlant, w_t, fitted_on, members, tick=lambda what: None,
          unstepped: dict[str, Any] | None = None, clock: _Stopwatch | None = None):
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
    H-infinity design under the same limits.  Returns (result, selection record).
    ``unstepped`` holds (or receives) the H-infinity candidate of a design of the same
    spec at another time step (it does not depend on the step); ``clock`` receives each
    candidate's seconds (on its own thread), the candidates' together and the choice's.
    """
    clock = clock or _Stopwatch()
    d = spec.design
    search = searching_worst_iae(plant, fitted_on, objective_scenario(spec))
    seen: dict[int, tuple] = {}   # id(Q) -> (Q, its cost): each candidate simulated once

    def cost(qf, above: float = np.inf) -> float:
        """The objective of ``qf``, or a lower bound above ``above`` (not kept)."""
        if id(qf) in seen:
            return seen[id(qf)][1]
        with clock("choice"):
            value = search(qf, above)
        if value <= above:
            seen[id(qf)] = (qf, value)
        return value
    cands: list[tuple[str, Any]] = []   # (engine, its result: every one has .qfilter)

    checked: dict[int, tuple] = {}   # id(Q) -> (Q, meets_limits): each candidate once

    def admissible(qf) -> tuple[bool, dict]:
        if id(qf) not in checked:
            with clock("choice"):
                checked[id(qf)] = (qf, meets_limits(plant, qf, members, d))
        return checked[id(qf)][1]

    sizes = AUTO_BASIS if d.basis_size is None else (d.basis_size,)
    solver = (InfeasibleError, ValueError, ArithmeticError)
    unstepped = {} if unstepped is None else unstepped
    with clock("candidates"):
        done = _concurrently({   # the longest first
            "fixed": (lambda: best_fixed_form(spec, plant, fitted_on, members),),
            "fsp": (lambda: _fsp_candidate(spec, plant, members),),
            "convex_iae": (lambda: _convex(spec, plant, members, "iae", sizes[0]), solver),
            **({} if "hinf" in unstepped else {"hinf": (lambda: hinf_dob(plant, w_t, d),)})},
            clock)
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
    first, why = done["convex_iae"]
    convex: list[ConvexResult] = [] if first is None else [first]
    tick(f"convex_iae ({sizes[0]} functions)")
    for n in sizes[1:]:
        # a larger basis costs several solves: worth it only while the convex optimum is in
        # the running (the nominal optimum on more functions is not always better on the family)
        if convex and others and cost(convex[-1].qfilter) > LARGER_BASIS_WITHIN * min(others):
            break
        with clock("convex_iae"):
            res, why = _caught(lambda n=n: _convex(spec, plant, members, "iae", n), solver)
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
    rest = [t for t in table if t["name"] != name and t.get("worst_iae") is not None]
    statement = f"{name} (worst-case IAE {value:.4g}" + "".join(
        f", {t['name']} {t['worst_iae']:.4g}" + ("" if t["feasible"] else " (misses a limit)")
        for t in rest) + ")"
    return res, {"objective": "worst_iae", "objective_value": value, "chosen": name,
                 "members": len(fitted_on), "candidates": table, "statement": statement}

