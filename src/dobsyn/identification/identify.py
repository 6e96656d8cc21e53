"""``identify``: from step tests to the plant family a design can trust.

records -> checked experiments (:mod:`.data`) -> a fit of each candidate structure
(:mod:`.fit`) -> the structure chosen on an information criterion and on what the data
resolves -> residual tests (:mod:`.diagnostics`) -> the family the data supports, widened
until it contains the records (:mod:`.uncertainty`) -> ``identified.toml``, the
configuration ``dobsyn design`` reads (docs/identify.md).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from .. import __version__
from ..errors import InputError
from ..outputs import stamped
from ..threads import one_blas_thread
from .data import Experiment, experiments_from
from .diagnostics import ResidualTests, fit_percent, residual_tests
from .fit import CONFIDENCE, ModelFit, bootstrapped, delay_grid, fit_structure
from .structures import AUTO_CANDIDATES, STRUCTURES, Structure
from .uncertainty import (
    CONTAIN_FRACTION,
    CONTAIN_SIGMAS,
    Member,
    bounded,
    box_corners,
    family_members,
    widened,
)

if TYPE_CHECKING:
    import pandas as pd


__all__ = ["Identification", "identify", "STRUCTURE_CHOICES"]

#: What ``structure`` accepts.
STRUCTURE_CHOICES = ("auto", *STRUCTURES)
#: Records of one process respond within this factor of each other's time scale.
SAME_PROCESS_RATIO = 20.0


@dataclass(frozen=True)
class Identification:
    """What ``identify`` found.

    Attributes
    ----------
    experiments : tuple of Experiment
        The records fitted.
    validation : tuple of Experiment
        Records kept out of the fit, used to validate it.
    nominal : ModelFit
        The chosen structure fitted to all records at once.
    fits : tuple of ModelFit
        The chosen structure fitted to each record alone.
    reason : str
        Why this structure, in words.
    candidates : tuple of dict
        Every structure tried: name, BIC, fit %, residual tests passed, unresolved parameter.
    tests : tuple of ResidualTests
        Residual tests of each record's own fit.
    widening : float
        Factor applied to the confidence half-widths so that the family contains the data.
    containment : float
        Least share of samples of any record inside the family's envelope.
    drift : bool
        Whether a linear drift was fitted.
    family : tuple of Member
        The family as explicit members; empty when it is the box of the nominal's intervals
        (one record whose residuals pass).
    richer : tuple of str
        Structures that explain the data better than the chosen one and whose fits are in
        the family (when the chosen one's residuals fail: what a step test cannot show of
        the faster dynamics is then not assumed away).
    validation_fit : tuple of float
        Fit % of each validation record under the nominal model.
    bootstrap : int
        Bootstrap replications behind the intervals (0: Gauss-Newton).

    Examples
    --------
    The shipped Wood-Berry step test as a first-order lag with dead time (time in minutes):

    >>> import dobsyn
    >>> from dobsyn.examples import data_path
    >>> ident = dobsyn.identify(dobsyn.read_csv(data_path("wood_berry_step")), structure="p1d")
    >>> ident.structure.name, round(ident.nominal.params["K"], 1), "[plant]" in ident.to_toml()
    ('p1d', 13.7, True)
    """

    experiments: tuple[Experiment, ...]
    validation: tuple[Experiment, ...]
    nominal: ModelFit
    fits: tuple[ModelFit, ...]
    reason: str
    candidates: tuple[dict, ...]
    tests: tuple[ResidualTests, ...]
    widening: float
    containment: float
    drift: bool
    family: tuple[Member, ...] = ()
    richer: tuple[str, ...] = ()
    validation_fit: tuple[float, ...] = field(default=())
    bootstrap: int = 0

    @property
    def structure(self) -> Structure:
        """The chosen structure."""
        return self.nominal.structure

    def intervals(self) -> dict[str, tuple[float, float]]:
        """The nominal's parameter intervals: confidence times ``widening``."""
        return {n: bounded(self.nominal, n, self.widening) for n in self.structure.parameters}

    def fit_percents(self) -> list[float]:
        """Fit % of each record's own fit."""
        return [fit_percent(e.y, f.yhat[0]) for e, f in zip(self.experiments, self.fits,
                                                            strict=True)]

    def signals(self) -> list[tuple[str, str]]:
        """``("input", "FIC101.OUT [%]")`` and the output's, as the first record names them
        (none for the default names ``u``, ``y`` without units)."""
        e = self.experiments[0]
        out = []
        for key, name, unit in (("input", e.signals[1], e.units[1]),
                                ("output", e.signals[2], e.units[2])):
            label = f"{name} [{unit}]" if unit else name
            if label not in ("u", "y"):
                out.append((key, label))
        return out

    @property
    def time_unit(self) -> str | None:
        """The records' time unit when the data says it (timestamps, a ``t [min]`` header,
        ``time_unit``), else None."""
        return next((e.time_unit for e in self.experiments if e.time_unit), None)

    def to_frame(self) -> pd.DataFrame:
        """The nominal model's parameters as a pandas DataFrame indexed by name: value,
        standard deviation and the 95 % interval (widened as the family is).

        Returns
        -------
        pandas.DataFrame
            Columns ``value``, ``std``, ``lower``, ``upper``.
        """
        import pandas as pd
        nom, box = self.nominal, self.intervals()
        return pd.DataFrame({"value": nom.params, "std": nom.std,
                             "lower": {k: v[0] for k, v in box.items()},
                             "upper": {k: v[1] for k, v in box.items()}}).rename_axis("param")

    def __str__(self) -> str:
        """:meth:`summary`."""
        return self.summary()

    def summary(self) -> str:
        """A few lines for the terminal."""
        st, p = self.structure, self.nominal.params
        lines = [f"structure  {st.name}: {st.title}", f"  why      {self.reason}",
                 "nominal    " + ", ".join(f"{k} = {v:.5g} +- {self.nominal.half_width[k]:.2g}"
                                          for k, v in p.items())
                 + (f" (times in {self.time_unit})" if self.time_unit else "")]
        said: tuple[str, ...] = ()
        for e, fp, t in zip(self.experiments, self.fit_percents(), self.tests, strict=True):
            verdict = "residuals white and independent of the input" if t.passed else (
                "residuals " + ", ".join(x for x, ok in (("correlated", t.white),
                                                         ("correlated with the input",
                                                          t.independent)) if not ok))
            lines.append(f"record     {e.name}: fit {fp:.1f} %, {verdict}")
            lines += [f"  data     {n}" for n in e.notes if e.notes != said]   # a file's once
            said = e.notes
        for e, fp in zip(self.validation, self.validation_fit, strict=True):
            lines.append(f"validation {e.name}: fit {fp:.1f} %")
        lines.append(f"family     {self._family_words()}")
        if st.integrating:
            lines.append("note       an integrating process: K is the output's rate per unit "
                         "input (identified.toml holds the model and its intervals; dobsyn "
                         "design holds Q to the integrator's interpolation, docs/method.md "
                         "section 15)")
        return "\n".join(lines)

    def _family_words(self) -> str:
        kind = ("the box of the parameters' intervals" if not self.family else
                f"{len(self.family)} members from {len(self.experiments)} record(s)")
        if self.richer:
            kind += f" with the fits of {', '.join(self.richer)}"
        why = "" if self.widening == 1.0 else (
            f", intervals widened {self.widening:g}x so that the family contains the data")
        return (f"{kind} ({CONFIDENCE:.0%} confidence{why}); "
                f"{self.containment:.1%} of samples inside its envelope +-{CONTAIN_SIGMAS:g} sigma")

    def to_toml(self) -> str:
        """``identified.toml``: the configuration ``dobsyn design`` reads, each number with a
        comment saying where it came from."""
        st, nom = self.structure, self.nominal
        src = ", ".join(f"{e.name} ({e.t.size} samples, {e.hold})" for e in self.experiments)
        out = [f"# Identified by dobsyn {__version__} (dobsyn identify) from {src}.",
               f"# Structure {st.name}, {st.title}: {self.reason}.",
               "# Time in the data's unit"
               + "".join(sorted({f" ({e.time_unit})" for e in self.experiments if e.time_unit}))
               + "; input and output are deviations from the operating point",
               "# " + ", ".join(f"u0 = {e.u0:.6g}, y0 = {y0:.6g}"
                                + (f", drift {b:.3g} per time unit" if self.drift else "")
                                + f" ({e.name})" for e, y0, b in
                                zip(self.experiments, nom.offsets, nom.drifts, strict=True))
               + ".",
               "", "[plant]", f'model = "{st.model}"', 'delay = "tau"',
               *([f'time_unit = "{self.time_unit}"   # the data\'s'] if self.time_unit else []),
               *[f"{key} = {json.dumps(label)}   # the data's" for key, label in self.signals()],
               "", "[plant.nominal]"]
        how = "fitted to every record" if len(self.experiments) > 1 else "output-error fit"
        for k, v in nom.params.items():
            out.append(f"{k} = {v!r}   # {how}; +- {nom.half_width[k]:.3g} ({CONFIDENCE:.0%})")
        widen = "" if self.widening == 1.0 else f" widened {self.widening:g}x to contain the data"
        if not self.family:
            out += ["", "[plant.uncertain]"]
            how = f"bootstrap, {self.bootstrap} resamples" if self.bootstrap else "Gauss-Newton"
            for k, (lo, hi) in self.intervals().items():
                out.append(f"{k} = [{lo!r}, {hi!r}]   # {CONFIDENCE:.0%} interval ({how}){widen}")
        else:
            for m in self.family:
                out += ["", f"[[plant.members]]   # {m.origin}{widen}",
                        f"num = [{', '.join(repr(c) for c in m.num)}]",
                        f"den = [{', '.join(repr(c) for c in m.den)}]", f"delay = {m.delay!r}"]
        return "\n".join(out) + "\n"

    def to_dict(self) -> dict:
        """``identification.json``."""
        nom = self.nominal

        def fit_doc(f: ModelFit) -> dict:
            return {"params": f.params, "std": f.std,
                    "interval": {k: list(f.interval(k)) for k in f.params},
                    "bic": f.bic, "samples": f.samples}

        records = [{"name": e.name, "samples": int(e.t.size), "hold": e.hold, "u0": e.u0,
                    "y0": y0, "drift": b, "fit_percent": fp, "fit": fit_doc(f),
                    "residual_tests": t.to_dict(), "signals": list(e.signals),
                    "units": list(e.units), "time_unit": e.time_unit, "data": list(e.notes)}
                   for e, y0, b, fp, f, t in zip(self.experiments, nom.offsets, nom.drifts,
                                                 self.fit_percents(), self.fits, self.tests,
                                                 strict=True)]
        fam: dict = {"confidence": CONFIDENCE, "widening": self.widening,
                     "intervals_from": (f"bootstrap ({self.bootstrap} resamples)"
                                        if self.bootstrap else "Gauss-Newton covariance"),
                     "containment": self.containment, "contain_sigmas": CONTAIN_SIGMAS,
                     "contain_fraction": CONTAIN_FRACTION}
        fam["intervals"] = {k: list(v) for k, v in self.intervals().items()}
        fam["richer_structures"] = list(self.richer)
        if self.family:
            fam["members"] = [{"num": list(m.num), "den": list(m.den), "delay": m.delay,
                               "origin": m.origin} for m in self.family]
        return stamped("identification.json", {"structure": self.structure.name,
                "title": self.structure.title, "model": self.structure.model,
                "reason": self.reason, "candidates": list(self.candidates),
                "drift": self.drift, "nominal": fit_doc(nom), "records": records,
                "validation": [{"name": e.name, "fit_percent": fp} for e, fp in
                               zip(self.validation, self.validation_fit, strict=True)],
                "family": fam})


def _one_time_unit(exps: Sequence[Experiment]) -> None:
    """Records in different time units cannot be fitted together (a delay in min and one in
    s are not one parameter)."""
    said = [e for e in exps if e.time_unit]
    for e in said:
        if e.time_unit != said[0].time_unit:
            raise InputError(e.name, f"its time is in {e.time_unit}, {said[0].name}'s in "
                             f"{said[0].time_unit}: give --time-unit (time_unit) to read both "
                             "in one")


def _start_from(simpler: ModelFit, structure: Structure) -> np.ndarray:
    """A simpler structure's optimum as a start: the extra zero at 0, the extra lag small."""
    p = simpler.params
    t = p.get("T", max(0.1 * p["tau"], 1e-3 * simpler.span))   # a lag added to an integrator
    v = {"T": t, "zeta": p.get("zeta", 1.0), "Tz": p.get("Tz", 0.0), "T3": 0.1 * t}
    return np.array([v[n] for n in structure.shape] + [p["tau"]])


def _fit_each(structure: Structure, exps: Sequence[Experiment], drift: bool,
              simpler: list[ModelFit] | None, grids: Sequence[Sequence[np.ndarray]]
              ) -> list[ModelFit]:
    starts = [[_start_from(f, structure)] for f in simpler] if simpler else [[]] * len(exps)
    return [fit_structure(structure, [e], drift=drift, starts=s, grid=g)
            for e, s, g in zip(exps, starts, grids, strict=True)]


def _unresolved(structure: Structure, tried: dict[str, list[ModelFit]]) -> str | None:
    """Why the data does not show what makes ``structure`` richer than its simpler one, or
    None: a shape parameter ended on its search bound, a time constant is longer than the
    record (its gain is an extrapolation, a drift mistaken for a slow mode), the interval
    of the extra parameter (``Tz`` the zero, ``T3`` the third lag) holds zero, or the
    simpler structure has no larger a BIC."""
    simpler = structure.simpler
    if simpler is None:
        return None
    fits = tried[structure.name]
    for f in fits:
        if f.at_bound:
            return f"{', '.join(f.at_bound)} ended on its search bound"
        if f.slowest > f.span:
            return (f"its slowest time constant ({f.slowest:.3g}) is longer than the record "
                    f"({f.span:.3g}): the data does not show it settle (a drift? --drift)")
    extra = {"p2dz": "Tz", "p3dz": "T3"}.get(structure.name)
    if extra is None:
        return None
    if not all(f.resolved(extra) for f in fits):
        return (f"the data does not resolve {extra} (its {CONFIDENCE:.0%} interval contains "
                "0)")
    bic, bic_simple = (sum(f.bic for f in tried[n]) for n in (structure.name, simpler))
    if bic_simple <= bic:
        return (f"{simpler} explains the data as well (BIC {bic_simple:.1f} against "
                f"{bic:.1f})")
    return None


def _simpler_first(name: str) -> list[str]:
    """``name`` and the structures it reduces to, simplest first."""
    chain = [name]
    while (simpler := STRUCTURES[chain[-1]].simpler) is not None:
        chain.append(simpler)
    return chain[::-1]


def _choose(exps: Sequence[Experiment], structure: str, drift: bool) -> tuple[
        list[ModelFit], str, tuple[dict, ...], tuple[dict[str, list[ModelFit]], list]]:
    """Fit the candidates, choose one; returns (fits, reason, candidates)."""
    names = list(AUTO_CANDIDATES) if structure == "auto" else [structure]
    tried: dict[str, list[ModelFit]] = {}
    grids = [delay_grid([e], drift) for e in exps]
    chains = [_simpler_first(n) for n in names]
    for name in dict.fromkeys(n for c in sorted(chains, key=len) for n in c):   # simpler too
        prev = tried.get(simpler) if (simpler := STRUCTURES[name].simpler) else None
        tried[name] = _fit_each(STRUCTURES[name], exps, drift, prev, grids)
    candidates: list[dict[str, Any]] = []
    for name in names:
        fits = tried[name]
        candidates.append({
            "structure": name, "bic": float(sum(f.bic for f in fits)),
            "fit_percent": float(np.mean([fit_percent(e.y, f.yhat[0])
                                          for e, f in zip(exps, fits, strict=True)])),
            "residuals_pass": all(residual_tests(e.y - f.yhat[0], e.u).passed
                                  for e, f in zip(exps, fits, strict=True)),
            "unresolved": _unresolved(STRUCTURES[name], tried)})
    best = min(candidates, key=lambda c: c["bic"])
    reason = (f"least BIC ({best['bic']:.1f}) of {', '.join(names)}" if len(names) > 1
              else "as asked")
    name = best["structure"]
    while ((why := _unresolved(STRUCTURES[name], tried)) is not None
           and (simpler := STRUCTURES[name].simpler) is not None):
        reason += f"; {name} dropped: {why}, so {simpler}"
        name = simpler
    return tried[name], reason, tuple(candidates), (tried, grids)


def _richer(st: Structure, exps: Sequence[Experiment], drift: bool, tried: dict,
            grids: Sequence[Sequence[np.ndarray]]) -> dict[str, list[ModelFit]]:
    """Structures richer than ``st`` (up to ``p2dz``, or ``p3dz`` above it) with a smaller
    total BIC: they explain what ``st`` leaves in the residuals."""
    order = ["p1d", "p2d", "p2dz", "p3dz"]
    top = max(order.index("p2dz"), order.index(st.name) + 1)
    out = {}
    own = sum(f.bic for f in tried[st.name])
    for name in order[order.index(st.name) + 1:top + 1]:
        if name not in tried:
            prev = tried.get(STRUCTURES[name].simpler)
            tried[name] = _fit_each(STRUCTURES[name], exps, drift, prev, grids)
        if sum(f.bic for f in tried[name]) < own:
            out[name] = tried[name]
    return out


def _same_process(fits: Sequence[ModelFit], exps: Sequence[Experiment]) -> None:
    """Records whose gains have opposite signs or whose time scales differ by more than
    ``SAME_PROCESS_RATIO`` cannot be one process."""
    ref = fits[0]
    lags = [np.abs(np.roots(f.polynomials()[1])) for f in fits]   # an integrator's 0: no lag
    scale = [f.params["tau"] + float(np.sum(1.0 / r[r > 0])) for f, r in zip(fits, lags,
                                                                            strict=True)]
    for f, e, s in zip(fits[1:], exps[1:], scale[1:], strict=True):
        if np.sign(f.params["K"]) != np.sign(ref.params["K"]) and f.resolved("K"):
            raise InputError(e.name, f"gain {f.params['K']:.3g} has the opposite sign of "
                             f"{exps[0].name}'s ({ref.params['K']:.3g}): the records cannot be "
                             "one process")
        if max(s / scale[0], scale[0] / s) > SAME_PROCESS_RATIO:
            raise InputError(e.name, f"responds on a time scale {s:.3g} against "
                             f"{exps[0].name}'s {scale[0]:.3g}: the records cannot be one "
                             "process")


def _offsets(nominal: ModelFit, e: Experiment, drift: bool) -> tuple[float, float, float]:
    """A validation record under the nominal model: its operating point (and drift), by least
    squares with the gain left free so that a gain the record does not share cannot bias the
    operating point, then the fit % of the nominal (its own gain) from there."""
    from .response import response
    num, den = nominal.polynomials()
    s = response(num, den, nominal.params["tau"], e.t, e.v, e.hold)
    a = np.column_stack([s, np.ones_like(e.t)] + ([e.t - e.t[0]] if drift else []))
    coef, *_ = np.linalg.lstsq(a, e.y, rcond=None)
    base = a[:, 1:] @ coef[1:]
    return float(coef[1]), float(coef[2]) if drift else 0.0, fit_percent(e.y, s + base)


@one_blas_thread
def identify(data: Any, *, structure: str = "auto", drift: bool = False, hold: str = "zoh",
             validation: Any = (), bootstrap: int = 0, seed: int = 0) -> Identification:
    """Identify a process model with dead time, and the family the data supports, from step
    tests.

    Parameters
    ----------
    data : Experiment, tuple, mapping or DataFrame, or a sequence of them
        The records fitted: ``(t, u, y)`` arrays or tables with ``t``, ``u``, ``y`` columns
        (:func:`.data.read_csv` reads files).  Each starts at rest.
    structure : str
        ``auto`` (choose among ``p1d``, ``p2d``, ``p2dz`` on BIC and on what the data
        resolves) or one of :data:`STRUCTURES`.
    drift : bool
        Also fit a linear drift per record.
    hold : {"zoh", "foh"}
        How the input went between samples (for arrays; records carry their own).
    validation : same as ``data``
        Records kept out of the fit: their fit % is reported and the family must contain
        them.
    bootstrap : int
        Bootstrap replications for the intervals (0: Gauss-Newton intervals).
    seed : int
        Seed of the bootstrap.

    Returns
    -------
    Identification
        The structure, the fits, the residual tests and the family; ``to_toml()`` is the
        configuration ``dobsyn design`` reads.

    Raises
    ------
    InputError
        Records that cannot be identified or cannot be one process, an unknown structure.

    Examples
    --------
    A first-order step test with dead time, sampled at 0.1:

    >>> import numpy as np
    >>> t = np.arange(0, 30, 0.1)
    >>> u = np.where(t >= 1, 1.0, 0.0)
    >>> y = 2 * np.where(t >= 1.45, 1 - np.exp(-(t - 1.45) / 3), 0.0)
    >>> y += 0.01 * np.random.default_rng(0).standard_normal(t.size)
    >>> r = identify((t, u, y), structure="p1d")
    >>> truth = {"K": 2.0, "T": 3.0, "tau": 0.45}
    >>> all(r.nominal.interval(k)[0] <= v <= r.nominal.interval(k)[1] for k, v in truth.items())
    True
    >>> r.tests[0].passed
    True
    """
    if structure not in STRUCTURE_CHOICES:
        raise InputError("structure", f"must be one of {', '.join(STRUCTURE_CHOICES)}, got "
                         f"{structure!r}")
    exps = experiments_from(data, hold)
    checks_v = experiments_from(validation, hold) if len(validation) else []
    _one_time_unit([*exps, *checks_v])
    if not isinstance(bootstrap, int) or bootstrap < 0 or bootstrap == 1:
        raise InputError("bootstrap", f"must be 0 or at least 2 replications, got {bootstrap!r}")
    fits, reason, candidates, (tried, grids) = _choose(exps, structure, drift)
    _same_process(fits, exps)
    st = fits[0].structure
    if bootstrap:
        fits = [bootstrapped(f, [e], drift, bootstrap, seed + i)
                for i, (f, e) in enumerate(zip(fits, exps, strict=True))]
    nominal = fits[0] if len(exps) == 1 else fit_structure(
        st, exps, drift=drift, starts=[_start_from(f, st) for f in fits])
    if bootstrap and len(exps) > 1:
        nominal = bootstrapped(nominal, exps, drift, bootstrap, seed + len(exps))
    tests = tuple(residual_tests(e.y - f.yhat[0], e.u) for e, f in zip(exps, fits,
                                                                        strict=True))
    richer = {} if all(t.passed for t in tests) else _richer(st, exps, drift, tried, grids)
    vals = [_offsets(nominal, e, drift) for e in checks_v]
    checks = [(e, f.offsets[0], f.drifts[0]) for e, f in zip(exps, fits, strict=True)]
    checks += [(e, y0, b) for e, (y0, b, _) in zip(checks_v, vals, strict=True)]
    explicit = len(exps) > 1 or bool(richer)

    def build(scale: float) -> list[Member]:
        own = box_corners(nominal, scale) if len(exps) == 1 else [
            m for f, e in zip(fits, exps, strict=True) for m in family_members(f, scale, e.name)]
        return own + [m for name, fs in richer.items() for f, e in zip(fs, exps, strict=True)
                      for m in family_members(f, 1.0, f"{e.name} ({name})")]
    scale, inside = widened(build, checks)
    if richer:
        reason += (f"; the residuals show what {st.name} does not explain, so the fits of "
                   f"{', '.join(richer)} (which explain it better) join the family and a "
                   f"design must respect them (a nominal that fits: --structure "
                   f"{min(richer, key=lambda n: sum(f.bic for f in richer[n]))})")
    if inside < CONTAIN_FRACTION:
        reason += (f"; even widened {scale:g}x the family holds only {inside:.0%} of the "
                   "records: they may not be one process at one operating point")
    elif scale > 1.0:
        reason += (f"; the intervals are widened {scale:g}x so that the family contains the "
                   "records")
    result = Identification(tuple(exps), tuple(checks_v), nominal, tuple(fits), reason,
                            candidates, tests, scale, inside, drift,
                            tuple(build(scale)) if explicit else (), tuple(richer),
                            tuple(v[2] for v in vals), bootstrap)
    return result
