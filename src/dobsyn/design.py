"""The design pipeline: the steps from a configuration to a certified design, one call.

    Spec -> PlantFamily -> W_T (given, or fitted to the exact-delay envelope,
                                :func:`~dobsyn.weights.uncertainty_weight`)
         -> Q (engine "best": the H-infinity, fixed-form, FSP and convex-IAE candidates, the
            one with the least worst-case IAE over the family within every limit,
            :mod:`dobsyn.synthesis.choice`; or one engine)
         -> IMC prefilter -> certificates -> the step and the horizon checked on the result

``design(spec)`` returns a frozen :class:`~dobsyn.design_result.Design`; ``load_design``
reads one back from its design.json.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from .certificates import certify
from .design_result import Design
from .designfile import read_design
from .family import PlantFamily
from .loop import LoopFilters
from .lti import characteristic_band
from .objective import objective_scenario
from .plant import DelayPlant
from .prefilter import imc_prefilter
from .progress import Stopwatch, progress_bar, ticker
from .simulation import Settling, accurate_scenario
from .spec import Spec, verification_members
from .synthesis.choice import best_candidate, best_fixed_form, convex_candidate, start_helper
from .synthesis.convex import AUTO_BASIS
from .synthesis.hinf import hinf_dob
from .threads import one_blas_thread
from .weights import WeightFit, performance_weight, uncertainty_weight

__all__ = ["design", "load_design"]


_WEIGHTS: dict = {}   # (family fingerprint, samples, seed, order) -> WeightFit


def _fitted_weight(spec: Spec, family: PlantFamily, fitted_on: list[DelayPlant]) -> WeightFit:
    """:func:`uncertainty_weight` of the spec's family, fitted once per family: a comparison
    redesigns the same family with other engines and noise bounds (the fit is deterministic,
    and a WeightFit is frozen)."""
    key = (spec.fingerprint(), spec.samples, spec.seed, spec.weight_order)
    if key not in _WEIGHTS:
        if len(_WEIGHTS) >= 32:
            _WEIGHTS.clear()
        _WEIGHTS[key] = uncertainty_weight(family, spec.weight_order, fitted_on)
    return _WEIGHTS[key]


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
    t0, clock = time.perf_counter(), Stopwatch()
    unstepped: dict[str, Any] = {}   # the parts that do not depend on the time step
    if best:
        start_helper()   # it imports while W_T is fitted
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
    return _judged_as(out, dataclasses.replace(out, elapsed=time.perf_counter() - t0,
                                               stages=clock.record()))


#: what a :class:`Design` computes once and caches (``functools.cached_property``)
_JUDGED = ("settling", "time_grid")


def _judged_as(judged: Design, d: Design) -> Design:
    """``d`` (the same Q, spec and members as ``judged``, another record of how long it took)
    with what ``judged`` already computed: ``dataclasses.replace`` makes a new object
    without its caches, and the settling certificate of a resonant plant is minutes of
    simulation (the summary and design.json would run it again)."""
    for name in _JUDGED:
        if name in judged.__dict__:
            d.__dict__[name] = judged.__dict__[name]
    return d


def _settled_horizon(d: Design) -> Design:
    """``d`` with its scenario's horizon raised to the one its error settles on
    (:attr:`Design.settling`), where dobsyn chose the horizon: every later simulation of the
    design (simulate, compare, the report's figures) then runs to the end of its response.
    A design whose error does not settle keeps its horizon (it fails its certificate, and a
    longer run shows no more of it)."""
    sc, s = d.spec.simulation, d.settling
    if sc.horizon_reason == "given" or s.horizon <= sc.t_final or not s.settled:
        return d
    spec = dataclasses.replace(d.spec, simulation=dataclasses.replace(
        sc, t_final=s.horizon, horizon_reason=f"{sc.horizon_reason}; doubled to "
        f"{s.horizon:.4g} {d.time_unit}, where this design's error settles"))
    out = dataclasses.replace(d, spec=spec)
    out.__dict__["settling"] = s   # the same Q, members and objective: already judged
    return out   # time_grid is judged again: it reports the raised horizon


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


def _design(spec: Spec, tick: Callable[[str], None], unstepped: dict[str, Any],
            clock: Stopwatch | None = None) -> Design:
    """:func:`design`; ``tick(what)`` after each candidate and the certificates.
    ``unstepped`` keeps what a design at a finer time step of the same spec reuses: the
    fitted W_T, the H-infinity candidate (frequency-domain computations) and the convex
    candidates (their IAE grid a whole multiple of the coarser step); a step chosen by
    dobsyn that proves too coarse for the designed Q makes :func:`design` run again.
    ``clock`` receives each stage's seconds."""
    t0, clock = time.perf_counter(), clock or Stopwatch()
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
    settled: dict[str, Settling] = {}   # the chosen Q's judgment, from the engine chooser
    engine = "hinf" if (d.engine == "best" and d.fixed) else d.engine
    if engine == "best":
        res, selection = best_candidate(spec, plant, w_t, fitted_on, members, tick, unstepped,
                                        clock, settled)
    elif engine == "convex":
        with clock("convex"):
            res = convex_candidate(spec, plant, members, d.objective)
    elif engine == "fixed":
        with clock("fixed"):
            res = best_fixed_form(spec, plant, fitted_on, members)
    else:
        if "hinf" not in unstepped:
            with clock("hinf"):
                unstepped["hinf"] = (hinf_dob(plant, w_t, d, spec.time_unit), None)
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
    out = Design(spec, plant, res.qfilter, w_t, fit, ws, pre, cert, res,
                 time.perf_counter() - t0, selection)
    if "chosen" in settled:   # the engine chooser judged this Q on these members already
        out.__dict__["settling"] = settled["chosen"]
    return out


@one_blas_thread
def load_design(path: str | Path, spec: Spec | None = None) -> Design:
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

    Examples
    --------
    A design written as design.json and read back, its certificates recomputed:

    >>> import dobsyn
    >>> spec = dobsyn.loads_config('[plant]\\nnum = [1.0]\\nden = [1.0, 1.0]\\ndelay = 0.5\\n'
    ...                            '[design]\\nengine = "hinf"')
    >>> d = dobsyn.design(spec)
    >>> import json, pathlib, tempfile
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "design.json"
    >>> _ = path.write_text(json.dumps(d.to_dict()))
    >>> back = dobsyn.load_design(path)
    >>> back.engine, back.passed, back.qfilter.order == d.qfilter.order
    ('hinf', True, True)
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

