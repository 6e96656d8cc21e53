"""dobsyn: H-infinity optimal disturbance observers for stable NMP plants with dead time.

Public API (docs/method.md is the design reference)::

    import dobsyn
    spec = dobsyn.load_config("process.toml")
    d = dobsyn.design(spec)            # synthesis + exact-delay certificates
    d.q, d.q_over_pn                   # python-control TransferFunctions
    r = dobsyn.simulate(d, samples=200)   # exact-delay Monte Carlo over the family
    dob = dobsyn.DiscreteDOB.from_design(d, ts=0.01)   # sampled loop certified
    u = dob.step(y_meas, u_r)          # once per sample; dobsyn export writes it as C

The names are loaded on first use (PEP 562), so reading a configuration loads the model
layer only, not the synthesis, the compiled simulator or the plotting.
"""

from __future__ import annotations

import importlib
import sys
import types

__version__ = "0.1.0"

#: public name -> the module that owns it (layers: errors < lti < model < synthesis <
#: analysis, simulation, digital < design < compare, report, export, cli)
_HOME = {
    "DobsynError": "errors", "InfeasibleError": "errors", "InputError": "errors",
    "DelayPlant": "plant", "allpass": "plant",
    "PlantFamily": "family", "PlantModel": "family",
    "QFilter": "loop", "LoopFilters": "loop",
    "Scenario": "scenario", "Signal": "scenario",
    "actuator_weight": "weights", "fit_uncertainty_weight": "weights", "makeweight": "weights",
    "performance_weight": "weights",
    "DesignSpec": "options", "Spec": "spec", "load_config": "config", "loads_config": "config",
    "parse_config": "config",
    "hinf_dob": "synthesis.hinf",
    "Prefilter": "prefilter", "imc_prefilter": "prefilter",
    "Certificates": "certificates", "certify": "certificates",
    "SimulationResult": "simulation", "run_simulation": "simulation", "simulate": "simulation",
    "simulate_batch": "simulation", "monte_carlo": "simulation",
    "MonteCarloResult": "simulation",
    "DiscreteDOB": "digital", "SampledCertificates": "digital", "discretize": "digital",
    "Design": "design_result", "design": "design", "uncertainty_weight": "weights",
    "load_design": "design",
    "compare": "compare", "Comparison": "compare",
    "identify": "identification", "Identification": "identification",
    "Experiment": "identification", "read_csv": "identification",
    "read_record": "identification",
}

__all__ = ["__version__", *_HOME]


class _Package(types.ModuleType):
    """``design`` and ``simulate`` name both a submodule and its public function; the import
    system binds every loaded submodule on its package, which would hide the function."""

    def __setattr__(self, name: str, value: object) -> None:
        if name in _HOME and isinstance(value, types.ModuleType):
            return
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package


def __getattr__(name: str) -> object:
    home = _HOME.get(name)
    if home is None:
        raise AttributeError(f"module 'dobsyn' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{home}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_HOME))
