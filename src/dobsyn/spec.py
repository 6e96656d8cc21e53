"""The whole problem as one frozen object: :class:`Spec` (the plant family, the weights,
the limits, the scenario), its constructors from python-control models and measured
frequency responses, the defaults it is completed with, its fingerprint, and the members
every certificate is computed on.

The TOML reader (:mod:`dobsyn.config`) builds the same object from a file.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from collections.abc import Collection, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import control
import numpy as np

from .errors import InputError
from .family import RELATIVE_NOMINAL, PlantFamily, PlantModel, relative_intervals
from .measured import BETWEEN, MeasuredPlant
from .options import DesignSpec, resolve_noise_bound
from .plant import DelayPlant, infeasible
from .scenario import (
    DEFAULT_TOLERANCE,
    SETTLE,
    STEP_BUDGET,
    Scenario,
    default_event_time,
    default_step,
    response_time,
    settled_horizon,
)
from .units import checked_time_unit, seconds

__all__ = ["Spec", "verification_members", "checked_number", "member_from_tf",
           "with_time_defaults", "checked", "DEFAULT_RELATIVE", "MAX_STEPS",
           "SCALE_SPAN"]

#: Relative uncertainty assumed when a configuration gives none (see
#: :func:`dobsyn.family.relative_intervals`): +-10 % gain and +-10 % delay, the usual
#: identification accuracy of a step-test model (Skogestad & Postlethwaite 2005, section 7.4;
#: the +-10 % gain and delay perturbations of the Astrom-Hagglund PID benchmark studies).
DEFAULT_RELATIVE = {"gain": 0.1, "delay": 0.1}


@dataclass(frozen=True)
class Spec:
    """A whole problem: the plant family, the uncertainty weight, the design targets.

    Attributes
    ----------
    model : PlantModel
        The plant as an expression or coefficients of named parameters.
    nominal : Mapping[str, float]
        The parameters' nominal values.
    uncertain : Mapping[str, tuple[float, float]]
        Closed intervals of the uncertain parameters.
    weight : control.TransferFunction or None
        User W_T; None = fit to the family.
    samples : int
        Seeded family draws for fit and checks.
    seed : int
        Seed of the draws.
    weight_order : int
        Max order of the fitted W_T.
    design : DesignSpec
        The ``[design]`` limits and engine.
    prefilter_lambda : float or None
        The reference prefilter's time constant (None: the default rule).
    simulation : Scenario
        The ``[simulation]`` scenario.
    source : str or None
        The TOML text it was read from (kept in design.json).
    relative : Mapping[str, float]
        {"gain": g, "delay": d}.
    members : tuple[DelayPlant, ...]
        Explicit family members (identified models).
    assumed_uncertainty : bool
        Relative = DEFAULT_RELATIVE, none was given.
    time_unit : str
        The model's time unit (:mod:`dobsyn.units`): every printed time and rate is in it.
    signals : tuple of str
        The plant's input and output as the data named them, units in brackets
        (``("FIC101.OUT [%]", "TI101.PV [degC]")``): the report's axes and the export's
        comments say them.

    Examples
    --------
    From a python-control model (or :func:`dobsyn.load_config` for a file): the family is the
    assumed +-10 % gain and delay, the scenario completed from the plant's time scales:

    >>> import control, dobsyn
    >>> spec = dobsyn.Spec.from_tf(control.tf([1.0], [2.0, 1.0]), 0.5)
    >>> spec.family().nominal.delay, len(spec.family().members()), spec.simulation.dt_reason
    (0.5, 37, '1/100 of the 0.5 s dead time')
    """

    model: PlantModel
    nominal: Mapping[str, float]
    uncertain: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    weight: control.TransferFunction | None = None
    samples: int = 32
    seed: int = 0
    weight_order: int = 4
    design: DesignSpec = DesignSpec()
    prefilter_lambda: float | None = None
    simulation: Scenario = Scenario()
    source: str | None = None
    relative: Mapping[str, float] = field(default_factory=dict)
    members: tuple[DelayPlant, ...] = ()
    assumed_uncertainty: bool = False
    time_unit: str = "s"
    signals: tuple[str, str] = ("u", "y")

    def family(self) -> PlantFamily:
        """The plant family: parameter intervals, relative gain/delay ranges, or the
        explicit members (:class:`~dobsyn.family.PlantFamily`)."""
        rel = relative_intervals(self.relative, self.model.build(self.nominal))
        return PlantFamily(self.model, {**self.nominal, **{k: RELATIVE_NOMINAL[k] for k in rel}},
                           {**self.uncertain, **rel}, self.samples, self.seed,
                           tuple(self.members))

    def fingerprint(self) -> str:
        """A hash of what determines the plant family, so that a design.json can be matched
        to its configuration.

        Returns
        -------
        str
            16 hexadecimal digits of the SHA-256 of the model, nominal values, intervals,
            relative ranges, explicit members and measured data.
        """
        m = self.model
        key = json.dumps({"model": m.model, "num": list(m.num), "den": list(m.den),
                          "delay": m.delay, "nominal": dict(self.nominal),
                          "uncertain": {k: list(v) for k, v in self.uncertain.items()},
                          "relative": dict(self.relative),
                          "members": [[list(p.num), list(p.den), p.delay] for p in self.members],
                          "measured": [[p.w_data.tolist(), p.h_data.real.tolist(),
                                        p.h_data.imag.tolist(), p.between]
                                       for p in self.members if isinstance(p, MeasuredPlant)]},
                         sort_keys=True, default=str)
        return hashlib.sha256(key.encode()).hexdigest()[:16]

    def uncertainty_description(self) -> str:
        """One line: where the family comes from (printed in the design summary)."""
        parts = []
        if self.uncertain:
            parts.append(f"{len(self.uncertain)} parameter interval(s)")
        if self.relative:
            parts.append(", ".join(f"+-{100 * v:g} % {k}" for k, v in self.relative.items()))
        measured = [m for m in self.members if isinstance(m, MeasuredPlant)]
        if measured:
            parts.append(f"{len(measured)} measured member(s) (frequency responses; between "
                         f"the points: {measured[0].between}; time simulations use each "
                         "member's fitted model)")
        elif self.members:
            parts.append(f"{len(self.members)} explicit member(s)")
        if self.weight is not None:
            parts.append("given W_T")
        text = "; ".join(parts) or "none"
        return text + (" (assumed: the configuration gives no uncertainty; "
                       "[uncertainty] strict = true refuses instead)" if self.assumed_uncertainty
                       else "")

    @classmethod
    def from_tf(cls, plant: control.LTI, delay: float = 0.0, *,
                relative: Mapping[str, float] | None = None, members: Sequence | None = None,
                weight: control.TransferFunction | None = None, design: DesignSpec | None = None,
                simulation: Scenario | None = None, time_unit: str = "s", **options: Any) -> Spec:
        """A problem from python-control objects, no TOML needed.

        Parameters
        ----------
        plant : control.TransferFunction or control.StateSpace
            Nominal rational part ``Pn`` (SISO, stable).
        delay : float
            Nominal delay ``taun``.
        relative : dict, optional
            Relative half-widths ``{"gain": 0.1, "delay": 0.1}`` of the family
            (:func:`dobsyn.family.relative_intervals`).
        members : sequence of (model, delay) pairs, optional
            Explicit family members, e.g. identified at several operating points; W_T is
            fitted over them.
        weight : control.TransferFunction, optional
            ``W_T`` given instead of a family.
        design, simulation : DesignSpec, Scenario, optional
            ``[design]`` and ``[simulation]``; ``options`` are :class:`DesignSpec` fields
            (``rs_target=0.7``, ...) applied on top of ``design``.  Without ``simulation``
            the default scenario's horizon is stretched until a slow loop settles, as for a
            configuration file without ``t_final``.
        time_unit : {"ms", "s", "min", "h"}, optional
            The model's time unit (``[plant] time_unit``): every time, rate and figure of
            the design is in it.

        Returns
        -------
        Spec
            With no family and no weight the default ``DEFAULT_RELATIVE`` is assumed, as
            for a configuration file.

        Raises
        ------
        InputError
            Invalid plant, member or option (the field is named).

        Examples
        --------
        ``e^{-0.5 s}/(s + 1)`` with +-20 % gain and a tighter RS target: the nominal, the four
        corners of (gain, delay) and seeded draws are the family.

        >>> import control, dobsyn
        >>> spec = dobsyn.Spec.from_tf(control.tf([1.0], [1.0, 1.0]), 0.5,
        ...                            relative={"gain": 0.2, "delay": 0.1}, rs_target=0.7)
        >>> spec.design.rs_target, len(spec.family().corner_params())
        (0.7, 4)
        """
        pn = DelayPlant.from_tf(plant, delay)
        refusal = infeasible(pn, options.get("ms", (design or DesignSpec()).ms))
        if refusal is not None:
            raise refusal
        explicit = tuple(member_from_tf(m, f"members[{i}]") for i, m in enumerate(members or ()))
        return _api_spec(cls, pn.num, pn.den, pn.delay, explicit, relative, weight, design,
                         simulation, options, time_unit)

    @classmethod
    def from_frd(cls, data: Sequence, *, order: int | str = "auto", between: str = "model",
                 integrators: int = 0, weight: control.TransferFunction | None = None,
                 design: DesignSpec | None = None,
                 simulation: Scenario | None = None, time_unit: str | None = None,
                 **options: Any) -> Spec:
        """A problem from measured frequency responses: one measured member each, the
        nominal model fitted to all of them (:func:`dobsyn.identification.identify_frd`).

        Parameters
        ----------
        data : sequence
            python-control ``FrequencyResponseData`` objects (SISO), ``(w, h)`` pairs
            (rad per time unit, complex response) or
            :class:`~dobsyn.identification.Measurement` objects: measurements of one plant.
        order : int or "auto", optional
            Order of the fitted models.
        between : {"model", "linear"}, optional
            The members' response between measured points (:mod:`dobsyn.measured`).
        integrators : int, optional
            Poles at the origin of the plant (a position, a level), which the data cannot
            tell from a slow lag.
        weight, design, simulation, **options
            As :meth:`from_tf`.
        time_unit : {"ms", "s", "min", "h"}, optional
            The time unit of the frequencies (rad per time unit) and of the model: default
            the :class:`~dobsyn.identification.Measurement` objects' own, else seconds.

        Returns
        -------
        Spec
            With the measured members as the family.

        Raises
        ------
        InputError
            Bad data (named), measurements that cannot be of one plant, or a bad option.

        Examples
        --------
        >>> import control, numpy as np
        >>> w = np.logspace(-1, 1.5, 40)
        >>> frds = [control.frd(k * np.exp(-0.1j * w) / (1j * w + 1), w) for k in (1.0, 1.2)]
        >>> spec = Spec.from_frd(frds)
        >>> len(spec.members), round(spec.family().nominal.delay, 3)
        (2, 0.1)
        """
        from .identification.frd import identify_frd
        from .identification.frequency import Measurement, measurement
        if between not in BETWEEN:
            raise InputError("between", f"must be one of {', '.join(BETWEEN)}, got {between!r}")
        ms = []
        for i, d in enumerate(data):
            name = f"measurement {i + 1}"
            if isinstance(d, Measurement):
                unit = d.time_unit if time_unit is None else time_unit
                ms.append(measurement(d.w * seconds(1.0, unit) / seconds(1.0, d.time_unit),
                                      d.h, name=d.name, coherence=d.coherence,
                                      time_unit=unit))
            elif isinstance(d, control.FrequencyResponseData):
                if d.ninputs != 1 or d.noutputs != 1:
                    raise InputError(name, "only SISO frequency responses are supported")
                ms.append(measurement(d.omega, d.frdata[0, 0], name=name,
                                      time_unit=time_unit or "s"))
            elif isinstance(d, tuple) and len(d) == 2:
                ms.append(measurement(d[0], d[1], name=name, time_unit=time_unit or "s"))
            else:
                raise InputError(name, "must be a FrequencyResponseData, a (w, h) pair or a "
                                 "Measurement")
        ident = identify_frd(ms, order=order, between=between, integrators=integrators)
        n = ident.nominal
        return _api_spec(cls, n.num, n.den, n.delay, ident.members, None, weight, design,
                         simulation, options, ident.time_unit)


def _api_spec(cls: type[Spec], num: Iterable[float], den: Iterable[float], delay: float,
              explicit: Sequence[Any], relative: Mapping[str, float] | None,
              weight: control.TransferFunction | None, design: DesignSpec | None,
              simulation: Scenario | None, options: Mapping[str, Any], time_unit: str) -> Spec:
    """The Spec of :meth:`Spec.from_tf` and :meth:`Spec.from_frd`, options checked."""
    model = PlantModel(num=tuple(float(x) for x in num), den=tuple(float(x) for x in den),
                       delay=float(delay))
    options = dict(options)
    if "noise_gain_absolute" in options:   # the configuration's keys: relative unless so named
        options.update(noise_gain=options.pop("noise_gain_absolute"), noise_relative=None)
    elif "noise_gain" in options:
        options["noise_relative"] = options.pop("noise_gain")
    unknown = sorted(set(options) - {f.name for f in dataclasses.fields(DesignSpec)})
    if unknown:
        raise InputError(f"design.{unknown[0]}", "unknown option")
    d = dataclasses.replace(design or DesignSpec(), **options)
    rel = dict(relative or {})
    for k, v in rel.items():
        if k not in ("gain", "delay"):
            raise InputError(f"relative.{k}", "unknown key (allowed: delay, gain)")
        checked_number(v, f"relative.{k}", lo=0.0, hi=0.99)
    assumed = not (rel or explicit or weight is not None)
    spec = checked(cls(model=model, nominal={}, weight=weight, design=d,
                        simulation=simulation or Scenario(),
                        relative=dict(DEFAULT_RELATIVE) if assumed else rel,
                        members=tuple(explicit), assumed_uncertainty=assumed,
                        time_unit=checked_time_unit(time_unit, "time_unit")))
    return spec if simulation is not None else with_time_defaults(spec, set())




def checked_number(v: Any, fld: str, *, positive: bool = False, lo: float | None = None,
            hi: float | None = None) -> float:
    """``v`` as a finite float within its bounds, else an :class:`InputError` naming ``fld``.

    Parameters
    ----------
    v : object
        The value given.
    fld : str
        Its field, for the message (``design.rs_target``).
    positive : bool, optional
        Require ``v > 0``.
    lo, hi : float, optional
        Inclusive bounds.

    Returns
    -------
    float
        The value.

    Raises
    ------
    InputError
        Naming the field and what is wrong.
    """
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise InputError(fld, f"must be a number, got {v!r}")
    v = float(v)
    if not math.isfinite(v):
        raise InputError(fld, f"must be finite, got {v}")
    if positive and v <= 0:
        raise InputError(fld, f"must be > 0, got {v:g}")
    if lo is not None and v < lo:
        raise InputError(fld, f"must be >= {lo:g}, got {v:g}")
    if hi is not None and v > hi:
        raise InputError(fld, f"must be <= {hi:g}, got {v:g}")
    return v



def member_from_tf(m: Any, fld: str) -> DelayPlant:
    """A (model, delay) pair, or a model alone (delay 0), as an explicit family member.

    Parameters
    ----------
    m : DelayPlant, python-control model or (model, delay)
        The member as given to :meth:`Spec.from_tf`.
    fld : str
        Its field, for messages (``members[2]``).

    Returns
    -------
    DelayPlant
        The member, its ``field`` set to ``fld``.

    Raises
    ------
    InputError
        Naming ``fld`` when it is neither a model nor a (model, delay) pair.
    """
    if isinstance(m, DelayPlant):
        return m
    sys, delay = (m if isinstance(m, tuple) and len(m) == 2 else (m, 0.0))
    if not isinstance(sys, (control.TransferFunction, control.StateSpace)):
        raise InputError(fld, "must be a python-control model or a (model, delay) pair")
    try:
        p = DelayPlant.from_tf(sys, checked_number(delay, f"{fld}.delay", lo=0.0))
    except InputError as e:
        raise InputError(fld, e.problem) from None
    return dataclasses.replace(p, field=fld)



MAX_STEPS = 5e7   #: most time steps of a run a configuration may ask for


def with_time_defaults(spec: Spec, given: Collection[str]) -> Spec:
    """Complete ``[simulation]`` from the plant's own time scales where ``given`` (the keys
    the user set) lacks them, so that the same plant in other time units gets the same run:
    the default disturbance step at :func:`~dobsyn.scenario.default_event_time`, ``dt`` by
    :func:`~dobsyn.scenario.default_step` (checked later against
    :data:`~dobsyn.scenario.DEFAULT_TOLERANCE` by step doubling), the horizon
    :func:`~dobsyn.scenario.settled_horizon`; a default that would need more than
    :data:`~dobsyn.scenario.STEP_BUDGET` steps is coarsened to it, and says so.

    Parameters
    ----------
    spec : Spec
        The problem, its scenario as given.
    given : collection of str
        The ``[simulation]`` keys the user set (``dt``, ``t_final``, ``disturbance``).

    Returns
    -------
    Spec
        The same problem with its scenario completed.

    Raises
    ------
    InputError
        When the run would need more than :data:`MAX_STEPS` steps.
    """
    sc, plant, unit = spec.simulation, spec.model.build(spec.nominal), spec.time_unit
    if response_time(plant) <= 0:   # static and delay-free: nothing to scale by
        return spec
    if "disturbance" not in given:
        sc = dataclasses.replace(sc, disturbance=tuple(
            dataclasses.replace(s, time=default_event_time(plant)) for s in sc.disturbance))
    signals = sc.disturbance + sc.reference
    if "t_final" not in given:
        last = max(s.time for s in signals) if signals else 0.0
        sc = dataclasses.replace(
            sc, t_final=settled_horizon(plant, signals, 0.0),
            horizon_reason=f"the last event at {last:.3g} {unit} + {SETTLE:g} response times "
                           f"(delay + decay time constants, {response_time(plant):.3g} {unit})")
    if "dt" not in given:
        dt, why = default_step(plant, signals, sc.sample_time, unit)
        if sc.t_final / dt > STEP_BUDGET:
            n = math.ceil(sc.t_final / dt / STEP_BUDGET)
            dt, why = dt * n, why + f", coarsened {n}x to the {STEP_BUDGET:.0e}-step budget"
            if sc.sample_time is not None:   # still a whole fraction of the sample time
                dt = sc.sample_time / max(1, math.floor(sc.sample_time / dt))
        sc = dataclasses.replace(sc, dt=dt, dt_reason=why,
                                 tolerance=sc.tolerance or DEFAULT_TOLERANCE)
    if sc.t_final / sc.dt > MAX_STEPS:
        raise InputError("simulation.dt" if "dt" in given else "simulation.t_final",
                         f"the plant needs about {sc.t_final:.3g} {unit} to settle, more than "
                         f"{MAX_STEPS:.0e} steps of dt = {sc.dt:g}: set t_final or dt")
    return dataclasses.replace(spec, simulation=sc)


SCALE_SPAN = 1e10   #: most the fastest and slowest rates of one plant may be apart


def checked(spec: Spec) -> Spec:
    """Build the nominal plant and every corner of the family (validates both), and refuse a
    nominal plant whose rates (its poles, zeros and 1/delay) span more than
    :data:`SCALE_SPAN`: in double precision the roots of its polynomials, the grids and the
    exponentials of one step cannot hold both ends.

    Parameters
    ----------
    spec : Spec
        The problem.

    Returns
    -------
    Spec
        The same problem, its noise bound resolved against the nominal plant.

    Raises
    ------
    InputError
        Naming the plant when a member cannot be built or its scales are too far apart.
    InfeasibleError
        An unstable plant no design could meet ``ms`` for (:func:`~dobsyn.plant.infeasible`).
    """
    fam = spec.family()
    p = fam.nominal
    refusal = infeasible(p, spec.design.ms)
    if refusal is not None:
        raise refusal
    fam.members(fam.corner_params())
    rates = [abs(r) for r in np.concatenate([p.poles, p.zeros]) if abs(r) > 0]
    rates += [] if p.delay_free else [1.0 / p.delay]
    if rates and max(rates) > SCALE_SPAN * min(rates):
        unit = spec.time_unit
        raise InputError("plant", f"its time scales run from {1 / max(rates):.3g} {unit} to "
                         f"{1 / min(rates):.3g} {unit}, more than {SCALE_SPAN:.0e} apart: no "
                         "step and no frequency grid holds both in double precision; leave out "
                         "the fast dynamics (a static gain at the plant's time scale) or the "
                         "slow ones")
    return dataclasses.replace(spec, design=resolve_noise_bound(spec.design, p))



def verification_members(spec: Spec, fitted: list[DelayPlant] | None = None) -> list[DelayPlant]:
    """The members every certificate is computed on: those the W_T fit saw (``fitted``:
    nominal, corners, seeded draws) plus as many fresh draws from another seed (out of
    sample).

    Parameters
    ----------
    spec : Spec
        The problem (family, samples, seed).
    fitted : list of DelayPlant, optional
        The fitted members; default the family's own.

    Returns
    -------
    list of DelayPlant
        ``fitted`` followed by the fresh draws (seed ``spec.seed + 1``).
    """
    family = spec.family()
    fitted = family.members() if fitted is None else fitted
    return list(fitted) + family.members(family.sample_params(seed=spec.seed + 1))
