"""dobsyn: H-infinity optimal disturbance observers for stable NMP plants with dead time.

Public API (docs/method.md is the design reference)::

    import dobsyn
    spec = dobsyn.load_config("process.toml")
    d = dobsyn.design(spec)            # synthesis + exact-delay certificates
    d.q, d.q_over_pn                   # python-control TransferFunctions
    r = dobsyn.simulate(d, samples=200)   # exact-delay Monte Carlo over the family
    dob = dobsyn.DiscreteDOB.from_design(d, ts=0.01)   # sampled loop certified
    u = dob.step(y_meas, u_r)          # once per sample; dobsyn export writes it as C
"""

__version__ = "0.1.0"

from .certificates import Certificates, certify  # noqa: E402
from .config import DesignSpec, Spec, load_config, loads_config, parse_config  # noqa: E402
from .design import Design, design, uncertainty_weight  # noqa: E402
from .digital import DiscreteDOB, SampledCertificates, discretize  # noqa: E402
from .errors import DobsynError, InfeasibleError, InputError  # noqa: E402
from .family import PlantFamily, PlantModel  # noqa: E402
from .loop import QFilter  # noqa: E402
from .plant import DelayPlant, allpass  # noqa: E402
from .prefilter import Prefilter, imc_prefilter  # noqa: E402
from .simulate import (LoopFilters, Scenario, Signal, SimulationResult,  # noqa: E402
                       run_simulation, simulate, simulate_batch)
from .synthesis.hinf import HinfOptions, hinf_dob  # noqa: E402
from .weights import (actuator_weight, fit_uncertainty_weight, makeweight,  # noqa: E402
                      performance_weight)

__all__ = ["__version__", "Certificates", "certify", "DesignSpec", "Spec", "load_config",
           "loads_config", "parse_config", "Design", "design", "uncertainty_weight", "DobsynError",
           "InfeasibleError", "InputError", "PlantFamily", "PlantModel", "QFilter",
           "DelayPlant", "allpass", "Prefilter", "imc_prefilter", "HinfOptions", "hinf_dob",
           "actuator_weight", "fit_uncertainty_weight", "makeweight", "performance_weight",
           "LoopFilters", "Scenario", "Signal", "SimulationResult", "run_simulation",
           "simulate", "simulate_batch", "DiscreteDOB", "SampledCertificates", "discretize"]
