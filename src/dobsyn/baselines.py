"""The methods an engineer would otherwise use, as designs in the same objects.

Every method is a :class:`Method`: the filters the simulator runs (the DOB loop of
``simulate.py``; a one-degree-of-freedom controller C is the special case ``Q = 0``,
``Q Pn^{-1} = C``, ``F = C``) and the nominal frequency responses its figures of merit are
computed from, with exact delays:

* ``robust_stability_margin = max_w u(w) |T|``, T the nominal complementary sensitivity
  (``Q e^{-taun s}`` for a DOB, ``L/(1 + L)`` for a feedback controller), docs/method.md R3,
  with ``u`` the uncertainty magnitude: the members' envelope ``max_p |Delta_p(jw)|``
  (:func:`member_envelope`, the one measure for every method in a comparison) or ``|W_T|``;
* ``noise_gain = max_w |u/n|`` nominal (``|Q Pn^{-1}|`` for a DOB, ``|C/(1 + L)|`` for C);
* ``sensitivity_peak = max_w |S|`` nominal (``|1 - Q'|`` for a DOB, ``|1/(1 + L)|`` for C);
* internal stability of the DOB filters (Q and Q Pn^{-1} stable) or of the feedback loop
  (exact-delay Nyquist of every family member).

Fixed-form methods are tuned over their one knob (lam, or tau_c) to the user's limits: RS
target, noise-gain bound and sensitivity peak (:func:`tune`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import control
import numpy as np

from .certificates import characteristic_band, frequency_grid, winding_number
from .loop import QFilter
from .plant import DelayPlant
from .simulate import LoopFilters
from .synthesis.fixed import smallest_passing
from .synthesis.hinf import rolloff_filter
from .weights import tf_freqresp

__all__ = ["Method", "binomial_q", "conventional_dob", "allpass_dob", "no_dob", "simc_pid",
           "simc_rules", "hinf_method", "tune", "failed_method", "METHOD_NAMES"]

METHOD_NAMES = ("dobsyn", "hinf_dob", "convex_dob", "conventional_dob", "allpass_dob", "no_dob",
                "pid")


@dataclass(frozen=True)
class Method:
    """One method, ready to simulate and to compare."""

    name: str
    filters: LoopFilters
    tuning: dict
    internally_stable: bool
    robust_stability_margin: float
    noise_gain: float
    note: str = ""
    qfilter: QFilter | None = field(default=None, compare=False)
    sensitivity_peak: float = float("nan")
    default: bool = False      #: the design dobsyn gives by default

    def to_dict(self) -> dict:
        return {"name": self.name, "default": self.default, "tuning": self.tuning,
                "internally_stable": self.internally_stable,
                "robust_stability_margin": self.robust_stability_margin,
                "noise_gain": self.noise_gain, "sensitivity_peak": self.sensitivity_peak,
                "note": self.note}


def binomial_q(lam: float, order: int) -> control.TransferFunction:
    """Binomial Q = 1/(lam s + 1)^order (the textbook DOB filter), Q(0) = 1."""
    return rolloff_filter(lam, order)


def _grid(plant: DelayPlant) -> np.ndarray:
    return frequency_grid(characteristic_band(plant), 4000)


def member_envelope(plant: DelayPlant, members) -> np.ndarray:
    """``max_p |Delta_p(jw)|`` on the baselines' grid (:func:`_grid`), exact delays."""
    w = _grid(plant)
    pn = plant.freqresp(w)
    return np.max([np.abs(m.freqresp(w) / pn - 1.0) for m in members], axis=0)


def _uncertainty(unc, plant: DelayPlant, w: np.ndarray) -> np.ndarray:
    """The uncertainty magnitude on ``w``: a :func:`member_envelope` array or ``|W_T(jw)|``."""
    if isinstance(unc, np.ndarray):
        return unc
    return np.abs(tf_freqresp(unc, w))


def _dob_method(name, plant, qf: QFilter, w_t, tuning) -> Method:
    w = _grid(plant)
    q = qf.q_resp(w)
    rs = float(np.max(_uncertainty(w_t, plant, w) * np.abs(q)))
    peak = float(np.max(np.abs(1 - q * np.exp(-1j * w * plant.delay))))
    qp_poles = np.roots(qf.q_over_pn.den[0][0])
    stable = bool(np.all(np.roots(qf.q.den[0][0]).real < 0) and np.all(qp_poles.real < 0))
    note = ""
    if not stable:
        bad = qp_poles[qp_poles.real >= 0]
        note = (f"internally unstable: Q Pn^-1 has the pole(s) {np.round(bad, 4).tolist()} "
                "(the plain inverse of Pn keeps its RHP zeros as poles)")
        noise = float("inf")
    else:
        noise = float(np.max(np.abs(qf.q_over_pn_resp(w))))
    filters = LoopFilters(tuple(qf.q_factors), tuple(qf.q_over_pn_factors),
                          control.tf([1.0], [1.0]), qf.delay)
    return Method(name, filters, tuning, stable, rs, noise, note, qf, peak)


def conventional_dob(plant, lam, w_t, prefilter) -> Method:
    """Binomial Q with the plain inverse ``Q Pn^{-1} = Q D/num`` (unstable if Pn is NMP)."""
    rho = max(plant.relative_degree, 1)
    m = _dob_method("conventional_dob", plant, QFilter.from_q(plant, binomial_q(lam, rho)),
                    w_t, {"lam": lam, "order": rho})
    return _with_prefilter(m, prefilter)


def allpass_dob(plant, lam, w_t, prefilter) -> Method:
    """``Q = A(s)/(lam s + 1)^rho``: the allpass-corrected fixed form of earlier NMP-DOB work."""
    rho = max(plant.relative_degree, 1)
    qf = QFilter.from_structure(plant, rolloff_filter(lam, rho), control.tf([1.0], [1.0]))
    return _with_prefilter(_dob_method("allpass_dob", plant, qf, w_t,
                                       {"lam": lam, "order": rho}), prefilter)


def hinf_method(design, name: str = "hinf_dob", unc=None, default: bool = False) -> Method:
    """A design of :func:`dobsyn.design` (any engine) in the same terms as the baselines.

    The RS margin is ``max_w u |Q'|`` with ``u`` the uncertainty magnitude the baselines are
    measured with (``unc``: a :func:`member_envelope`, or the design's W_T by default), so the
    column compares like with like."""
    c = design.certificates
    w = _grid(design.plant)
    q = design.qfilter.q_resp(w)
    rs = float(np.max(_uncertainty(design.uncertainty_weight if unc is None else unc,
                                   design.plant, w) * np.abs(q)))
    return Method(name, LoopFilters.from_design(design),
                  {"engine": design.engine, "wb": design.synthesis.wb,
                   "q_order": design.qfilter.order,
                   "noise_gain_bound": design.spec.design.noise_gain,
                   "bandwidth": c.disturbance_bandwidth},
                  c.q_stable and c.q_over_pn_stable, rs,
                  float(c.noise_gain), "", design.qfilter, float(c.sensitivity_peak), default)


def failed_method(name: str, why: str) -> Method:
    """A row for a method that could not be designed: not simulated, ``why`` in its note."""
    zero = control.tf([0.0], [1.0])
    return Method(name, LoopFilters((zero,), (zero,), zero, 0.0), {}, False, float("nan"),
                  float("nan"), why)


def no_dob(plant, prefilter) -> Method:
    """The H2/IMC prefilter alone, ``u = F r``: nothing estimates or rejects the disturbance."""
    zero = control.tf([0.0], [1.0])
    return Method("no_dob", LoopFilters((zero,), (zero,), prefilter, plant.delay),
                  {"lambda": None}, True, 0.0, 0.0,
                  "no feedback: an input disturbance is not rejected")


def _with_prefilter(m: Method, prefilter) -> Method:
    f = m.filters
    return Method(m.name, LoopFilters(f.q_factors, f.q_over_pn_factors, prefilter, f.delay),
                  m.tuning, m.internally_stable, m.robust_stability_margin, m.noise_gain,
                  m.note, m.qfilter)


# ------------------------------------------------------------------------ PID
def simc_rules(plant: DelayPlant, tau_c: float | None = None) -> dict:
    """SIMC PID (Skogestad 2003, J. Process Control 13, Eqs. 9-10 and the half rule).

    The plant is reduced to ``k e^{-theta s}/((tau1 s + 1)(tau2 s + 1))``: time constants
    ``1/|p|`` of the poles sorted, the largest two kept, half of the third added to tau2 and
    half to theta, the rest and every RHP-zero time constant ``1/xi`` (inverse response)
    added to theta.  Then ``Kc = tau1/(k (tau_c + theta))``, ``tau_I = min(tau1,
    4 (tau_c + theta))``, ``tau_D = tau2``; default ``tau_c = theta`` (tight control).
    """
    taus = sorted((1.0 / abs(p) for p in plant.poles), reverse=True)
    theta = plant.delay + sum(1.0 / abs(z) for z in plant.rhp_zeros)
    tau1 = taus[0]
    tau2 = taus[1] if len(taus) > 1 else 0.0
    if len(taus) > 2:
        tau2 += taus[2] / 2
        theta += taus[2] / 2 + sum(taus[3:])
    tau_c = theta if tau_c is None else float(tau_c)
    k = plant.dc_gain
    return {"Kc": tau1 / (k * (tau_c + theta)), "tau_I": min(tau1, 4 * (tau_c + theta)),
            "tau_D": tau2, "theta": theta, "tau1": tau1, "tau_c": tau_c}


def pid_tf(kc: float, tau_i: float, tau_d: float, filt: float = 0.1) -> control.TransferFunction:
    """Series PID ``Kc (tau_I s + 1)(tau_D s + 1)/(tau_I s (filt tau_D s + 1))``."""
    num = kc * np.polymul([tau_i, 1.0], [tau_d, 1.0])
    den = np.polymul([tau_i, 0.0], [filt * tau_d, 1.0]) if tau_d > 0 else [tau_i, 0.0]
    return control.tf(num, den)


def simc_pid(plant: DelayPlant, tau_c, w_t, members) -> Method:
    """SIMC PID on the delayed plant, certified by the exact-delay Nyquist of every member."""
    r = simc_rules(plant, tau_c)
    c = pid_tf(r["Kc"], r["tau_I"], r["tau_D"])
    w = _grid(plant)
    cw = tf_freqresp(c, w)
    loop = plant.freqresp(w) * cw
    t = loop / (1 + loop)
    rs = float(np.max(_uncertainty(w_t, plant, w) * np.abs(t)))
    noise = float(np.max(np.abs(cw / (1 + loop))))
    peak = float(np.max(np.abs(1 / (1 + loop))))
    band = characteristic_band(plant)
    f0 = r["Kc"] / r["tau_I"]  # lim s L(s) / P(0) as s -> 0 (the integrator's residue)
    unstable = []
    for i, m in enumerate(members):
        # F = s (1 + L)/(s + 1): the integrator of C removed, same RHP zeros as 1 + L
        def f_of(x, m=m):
            s = 1j * x
            with np.errstate(divide="ignore", invalid="ignore"):
                f = (s + s * m.freqresp(x) * tf_freqresp(c, x)) / (s + 1)
            return np.where(x == 0, f0 * m.dc_gain, f)
        if winding_number(f_of, band)[0] != 0:
            unstable.append(i)
    note = f"unstable for family members {unstable}" if unstable else ""
    filters = LoopFilters((control.tf([0.0], [1.0]),), (c,), c, plant.delay)
    return Method("pid", filters, {k: float(v) for k, v in r.items()}, not unstable, rs, noise,
                  note, None, peak)


# --------------------------------------------------------------------- tuning
def tune(make, lo: float, hi: float, rs_target: float, noise_limit: float,
         iters: int = 40, ms: float = np.inf) -> tuple[Method, bool]:
    """Smallest knob value in [lo, hi] (bisection in log) whose method meets
    ``robust_stability_margin <= rs_target``, ``noise_gain <= noise_limit`` and
    ``sensitivity_peak <= ms``.

    The figures fall as the knob (lam, tau_c) grows.  Returns the method and whether the
    targets were met; when even ``hi`` fails, the method at ``hi`` is returned with False.
    """
    ok = lambda m: (m.robust_stability_margin <= rs_target and m.noise_gain <= noise_limit
                    and not m.sensitivity_peak > ms)
    return smallest_passing(make, ok, lo, hi, iters)
