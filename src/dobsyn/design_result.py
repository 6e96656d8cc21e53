"""The result of a design: :class:`Design` (Q, its weights, prefilter and certificates,
with the verdict, summary and notebook view that read them) and :class:`Bound`, one of the
user's limits against the figure that certifies it.

Made by :func:`dobsyn.design` and read back by :func:`dobsyn.load_design`;
``Design.to_dict()`` is its design.json document (:mod:`dobsyn.designfile`).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import Any

import control
import numpy as np

from .certificates import Certificates
from .designfile import StoredSynthesis, design_document
from .family import deltas, radii
from .loop import LoopFilters, QFilter
from .lti import characteristic_band, frequency_grid
from .objective import objective_scenario, tuning_step
from .options import LIMIT_TOL, MS_TOL
from .plant import DelayPlant
from .prefilter import Prefilter
from .scenario import SETTLED
from .simulation import Settling, estimate_error, settled_worst_iae
from .spec import Spec, verification_members
from .synthesis import SynthesisResult
from .synthesis.convex import ConvexResult
from .synthesis.fixed import FixedResult
from .synthesis.fsp import FspResult
from .synthesis.hinf import HinfResult, order_limit
from .units import rate
from .weights import WeightFit

__all__ = ["Design", "Bound", "verdict_html"]

ACTIVE = 0.95          #: a limit counts as active when the design reaches this fraction of it
LIMIT_WORDS_POINTS = 2000   #: frequency points :meth:`Design.limit_reasons` locates limits on

#: each engine's result class by the name it carries: the words of a record read back
#: from design.json (:class:`~dobsyn.designfile.StoredSynthesis`) are its engine's
_RESULT_TYPES = {cls.engine: cls for cls in (HinfResult, ConvexResult, FixedResult, FspResult)}


def _record_type(syn: SynthesisResult) -> Any:
    """The class whose ``describe`` and ``stopped_by`` give the words for ``syn``."""
    return _RESULT_TYPES[syn.engine] if isinstance(syn, StoredSynthesis) else type(syn)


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
        Where ``elapsed`` went (:class:`~dobsyn.progress.Stopwatch`): ``passes`` (2 when a
        step chosen by dobsyn proved too coarse and the design ran again), ``threads`` (the
        candidates run concurrently), then seconds per stage (``W_T fit``, each candidate on its own
        thread, ``convex_iae 24`` when the larger basis was solved beside them, ``candidates``
        together, ``choice``, ``certificates``, ``step check``, ``settling``), summed over the
        passes; None for a design read from a file.

    Examples
    --------
    The source's H-infinity design of ``e^{-0.5 s}/(s + 1)``, certified on 69 members:

    >>> import dobsyn
    >>> spec = dobsyn.loads_config('[plant]\\nnum = [1.0]\\nden = [1.0, 1.0]\\ndelay = 0.5\\n'
    ...                            '[design]\\nengine = "hinf"')
    >>> d = dobsyn.design(spec)
    >>> d.engine, d.passed, d.certificates.family_members_checked
    ('hinf', True, 69)
    >>> d.summary().splitlines()[0].startswith("plant")
    True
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
        """``Q Pn^-1`` built from its factors (the DOB's filter on the measured output)."""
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
            out.append(f"not settled: |e| over the second half of {s.horizon:.4g} "
                       f"{self.time_unit} reaches {s.late_fraction:.3g} of its peak on a member "
                       f"(limit {SETTLED:g})"
                       + ("; the error grows without bound (an unstable loop)" if s.growing
                          else ""))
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
                f"{s.horizon:.4g} {self.time_unit} on every member (limit {SETTLED:g}"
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
                           f"of {d.rs_target:g} (member {k}, at {at:.3g} {rate(self.time_unit)})")
            elif lim == "noise_gain":
                g = np.abs(self.qfilter.q_over_pn_resp(w))
                out.append(f"More bandwidth would raise the noise gain above its bound: "
                           f"|Q Pn^-1| reaches {c.noise_gain:.3g} of {d.noise_gain:g} (from "
                           f"{w[np.argmax(g)]:.3g} {rate(self.time_unit)} up)")
            elif lim == "ms":
                sens = np.abs(1 - qp)
                out.append(f"A faster Q would raise the sensitivity peak above its bound: "
                           f"|1 - Q'| reaches {c.sensitivity_peak:.3g} of {d.ms:g} (at "
                           f"{w[np.argmax(sens)]:.3g} {rate(self.time_unit)})")
            else:
                out.append(f"Q has the most states allowed ({self.qfilter.order}, "
                           "design.max_order): a higher order could do better")
        return out

    def limit_statement(self) -> str:
        """One line for the summary and design.json: what stops the design."""
        lim = self.limits()
        if lim:
            return "limited by " + ", ".join(lim)
        why = _record_type(self.synthesis).stopped_by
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
        u = self.time_unit
        return (f"dt {g['dt']:.3g} {u} ({g['dt_reason']}), horizon {g['t_final']:.4g} {u} "
                f"({g['horizon_reason']}); error estimate {g['estimated_error']:.2g}{tol}")

    @property
    def time_unit(self) -> str:
        """The model's time unit (``[plant] time_unit``): every time and rate printed is in
        it."""
        return self.spec.time_unit

    @property
    def passed(self) -> bool:
        """True when the design is certified: :meth:`failures` is empty."""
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
        """The design in a dozen lines: plant, family, Q, how it was chosen, the limits, the
        certificates, the time grid, the settling and where the time went.

        Returns
        -------
        str
            One line per topic, each headed by its name.
        """
        c = self.certificates
        lines = [
            f"plant      {self.plant.summary(self.time_unit)}",
            f"family     {self.spec.uncertainty_description()}",
            f"Q          order {self.qfilter.order} "
            f"(R {self.qfilter.q_factors[2].den[0][0].size - 1} "
            f"of {self.synthesis.full_order}), "
            + _record_type(self.synthesis).describe(self.synthesis, self.time_unit),
            *([f"chosen     {self.selection['statement']}"] if self.selection else []),
            f"limits     {self.limit_statement()}",
            f"bandwidth  {_fmt(c.disturbance_bandwidth)} {rate(self.time_unit)} (|1 - Q'| = "
            f"1/sqrt 2); nominal recovered up to {_fmt(c.recovery_bandwidth)} "
            f"{rate(self.time_unit)}",
            f"robust     {self._robust_statement()}, Nyquist "
            + ("all stable" if c.family_all_stable
               else f"FAILS for {list(c.family_unstable_members)}")
            + f"; gain margins {_gain_margins(c)}",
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
        own = ", ".join(f"{k} {st.pop(k):.2f}" for k in list(st) if together and _candidate(k))
        how = f"on {threads} threads" if threads > 1 else "one after another"
        parts = [f"{k} {v:.2f}" + (f" {how} ({own})" if k == "candidates" else "")
                 for k, v in st.items()]
        again = "; 2 passes: the step was refined" if passes > 1 else ""
        return f"{self.elapsed:.2f} s" + (f" ({'; '.join(parts)}{again})" if parts else "")


#: the candidates' stage names (:attr:`Design.stages`)
_CANDIDATES = ("hinf", "fixed", "fsp", "convex_iae")


def _candidate(stage: str) -> bool:
    """A candidate's stage: one of :data:`_CANDIDATES`, or ``"convex_iae N"``, the convex
    optimum on N functions solved beside the candidates (on two threads)."""
    return stage in _CANDIDATES or stage.startswith("convex_iae ")


def _fmt(x: float | None) -> str:
    return "n/a" if x is None else f"{x:.4g}"


def _gain_margins(c: Certificates) -> str:
    """The family's gain margins in words: ``"x 0.317 to x 1.28"``, the plant's gain may
    fall to the first or rise to the second factor on every member."""
    lower = f"x {c.gain_margin_lower:.3g}" if c.gain_margin_lower > 0 else "0"
    upper = (f"x {c.gain_margin_upper:.3g}" if np.isfinite(c.gain_margin_upper)
             else "beyond x 1e4")
    return f"{lower} to {upper} of each member's gain"
