"""Measured frequency responses -> a nominal model and one family member per measurement.

Several measurements are several states of one plant (positions, loads, units): each becomes a
:class:`~dobsyn.measured.MeasuredPlant` (its data, and a model fitted to it alone for time
simulation and the between-point rule).  The nominal model ``Pn e^{-taun s}`` is, among the
fit to all measurements at once (with the order the members' fits chose, their median: a
free order would fit their average, which is no plant) and each member's own model, the one
whose largest relative distance ``|h / Pn - 1|`` from any measured point is least: that
envelope is what the DOB's robust-stability limit is measured with (on the shipped servo the
pooled least-squares fit of three resonances at three frequencies is 2.27 from the farthest
point, the middle position's own model 1.96, and the default design's worst-case IAE on the
true plants 0.0122 with it against 0.0235).  What cannot be one plant
is refused: measurements whose frequency ranges do not overlap, or whose responses over the
common range differ in gain by more than :data:`SAME_GAIN` or in phase by more than
:data:`SAME_PHASE` degrees (medians over the common points: a moving resonance differs at a
few).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from ..errors import InputError
from ..measured import MeasuredPlant, measured_plant
from ..outputs import stamped
from ..threads import one_blas_thread
from ..units import rate
from .frequency import FrequencyFit, Measurement, fit_frequency_model, fit_percent

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["FrdIdentification", "identify_frd", "same_plant", "at_origin", "integrating",
           "SAME_GAIN", "SAME_PHASE", "POOR_FIT"]

#: The most two measurements of one plant may differ in gain (median over the common points).
SAME_GAIN = 10.0
#: The most, in degrees, they may differ in phase (median over the common points).
SAME_PHASE = 90.0
#: A member's model missing its data by more than this at the first or last point is said:
#: beyond the measured band only the model is known.
END_RESIDUAL = 0.1


#: A member fitted worse than this, in percent, on data that looks integrating is said to.
POOR_FIT = 90.0


def integrating(m: Measurement, points: int = 5) -> int:
    """1 or 2 when the first ``points`` of ``m`` fall 20 or 40 dB a decade (within 4 dB)
    with their phase within 20 degrees of -90 or -180 (less the delay's lag, which is small
    there: what an integrator looks like, and what a lag whose corner lies below the band
    looks like too), else 0.

    Parameters
    ----------
    m : Measurement
        The data.
    points : int, optional
        The points of the low end looked at.

    Returns
    -------
    int
        The integrators the low end suggests.
    """
    w, h = m.w[:points], m.h[:points]
    if w.size < 2:
        return 0
    slope = 20 * np.polyfit(np.log10(w), np.log10(np.abs(h)), 1)[0]
    phase = np.degrees(np.unwrap(np.angle(h)))
    phase = phase - 360 * np.round((phase[0] + 90) / 360)   # the first point near -90 or less
    for k in (1, 2):
        if abs(slope + 20 * k) <= 4 and np.all(np.abs(phase + 90 * k) <= 20):
            return k
    return 0


def same_plant(measurements: Sequence[Measurement]) -> None:
    """Refuse measurements that cannot be of one plant (module docstring).

    Parameters
    ----------
    measurements : sequence of Measurement
        The measurements.

    Raises
    ------
    InputError
        Naming the measurement and the problem.
    """
    first = measurements[0]
    unit = rate(first.time_unit)
    for m in measurements[1:]:
        if m.time_unit != first.time_unit:
            raise InputError(m.name, f"its frequencies are in {rate(m.time_unit)}, those of "
                             f"{first.name} in {unit}: give one time unit for all "
                             "(--time-unit, [plant] time_unit)")
        lo, hi = max(first.w[0], m.w[0]), min(first.w[-1], m.w[-1])
        if lo >= hi:
            raise InputError(m.name, f"its frequencies ({m.w[0]:.4g}-{m.w[-1]:.4g} {unit}) do "
                             f"not overlap those of {first.name} ({first.w[0]:.4g}-"
                             f"{first.w[-1]:.4g} {unit}): not measurements of one plant")
        common = m.w[(m.w >= lo) & (m.w <= hi)]
        if common.size == 0:
            continue
        lw = np.log(first.w)
        ref = np.exp(np.interp(np.log(common), lw, np.log(np.abs(first.h)))
                     + 1j * np.interp(np.log(common), lw, np.unwrap(np.angle(first.h))))
        ratio = np.interp(np.log(common), np.log(m.w), np.abs(m.h)) / np.abs(ref)
        gain = float(np.exp(np.median(np.abs(np.log(ratio)))))
        if gain > SAME_GAIN:
            raise InputError(m.name, f"its gain differs from {first.name}'s by {gain:.3g}x "
                             f"(median over the common frequencies; at most {SAME_GAIN:g}x): "
                             "not a measurement of the same plant (units?)")
        own = m.h[(m.w >= lo) & (m.w <= hi)]
        phase = float(np.degrees(np.median(np.abs(np.angle(own / ref)))))
        if phase > SAME_PHASE:
            raise InputError(m.name, f"its phase differs from {first.name}'s by {phase:.0f} "
                             f"degrees (median over the common frequencies; at most "
                             f"{SAME_PHASE:g}): not the same plant (the sign reversed?)")


@dataclass(frozen=True)
class FrdIdentification:
    """The nominal model and the measured members of :func:`identify_frd`.

    Attributes
    ----------
    measurements : tuple of Measurement
        The data.
    nominal : FrequencyFit
        Fitted to all measurements.
    fits : tuple of FrequencyFit
        Each member's own model.
    members : tuple of MeasuredPlant
        The family members.
    between : str
        Their rule between points (:mod:`dobsyn.measured`).
    time_unit : str
        The measurements' time unit, the models' (frequencies in rad per time unit).
    """

    measurements: tuple[Measurement, ...]
    nominal: FrequencyFit
    fits: tuple[FrequencyFit, ...]
    members: tuple[MeasuredPlant, ...]
    between: str
    time_unit: str = "s"

    def to_frame(self) -> pd.DataFrame:
        """One row per measurement as a pandas DataFrame indexed by name: its points and
        band (rad per time unit), its own model's order, delay and fit %, and the nominal
        model's fit % on it.

        Returns
        -------
        pandas.DataFrame
            The table.
        """
        import pandas as pd
        rows = [{"name": m.name, "points": m.w.size, "w_min": m.w[0], "w_max": m.w[-1],
                 "order": f.order, "delay": f.delay, "fit_percent": f.fit_percent[0],
                 "nominal_fit_percent": fn}
                for m, f, fn in zip(self.measurements, self.fits, self.nominal.fit_percent,
                                    strict=True)]
        return pd.DataFrame(rows).set_index("name")

    def __str__(self) -> str:
        """:meth:`summary`."""
        return self.summary()

    def summary(self) -> str:
        """Lines for the terminal: the nominal model and each member's fit."""
        n = self.nominal
        unit = self.time_unit
        out = [f"identified frequency response: {len(self.members)} measurement(s), nominal "
               f"order {n.order}" + (f" ({n.integrators} at the origin)" if n.integrators else "")
               + f", delay {n.delay:.4g} {unit}"]
        zeros = np.roots(n.num) if n.num.size > 1 else np.zeros(0)
        rhp = zeros[zeros.real > 0]
        out.append("  nominal RHP zeros: " + (", ".join(f"{z:.4g}" for z in rhp) or "none")
                   + (f" ({rate(unit)})" if rhp.size else ""))
        for m, f, fn, p in zip(self.measurements, self.fits, n.fit_percent, self.members,
                               strict=True):
            out.append(f"  {m.name}: {m.w.size} points {m.w[0]:.4g}-{m.w[-1]:.4g} "
                       f"{rate(unit)}; own model order {f.order}, delay {f.delay:.4g} {unit}, "
                       f"fit {f.fit_percent[0]:.1f} %; nominal fit {fn:.1f} %")
            ends = np.abs(p.residual[[0, -1]])
            if np.max(ends) > END_RESIDUAL:
                out.append(f"    its model misses the data by {100 * np.max(ends):.0f} % at an "
                           "end of the measured band: beyond the band the design rests on that "
                           "model (design.json uncertainty.measured states how much)")
        k = integrating(self.measurements[0])
        if k and not n.integrators and min(f.fit_percent[0] for f in self.fits) < POOR_FIT:
            out.append(f"  the data's low end falls {20 * k} dB a decade with its phase near "
                       f"-{90 * k} degrees: an integrating plant? (--integrators {k}, "
                       f"[plant] integrators = {k})")
        return "\n".join(out)

    def to_toml(self) -> str:
        """A configuration: the nominal as ``[plant]``, each measurement inline as
        ``[[plant.frd]]`` with its own model (so nothing is fitted again when it is read)."""
        n = self.nominal
        out = ["# written by dobsyn identify from measured frequency responses",
               f"# nominal: fitted to all {len(self.members)} measurement(s), order {n.order}; "
               "fit % per measurement: " + ", ".join(f"{x:.1f}" for x in n.fit_percent),
               "[plant]", f"num = {_floats(n.num)}", f"den = {_floats(n.den)}",
               f"delay = {n.delay!r}", f'time_unit = "{self.time_unit}"',
               *([f"integrators = {n.integrators}   # poles at the origin of every model"]
                 if n.integrators else []), "",
               "[uncertainty]",
               f'between = "{self.between}"   # the response between measured points '
               "(docs/frequency.md)", ""]
        for m, f in zip(self.measurements, self.fits, strict=True):
            out += [f"[[plant.frd]]   # own model fit {f.fit_percent[0]:.1f} %",
                    f"name = {_string(m.name)}", f"w = {_floats(m.w)}",
                    f"re = {_floats(m.h.real)}", f"im = {_floats(m.h.imag)}"]
            if m.coherence is not None:
                out.append(f"coh = {_floats(m.coherence)}")
            out += [f"num = {_floats(f.num)}", f"den = {_floats(f.den)}",
                    f"delay = {f.delay!r}", ""]
        return "\n".join(out)

    def to_dict(self) -> dict:
        """identification.json: the nominal and each member's fit."""
        def fit(f: FrequencyFit) -> dict:
            return {"num": f.num.tolist(), "den": f.den.tolist(), "delay": f.delay,
                    "order": f.order, "fit_percent": list(f.fit_percent), "bic": f.bic}
        n = self.nominal
        return stamped("identification.json", {"kind": "frequency_response",
                                               "between": self.between,
                                               "time_unit": self.time_unit,
                "structure": f"order {n.order}",
                "title": "rational model with a dead time, by vector fitting",
                "reason": (f"each measurement's order by BIC, the nominal at their median "
                           f"({n.order}), delay {n.delay:.4g} {self.time_unit}; one member per "
                           f"measurement, between the points: {self.between}"),
                "nominal": fit(self.nominal),
                "measurements": [{"name": m.name, "points": int(m.w.size),
                                  "w_range": [float(m.w[0]), float(m.w[-1])], "model": fit(f)}
                                 for m, f in zip(self.measurements, self.fits, strict=True)]})


def _floats(v: ArrayLike) -> str:
    return "[" + ", ".join(repr(float(x)) for x in np.asarray(v, float)) + "]"


def _string(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


@one_blas_thread
def identify_frd(measurements: Sequence[Measurement], *, order: int | str = "auto",
                 between: str = "model",
                 models: Sequence[tuple | None] | None = None,
                 nominal: tuple | None = None, integrators: int = 0) -> FrdIdentification:
    """Fit each measurement's own model and the nominal (module docstring).

    Parameters
    ----------
    measurements : sequence of Measurement
        Measurements of one plant.
    order : int or "auto", optional
        Model order of every fit, the integrators included (``"auto"``: each member's by
        BIC, the nominal the members' median).
    between : {"model", "linear"}, optional
        The members' rule between points.
    models : sequence of (num, den, delay) or None, optional
        Members' models already fitted (from a configuration), None where one is fitted.
    nominal : (num, den, delay), optional
        The nominal model, when given (else fitted).
    integrators : int, optional
        Poles at the origin of every model: an integrating plant (a position, a level),
        which no measurement within a band tells from a slow lag
        (:func:`~dobsyn.identification.frequency.fit_frequency_model`); a given model must
        have as many.

    Returns
    -------
    FrdIdentification
        The nominal, the members' fits and the members.

    Raises
    ------
    InputError
        Measurements that cannot be of one plant, or a model that is not a valid plant.

    Examples
    --------
    >>> import numpy as np
    >>> from dobsyn.identification.frequency import measurement
    >>> w = np.logspace(-1, 1.5, 40)
    >>> ms = [measurement(w, k * np.exp(-0.1j * w) / (1j * w + 1), name=f"m{k}")
    ...       for k in (1.0, 1.2)]
    >>> ident = identify_frd(ms)
    >>> ident.nominal.order, round(ident.nominal.delay, 3), len(ident.members)
    (1, 0.1, 2)
    """
    measurements = tuple(measurements)
    if not measurements:
        raise InputError("plant.frd", "no measurement given")
    same_plant(measurements)
    models = list(models) if models is not None else [None] * len(measurements)
    k = integrators
    rest = order if order == "auto" else _rest_order(int(order), k)
    fits = [fit_frequency_model([m], rest, integrators=k) if given is None
            else _given(given, [m], k, f"plant.frd[{i}].den")
            for i, (m, given) in enumerate(zip(measurements, models, strict=True))]
    nominal_rest = int(np.median([f.order for f in fits])) - k if order == "auto" else rest
    if nominal is None:   # the pooled fit, or a member's own model when that fits all better
        candidates = [fit_frequency_model(measurements, max(nominal_rest, 1), integrators=k)
                      ] + [_given((f.num, f.den, f.delay), measurements, k) for f in fits]
        nominal_fit = min(candidates, key=lambda f: _envelope_peak(f, measurements))
    else:
        nominal_fit = _given(nominal, measurements, k, "plant.den")
    members = tuple(measured_plant(f.num, f.den, f.delay, m.w, m.h, between=between,
                                   name=m.name, field=f"plant.frd[{i}]",
                                   coherence=m.coherence)
                    for i, (m, f) in enumerate(zip(measurements, fits, strict=True)))
    return FrdIdentification(measurements, nominal_fit, tuple(fits), members, between,
                             measurements[0].time_unit)


def _envelope_peak(f: FrequencyFit, measurements: Sequence[Measurement]) -> float:
    """``max_i max_k |h_ik / Pn(j w_ik) - 1|``: the largest relative distance of a measured
    point from the candidate nominal (the envelope the RS limit is measured with)."""
    return max(float(np.max(np.abs(m.h / f.freqresp(m.w) - 1))) for m in measurements)


def _rest_order(order: int, integrators: int) -> int:
    """The poles a fit of ``order`` poles has besides its integrators (at least one)."""
    if order <= integrators:
        raise InputError("order", f"must exceed the integrators ({integrators}): the model "
                         f"has {order} pole(s) in all")
    return order - integrators


def at_origin(den: np.ndarray) -> int:
    """Poles at the origin of ``den`` (descending powers of s): its trailing zeros.

    Parameters
    ----------
    den : numpy.ndarray
        Denominator coefficients.

    Returns
    -------
    int
        How many.
    """
    nonzero = np.flatnonzero(np.asarray(den, float))
    return int(len(den) - 1 - nonzero[-1]) if nonzero.size else 0


def _given(model: tuple, measurements: Sequence[Measurement], integrators: int = 0,
           field: str = "plant.den") -> FrequencyFit:
    """A model given as (num, den, delay), with its fit on ``measurements``; refused (named
    ``field``) when it has another number of poles at the origin than the measurements'."""
    num, den, delay = np.asarray(model[0], float), np.asarray(model[1], float), float(model[2])
    if at_origin(den) != integrators:
        raise InputError(field, f"has {at_origin(den)} pole(s) at the origin, the measured "
                         f"plant {integrators} ([plant] integrators)")
    return FrequencyFit(num / den[0], den / den[0], delay, den.size - 1,
                        tuple(fit_percent(m, num, den, delay) for m in measurements),
                        float("nan"), integrators)
