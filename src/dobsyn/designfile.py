"""The design file (design.json): its identity and its reader.

design.json files are passed between people, so what is read is checked before anything is
built from it: the dobsyn version that wrote it, the plant family it belongs to (the
fingerprint of the configuration), and every transfer function in it (coefficients finite
numbers, lists of a bounded length, a nonzero leading denominator coefficient), and the
stored ``q`` and ``q_over_pn`` equal to what their factors give (``Q = A Gr R`` and
``Q Pn^{-1} = Q / Pn``).  Anything else is refused with :class:`~dobsyn.errors.InputError`
naming the field (exit status 2), within a second.  The writer is
:meth:`dobsyn.design.Design.to_dict`; the keys are listed in docs/design-json.md.
"""

from __future__ import annotations

import hashlib
import json
import math
from numbers import Real
from pathlib import Path

import numpy as np

from . import __version__
from .config import Spec, loads_config
from .errors import InputError
from .identification.frequency import Measurement, measurement
from .measured import MeasuredPlant

__all__ = ["spec_fingerprint", "load_design_document", "validate_document", "MAX_COEFFICIENTS",
           "TRANSFER_FUNCTIONS", "AGREEMENT"]

#: The longest coefficient list accepted (order 256; dobsyn writes filters of order < 100).
MAX_COEFFICIENTS = 257
#: The transfer functions of a design.json, by their path in the document.
TRANSFER_FUNCTIONS = ("plant", "q", "q_over_pn", "q_factors.allpass", "q_factors.rolloff",
                      "q_factors.r", "prefilter", "uncertainty_weight", "performance_weight")
#: Relative agreement required between ``q`` (and ``q_over_pn``) and their factors.
AGREEMENT = 1e-6


def spec_fingerprint(spec: Spec) -> str:
    """A hash of what determines the plant family, so a design.json can be matched to its config.

    Parameters
    ----------
    spec : Spec
        The problem.

    Returns
    -------
    str
        16 hexadecimal digits of the SHA-256 of the model, nominal values, intervals,
        relative ranges, explicit members and measured data.
    """
    m = spec.model
    key = json.dumps({"model": m.model, "num": list(m.num), "den": list(m.den),
                      "delay": m.delay, "nominal": dict(spec.nominal),
                      "uncertain": {k: list(v) for k, v in spec.uncertain.items()},
                      "relative": dict(spec.relative),
                      "members": [[list(p.num), list(p.den), p.delay] for p in spec.members],
                      "measured": [[m.w_data.tolist(), m.h_data.real.tolist(),
                                    m.h_data.imag.tolist(), m.between] for m in spec.members
                                   if isinstance(m, MeasuredPlant)]},
                     sort_keys=True, default=str)
    return hashlib.sha256(key.encode()).hexdigest()[:16]


def _node(doc: dict, path: str):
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


def _response(tf, s):
    with np.errstate(all="ignore"):
        return np.polyval(tf[0], s) / np.polyval(tf[1], s)


def _check_agreement(name: str, stored, product, s) -> None:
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
                         f"(relative difference {rel[i]:.3g} at w = {s[ok][i].imag:.4g} rad/s)")


def validate_document(doc) -> dict:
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
    roots = np.concatenate([np.roots(tfs[p][1]) for p in ("plant", "q")])
    mags = np.abs(roots[np.abs(roots) > 0])
    centre = float(np.exp(np.mean(np.log(mags)))) if mags.size else 1.0
    s = 1j * centre * np.geomspace(1e-3, 1e3, 61)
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


def load_design_document(path: Path, spec: Spec | None = None) -> tuple[dict, Spec]:
    """Read a design.json: dobsyn version, contents (:func:`validate_document`) and spec
    fingerprint checked.

    Without ``spec`` the configuration stored in the file (``config_toml``) is used, and the
    file must agree with it; with ``spec`` the file must have been designed for that spec.

    Parameters
    ----------
    path : pathlib.Path
        The design.json.
    spec : Spec, optional
        The configuration it must belong to.

    Returns
    -------
    doc : dict
        The parsed document.
    spec : Spec
        ``spec``, or the one read from ``config_toml``.

    Raises
    ------
    InputError
        Unreadable, another dobsyn version, malformed, no stored configuration, or another
        plant family.
    """
    try:
        doc = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise InputError("design.json", f"cannot read {path}: {e}") from None
    if not isinstance(doc, dict):
        raise InputError("design.json", "is not a JSON object")
    version = doc.get("dobsyn_version")
    if not isinstance(version, str) or version.split(".")[:2] != __version__.split(".")[:2]:
        raise InputError("design.json", f"was written by dobsyn {version!r}, this is "
                         f"{__version__}; design again")
    if spec is None:
        if not isinstance(doc.get("config_toml"), str) or not doc["config_toml"]:
            raise InputError("design.json", "has no config_toml (written from the Python API?); "
                             "design again with the CLI")
        spec = loads_config(doc["config_toml"], stored=_stored_measurements(doc))
    if doc.get("spec_fingerprint") != spec_fingerprint(spec):
        raise InputError("design.json", f"{path} was designed for another plant family than "
                         "this configuration; run 'dobsyn design' again or use another --out")
    return validate_document(doc), spec
