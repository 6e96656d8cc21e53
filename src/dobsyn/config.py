"""The TOML reader: a configuration file -> a :class:`~dobsyn.spec.Spec`, every field
validated here (``[plant]`` with its measured ``[[plant.frd]]`` files, ``[uncertainty]``,
``[design]``, ``[prefilter]``, ``[simulation]``).

Errors are :class:`~dobsyn.errors.InputError` naming the field (``plant.uncertain.K``,
``design.rs_target``, ...) and the problem; the CLI prints that one line and exits 2.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import control
import numpy as np

from .engines import REQUESTABLE
from .errors import InputError
from .family import RESERVED, PlantModel
from .measured import BETWEEN
from .options import DesignSpec
from .plant import MAX_INTEGRATORS, DelayPlant
from .scenario import (
    Scenario,
    Signal,
)
from .spec import (
    DEFAULT_RELATIVE,
    MAX_STEPS,
    Spec,
    checked,
    with_time_defaults,
)
from .spec import checked_number as _number
from .units import checked_time_unit, rate

if TYPE_CHECKING:
    from .identification.frd import FrdIdentification
    from .identification.frequency import Measurement

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = ["load_config", "loads_config", "parse_config", "parse_simulation", "ENGINES",
           "FRD_KEYS"]


_SECTIONS = {"plant", "uncertainty", "design", "prefilter", "simulation"}

#: the design engines: the least worst-case IAE among the others' designs, the source's
#: H-infinity method, the convex Laguerre program, the fixed form A/(lam s + 1)^rho
ENGINES = REQUESTABLE   #: what ``[design] engine`` accepts


# ---------------------------------------------------------------- primitives
def _integer(v: Any, fld: str, lo: int, hi: int) -> int:
    if isinstance(v, bool) or not isinstance(v, int):
        raise InputError(fld, f"must be an integer, got {v!r}")
    if not lo <= v <= hi:
        raise InputError(fld, f"must be in [{lo}, {hi}], got {v}")
    return v


def _table(v: Any, fld: str) -> Mapping[str, Any]:
    if not isinstance(v, Mapping):
        raise InputError(fld, "must be a table")
    return v


def _keys(t: Mapping[str, Any], fld: str, allowed: set[str]) -> None:
    extra = sorted(set(t) - allowed)
    if extra:
        raise InputError(f"{fld}.{extra[0]}" if fld else extra[0],
                         f"unknown key (allowed: {', '.join(sorted(allowed))})")


def _coeffs(v: Any, fld: str) -> tuple:
    if not isinstance(v, list) or not v:
        raise InputError(fld, "must be a non-empty list of numbers or expressions")
    out: list[str | float] = []
    for i, c in enumerate(v):
        if isinstance(c, str):
            out.append(c)
        else:
            out.append(_number(c, f"{fld}[{i}]"))
    return tuple(out)


def _tf(v: Any, fld: str) -> control.TransferFunction:
    t = _table(v, fld)
    _keys(t, fld, {"num", "den"})
    if "num" not in t or "den" not in t:
        raise InputError(fld, "needs both num and den")
    num, den = (np.array([_number(c, f"{fld}.{k}[{i}]")
                          for i, c in enumerate(_list(t[k], f"{fld}.{k}"))])
                for k in ("num", "den"))
    num, den = np.trim_zeros(num, "f"), np.trim_zeros(den, "f")
    if den.size == 0 or num.size == 0:
        raise InputError(fld, "numerator and denominator must not be zero")
    if num.size > den.size:
        raise InputError(fld, "improper weight")
    if np.any(np.roots(den).real >= 0):
        raise InputError(fld, "weight must be stable")
    return control.tf(num, den)


def _list(v: Any, fld: str) -> list:
    if not isinstance(v, list) or not v:
        raise InputError(fld, "must be a non-empty list")
    return v


# ---------------------------------------------------------------- sections
def _plant(t: Mapping[str, Any], frd: FrdIdentification | None = None
           ) -> tuple[PlantModel, dict, dict, tuple[DelayPlant, ...]]:
    """``[plant]``: the model, its nominal values and intervals, or its explicit or measured
    members."""
    _keys(t, "plant", {"model", "num", "den", "delay", "nominal", "uncertain", "members", "frd",
                       "time_unit", "input", "output", "integrators"})
    if "integrators" in t and frd is None:
        raise InputError("plant.integrators", "is for measured frequency responses "
                         "([[plant.frd]]); a model's integrators are its den's roots at 0")
    model = _model(t, frd)
    nominal = {k: _number(v, f"plant.nominal.{k}")
               for k, v in _table(t.get("nominal", {}), "plant.nominal").items()}
    uncertain = _uncertain(t, nominal)
    _check_parameters(model, nominal)
    members = _members(t["members"]) if "members" in t else ()
    if members and uncertain:
        raise InputError("plant.members", "give either [plant.uncertain] intervals or "
                         "[[plant.members]], not both")
    if frd is not None:
        if members or uncertain or nominal:
            raise InputError("plant.frd", "measured members come alone: no [plant.uncertain], "
                             "[plant.nominal] parameters or [[plant.members]] beside them")
        members = frd.members
    return model, nominal, uncertain, members


def _model(t: Mapping[str, Any], frd: FrdIdentification | None) -> PlantModel:
    """The plant's expression or coefficients, else the nominal fitted to the measurements."""
    if "model" in t and ("num" in t or "den" in t):
        raise InputError("plant", "give either model or num/den, not both")
    if frd is not None and not ({"model", "num", "den"} & set(t)):
        n = frd.nominal
        return PlantModel(num=tuple(float(x) for x in n.num),
                          den=tuple(float(x) for x in n.den), delay=float(n.delay))
    if "model" in t:
        if not isinstance(t["model"], str):
            raise InputError("plant.model", "must be a string expression")
        return PlantModel(model=t["model"], delay=_delay(t))
    if "num" in t and "den" in t:
        return PlantModel(num=_coeffs(t["num"], "plant.num"), den=_coeffs(t["den"], "plant.den"),
                          delay=_delay(t))
    raise InputError("plant", "needs model = \"...\" or num = [...] and den = [...]")


def _uncertain(t: Mapping[str, Any], nominal: Mapping[str, float]
               ) -> dict[str, tuple[float, float]]:
    """``[plant.uncertain]``: each interval ordered and holding its nominal value."""
    uncertain: dict[str, tuple[float, float]] = {}
    for k, v in _table(t.get("uncertain", {}), "plant.uncertain").items():
        fld = f"plant.uncertain.{k}"
        if not isinstance(v, list) or len(v) != 2:
            raise InputError(fld, "must be an interval [low, high]")
        lo, hi = _number(v[0], fld + "[0]"), _number(v[1], fld + "[1]")
        if lo > hi:
            raise InputError(fld, f"interval low {lo:g} > high {hi:g}")
        if k not in nominal:
            raise InputError(fld, f"missing nominal value: add {k} to [plant.nominal]")
        if not lo <= nominal[k] <= hi:
            raise InputError(fld, f"interval [{lo:g}, {hi:g}] does not contain the nominal "
                             f"value {nominal[k]:g}")
        uncertain[k] = (lo, hi)
    return uncertain


def _check_parameters(model: PlantModel, nominal: Mapping[str, float]) -> None:
    """Every parameter the model uses has a nominal value, none is reserved or unused."""
    used = model.parameter_names()
    reserved = sorted(used & set(RESERVED))
    if reserved:
        raise InputError("plant.model", f"parameter name '{reserved[0]}' is reserved "
                         f"(reserved: {', '.join(RESERVED)})")
    missing, unused = sorted(used - set(nominal)), sorted(set(nominal) - used)
    if missing:
        raise InputError("plant.nominal", f"missing nominal value for parameter '{missing[0]}'")
    if unused:
        raise InputError(f"plant.nominal.{unused[0]}",
                         "unknown parameter: the model does not use it")


#: Keys of a ``[[plant.frd]]`` table.
FRD_KEYS = {"file", "w", "f", "re", "im", "mag", "mag_db", "phase_deg", "coh", "name", "num",
            "den", "delay"}


def _frd(t: Mapping[str, Any], between: str, base: Path | None,
         stored: Sequence[Measurement] | None) -> FrdIdentification:
    """``[[plant.frd]]``: measured members, each a ``file`` (relative to the configuration;
    the copy kept in a design.json when ``stored``) or inline ``w`` (or ``f``) with ``re`` and
    ``im`` (or ``mag``/``mag_db`` and ``phase_deg``), optional ``coh``, and optionally its own
    fitted model ``num``, ``den``, ``delay`` (else fitted here); the nominal is the
    ``[plant]`` model when one is given, else fitted to all measurements."""
    # imported here: the identification package also holds the step-test fitter, whose
    # compiled kernels a configuration without measurements must not load
    from .identification.frd import at_origin, identify_frd
    from .identification.frequency import read_frd
    v = t["frd"]
    unit = checked_time_unit(t.get("time_unit", "s"))   # w in rad per the model's unit
    if not isinstance(v, list) or not v:
        raise InputError("plant.frd", "must be a non-empty array of tables ([[plant.frd]] "
                         "with file, or w, re, im)")
    measurements: list = []
    models: list[tuple | None] = []
    for i, m in enumerate(v):
        fld = f"plant.frd[{i}]"
        m = _table(m, fld)
        _keys(m, fld, FRD_KEYS)
        if "file" in m:
            if not isinstance(m["file"], str) or not m["file"]:
                raise InputError(f"{fld}.file", "must be a file name")
            if stored is not None and i < len(stored):
                measurements.append(dataclasses.replace(stored[i], time_unit=unit))
            else:
                measurements.append(read_frd((base or Path(".")) / m["file"], time_unit=unit))
        else:
            measurements.append(_inline_frd(m, fld, unit))
        if "num" in m or "den" in m:
            if "num" not in m or "den" not in m:
                raise InputError(fld, "its own model needs both num and den")
            models.append(tuple(
                [_number(c, f"{fld}.{k}[{j}]") for j, c in enumerate(_list(m[k], f"{fld}.{k}"))]
                for k in ("num", "den")) + (_number(m.get("delay", 0.0), f"{fld}.delay", lo=0.0),))
        else:
            models.append(None)
    nominal = None
    if isinstance(t.get("num"), list) and isinstance(t.get("den"), list) and not any(
            isinstance(c, str) for c in t["num"] + t["den"]):
        nominal = ([_number(c, "plant.num") for c in t["num"]],
                   [_number(c, "plant.den") for c in t["den"]],
                   _number(t.get("delay", 0.0), "plant.delay", lo=0.0))
    # an integrating plant is said (a band cannot tell an integrator from a slow lag), or
    # read off the nominal model given with the measurements
    integrators = _integer(t.get("integrators", 0 if nominal is None else at_origin(
        np.asarray(nominal[1]))), "plant.integrators", 0, MAX_INTEGRATORS)
    return identify_frd(measurements, between=between, models=models, nominal=nominal,
                        integrators=integrators)


def _inline_frd(m: Mapping[str, Any], fld: str, unit: str) -> Measurement:
    from .identification.frequency import measurement
    def numbers(key: str) -> np.ndarray:
        return np.array([_number(c, f"{fld}.{key}[{j}]")
                         for j, c in enumerate(_list(m[key], f"{fld}.{key}"))])
    if "w" in m:
        w = numbers("w")
    elif "f" in m:
        w = 2 * np.pi * numbers("f")
    else:
        raise InputError(fld, f"needs file, or w ({rate(unit)}) or f (cycles per {unit})")
    if "re" in m and "im" in m:
        re, im = numbers("re"), numbers("im")
        if re.size != im.size:
            raise InputError(f"{fld}.im", f"has {im.size} values, re has {re.size}")
        h = re + 1j * im
    elif ("mag" in m or "mag_db" in m) and "phase_deg" in m:
        mag = numbers("mag") if "mag" in m else 10.0 ** (numbers("mag_db") / 20.0)
        ph = numbers("phase_deg")
        if mag.size != ph.size:
            raise InputError(f"{fld}.phase_deg", f"has {ph.size} values, the magnitude "
                             f"{mag.size}")
        h = mag * np.exp(1j * np.deg2rad(ph))
    else:
        raise InputError(fld, "needs re and im, or mag (or mag_db) and phase_deg")
    coh = numbers("coh") if "coh" in m else None
    name = m.get("name", fld)
    if not isinstance(name, str):
        raise InputError(f"{fld}.name", "must be a string")
    try:
        return measurement(w, h, name=name, coherence=coh, time_unit=unit)
    except InputError as e:
        raise InputError(fld, f"{e.field}: {e.problem}" if e.field != name else e.problem
                         ) from None


def _members(v: Any) -> tuple[DelayPlant, ...]:
    """``[[plant.members]]``: explicit family members, each ``num``, ``den`` (numbers) and
    ``delay`` (s, default 0)."""
    if not isinstance(v, list) or not v:
        raise InputError("plant.members", "must be a non-empty array of tables "
                         "([[plant.members]] with num, den, delay)")
    out = []
    for i, m in enumerate(v):
        fld = f"plant.members[{i}]"
        m = _table(m, fld)
        _keys(m, fld, {"num", "den", "delay"})
        if "num" not in m or "den" not in m:
            raise InputError(fld, "needs num and den")
        num = [_number(c, f"{fld}.num[{j}]") for j, c in enumerate(_list(m["num"], f"{fld}.num"))]
        den = [_number(c, f"{fld}.den[{j}]") for j, c in enumerate(_list(m["den"], f"{fld}.den"))]
        out.append(DelayPlant.from_coefficients(
            num, den, _number(m.get("delay", 0.0), f"{fld}.delay", lo=0.0), field=fld))
    return tuple(out)


def _delay(t: Mapping[str, Any]) -> str | float:
    d = t.get("delay", 0.0)
    if isinstance(d, str):
        return d
    return _number(d, "plant.delay", lo=0.0)


def _design(t: Mapping[str, Any]) -> DesignSpec:
    _keys(t, "design", {"bandwidth", "rs_target", "noise_gain", "noise_gain_absolute", "max_order",
                        "disturbance_frequencies", "peak", "ms", "es", "rolloff_frequency",
                        "performance_weight", "engine", "objective", "basis_size", "basis_pole"})
    if isinstance(t.get("max_order"), str) and t["max_order"] != "auto":
        raise InputError("design.max_order",
                         f"must be \"auto\" or an integer, got {t['max_order']!r}")
    engine = t.get("engine", "best")
    if engine not in ENGINES:
        raise InputError("design.engine", "must be one of " + ", ".join(
            f'"{e}"' for e in ENGINES) + f", got {engine!r}")
    objective = t.get("objective", "bandwidth")
    if objective not in ("bandwidth", "ise", "iae"):
        raise InputError("design.objective", f"must be \"bandwidth\", \"ise\" or \"iae\", "
                         f"got {objective!r}")
    pole = t.get("basis_pole")
    d = DesignSpec()
    bw = t.get("bandwidth", "max")
    if bw == "max":
        bw = None
    elif isinstance(bw, str):
        raise InputError("design.bandwidth", f"must be \"max\" or a number in rad per time unit "
                         f"([plant] time_unit), got {bw!r}")
    else:
        bw = _number(bw, "design.bandwidth", positive=True)
    freqs = t.get("disturbance_frequencies", [])
    if not isinstance(freqs, list):
        raise InputError("design.disturbance_frequencies", "must be a list of numbers "
                         "(rad per time unit)")
    fr = tuple(_number(f, f"design.disturbance_frequencies[{i}]", positive=True)
               for i, f in enumerate(freqs))
    rs = _number(t.get("rs_target", d.rs_target), "design.rs_target", positive=True)
    if rs >= 1:
        raise InputError("design.rs_target", f"must be < 1 (robust stability needs it), got {rs:g}")
    roll = t.get("rolloff_frequency")
    if "noise_gain" in t and "noise_gain_absolute" in t:
        raise InputError("design.noise_gain_absolute", "give noise_gain (relative to 1/|Pn(0)|) "
                         "or noise_gain_absolute, not both")
    absolute = ("noise_gain_absolute" in t and
                _number(t["noise_gain_absolute"], "design.noise_gain_absolute", positive=True))
    return DesignSpec(
        bandwidth=bw, rs_target=rs,
        noise_relative=None if absolute else _number(
            t.get("noise_gain", d.noise_relative), "design.noise_gain", positive=True),
        noise_gain=absolute or d.noise_gain,
        max_order=(None if t.get("max_order", "auto") == "auto"
                   else _integer(t["max_order"], "design.max_order", 2, 60)),
        disturbance_frequencies=fr,
        peak=_number(t.get("peak", d.peak), "design.peak", lo=1.0),
        ms=_number(t.get("ms", d.ms), "design.ms", lo=1.0),
        es=_number(t.get("es", d.es), "design.es", positive=True, hi=0.5),
        rolloff_frequency=None if roll is None else _number(roll, "design.rolloff_frequency",
                                                            positive=True),
        performance_weight=(_tf(t["performance_weight"], "design.performance_weight")
                            if "performance_weight" in t else None),
        engine=engine, objective=objective,
        basis_size=(None if t.get("basis_size", "auto") == "auto"
                    else _integer(t["basis_size"], "design.basis_size", 1, 80)),
        basis_pole=None if pole is None else _number(pole, "design.basis_pole", positive=True))


_SIGNAL_KEYS = {"step": {"time", "value"}, "ramp": {"time", "slope"},
                "sine": {"time", "amplitude", "frequency", "phase"}, "array": {"t", "values"}}


def _signal(v: Any, fld: str) -> Signal:
    t = _table(v, fld)
    kind = t.get("type")
    if kind not in _SIGNAL_KEYS:
        raise InputError(f"{fld}.type", f"unknown signal type {kind!r} (allowed: "
                         f"{', '.join(_SIGNAL_KEYS)})")
    _keys(t, fld, _SIGNAL_KEYS[kind] | {"type"})
    if kind == "array":
        ts = [_number(x, f"{fld}.t[{i}]") for i, x in enumerate(_list(t.get("t"), f"{fld}.t"))]
        vs = [_number(x, f"{fld}.values[{i}]")
              for i, x in enumerate(_list(t.get("values"), f"{fld}.values"))]
        if len(ts) != len(vs):
            raise InputError(fld, "t and values must have the same length")
        if any(b <= a for a, b in zip(ts, ts[1:], strict=False)):
            raise InputError(f"{fld}.t", "must be strictly increasing")
        return Signal("array", t=tuple(ts), values=tuple(vs))
    nums: dict[str, Any] = {k: _number(t[k], f"{fld}.{k}") for k in _SIGNAL_KEYS[kind] if k in t}
    if nums.get("time", 0.0) < 0:
        raise InputError(f"{fld}.time", "must be >= 0")
    if kind == "sine" and nums.get("frequency", 0.0) <= 0:
        raise InputError(f"{fld}.frequency", "must be > 0 (rad per time unit)")
    return Signal(kind, **nums)


def _signals(v: Any, fld: str) -> tuple[Signal, ...]:
    if isinstance(v, list):
        return tuple(_signal(x, f"{fld}[{i}]") for i, x in enumerate(v))
    return (_signal(v, fld),)


def parse_simulation(t: Mapping[str, Any]) -> Scenario:
    """``[simulation]``; every key optional (defaults of :class:`~dobsyn.scenario.Scenario`).

    Parameters
    ----------
    t : Mapping
        The parsed ``[simulation]`` table.

    Returns
    -------
    Scenario
        The scenario as given (the defaults from the plant's time scales come later,
        :func:`~dobsyn.spec.with_time_defaults`).

    Raises
    ------
    InputError
        Naming the key that is wrong.
    """
    _keys(t, "simulation", {"t_final", "dt", "sample_time", "reference", "disturbance",
                            "noise", "samples", "seed", "saturation", "tolerance"})
    d = Scenario()
    dt = _number(t.get("dt", d.dt), "simulation.dt", positive=True)
    t_final = _number(t.get("t_final", d.t_final), "simulation.t_final", positive=True)
    both = "dt" in t and "t_final" in t   # otherwise completed from the plant (_time_defaults)
    if both and t_final < dt:
        raise InputError("simulation.t_final", f"{t_final:g} is shorter than dt = {dt:g}")
    if both and t_final / dt > MAX_STEPS:
        raise InputError("simulation.dt", f"more than {MAX_STEPS:.0e} steps: raise dt or "
                         "shorten t_final")
    ts = t.get("sample_time")
    if ts is not None:
        ts = _number(ts, "simulation.sample_time", positive=True)
        r = ts / dt
        if "dt" in t and (r < 1 - 1e-9 or abs(r - round(r)) > 1e-6):
            raise InputError("simulation.sample_time", f"must be a whole multiple of dt = {dt:g}")
    noise = _table(t.get("noise", {}), "simulation.noise")
    _keys(noise, "simulation.noise", {"std", "seed"})
    sat = _table(t.get("saturation", {}), "simulation.saturation")
    _keys(sat, "simulation.saturation", {"min", "max"})
    u_min = _number(sat.get("min", -1e300), "simulation.saturation.min")
    u_max = _number(sat.get("max", 1e300), "simulation.saturation.max")
    if u_min >= u_max:
        raise InputError("simulation.saturation", "min must be below max")
    tol = t.get("tolerance")
    if tol is not None:
        tol = _number(tol, "simulation.tolerance", positive=True, hi=0.1)
    return Scenario(
        t_final=t_final, dt=dt, sample_time=ts,
        reference=_signals(t["reference"], "simulation.reference") if "reference" in t else (),
        disturbance=(_signals(t["disturbance"], "simulation.disturbance")
                     if "disturbance" in t else d.disturbance),
        noise_std=_number(noise.get("std", 0.0), "simulation.noise.std", lo=0.0),
        noise_seed=_integer(noise.get("seed", 0), "simulation.noise.seed", 0, 2 ** 63 - 1),
        u_min=u_min if "min" in sat else -math.inf, u_max=u_max if "max" in sat else math.inf,
        samples=_integer(t.get("samples", d.samples), "simulation.samples", 1, 1_000_000),
        seed=_integer(t.get("seed", d.seed), "simulation.seed", 0, 2 ** 63 - 1), tolerance=tol)


def parse_config(doc: Mapping[str, Any], base: Path | None = None,
                 stored: Sequence[Measurement] | None = None) -> Spec:
    """Validate a parsed TOML document into a :class:`Spec` (builds the nominal plant).

    Parameters
    ----------
    doc : mapping
        A parsed TOML document.
    base : pathlib.Path, optional
        The folder ``[[plant.frd]]`` file names are relative to (default: the working one).
    stored : sequence of Measurement, optional
        The measurements a design.json keeps, read instead of the files.

    Returns
    -------
    Spec
        As :func:`load_config`, which also names the errors raised.

    Examples
    --------
    A parsed TOML document (as ``tomllib.loads`` gives it):

    >>> import dobsyn
    >>> spec = dobsyn.parse_config({"plant": {"num": [1.0], "den": [2.0, 1.0], "delay": 0.5}})
    >>> spec.family().nominal.delay, spec.design.engine
    (0.5, 'best')
    """
    _keys(doc, "", _SECTIONS)
    if "plant" not in doc:
        raise InputError("plant", "missing [plant] section")
    unc = _table(doc.get("uncertainty", {}), "uncertainty")
    _keys(unc, "uncertainty", {"weight", "samples", "seed", "order", "gain", "delay", "strict",
                               "between"})
    between = unc.get("between", "model")
    if between not in BETWEEN:
        raise InputError("uncertainty.between", f"must be one of {', '.join(BETWEEN)}, got "
                         f"{between!r}")
    plant_t = _table(doc["plant"], "plant")
    frd = _frd(plant_t, between, base, stored) if "frd" in plant_t else None
    model, nominal, uncertain, members = _plant(plant_t, frd)
    weight = _tf(unc["weight"], "uncertainty.weight") if "weight" in unc else None
    relative = {k: _number(unc[k], f"uncertainty.{k}", lo=0.0, hi=0.99)
                for k in ("gain", "delay") if k in unc}
    strict = unc.get("strict", False)
    if not isinstance(strict, bool):
        raise InputError("uncertainty.strict", f"must be true or false, got {strict!r}")
    if members and relative:
        raise InputError("plant.frd" if frd else "plant.members", "give either explicit or "
                         "measured members or relative [uncertainty] gain/delay, not both")
    pre = _table(doc.get("prefilter", {}), "prefilter")
    _keys(pre, "prefilter", {"lambda"})
    sim = _table(doc.get("simulation", {}), "simulation")
    assumed = not (weight is not None or uncertain or relative or members)
    if assumed and strict:
        raise InputError("plant.uncertain", "no uncertain parameters, no [[plant.members]] and "
                         "no [uncertainty] weight or gain/delay (strict = true: nothing assumed)")
    spec = Spec(
        model=model, nominal=nominal, uncertain=uncertain, weight=weight,
        samples=_integer(unc.get("samples", 32), "uncertainty.samples", 0, 100_000),
        seed=_integer(unc.get("seed", 0), "uncertainty.seed", 0, 2 ** 63 - 1),
        weight_order=_integer(unc.get("order", 4), "uncertainty.order", 1, 8),
        design=_design(_table(doc.get("design", {}), "design")),
        prefilter_lambda=(None if "lambda" not in pre
                          else _number(pre["lambda"], "prefilter.lambda", positive=True)),
        simulation=parse_simulation(sim),
        relative=dict(DEFAULT_RELATIVE) if assumed else relative, members=members,
        assumed_uncertainty=assumed,
        time_unit=checked_time_unit(plant_t.get("time_unit", "s")),
        signals=(_label(plant_t, "input", "u"), _label(plant_t, "output", "y")))
    return with_time_defaults(checked(spec), set(sim))


def _label(t: Mapping[str, Any], key: str, default: str) -> str:
    """``[plant] input``/``output``: a signal's name (its unit in brackets), one line."""
    v = t.get(key, default)
    if not isinstance(v, str) or not v.strip() or "\n" in v or len(v) > 80:
        raise InputError(f"plant.{key}", f"must be a name of one line (at most 80 characters), "
                         f"got {v!r}")
    return v.strip()


def load_config(path: str | Path) -> Spec:
    """Read and validate a TOML file.

    Parameters
    ----------
    path : str or pathlib.Path
        The configuration file.

    Returns
    -------
    Spec
        The validated specification, its TOML text kept in ``Spec.source``.

    Raises
    ------
    InputError
        Naming the field (or the file) that is wrong; exit status 2 in the CLI.

    Examples
    --------
    The shipped process example: an inverse-response plant with dead time and its
    uncertain parameters:

    >>> import dobsyn
    >>> from dobsyn.examples import example_path
    >>> spec = dobsyn.load_config(example_path("process"))
    >>> spec.family().nominal.delay > 0, sorted(spec.uncertain) != []
    (True, True)
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        why = getattr(e, "strerror", None) or e
        raise InputError("config", f"cannot read {p}: {why}") from None
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise InputError("config", f"invalid TOML in {p}: {e}") from None
    return dataclasses.replace(parse_config(doc, base=p.parent), source=text)


def loads_config(text: str, stored: Sequence[Measurement] | None = None) -> Spec:
    """Validate TOML text (for example the copy kept in a design.json).

    Parameters
    ----------
    text : str
        TOML text.
    stored : sequence of Measurement, optional
        The ``[[plant.frd]]`` measurements a design.json keeps (read instead of files).

    Returns
    -------
    Spec
        As :func:`load_config`, which also names the errors raised.

    Examples
    --------
    A plant alone: the +-10 % gain and delay assumed, and said so:

    >>> import dobsyn
    >>> spec = dobsyn.loads_config("[plant]\\nnum = [1.0]\\nden = [2.0, 1.0]\\ndelay = 0.5")
    >>> dict(spec.relative), spec.assumed_uncertainty
    ({'gain': 0.1, 'delay': 0.1}, True)
    """
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise InputError("config", f"invalid TOML: {e}") from None
    return dataclasses.replace(parse_config(doc, stored=stored), source=text)

