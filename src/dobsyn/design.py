"""The design pipeline and its result.

    Spec -> PlantFamily -> W_T (given, or fitted to the exact-delay envelope)
         -> H-infinity Q (synthesis/hinf.py) -> IMC prefilter -> certificates

``design(spec)`` returns a frozen :class:`Design`; ``Design.to_dict()`` is the
``design.json`` schema of issue 2 (coefficients in descending powers of s).
"""

from __future__ import annotations

import hashlib
import json
import time
from dataclasses import dataclass
from pathlib import Path

import control
import numpy as np

from . import __version__
from .certificates import Certificates, certify, characteristic_band, frequency_grid
from .config import Spec, loads_config
from .errors import InputError
from .family import PlantFamily
from .loop import QFilter
from .plant import DelayPlant
from .prefilter import Prefilter, imc_prefilter
from .synthesis.convex import ConvexOptions, ConvexResult, convex_dob
from .synthesis.hinf import HinfOptions, HinfResult, hinf_dob
from .weights import WeightFit, fit_uncertainty_weight, performance_weight, uncertainty_envelope

__all__ = ["Design", "design", "uncertainty_weight", "spec_fingerprint", "verification_members",
           "load_design_document"]

FIT_POINTS, CHECK_POINTS = 300, 3000


def uncertainty_weight(family: PlantFamily, max_order: int = 4,
                       members: list[DelayPlant] | None = None) -> WeightFit:
    """Fit ``W_T`` over ``max_p |Delta_p(jw)|`` (exact delays) of every family member.

    Fitted on a 300-point grid, checked (and the gain raised if needed) on a
    3000-point grid over the same band (docs/method.md section 3).  ``members`` defaults to
    the family's nominal, corners and samples.
    """
    members = family.members() if members is None else members
    band = characteristic_band(family.nominal)
    w, wd = frequency_grid(band, FIT_POINTS), frequency_grid(band, CHECK_POINTS)
    return fit_uncertainty_weight(w, uncertainty_envelope(family.deltas(w, members)), wd,
                                  uncertainty_envelope(family.deltas(wd, members)), max_order)


def spec_fingerprint(spec: Spec) -> str:
    """A hash of what determines the plant family, so a design.json can be matched to its config."""
    m = spec.model
    key = json.dumps({"model": m.model, "num": list(m.num), "den": list(m.den),
                      "delay": m.delay, "nominal": dict(spec.nominal),
                      "uncertain": {k: list(v) for k, v in spec.uncertain.items()},
                      "relative": dict(spec.relative),
                      "members": [[list(p.num), list(p.den), p.delay] for p in spec.members]},
                     sort_keys=True, default=str)
    return hashlib.sha256(key.encode()).hexdigest()[:16]


def verification_members(spec: Spec, fitted: list[DelayPlant] | None = None) -> list[DelayPlant]:
    """The members every certificate is computed on: those the W_T fit saw (``fitted``:
    nominal, corners, seeded draws) plus as many fresh draws from another seed (out of
    sample)."""
    family = spec.family()
    fitted = family.members() if fitted is None else fitted
    return list(fitted) + family.members(family.sample_params(seed=spec.seed + 1))


def load_design_document(path: Path, spec: Spec | None = None) -> tuple[dict, Spec]:
    """Read a design.json: dobsyn version, keys and spec fingerprint checked.

    Without ``spec`` the configuration stored in the file (``config_toml``) is used, and the
    file must agree with it; with ``spec`` the file must have been designed for that spec.
    Raises :class:`InputError` naming what does not match.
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
        spec = loads_config(doc["config_toml"])
    if doc.get("spec_fingerprint") != spec_fingerprint(spec):
        raise InputError("design.json", f"{path} was designed for another plant family than "
                         "this configuration; run 'dobsyn design' again or use another --out")
    return doc, spec


@dataclass(frozen=True)
class Design:
    """A certified H-infinity DOB design (see :func:`design`)."""

    spec: Spec
    plant: DelayPlant
    qfilter: QFilter
    uncertainty_weight: control.TransferFunction
    weight_fit: WeightFit | None
    performance_weight: control.TransferFunction
    prefilter: Prefilter
    certificates: Certificates
    synthesis: HinfResult
    elapsed: float

    @property
    def q(self) -> control.TransferFunction:
        """Delay-free Q; the loop uses ``Q e^{-taun s}``."""
        return self.qfilter.q

    @property
    def q_over_pn(self) -> control.TransferFunction:
        return self.qfilter.q_over_pn

    @property
    def engine(self) -> str:
        return "convex" if isinstance(self.synthesis, ConvexResult) else "hinf"

    def failures(self) -> list[str]:
        d = self.spec.design
        rs = 1.0 if d.fixed else d.rs_target
        convex = self.engine == "convex"
        out = self.certificates.failures(rs_target=np.inf if convex else rs,
                                         noise_gain=d.noise_gain)
        if convex and self.certificates.family_worst_rs > rs:
            # no W_T here: the members themselves carry the RS requirement
            out.append(f"family worst |Delta Q'| = {self.certificates.family_worst_rs:.4g} > {rs:.4g}")
        return out

    @property
    def passed(self) -> bool:
        return not self.failures()

    def to_dict(self) -> dict:
        c = self.certificates
        p = self.plant
        return {
            "dobsyn_version": __version__,
            "spec_fingerprint": spec_fingerprint(self.spec),
            "plant": {"num": _coef(p.num), "den": _coef(p.den), "delay": p.delay,
                      "rhp_zeros": [[float(z.real), float(z.imag)] for z in p.rhp_zeros],
                      "relative_degree": p.relative_degree, "order": p.order,
                      "cancelled_factors": p.cancelled, "dc_gain": p.dc_gain,
                      "nominal_parameters": dict(self.spec.nominal),
                      "uncertain_parameters": {k: list(v) for k, v in self.spec.uncertain.items()}},
            "uncertainty": {"description": self.spec.uncertainty_description(),
                            "assumed_default": self.spec.assumed_uncertainty,
                            "relative": dict(self.spec.relative),
                            "intervals": {k: list(v) for k, v in
                                          self.spec.family().intervals.items()},
                            "members": [{"num": _coef(m.num), "den": _coef(m.den),
                                         "delay": m.delay} for m in self.spec.members]},
            "q": _tfd(self.q),
            "q_over_pn": _tfd(self.q_over_pn),
            "q_factors": {"allpass": _tfd(p.allpass), "rolloff": _tfd(self.synthesis.rolloff),
                          "r": _tfd(self.qfilter.q_factors[2])},
            "prefilter": {**_tfd(self.prefilter.f), "lambda": self.prefilter.lam},
            "controller": _tfd(self.prefilter.controller),
            "uncertainty_weight": {**_tfd(self.uncertainty_weight),
                                   "fitted": self.weight_fit is not None,
                                   "fit_order": None if self.weight_fit is None else self.weight_fit.order},
            "performance_weight": {**_tfd(self.performance_weight), "wb": self.synthesis.wb},
            "certificates": {**c.to_dict(), "passed": self.passed, "failures": self.failures()},
            "performance": {"disturbance_bandwidth": c.disturbance_bandwidth,
                            "noise_gain": c.noise_gain, "sensitivity_peak": c.sensitivity_peak,
                            "recovery_bandwidth": c.recovery_bandwidth},
            "synthesis": {"engine": self.engine, "gamma": self.synthesis.gamma,
                          "pade_order": self.synthesis.pade_order,
                          "pade_error": self.synthesis.pade_error,
                          "r_full_order": self.synthesis.full_order,
                          "q_order": self.qfilter.order, "rs_target": self.spec.design.rs_target,
                          "noise_gain_bound": self.spec.design.noise_gain,
                          **({"objective": self.spec.design.objective,
                              "objective_value": self.synthesis.objective_value,
                              "basis_size": self.synthesis.full_order,
                              "basis_pole": self.synthesis.basis_pole,
                              "solves": self.synthesis.solves,
                              "refinements": self.synthesis.refinements,
                              "solve_time_s": self.synthesis.solve_time}
                             if self.engine == "convex" else {})},
            "elapsed_s": self.elapsed,
            "config_toml": self.spec.source,
        }

    def summary(self) -> str:
        c = self.certificates
        lines = [
            f"plant      {self.plant.summary()}",
            f"family     {self.spec.uncertainty_description()}",
            f"Q          order {self.qfilter.order} (R {self.qfilter.q_factors[2].den[0][0].size - 1} "
            f"of {self.synthesis.full_order}), "
            + (f"Pade order {self.synthesis.pade_order}, gamma {self.synthesis.gamma:.3g}"
               if self.engine == "hinf" else
               f"convex engine ({self.spec.design.objective} {self.synthesis.objective_value:.4g}, "
               f"{self.synthesis.solves} solves, no Pade, no W_T)"),
            f"bandwidth  {_fmt(c.disturbance_bandwidth)} rad/s (|1 - Q'| = 1/sqrt 2); "
            f"nominal recovered up to {_fmt(c.recovery_bandwidth)} rad/s",
            f"robust     ||W_T Q|| = {_fmt(c.robust_stability_margin)} (target "
            f"{self.spec.design.rs_target:g}); family worst |Delta Q'| = {c.family_worst_rs:.3g} "
            f"over {c.family_members_checked} members, Nyquist "
            + ("all stable" if c.family_all_stable else f"FAILS for {list(c.family_unstable_members)}"),
            f"noise      ||Q Pn^-1|| = {c.noise_gain:.4g} (bound {self.spec.design.noise_gain:g}); "
            f"peak |1 - Q'| = {c.sensitivity_peak:.3g}",
            f"time       {self.elapsed:.2f} s",
        ]
        return "\n".join(lines)


def _coef(p) -> list[float]:
    return [float(x) for x in np.atleast_1d(p)]


def _tfd(sys) -> dict:
    sys = control.ss2tf(sys) if isinstance(sys, control.StateSpace) else sys
    lead = sys.den[0][0][0]  # monic denominator
    return {"num": _coef(sys.num[0][0] / lead), "den": _coef(sys.den[0][0] / lead)}


def _fmt(x) -> str:
    return "n/a" if x is None else f"{x:.4g}"


def design(spec: Spec) -> Design:
    """Run the whole pipeline of this module's docstring; certificates included.

    Raises :class:`~dobsyn.errors.InfeasibleError` when the automatic bandwidth
    search finds no robustly stable Q.  A fixed ``design.bandwidth`` is designed
    as asked and its certificates say whether it holds (``Design.failures()``).
    """
    t0 = time.perf_counter()
    family = spec.family()
    plant = family.nominal
    fitted_on = family.members()
    fit = None
    if spec.weight is None:
        fit = uncertainty_weight(family, spec.weight_order, fitted_on)
        w_t = fit.weight
    else:
        w_t = spec.weight
    d = spec.design
    opts = HinfOptions(rs_target=d.rs_target, noise_gain=d.noise_gain, bandwidth=d.bandwidth,
                       max_order=d.max_order, disturbance_frequencies=d.disturbance_frequencies,
                       peak=d.peak, ms=d.ms, es=d.es, rolloff_frequency=d.rolloff_frequency,
                       performance_weight=d.performance_weight)
    members = verification_members(spec, fitted_on)
    if d.engine == "convex":
        res = convex_dob(plant, members, ConvexOptions(
            rs_target=d.rs_target, noise_gain=d.noise_gain, objective=d.objective,
            basis_size=d.basis_size, basis_pole=d.basis_pole, max_order=d.max_order,
            rolloff_frequency=d.rolloff_frequency, disturbance_frequencies=d.disturbance_frequencies,
            peak=d.peak, ms=d.ms, es=d.es, bandwidth=d.bandwidth))
        # ||W_T Q|| is reported for the one schema; the members carry the RS requirement
        cert = certify(res.qfilter, family, w_t, members, gamma=res.gamma)
    else:
        res = hinf_dob(plant, w_t, opts)
        cert = certify(res.qfilter, family, w_t, members, gamma=res.gamma,
                       pade_order=res.pade_order, pade_error=res.pade_error)
    pre = imc_prefilter(plant, spec.prefilter_lambda, cert.disturbance_bandwidth)
    ws = (d.performance_weight if d.performance_weight is not None else
          performance_weight(res.wb if res.wb is not None else cert.disturbance_bandwidth,
                             d.ms, d.es, d.disturbance_frequencies, d.peak))
    return Design(spec, plant, res.qfilter, w_t, fit, ws, pre, cert, res,
                  time.perf_counter() - t0)
