"""The design file (design.json): its schema, writer and reader, in one place.

:func:`design_document` writes a :class:`~dobsyn.design_result.Design` as the document
(coefficients in descending powers of s; the keys are listed in docs/design-json.md);
:func:`read_design` reads one back as objects (:class:`StoredDesign`) for
:func:`dobsyn.load_design`, :meth:`dobsyn.DiscreteDOB.from_file` and the CLI.

design.json files are passed between people, so what is read is checked before anything is
built from it: the schema version (older schemas are upgraded, :data:`UPGRADES`; a newer one
is refused), the plant family it belongs to (the fingerprint of the configuration, and the
stored plant equal to that family's nominal), every transfer function in it (coefficients
finite numbers, lists of a bounded length, a nonzero leading denominator coefficient), the
stored ``q`` and ``q_over_pn`` equal to what their factors give (``Q = A Gr R`` and
``Q Pn^{-1} = Q / Pn``), and the synthesis record's types.  Anything else is refused with
:class:`~dobsyn.errors.InputError` naming the field (exit status 2), within a second: the
document's checks (:func:`validate_document`) need numpy only, and what builds objects
(python-control and the configuration reader, about 2 s to import) is imported where the
objects are built, after them.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from numbers import Real
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from . import __version__
from .engines import ENGINES
from .errors import InputError

if TYPE_CHECKING:
    import control

    from .identification.frequency import Measurement
    from .loop import LoopFilters, QFilter
    from .spec import Spec

__all__ = ["SCHEMA", "UPGRADES", "design_document", "read_design",
           "StoredDesign", "StoredSynthesis", "validate_document", "upgrade", "MAX_COEFFICIENTS",
           "TRANSFER_FUNCTIONS", "AGREEMENT"]

#: The design.json schema this dobsyn writes (key ``schema``; CHANGELOG.md lists each change).
SCHEMA = 2
#: The longest coefficient list accepted (order 256; dobsyn writes filters of order < 100).
MAX_COEFFICIENTS = 257
#: The transfer functions of a design.json, by their path in the document.
TRANSFER_FUNCTIONS = ("plant", "q", "q_over_pn", "q_factors.allpass", "q_factors.rolloff",
                      "q_factors.r", "prefilter", "uncertainty_weight", "performance_weight")
#: Relative agreement required between ``q`` (and ``q_over_pn``) and their factors, and
#: between the stored plant and the configuration's nominal.
AGREEMENT = 1e-6


def _coef(p: ArrayLike) -> list[float]:
    return [float(x) for x in np.atleast_1d(p)]


def _tfd(sys: control.TransferFunction) -> dict:
    """``{"num", "den"}`` of a SISO system, the denominator monic."""
    import control
    sys = control.ss2tf(sys) if isinstance(sys, control.StateSpace) else sys
    lead = sys.den[0][0][0]
    return {"num": _coef(sys.num[0][0] / lead), "den": _coef(sys.den[0][0] / lead)}


def _synthesis_document(design: Any) -> dict:
    syn = design.synthesis
    d = design.spec.design
    out = {"engine": design.engine, "requested_engine": d.engine, "limits": design.limits(),
           "limit_statement": design.limit_statement(), "selection": design.selection,
           "gamma": syn.gamma, "pade_order": syn.pade_order, "pade_error": syn.pade_error,
           "r_full_order": syn.full_order, "q_order": design.qfilter.order,
           "rs_target": d.rs_target, "noise_gain_bound": d.noise_gain,
           "noise_gain_rule": d.noise_statement}
    if design.engine == "convex":
        out.update(objective=syn.objective, objective_value=syn.objective_value,
                   basis_size=syn.full_order, basis_pole=syn.basis_pole, solves=syn.solves,
                   refinements=syn.refinements, solve_time_s=syn.solve_time)
    if design.engine == "fixed":
        out["lead"] = list(syn.lead) if syn.lead else None
    return out


def design_document(design: Any) -> dict:
    """The design.json document of a design (schema :data:`SCHEMA`; docs/design-json.md).

    Parameters
    ----------
    design : Design
        A design made by :func:`dobsyn.design` (or read by :func:`dobsyn.load_design`).

    Returns
    -------
    dict
        The document, JSON-serializable after :func:`dobsyn.files.jsonable`.
    """
    from .measured import measured_document
    c, p, spec = design.certificates, design.plant, design.spec
    fit = design.weight_fit
    return {
        "schema": SCHEMA,
        "dobsyn_version": __version__,
        "spec_fingerprint": spec.fingerprint(),
        "time_unit": spec.time_unit,
        "plant": {"num": _coef(p.num), "den": _coef(p.den), "delay": p.delay,
                  "rhp_zeros": [[float(z.real), float(z.imag)] for z in p.rhp_zeros],
                  "relative_degree": p.relative_degree, "order": p.order,
                  "cancelled_factors": p.cancelled, "dc_gain": p.dc_gain,
                  "nominal_parameters": dict(spec.nominal),
                  "uncertain_parameters": {k: list(v) for k, v in spec.uncertain.items()}},
        "uncertainty": {"description": spec.uncertainty_description(),
                        "assumed_default": spec.assumed_uncertainty,
                        "relative": dict(spec.relative),
                        "intervals": {k: list(v) for k, v in spec.family().intervals.items()},
                        "members": [{"num": _coef(m.num), "den": _coef(m.den),
                                     "delay": m.delay} for m in spec.members],
                        "measured": measured_document(spec.members, p,
                                                      design.qfilter.q_prime)},
        "q": _tfd(design.q),
        "q_over_pn": _tfd(design.q_over_pn),
        "q_factors": {"allpass": _tfd(p.allpass), "rolloff": _tfd(design.synthesis.rolloff),
                      "r": _tfd(design.qfilter.q_factors[2])},
        "prefilter": {**_tfd(design.prefilter.f), "lambda": design.prefilter.lam},
        "controller": _tfd(design.prefilter.controller),
        "uncertainty_weight": {**_tfd(design.uncertainty_weight), "fitted": fit is not None,
                               "fit_order": None if fit is None else fit.order},
        "performance_weight": {**_tfd(design.performance_weight), "wb": design.synthesis.wb},
        "certificates": {**c.to_dict(), "passed": design.passed,
                         "failures": design.failures()},
        "performance": {"disturbance_bandwidth": c.disturbance_bandwidth,
                        "noise_gain": c.noise_gain, "sensitivity_peak": c.sensitivity_peak,
                        "recovery_bandwidth": c.recovery_bandwidth,
                        "optimality": design.optimality},
        "synthesis": _synthesis_document(design),
        "time_grid": design.time_grid,
        "elapsed_s": design.elapsed,
        "stage_seconds": design.stages,
        "config_toml": spec.source,
    }


def _from_schema_1(doc: dict) -> dict:
    """Schema 1 (dobsyn 0.1.0 before the ``schema`` key) has the keys of schema 2."""
    return {**doc, "schema": 2}


#: ``{n: f}``: ``f`` turns a schema-``n`` document into a schema ``n + 1`` one.
UPGRADES: dict[int, Callable[[dict], dict]] = {1: _from_schema_1}


def upgrade(doc: dict) -> dict:
    """A design.json document brought to schema :data:`SCHEMA` through :data:`UPGRADES`.

    A document without a ``schema`` key is schema 1.

    Parameters
    ----------
    doc : dict
        The parsed document.

    Returns
    -------
    dict
        The document at schema :data:`SCHEMA` (``doc`` itself when it already is).

    Raises
    ------
    InputError
        A schema that is not a positive integer, or one newer than this dobsyn reads.
    """
    n = doc.get("schema", 1)
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise InputError("design.json schema", f"must be a positive integer, got {n!r}")
    if n > SCHEMA:
        raise InputError("design.json schema", f"is {n}, written by dobsyn "
                         f"{doc.get('dobsyn_version')!r}; this dobsyn {__version__} reads "
                         f"schemas up to {SCHEMA}: upgrade dobsyn")
    while n < SCHEMA:
        doc, n = UPGRADES[n](doc), n + 1
    return doc


def _node(doc: dict, path: str) -> dict:
    node = doc
    for key in path.split("."):
        if not isinstance(node, dict) or key not in node:
            raise InputError(f"design.json {path}", "is missing")
        node = node[key]
    if not isinstance(node, dict):
        raise InputError(f"design.json {path}", "must be an object with num and den")
    return node


def _coefficients(node: dict, path: str, key: str) -> np.ndarray:
    fld = f"design.json {path}.{key}"
    v = node.get(key)
    if not isinstance(v, list) or not v:
        raise InputError(fld, "must be a non-empty list of numbers")
    if len(v) > MAX_COEFFICIENTS:
        raise InputError(fld, f"has {len(v)} coefficients (order {len(v) - 1}); at most "
                         f"{MAX_COEFFICIENTS} are accepted")
    for i, c in enumerate(v):
        if isinstance(c, bool) or not isinstance(c, Real) or not math.isfinite(c):
            raise InputError(f"{fld}[{i}]", f"must be a finite number, got {c!r}")
    return np.asarray(v, dtype=float)


def _transfer_function(doc: dict, path: str) -> tuple[np.ndarray, np.ndarray]:
    node = _node(doc, path)
    num, den = (_coefficients(node, path, k) for k in ("num", "den"))
    if den[0] == 0.0:
        raise InputError(f"design.json {path}.den", "leading coefficient is zero")
    if not np.any(num):
        raise InputError(f"design.json {path}.num", "is zero")
    return num, den


def _response(tf: tuple[np.ndarray, np.ndarray], s: np.ndarray) -> np.ndarray:
    with np.errstate(all="ignore"):
        return np.polyval(tf[0], s) / np.polyval(tf[1], s)


def _check_agreement(name: str, stored: tuple[np.ndarray, np.ndarray], product: np.ndarray,
                     s: np.ndarray) -> None:
    """``stored`` and ``product`` agree, relative to the product, where both are finite."""
    a, b = _response(stored, s), product
    finite = np.isfinite(a) & np.isfinite(b)
    if not np.any(finite):
        raise InputError(f"design.json {name}", "cannot be evaluated (coefficients overflow)")
    ok = finite & (np.abs(b) > 1e-12 * np.max(np.abs(b[finite])))
    with np.errstate(all="ignore"):
        rel = np.abs(a[ok] - b[ok]) / np.abs(b[ok])
    if np.max(rel) > AGREEMENT:
        i = int(np.argmax(rel))
        raise InputError(f"design.json {name}", f"does not equal what its factors give "
                         f"(relative difference {rel[i]:.3g} at w = {s[ok][i].imag:.4g} "
                         "rad per time unit)")


def _grid(*dens: np.ndarray) -> np.ndarray:
    """61 points of the imaginary axis over six decades about the poles' geometric mean."""
    roots = np.concatenate([np.roots(d) for d in dens])
    mags = np.abs(roots[np.abs(roots) > 0])
    center = float(np.exp(np.mean(np.log(mags)))) if mags.size else 1.0
    return 1j * center * np.geomspace(1e-3, 1e3, 61)


def validate_document(doc: object) -> dict:
    """Check a parsed design.json (module docstring) and return it.

    Parameters
    ----------
    doc : object
        What ``json.loads`` returned.

    Returns
    -------
    dict
        ``doc``, checked.

    Raises
    ------
    InputError
        Naming the first field that is missing or malformed, or the filter that does not
        equal its factors.
    """
    if not isinstance(doc, dict):
        raise InputError("design.json", "is not a JSON object")
    tfs = {p: _transfer_function(doc, p) for p in TRANSFER_FUNCTIONS}
    delay = doc["plant"].get("delay")
    if isinstance(delay, bool) or not isinstance(delay, (int, float)) or not (
            math.isfinite(delay) and delay >= 0):
        raise InputError("design.json plant.delay", f"must be a finite number >= 0, got "
                         f"{delay!r}")
    s = _grid(tfs["plant"][1], tfs["q"][1])
    with np.errstate(all="ignore"):   # an overflow is a non-finite value, refused below
        q = _response(tfs["q_factors.allpass"], s) * _response(tfs["q_factors.rolloff"], s) \
            * _response(tfs["q_factors.r"], s)
        qp = q / _response(tfs["plant"], s)
    _check_agreement("q", tfs["q"], q, s)
    _check_agreement("q_over_pn", tfs["q_over_pn"], qp, s)
    return doc


def _stored_measurements(doc: dict) -> list[Measurement] | None:
    """The measurements design.json keeps (``uncertainty.measured.members``), checked."""
    measured = (doc.get("uncertainty") or {}).get("measured") if isinstance(
        doc.get("uncertainty"), dict) else None
    if measured is None:
        return None
    from .identification.frequency import measurement
    members = measured.get("members") if isinstance(measured, dict) else None
    if not isinstance(members, list):
        raise InputError("design.json uncertainty.measured.members", "must be a list")
    out = []
    for i, m in enumerate(members):
        fld = f"design.json uncertainty.measured.members[{i}]"
        if not isinstance(m, dict):
            raise InputError(fld, "must be an object with w, re, im")
        cols = {}
        for k in ("w", "re", "im"):
            v = m.get(k)
            if not isinstance(v, list) or not all(
                    isinstance(c, Real) and not isinstance(c, bool) for c in v):
                raise InputError(f"{fld}.{k}", "must be a list of numbers")
            cols[k] = np.asarray(v, dtype=float)
        if cols["re"].size != cols["im"].size:
            raise InputError(f"{fld}.im", "must have as many values as re")
        name = m["name"] if isinstance(m.get("name"), str) else fld
        coh = m.get("coh")
        if coh is not None and not (isinstance(coh, list) and all(
                isinstance(c, Real) and not isinstance(c, bool) for c in coh)):
            raise InputError(f"{fld}.coh", "must be a list of numbers or null")
        try:
            out.append(measurement(cols["w"], cols["re"] + 1j * cols["im"], name=name,
                                   coherence=coh))
        except InputError as e:
            raise InputError(fld, e.problem) from None
    return out


def _number(node: dict, path: str, key: str, optional: bool = True,
            integer: bool = False) -> Any:
    v = node.get(key)
    if v is None and optional:
        return None
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or (
            integer and not isinstance(v, int)):
        kind = "an integer" if integer else "a finite number"
        raise InputError(f"design.json {path + '.' if path else ''}{key}", f"must be {kind}"
                         f"{' or null' if optional else ''}, got {v!r}")
    return v


def _table(doc: dict, key: str) -> dict:
    v = doc.get(key)
    if not isinstance(v, dict):
        raise InputError(f"design.json {key}", "must be an object")
    return v


@dataclass(frozen=True)
class StoredSynthesis:
    """The synthesis record of a design read back from design.json: what the engine
    reported, without its solver state (nothing is re-solved).

    Attributes
    ----------
    engine : str
        "hinf", "convex" or "fixed".
    rolloff : control.TransferFunction
        ``Gr``, the exact factor of ``Q = A Gr R``.
    wb : float or None
        The W_S bandwidth designed for.
    gamma : float or None
        The H-infinity level (None without one).
    pade_order : int or None
        The synthesis' Padé order.
    pade_error : float or None
        Its exact-delay check.
    full_order : int
        Order of R before reduction.
    objective : str or None
        The convex engine's objective.
    objective_value : float or None
        Its value.
    basis_pole : float or None
        Its Laguerre pole.
    solves : int or None
        Its convex programs solved.
    refinements : int or None
        Its grid refinements.
    solve_time : float or None
        Its seconds in the solver.
    lead : tuple or None
        The fixed form's lead-lag (alpha, gamma), if any.
    """

    engine: str
    rolloff: control.TransferFunction
    wb: float | None
    gamma: float | None
    pade_order: int | None
    pade_error: float | None
    full_order: int
    objective: str | None = None
    objective_value: float | None = None
    basis_pole: float | None = None
    solves: int | None = None
    refinements: int | None = None
    solve_time: float | None = None
    lead: tuple | None = None

    @property
    def lam(self) -> float:
        """The fixed form's lam from ``Gr = 1/(lam s + 1)^rho`` (stored monic)."""
        den = self.rolloff.den[0][0]
        return float(den[-1] ** (-1.0 / (den.size - 1)))


def _stored_synthesis(doc: dict, rolloff: control.TransferFunction) -> StoredSynthesis:
    syn, path = _table(doc, "synthesis"), "synthesis"
    if syn.get("engine") not in ENGINES:
        raise InputError("design.json synthesis.engine", f"must be one of {list(ENGINES)}, "
                         f"got {syn.get('engine')!r}")
    objective = syn.get("objective")
    if objective is not None and not isinstance(objective, str):
        raise InputError("design.json synthesis.objective", "must be a string or null")
    lead = syn.get("lead")
    if lead is not None and not (isinstance(lead, list) and len(lead) == 2 and all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
            for v in lead)):
        raise InputError("design.json synthesis.lead", "must be two finite numbers or null")
    if not isinstance(syn.get("selection"), (dict, list, type(None))):
        raise InputError("design.json synthesis.selection", "must be an object, a list or null")
    def number(key: str, **kw: Any) -> Any:
        return _number(syn, path, key, **kw)
    return StoredSynthesis(
        engine=syn["engine"], rolloff=rolloff,
        wb=_number(_table(doc, "performance_weight"), "performance_weight", "wb"),
        gamma=number("gamma"), pade_order=number("pade_order", integer=True),
        pade_error=number("pade_error"),
        full_order=number("r_full_order", optional=False, integer=True),
        objective=objective, objective_value=number("objective_value"),
        basis_pole=number("basis_pole"), solves=number("solves", integer=True),
        refinements=number("refinements", integer=True), solve_time=number("solve_time_s"),
        lead=tuple(lead) if lead else None)


@dataclass(frozen=True)
class StoredDesign:
    """A design.json read back as objects by :func:`read_design`, every part checked.

    Attributes
    ----------
    spec : Spec
        The configuration it belongs to (the one given, or the stored ``config_toml``),
        with the simulation step the design was made at (``time_grid.dt``, where dobsyn
        chose the step and refined it for this Q).
    qfilter : QFilter
        Q rebuilt from its stored factors (``Q = A Gr R``, A from the nominal plant).
    prefilter : control.TransferFunction
        The reference prefilter F.
    prefilter_lambda : float
        Its IMC time constant.
    uncertainty_weight : control.TransferFunction
        W_T.
    weight_fit_order : int or None
        The order W_T was fitted at, None when it was given.
    performance_weight : control.TransferFunction
        W_S.
    synthesis : StoredSynthesis
        What the engine reported.
    continuous : dict
        The stored continuous-time figures the sampled loop is compared with:
        ``noise_gain``, ``family_worst_rs``, ``disturbance_bandwidth``.
    selection : object
        ``synthesis.selection`` (engine "best": every candidate and why).
    optimality : dict or None
        ``performance.optimality``, when assessed.
    elapsed : float
        Seconds the design took.
    fingerprint : str
        ``spec_fingerprint``.
    document : dict
        The document itself, upgraded to schema :data:`SCHEMA`.
    """

    spec: Spec
    qfilter: QFilter
    prefilter: control.TransferFunction
    prefilter_lambda: float
    uncertainty_weight: control.TransferFunction
    weight_fit_order: int | None
    performance_weight: control.TransferFunction
    synthesis: StoredSynthesis
    continuous: dict
    selection: Any
    optimality: dict | None
    elapsed: float
    fingerprint: str
    document: dict

    @property
    def filters(self) -> LoopFilters:
        """What the simulator and the discretization need: Q, Q Pn^-1, F and taun."""
        from .loop import LoopFilters
        return LoopFilters.from_qfilter(self.qfilter, self.prefilter)


def _stored_step(doc: dict, spec: Spec) -> Spec:
    """``spec`` with the step and the horizon its design was made at (``time_grid``), where
    dobsyn chose them: the step refined for that Q, the horizon raised to where its error
    settles; a configured dt or t_final is kept."""
    from .spec import MAX_STEPS
    sc, grid = spec.simulation, doc.get("time_grid")
    if grid is None:
        return spec
    if not isinstance(grid, dict):
        raise InputError("design.json time_grid", "must be an object")
    t_final = _number(grid, "time_grid", "t_final")
    if sc.horizon_reason != "given" and t_final is not None and t_final != sc.t_final:
        why = grid.get("horizon_reason")
        if not (sc.t_final < t_final and t_final / sc.dt <= MAX_STEPS and isinstance(why, str)):
            raise InputError("design.json time_grid.t_final", f"must be a horizon above the "
                             f"rule's {sc.t_final:g} {spec.time_unit} with its horizon_reason, "
                             f"got {t_final!r}")
        sc = dataclasses.replace(sc, t_final=t_final, horizon_reason=why)
    dt, why = _number(grid, "time_grid", "dt", optional=False), grid.get("dt_reason")
    if not (sc.dt_reason == "given" and dt > 0 or dt == sc.dt):
        if not (0 < dt < sc.dt and sc.t_final / dt <= MAX_STEPS and isinstance(why, str)):
            raise InputError("design.json time_grid.dt", f"must be a step below the rule's "
                             f"{sc.dt:g} {spec.time_unit} with its dt_reason, got {dt!r}")
        sc = dataclasses.replace(sc, dt=dt, dt_reason=why)
    return dataclasses.replace(spec, simulation=sc)


def _stored_optimality(doc: dict) -> dict | None:
    """``performance.optimality``, checked (the verdict prints its statement)."""
    o = _table(doc, "performance").get("optimality")
    if o is None:
        return None
    if not (isinstance(o, dict) and isinstance(o.get("statement"), str)):
        raise InputError("design.json performance.optimality", "must be a table with a "
                         "statement, as dobsyn design --optimality writes it")
    return o


def _continuous(doc: dict) -> dict:
    cert = _table(doc, "certificates")
    return {k: _number(cert, "certificates", k, optional=k == "disturbance_bandwidth")
            for k in ("noise_gain", "family_worst_rs", "disturbance_bandwidth")}


def _document_tf(doc: dict, path: str) -> control.TransferFunction:
    import control
    return control.tf(*_transfer_function(doc, path))


def _prefilter_lambda(doc: dict) -> float:
    lam = _number(_table(doc, "prefilter"), "prefilter", "lambda", optional=False)
    if not lam > 0:
        raise InputError("design.json prefilter.lambda", f"must be positive, got {lam!r}")
    return float(lam)


def _fit_order(doc: dict) -> int | None:
    """The order W_T was fitted at, None when it was given."""
    w_t = _table(doc, "uncertainty_weight")
    if not isinstance(w_t.get("fitted"), bool):
        raise InputError("design.json uncertainty_weight.fitted", "must be true or false")
    if not w_t["fitted"]:
        return None
    return _number(w_t, "uncertainty_weight", "fit_order", optional=False, integer=True)


def _check_nominal(doc: dict, spec: Spec) -> None:
    """The stored plant is the configuration's nominal (same delay, same response)."""
    nominal = spec.family().nominal
    if not math.isclose(doc["plant"]["delay"], nominal.delay, rel_tol=AGREEMENT,
                        abs_tol=1e-12):
        raise InputError("design.json plant.delay", f"is {doc['plant']['delay']!r}, the "
                         f"configuration's nominal has {nominal.delay!r}")
    s = _grid(nominal.den)
    _check_agreement("plant", _transfer_function(doc, "plant"),
                     np.polyval(nominal.num, s) / np.polyval(nominal.den, s), s)


def read_design(path: str | Path, spec: Spec | None = None) -> StoredDesign:
    """Read a design.json as objects: schema, contents (:func:`validate_document`), spec
    fingerprint and nominal plant checked.

    Without ``spec`` the configuration stored in the file (``config_toml``) is used, and the
    file must agree with it; with ``spec`` the file must have been designed for that spec.

    Parameters
    ----------
    path : str or pathlib.Path
        The design.json.
    spec : Spec, optional
        The configuration it must belong to.

    Returns
    -------
    StoredDesign
        The design's parts.

    Raises
    ------
    InputError
        Unreadable, a newer schema, malformed, no stored configuration, or another plant
        family; the message names the field.
    """
    try:
        doc = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise InputError("design.json", f"cannot read {path}: {e}") from None
    doc = validate_document(upgrade(doc) if isinstance(doc, dict) else doc)
    # after the checks: these load python-control
    from .config import loads_config
    from .loop import QFilter
    if spec is None:
        if not isinstance(doc.get("config_toml"), str) or not doc["config_toml"]:
            raise InputError("design.json", "has no config_toml (written from the Python API?); "
                             "design again with the CLI")
        spec = loads_config(doc["config_toml"], stored=_stored_measurements(doc))
    if doc.get("spec_fingerprint") != spec.fingerprint():
        raise InputError("design.json", f"{path} was designed for another plant family than "
                         "this configuration; run 'dobsyn design' again or use another --out")
    _check_nominal(doc, spec)
    spec = _stored_step(doc, spec)
    rolloff = _document_tf(doc, "q_factors.rolloff")
    nominal = spec.family().nominal
    return StoredDesign(
        spec=spec,
        qfilter=QFilter.from_structure(nominal, rolloff, _document_tf(doc, "q_factors.r")),
        prefilter=_document_tf(doc, "prefilter"), prefilter_lambda=_prefilter_lambda(doc),
        uncertainty_weight=_document_tf(doc, "uncertainty_weight"),
        weight_fit_order=_fit_order(doc),
        performance_weight=_document_tf(doc, "performance_weight"),
        synthesis=_stored_synthesis(doc, rolloff), continuous=_continuous(doc),
        selection=doc["synthesis"].get("selection"), optimality=_stored_optimality(doc),
        elapsed=float(_number(doc, "", "elapsed_s", optional=False)),
        fingerprint=doc["spec_fingerprint"], document=doc)
