"""The deployable discrete DOB, ``step(y_meas, u_r) -> u`` once per sample, built from a
design or its design.json with the sampled loop certified in the first realization form
that keeps every certificate; and its dob.json document.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..designfile import read_design
from ..errors import InfeasibleError, InputError
from ..loop import LoopFilters
from ..outputs import document_text, stamped
from ..plant import DelayPlant
from ..spec import verification_members
from ..units import rate, seconds, with_seconds
from .discretization import DiscreteFilters, checked_sample_time, discretize, zoh_sampler
from .realization import FORMS, PRECISIONS, Roundoff, describe, roundoff
from .sampled import ROUNDOFF_LIMIT, SampledCertificates, certify_sampled, roots_json

if TYPE_CHECKING:
    from ..spec import Spec

__all__ = ["DiscreteDOB", "check_representable", "STATUS_AUTOMATIC", "STATUS_MANUAL",
           "STATUS_LIMITED"]


def _limit(v: object, name: str) -> float:
    if v is None:
        return -math.inf if name == "u_min" else math.inf
    if not isinstance(v, (int, float)) or math.isnan(v):
        raise InputError(name, f"must be a number, got {v!r}")
    return float(v)


#: ``DiscreteDOB.status`` values (the ``status`` output of the C and Structured Text code)
STATUS_AUTOMATIC, STATUS_MANUAL, STATUS_LIMITED = 0, 1, 2


#: sections of Q Pn^-1 up to which every order is tried for the least roundoff bound
ORDER_SEARCH_SECTIONS = 5


def least_roundoff_order(df: DiscreteFilters, pd: Callable[[np.ndarray], np.ndarray]
                         ) -> tuple[DiscreteFilters, Roundoff]:
    """``df`` with its ``Q Pn^-1`` sections in the order of least roundoff bound at ``u``
    (:func:`~dobsyn.digital.realization.roundoff` against the nominal ``pd``), and that bound.

    The sections commute, so the order changes no response and no other certificate, only
    where each section's arithmetic errors enter the chain that follows it: slow sections
    behind a near cancellation amplify them (the level ``0.2 e^{-5s}/s`` in single precision
    at 20 ms, the delta form: 1.66e-3 of the peak as ``scipy.signal.zpk2sos`` orders them,
    7.1e-4 at best, the limit 1e-3). The given order is kept when its bound meets
    :data:`~dobsyn.digital.sampled.ROUNDOFF_LIMIT`; otherwise every order of up to
    :data:`ORDER_SEARCH_SECTIONS` sections is tried (120 bounds at most).

    Parameters
    ----------
    df : DiscreteFilters
        The stored filters.
    pd : callable
        The nominal plant's ZOH frequency response (:func:`zoh_sampler`).

    Returns
    -------
    tuple
        ``(filters, roundoff)``.
    """
    def bound(d: DiscreteFilters) -> Roundoff:
        return roundoff(d.q_sections, d.q_delay, d.qp_sections, pd, d.ts, d.fir_stored)

    def per_unit(r: Roundoff) -> float:   # SampledCertificates.roundoff_per_unit's figure
        return r.bound(1.0, 1.0, 1.0)
    best = (df, bound(df))
    n = df.qp_sos.shape[0]
    if per_unit(best[1]) <= ROUNDOFF_LIMIT or not 2 < n <= ORDER_SEARCH_SECTIONS:
        return best
    for order in itertools.permutations(range(n)):
        if order != tuple(range(n)):
            d = dataclasses.replace(df, qp_sos=df.qp_sos[list(order)])
            ro = bound(d)
            if per_unit(ro) < per_unit(best[1]):
                best = (d, ro)
    return best


class DiscreteDOB:
    """The deployable discrete DOB: ``step(y_meas, u_r) -> u`` once per sample.

    ``u[k] = sat(u_r[k] - d_hat[k])``, ``d_hat = (Hqp y_meas)[k] - (Hq ua)[k]``; with
    ``antiwindup`` (default) the Q path is fed the applied, saturated command ``ua`` so the
    disturbance estimate does not wind up while the actuator is at a limit;
    ``antiwindup=False`` feeds the unsaturated command (for comparison only).

    Manual mode (bumpless transfer): ``step(y, u_r, manual=True, u_manual=v)`` applies
    ``sat(v)`` and feeds it to the Q path, so ``d_hat`` keeps estimating the disturbance
    from the command the plant really receives.  An outer controller that tracks
    ``u_manual + d_hat`` while in manual (its command in automatic would then apply exactly
    ``u_manual``) switches over with no step beyond one sample's change of ``d_hat``.

    The state is three arrays: the Q path's delay line and the two cascades' states; the
    sections run in ``filters.form`` with the coefficients rounded to ``filters.precision``
    (the arithmetic here is double precision: the reference that single-precision targets
    are checked against, within ``certificates.roundoff``).

    Build with :meth:`from_design` or :meth:`from_file`; both refuse (``InfeasibleError``)
    a sample time at which the sampled loop fails its certificates in every form, and
    (``InputError``) one that cannot represent the allpass factor or the DOB bandwidth.

    Attributes
    ----------
    filters : DiscreteFilters
        The sections, their form and precision, the delay line length.
    u_min, u_max : float
        Command limits (infinite when none).
    antiwindup : bool
        Feed the Q path the applied command (True) or the unsaturated one.
    certificates : SampledCertificates or None
        The sampled-loop certificates of the stored sections (None when not verified).
    time_unit : str
        The model's time unit, the unit of ``ts`` (dob.json gives ``ts_seconds`` beside it).
    signals : tuple of str
        The plant's input and output names (``[plant] input``, ``output``): ``u`` is in the
        input's unit, ``y_meas`` in the output's.
    fingerprint : str
        The design's ``spec_fingerprint``.
    realization_note : str
        Which form was taken and why (empty when the first form passed).
    d_hat : float
        The disturbance estimate of the last sample.
    status : int
        :data:`STATUS_AUTOMATIC`, :data:`STATUS_MANUAL` or :data:`STATUS_LIMITED` (automatic,
        command at a limit) after the last sample.

    Examples
    --------
    Built from sections alone (no certificate: :meth:`from_design` certifies the sampled loop);
    a measured step of 1 at rest gives a command that opposes it:

    >>> import control, dobsyn
    >>> from dobsyn.synthesis.fixed import fixed_form
    >>> p = dobsyn.DelayPlant.from_tf(control.tf([1.0], [2.0, 1.0]), 0.5)
    >>> qf = fixed_form(p, 0.5, [p]).qfilter   # Q = 1/(0.5 s + 1)
    >>> dob = dobsyn.DiscreteDOB(dobsyn.discretize(dobsyn.LoopFilters.from_qfilter(qf), 0.05))
    >>> bool(dob.step(1.0, 0.0) < 0), dob.status == 0
    (True, True)
    """

    def __init__(self, filters: DiscreteFilters, u_min: float | None = None,
                 u_max: float | None = None, antiwindup: bool = True,
                 certificates: SampledCertificates | None = None, fingerprint: str = "",
                 realization_note: str = "", time_unit: str = "s",
                 signals: tuple[str, str] = ("u", "y")):
        self.filters = filters
        self.u_min, self.u_max = _limit(u_min, "u_min"), _limit(u_max, "u_max")
        if self.u_min >= self.u_max:
            raise InputError("u_max", f"must exceed u_min ({self.u_max:g} <= {self.u_min:g})")
        self.antiwindup = antiwindup
        self.certificates = certificates
        self.fingerprint = fingerprint
        self.realization_note = realization_note
        self.time_unit = time_unit
        self.signals = signals
        self._q = filters.q_sections.step_function()
        self._qp = filters.qp_sections.step_function()
        self._fir = filters.fir_stored
        self.reset()

    @property
    def ts(self) -> float:
        """The sample time."""
        return self.filters.ts

    def reset(self) -> None:
        """Zero every state (the loop at rest)."""
        self.q_state = np.zeros((len(self.filters.q_sos), 2))
        self.qp_state = np.zeros((len(self.filters.qp_sos), 2))
        self.u_line = np.zeros(self.filters.q_delay)
        self.head = 0
        self.fir_line = np.zeros(self._fir.size)   # ua[k-1-i] at fir_head - 1 - i
        self.fir_head = 0
        self.d_hat = 0.0
        self.status = STATUS_AUTOMATIC

    def step(self, y_meas: float, u_r: float, manual: bool = False,
             u_manual: float = 0.0) -> float:
        """The command for this sample from the measurement and the outer controller's command
        (in manual, ``sat(u_manual)``, the states tracking it)."""
        q = self._q(self.q_state, float(self.u_line[self.head]))
        if self._fir.size:   # the stable realisation's FIR over the last commands
            q += float(self._fir @ np.roll(self.fir_line[::-1], self.fir_head))
        qp = self._qp(self.qp_state, float(y_meas))
        self.d_hat = qp - q
        u = float(u_manual) if manual else float(u_r) - self.d_hat
        ua = min(max(u, self.u_min), self.u_max)
        self.status = (STATUS_MANUAL if manual else
                       STATUS_LIMITED if ua != u else STATUS_AUTOMATIC)
        self.u_line[self.head] = ua if (self.antiwindup or manual) else u
        self.head = self.head + 1 if self.head + 1 < self.u_line.size else 0
        if self._fir.size:
            self.fir_line[self.fir_head] = self.u_line[self.head - 1]
            self.fir_head = (self.fir_head + 1) % self._fir.size
        return ua

    # ---------------------------------------------------------------- builders
    @classmethod
    def from_design(cls, design: Any, ts: float, u_min: float | None = None,
                    u_max: float | None = None, verify: bool = True,
                    precision: str = "double") -> DiscreteDOB:
        """From a :class:`~dobsyn.Design`; limits default to its ``[simulation]`` ones;
        ``precision`` is the target's (``"double"`` or ``"single"``).

        Parameters
        ----------
        design : Design
            The continuous design.
        ts : float
            Sample time, s.
        u_min, u_max : float, optional
            Command limits (default the design's ``[simulation]`` ones).
        verify : bool, optional
            Certify the sampled loop on the verification members.
        precision : str, optional
            ``"double"`` or ``"single"``.

        Returns
        -------
        DiscreteDOB
            At rest; refused when the sampled loop fails its certificates.

        Examples
        --------
        An H-infinity design sampled at 10 ms, its sampled loop certified again on every
        member; at rest, a measured step of 1 gives the command that starts to reject it:

        >>> import control, dobsyn
        >>> d = dobsyn.design(dobsyn.Spec.from_tf(control.tf([1.0], [1.0, 1.0]), 0.5,
        ...                                       engine="hinf"))
        >>> dob = dobsyn.DiscreteDOB.from_design(d, 0.01)
        >>> dob.certificates.family_all_stable
        True
        >>> bool(dob.step(1.0, 0.0) < 0)
        True
        """
        c = design.certificates
        return cls._build(LoopFilters.from_design(design), design.spec, ts, u_min, u_max,
                          {"noise_gain": c.noise_gain, "family_worst_rs": c.family_worst_rs,
                           "disturbance_bandwidth": c.disturbance_bandwidth},
                          verification_members(design.spec) if verify else None,
                          design.spec.fingerprint(), precision)

    @classmethod
    def from_file(cls, path: str | Path, ts: float, u_min: float | None = None,
                  u_max: float | None = None, verify: bool = True,
                  precision: str = "double") -> DiscreteDOB:
        """From a design.json written by ``dobsyn design`` (version and fingerprint checked)."""
        stored = read_design(path)
        return cls._build(stored.filters, stored.spec, ts, u_min, u_max, stored.continuous,
                          verification_members(stored.spec) if verify else None,
                          stored.fingerprint, precision)

    @classmethod
    def _build(cls, filters: LoopFilters, spec: Spec, ts: float, u_min: float | None,
               u_max: float | None, continuous: Mapping[str, Any],
               members: Sequence[DelayPlant] | None, fingerprint: str,
               precision: str = "double") -> DiscreteDOB:
        if precision not in PRECISIONS:
            raise InputError("precision", f"must be one of {sorted(PRECISIONS)}, got "
                             f"{precision!r}")
        sim = spec.simulation
        u_min = sim.u_min if u_min is None else u_min
        u_max = sim.u_max if u_max is None else u_max
        plant, unit = spec.family().nominal, spec.time_unit
        check_representable(checked_sample_time(ts), plant, continuous.get("disturbance_bandwidth"),
                            unit)
        exact = discretize(filters, ts)
        if members is None:
            return cls(exact.realized(FORMS[0], precision), u_min, u_max,
                       fingerprint=fingerprint, time_unit=unit, signals=spec.signals)
        d = spec.design
        tried = []
        limits = (1.0 if d.fixed else d.rs_target, d.noise_gain)
        for form in FORMS:   # the first form whose stored sections keep every certificate
            df = exact.realized(form, precision)
            cert = certify_sampled(df, plant, members, continuous, with_roundoff=False,
                                   stop_above=limits[0])
            bad = cert.failures(*limits)
            if not bad:   # the roundoff bound last: it is the costly one
                df, ro = least_roundoff_order(df, zoh_sampler(plant, df.ts))
                cert = dataclasses.replace(cert, roundoff=ro)
                bad = cert.failures(*limits)
            if bad and len(cert.arithmetic_failures()) < len(bad):
                tried.append((form, "; ".join(bad)))
                break   # the sampled loop itself fails: no form can cure it
            if not bad:
                note = "".join(f"{describe(f)} in {precision} precision fails ({why}); "
                               for f, why in tried)
                note += f"{describe(form)} taken" if tried else ""
                return cls(df, u_min, u_max, certificates=cert, fingerprint=fingerprint,
                           realization_note=note, time_unit=unit,
                           signals=spec.signals)
            tried.append((form, "; ".join(bad)))
        why = "; ".join(f"{describe(f)}: {b}" for f, b in tried)
        raise InfeasibleError(f"sample time {with_seconds(exact.ts, unit, 'g')}: the sampled loop "
                              "fails its "
                              f"certificates in {precision} precision ({why}); sample faster")

    def to_dict(self) -> dict:
        """The dob.json document (:mod:`dobsyn.outputs`): sections, delay line, limits, how
        it was discretized.

        Returns
        -------
        dict
            The format keys, then the filter.
        """
        df = self.filters
        def lim(v: float) -> float | None:
            return v if math.isfinite(v) else None
        return stamped("dob.json", {
            "ts": df.ts, "time_unit": self.time_unit,
            "signals": {"input": self.signals[0], "output": self.signals[1]},
            "ts_seconds": seconds(df.ts, self.time_unit),
            "spec_fingerprint": self.fingerprint,
            "equation": "u[k] = sat(u_r[k] - qp[k] + q[k]); q = z^-L Hq~(z) ua + sum_i "
                        "fir.weights[i] ua[k-1-i], qp = Hqp(z) y_meas",
            "fir": {"weights": df.fir_stored.tolist(),
                    "meaning": "the stable realisation of a plant with integrators or "
                               "unstable poles "
                               "(docs/method.md Eq. 30-32): the held commands weighted by the "
                               "integrals of h over each sample; empty otherwise"},
            "q_path": {"delay_samples": df.q_delay, "sos": df.q_sos.tolist(),
                       "discretization": "step invariant (ZOH) of Q e^{-taun s}, taun = (m + f) Ts "
                                         "exact (modified z-transform)"},
            "q_over_pn": {"sos": df.qp_sos.tolist(),
                          "discretization": "Tustin" + (
                              f" prewarped at {df.prewarp:.6g} {rate(self.time_unit)}"
                              if df.prewarp else "")},
            "sos_layout": "[b0, b1, b2, a0 = 1, a1, a2] per section, in z^-1, direct form II "
                          "transposed, cascaded",
            "precision": df.precision,
            "realization": {
                "form": df.form, "description": describe(df.form), "note": self.realization_note,
                "layout": ("[b0, b1, b2, a1, a2]" if df.form == "df2t" else
                           "[c0, c1, c2, d1, d2] in rho = z - 1: y = c0 x + s1; s1 += c1 x - d1 y"
                           " + s2; s2 += c2 x - d2 y (s2 updated from its old value)"),
                "q_coefficients": df.q_sections.coef.tolist(),
                "qp_coefficients": df.qp_sections.coef.tolist(),
            },
            "u_min": lim(self.u_min), "u_max": lim(self.u_max),
            "removed_modes": roots_json(df.removed_modes),
            "sampled_certificates": (None if self.certificates is None
                                     else self.certificates.to_dict()),
        })

    def to_json(self) -> str:
        """dob.json's text (:func:`~dobsyn.outputs.document_text`).

        Returns
        -------
        str
            Strict JSON.
        """
        return document_text("dob.json", self.to_dict())


def check_representable(ts: float, plant: DelayPlant, bandwidth: float | None,
                        time_unit: str = "s") -> None:
    """Refuse a sample time that cannot represent the design: the Nyquist frequency must lie
    above every RHP zero (else the allpass factor aliases) and above the DOB bandwidth; the
    delay is exact at any Ts.

    Parameters
    ----------
    ts : float
        The sample time.
    plant : DelayPlant
        The nominal plant (its RHP zeros).
    bandwidth : float or None
        The continuous design's disturbance bandwidth.
    time_unit : str
        The model's time unit, for the message.

    Raises
    ------
    InputError
        Naming ``ts`` and the frequency its Nyquist frequency falls below.
    """
    wn, r = math.pi / ts, rate(time_unit)
    if plant.rhp_zeros.size and np.max(np.abs(plant.rhp_zeros)) >= wn:
        raise InputError("ts", f"{ts:g} {time_unit} is too long: its Nyquist frequency {wn:.4g} "
                         f"{r} is below the RHP zero at {np.max(np.abs(plant.rhp_zeros)):.4g} {r}")
    if bandwidth is not None and bandwidth >= wn:
        raise InputError("ts", f"{ts:g} {time_unit} is too long: its Nyquist frequency {wn:.4g} "
                         f"{r} is below the DOB bandwidth {bandwidth:.4g} {r}")
