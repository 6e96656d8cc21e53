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

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, TypeAlias

import control
import numpy as np

from .family import envelope
from .loop import LoopFilters, QFilter
from .lti import (
    characteristic_band,
    closed_loop_rhp_poles,
    frequency_grid,
    hinf_norm,
    rolloff_filter,
    tf_freqresp,
)
from .options import LIMIT_TOL, MS_TOL, OPTIMIZER_MARGIN
from .plant import DelayPlant
from .reduction import half_rule, unstable_first_order
from .search import OPTIMIZER_ITERATIONS, least_cost_upward, limit_slack, optimize, smallest_passing
from .synthesis.fsp import best_fsp, fsp_filter

__all__ = ["Method", "Limits", "binomial_q", "conventional_dob", "allpass_dob", "no_dob",
           "simc_rules", "simc_pid", "pid_tf", "pid_method", "optimal_pid", "fsp",
           "optimal_fsp", "hinf_method", "tune", "failed_method", "member_envelope",
           "METHOD_NAMES"]

METHOD_NAMES = ("dobsyn", "hinf_dob", "convex_dob", "conventional_dob", "allpass_dob", "no_dob",
                "simc_pid", "pid", "fsp")


#: an uncertainty magnitude: the members' envelope on the baselines' grid, or a weight W_T
Uncertainty: TypeAlias = "np.ndarray | control.TransferFunction"


@dataclass(frozen=True)
class Method:
    """One method, ready to simulate and to compare.

    Attributes
    ----------
    name : str
        The method's name (:data:`METHOD_NAMES`).
    filters : LoopFilters
        What the simulator runs.
    tuning : dict
        Its knobs (e.g. ``Kc``, ``tau_I``) and how they were chosen.
    internally_stable : bool
        Every closed-loop pole of the nominal loop in the left half plane.
    robust_stability_margin : float
        Its RS figure against the design's uncertainty.
    noise_gain : float
        ``max_w |u/n|``.
    note : str
        Why it was not simulated, or a remark.
    qfilter : QFilter or None
        The DOB's Q for a DOB method (None for a feedback controller).
    sensitivity_peak : float
        ``max_w |S|``.
    default : bool
        The design dobsyn gives by default.
    rejects_steps : bool
        Whether the error of a step load returns to rest (integral action, or ``Q(0) = 1``);
        False for ``no_dob``, whose error keeps the plant's offset on every horizon.
    """

    name: str
    filters: LoopFilters
    tuning: dict
    internally_stable: bool
    robust_stability_margin: float
    noise_gain: float
    note: str = ""
    qfilter: QFilter | None = field(default=None, compare=False)
    sensitivity_peak: float = float("nan")
    default: bool = False
    rejects_steps: bool = True

    def to_dict(self) -> dict:
        """comparison.json's row of this method (limit figures and tuning)."""
        return {"name": self.name, "default": self.default, "tuning": self.tuning,
                "internally_stable": self.internally_stable,
                "robust_stability_margin": self.robust_stability_margin,
                "noise_gain": self.noise_gain, "sensitivity_peak": self.sensitivity_peak,
                "note": self.note}


def binomial_q(lam: float, order: int) -> control.TransferFunction:
    """Binomial Q = 1/(lam s + 1)^order (the textbook DOB filter), Q(0) = 1.

    Parameters
    ----------
    lam : float
        Time constant, s.
    order : int
        Order.

    Returns
    -------
    control.TransferFunction
        ``Q``.
    """
    return rolloff_filter(lam, order)


def _grid(plant: DelayPlant) -> np.ndarray:
    return frequency_grid(characteristic_band(plant), 4000)


def member_envelope(plant: DelayPlant, members: Sequence[DelayPlant]) -> np.ndarray:
    """``max_p |Delta_p(jw)|`` on the baselines' grid (:func:`_grid`), exact delays.

    Parameters
    ----------
    plant : DelayPlant
        The nominal plant.
    members : sequence of DelayPlant
        The members.

    Returns
    -------
    numpy.ndarray
        The envelope on the baselines' frequency grid.
    """
    return envelope(plant, members, _grid(plant))


def _uncertainty(unc: Uncertainty, plant: DelayPlant, w: np.ndarray) -> np.ndarray:
    """The uncertainty magnitude on ``w``: a :func:`member_envelope` array or ``|W_T(jw)|``."""
    if isinstance(unc, np.ndarray):
        return unc
    return np.abs(tf_freqresp(unc, w))


def _dob_method(name: str, plant: DelayPlant, qf: QFilter, w_t: Uncertainty, tuning: dict
                ) -> Method:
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
        noise = hinf_norm(qf.q_over_pn_factors)
    filters = LoopFilters.from_qfilter(qf, control.tf([1.0], [1.0]))
    return Method(name, filters, tuning, stable, rs, noise, note, qf, peak)


def conventional_dob(plant: DelayPlant, lam: float, w_t: Uncertainty,
                     prefilter: control.TransferFunction) -> Method:
    """Binomial Q with the plain inverse ``Q Pn^{-1} = Q D/num`` (unstable if Pn is NMP).

    Parameters
    ----------
    plant, lam, w_t, prefilter
        As :func:`allpass_dob`.

    Returns
    -------
    Method
        Internally unstable on a non-minimum-phase plant (the note names the poles).
    """
    if plant.integrators:
        return failed_method("conventional_dob", "not for an integrating plant: its Q misses "
                             "Q'(0) = tau (docs/method.md Eq. 28) and the load leaves an offset")
    if plant.unstable_poles.size:
        return failed_method("conventional_dob", "not for an unstable plant: its Q misses "
                             "Q(p) = e^(p tau) at the unstable pole (docs/method.md Eq. 28), so "
                             "the loop keeps the pole")
    rho = max(plant.relative_degree, 1)
    m = _dob_method("conventional_dob", plant, QFilter.from_q(plant, binomial_q(lam, rho)),
                    w_t, {"lam": lam, "order": rho})
    return _with_prefilter(m, prefilter)


def allpass_dob(plant: DelayPlant, lam: float, w_t: Uncertainty,
                prefilter: control.TransferFunction) -> Method:
    """``Q = A(s)/(lam s + 1)^rho``: the allpass-corrected fixed form of earlier NMP-DOB work;
    on an integrating plant times the interpolation factor with its poles at ``-1/lam``, the
    form of Zhong and Normey-Rico (2002) (docs/method.md Eq. 34).

    Parameters
    ----------
    plant : DelayPlant
        The nominal plant.
    lam : float
        Filter time constant, s.
    w_t : numpy.ndarray or control.TransferFunction
        The uncertainty magnitude of the RS margin (:func:`member_envelope` or ``W_T``).
    prefilter : control.TransferFunction
        The reference prefilter F.

    Returns
    -------
    Method
        Filters, tuning and the limit figures.
    """
    rho = max(plant.relative_degree, 1)
    qf = QFilter.from_structure(plant, rolloff_filter(lam, rho), control.tf([1.0], [1.0]),
                                lag=lam)
    return _with_prefilter(_dob_method("allpass_dob", plant, qf, w_t,
                                       {"lam": lam, "order": rho}), prefilter)


def hinf_method(design: Any, name: str = "hinf_dob", unc: Uncertainty | None = None,
                default: bool = False) -> Method:
    """A design of :func:`dobsyn.design` (any engine) in the same terms as the baselines.

    The RS margin is ``max_w u |Q'|`` with ``u`` the uncertainty magnitude the baselines are
    measured with (``unc``: a :func:`member_envelope`, or the design's W_T by default), so the
    column compares like with like.

    Parameters
    ----------
    design : Design
        The design.
    name : str, optional
        The row's name.
    unc : numpy.ndarray or control.TransferFunction
        The uncertainty magnitude of the RS margin: a :func:`member_envelope` or ``W_T``.
        Default the design's W_T.
    default : bool, optional
        Mark it as the default design's row.

    Returns
    -------
    Method
        Filters, tuning and the limit figures.
    """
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
    """A row for a method that could not be designed: not simulated, ``why`` in its note.

    Parameters
    ----------
    name : str
        The method.
    why : str
        The reason.

    Returns
    -------
    Method
        Filters, tuning and the limit figures.
    """
    zero = control.tf([0.0], [1.0])
    return Method(name, LoopFilters((zero,), (zero,), zero, 0.0), {}, False, float("nan"),
                  float("nan"), why)


def no_dob(plant: DelayPlant, prefilter: control.TransferFunction) -> Method:
    """The H2/IMC prefilter alone, ``u = F r``: nothing estimates or rejects the disturbance.

    Parameters
    ----------
    plant : DelayPlant
        The nominal plant.
    prefilter : control.TransferFunction
        The reference prefilter F.

    Returns
    -------
    Method
        Zero RS margin and noise gain: nothing feeds the output back.
    """
    if plant.unstable_poles.size:
        return failed_method("no_dob", "no feedback: the unstable plant is not stabilised")
    zero = control.tf([0.0], [1.0])
    return Method("no_dob", LoopFilters((zero,), (zero,), prefilter, plant.delay),
                  {"lambda": None}, True, 0.0, 0.0,
                  "no feedback: an input disturbance is not rejected", rejects_steps=False)


def _with_prefilter(m: Method, prefilter: control.TransferFunction) -> Method:
    f = m.filters
    return dataclasses.replace(m, filters=dataclasses.replace(f, prefilter=prefilter))


# ------------------------------------------------------------------ the limits
@dataclass(frozen=True)
class Limits:
    """The user's limits every method is tuned to: the RS target on the members' envelope,
    the noise-gain bound ``max_w |u/n|`` and the sensitivity peak ``max_w |S|``.

    Attributes
    ----------
    rs_target : float
        The RS target: ``max_w max_p |Delta_p Q'|`` (or ``|W_T Q|``) at most this.
    noise_gain : float
        The bound on ``max_w |u/n|``, the noise gain.
    ms : float
        The bound on the sensitivity peak ``max_w |S|`` (infinite: none).
    """

    rs_target: float
    noise_gain: float
    ms: float = np.inf

    def met(self, m: Method) -> bool:
        """True when ``m`` keeps the RS margin, the noise gain and the sensitivity peak."""
        return (m.robust_stability_margin <= self.rs_target and m.noise_gain <= self.noise_gain
                and not m.sensitivity_peak > self.ms)

    def slack(self, m: Method) -> np.ndarray:
        """``log(limit/figure)`` per limit less :data:`~dobsyn.options.OPTIMIZER_MARGIN`: all
        >= 0 when :meth:`met` with that margin (an optimizer's inequality constraints, scaled
        alike whatever the units; the same margin as the design's optimized forms)."""
        return limit_slack([m.robust_stability_margin, m.noise_gain, m.sensitivity_peak],
                           [self.rs_target, self.noise_gain, self.ms]) - OPTIMIZER_MARGIN

    def exceeded(self, m: Method) -> list[str]:
        """The limits ``m``'s figures exceed, beyond the tolerances its certificates are read
        with (:data:`~dobsyn.options.LIMIT_TOL`, :data:`~dobsyn.options.MS_TOL`), one
        "figure value > limit" each: what a design of an engine that does not hold a limit
        (the H-infinity and convex bandwidth optima are not held to ``ms``) shows in its
        comparison row.

        Parameters
        ----------
        m : Method
            A method's figures.

        Returns
        -------
        list of str
            Empty when every limit holds.
        """
        out = []
        for what, value, limit, tol in (
                ("RS margin", m.robust_stability_margin, self.rs_target, LIMIT_TOL),
                ("noise gain", m.noise_gain, self.noise_gain, LIMIT_TOL),
                ("sensitivity peak", m.sensitivity_peak, self.ms, MS_TOL)):
            if value > limit * (1 + tol):
                out.append(f"{what} {value:.3g} > {limit:g}")
        return out

    def statement(self) -> str:
        """The limits in words."""
        return (f"RS margin {self.rs_target:.3g}, noise gain {self.noise_gain:g} and "
                f"sensitivity peak {self.ms:g}")


# ------------------------------------------------------------------------ PID
def simc_rules(plant: DelayPlant, tau_c: float | None = None) -> dict:
    """SIMC PID (Skogestad 2003, J. Process Control 13, Eqs. 9-10) on the :func:`half_rule`
    model ``k e^{-theta s}/((tau1 s + 1)(tau2 s + 1))``: ``Kc = tau1/(k (tau_c + theta))``,
    ``tau_I = min(tau1, 4 (tau_c + theta))``, ``tau_D = tau2``; default ``tau_c = theta``
    (tight control).  A first-order model (``tau2 = 0``) gets the "improved" SIMC derivative
    ``tau_D = theta/3`` (Grimholt and Skogestad 2018, J. Process Control 70), which brings the
    rule close to the IAE-optimal PID on delay-dominant plants.

    Parameters
    ----------
    plant : DelayPlant
        The nominal plant.
    tau_c : float, optional
        Closed-loop time constant, s.

    Returns
    -------
    dict
        ``Kc``, ``tau_I``, ``tau_D``, ``tau_c`` and the half-rule model (``k``, ``theta``,
        ``tau1``, ``tau2``).
    """
    if plant.integrators:
        return _simc_integrating(plant, tau_c)
    if plant.unstable_poles.size:
        return _simc_unstable(plant, tau_c)
    r = half_rule(plant, 2)
    theta, tau1 = r.theta, r.tau1
    tau_c = theta if tau_c is None else float(tau_c)
    tau_d = r.tau2 if r.tau2 > 0 else theta / 3
    return {"Kc": tau1 / (r.k * (tau_c + theta)), "tau_I": min(tau1, 4 * (tau_c + theta)),
            "tau_D": tau_d, "theta": theta, "tau1": tau1, "tau_c": tau_c}


def _simc_integrating(plant: DelayPlant, tau_c: float | None) -> dict:
    """SIMC for ``k' e^{-theta s}/(s (tau2 s + 1))`` (Skogestad 2003, Table 1, the limit
    ``tau1 -> inf`` with ``k' = k/tau1``): ``Kc = 1/(k' (tau_c + theta))``,
    ``tau_I = 4 (tau_c + theta)``, ``tau_D = tau2`` (``theta/3`` without a lag, as above);
    and for ``k'' e^{-theta s}/s^2``: ``Kc = 1/(4 k'' (tau_c + theta)^2)``,
    ``tau_I = tau_D = 4 (tau_c + theta)``. The rest of the plant is reduced by the half rule."""
    r = half_rule(plant.without_integrators, 1)
    theta, k = r.theta, plant.static_gain
    tau_c = theta if tau_c is None else float(tau_c)
    if plant.integrators == 2:
        t = 4 * (tau_c + theta)
        return {"Kc": 1 / (4 * k * (tau_c + theta) ** 2), "tau_I": t, "tau_D": t,
                "theta": theta, "tau1": np.inf, "tau_c": tau_c}
    return {"Kc": 1 / (k * (tau_c + theta)), "tau_I": 4 * (tau_c + theta),
            "tau_D": r.tau1 if r.tau1 > 0 else theta / 3, "theta": theta, "tau1": np.inf,
            "tau_c": tau_c}


def _simc_unstable(plant: DelayPlant, tau_c: float | None) -> dict:
    """SIMC for ``K e^{-theta s}/(T s - 1)`` (:func:`~dobsyn.reduction.unstable_first_order`)
    by its integrating rule with ``k' = K/T`` (Skogestad 2003 treats a first-order process
    whose lag is long against theta as an integrator; a negative lag is handled alike):
    ``Kc = T/(K (tau_c + theta))``, ``tau_I = 4 (tau_c + theta)``, ``tau_D = theta/3``.  The
    loop then needs ``K Kc > 1`` (``tau_c + theta < T``) to hold the pole; the tuning search
    and the Nyquist count judge each ``tau_c``.  Defined for one real unstable pole only
    (ValueError otherwise)."""
    r = unstable_first_order(plant)
    if r is None:
        raise ValueError("SIMC's unstable rule needs one real unstable pole")
    theta, big_t, big_k = r.theta, -r.tau1, -r.k
    tau_c = theta if tau_c is None else float(tau_c)
    return {"Kc": big_t / (big_k * (tau_c + theta)), "tau_I": 4 * (tau_c + theta),
            "tau_D": theta / 3, "theta": theta, "tau1": r.tau1, "tau_c": tau_c}


DERIVATIVE_FILTER = 0.1   #: default tau_F/tau_D of the series PID's derivative filter


def pid_tf(kc: float, tau_i: float, tau_d: float,
           tau_f: float | None = None) -> control.TransferFunction:
    """Series PID ``Kc (tau_I s + 1)(tau_D s + 1)/(tau_I s (tau_F s + 1))``, default
    ``tau_F = DERIVATIVE_FILTER tau_D``; a PI when ``tau_D = 0``.

    Parameters
    ----------
    kc : float
        Gain.
    tau_i : float
        Integral time, s.
    tau_d : float
        Derivative time, s (0: a PI).
    tau_f : float, optional
        Derivative filter time constant, s.

    Returns
    -------
    control.TransferFunction
        ``C``.
    """
    if tau_d <= 0:
        return control.tf([kc * tau_i, kc], [tau_i, 0.0])
    tau_f = DERIVATIVE_FILTER * tau_d if tau_f is None else tau_f
    return control.tf(kc * np.polymul([tau_i, 1.0], [tau_d, 1.0]),
                      np.polymul([tau_i, 0.0], [tau_f, 1.0]))


def _high_frequency_gain(c: control.TransferFunction) -> float:
    num, den = c.num[0][0], c.den[0][0]
    return abs(num[0] / den[0]) if num.size == den.size else 0.0


def pid_method(name: str, plant: DelayPlant, c: control.TransferFunction, tuning: dict,
               unc: Uncertainty, members: Sequence[DelayPlant] | None = None) -> Method:
    """A one-degree-of-freedom controller C on the delayed plant, in the baselines' terms
    (module docstring; ``T = L/(1 + L)``, noise gain ``max_w |C/(1 + L)|`` including
    ``w -> inf``, ``S = 1/(1 + L)``).  Internal stability: the exact-delay Nyquist of every
    member in ``members``; ``None`` skips it (an optimizer's inner loop, checked after).

    Parameters
    ----------
    name : str
        The row's name.
    plant : DelayPlant
        The nominal plant.
    c : control.TransferFunction
        The controller.
    tuning : dict
        Its parameters (``Kc`` and ``tau_I`` are needed for the Nyquist test).
    unc : numpy.ndarray or control.TransferFunction
        The uncertainty magnitude of the RS margin: a :func:`member_envelope` or ``W_T``.
    members : sequence of DelayPlant, optional
        The members whose loops are certified.

    Returns
    -------
    Method
        Filters, tuning and the limit figures.
    """
    w = _grid(plant)
    cw = tf_freqresp(c, w)
    loop = plant.freqresp(w) * cw
    rs = float(np.max(_uncertainty(unc, plant, w) * np.abs(loop / (1 + loop))))
    noise = max(float(np.max(np.abs(cw / (1 + loop)))), _high_frequency_gain(c))
    peak = float(np.max(np.abs(1 / (1 + loop))))
    unstable = [] if members is None else unstable_members(c, tuning, plant, members)
    if plant.unstable_poles.size and (unstable if members is not None
                                      else unstable_members(c, tuning, plant, [plant])):
        # the figures of a loop that does not hold the pole are not its gains: none is met
        rs = noise = peak = float("inf")
    shown = ", ".join(map(str, unstable[:8])) + (", ..." if len(unstable) > 8 else "")
    note = (f"unstable for {len(unstable)} of {len(members or ())} family members ({shown})"
            if unstable else "")
    filters = LoopFilters((control.tf([0.0], [1.0]),), (c,), c, plant.delay)
    return Method(name, filters, {k: float(v) for k, v in tuning.items()}, not unstable, rs,
                  noise, note, None, peak)


def unstable_members(c: control.TransferFunction, tuning: dict, plant: DelayPlant,
                     members: Sequence[DelayPlant]) -> list[int]:
    """Indices of the members whose loop with the PI/PID ``c`` is unstable: the Nyquist
    count of :func:`~dobsyn.lti.closed_loop_rhp_poles` on ``L = P C``, exact delays, C's
    integrator indented and the member's own unstable poles counted."""
    band = characteristic_band(plant)
    f0 = tuning["Kc"] / tuning["tau_I"]  # lim s C(s) as s -> 0 (the integrator's residue)
    out = []
    for i, m in enumerate(members):
        def loop(x: np.ndarray, m: DelayPlant = m) -> np.ndarray:
            return m.freqresp(x) * tf_freqresp(c, x)
        count, _ = closed_loop_rhp_poles(loop, band, m.poles[m.poles.real > 0],
                                         integrators=1 + m.integrators,
                                         at_zero=f0 * m.static_gain)
        if count != 0:
            out.append(i)
    return out


def simc_pid(plant: DelayPlant, tau_c: float, w_t: Uncertainty,
             members: Sequence[DelayPlant] | None, ti_scale: float = 1.0) -> Method:
    """SIMC PID on the delayed plant, certified by the exact-delay Nyquist of every member.

    Parameters
    ----------
    plant : DelayPlant
        The nominal plant.
    tau_c : float
        Closed-loop time constant, s.
    w_t : numpy.ndarray or control.TransferFunction
        The uncertainty magnitude of the RS margin.
    members : sequence of DelayPlant or None
        The members whose loops are certified.
    ti_scale : float, optional
        ``tau_I`` times this (an unstable plant, where SIMC's integral time may hold no limit;
        recorded in the tuning when not 1).

    Returns
    -------
    Method
        Filters, tuning and the limit figures.
    """
    r = simc_rules(plant, tau_c)
    if ti_scale != 1.0:
        r = {**r, "tau_I": r["tau_I"] * ti_scale, "ti_scale": ti_scale}
    return pid_method("simc_pid", plant, pid_tf(r["Kc"], r["tau_I"], r["tau_D"]), r, w_t,
                      members)


#: the start grid of :func:`unstable_pid_start`: K Kc, tau_I / T and tau_D / theta
START_GAINS, START_INTEGRAL, START_DERIVATIVE = (1.2, 1.5, 2.0, 3.0), (2, 8, 32, 128), (0.3, 0.6, 1)
START_ITERATIONS = 200   #: evaluations of the start's limit excess after the grid


def unstable_pid_start(plant: DelayPlant, unc: Uncertainty, limits: Limits) -> Method | None:
    """An admissible start for :func:`optimal_pid` on an unstable plant whose SIMC rule holds
    no limit (a lag as long as the pole's time constant: SIMC's gain stays below the ``K Kc >
    1`` a pole needs). On the model ``K e^{-theta s}/(T s - 1)`` of
    :func:`~dobsyn.reduction.unstable_first_order`: the PID of least limit excess (the largest
    figure over its limit, infinite where the nominal loop does not hold the pole, the Nyquist
    count of :func:`pid_method`) among ``K Kc`` in :data:`START_GAINS`, ``tau_I/T`` in
    :data:`START_INTEGRAL` and ``tau_D/theta`` in :data:`START_DERIVATIVE`, then that excess
    minimised from there (Nelder-Mead in the logs of the three, at most
    :data:`START_ITERATIONS` evaluations) until it is at most 1; None when it stays above.

    Parameters
    ----------
    plant : DelayPlant
        The nominal plant.
    unc : numpy.ndarray or control.TransferFunction
        The uncertainty magnitude of the RS margin.
    limits : Limits
        RS target, noise gain, sensitivity peak.

    Returns
    -------
    Method or None
        The start.
    """
    import scipy.optimize
    r = unstable_first_order(plant)
    if r is None:
        return None
    big_k, big_t = -r.k, -r.tau1

    def make(x: np.ndarray) -> Method:
        tuning = dict(zip(("Kc", "tau_I", "tau_D"), np.exp(x) * [1 / big_k, 1.0, 1.0],
                          strict=True))
        return pid_method("pid", plant, pid_tf(*tuning.values()), tuning, unc)

    def excess(x: np.ndarray) -> float:
        m = make(x)
        return float(max(m.robust_stability_margin / limits.rs_target,
                         m.noise_gain / limits.noise_gain, m.sensitivity_peak / limits.ms,
                         0.0)) if np.isfinite(m.sensitivity_peak) else 1e3
    grid = [np.log([g, i * big_t, d * r.theta]) for g in START_GAINS for i in START_INTEGRAL
            for d in START_DERIVATIVE]
    x0 = min(grid, key=excess)
    if excess(x0) > 1:
        x0 = scipy.optimize.minimize(lambda x: max(excess(x), 1 - 1e-3), x0,
                                     method="Nelder-Mead",
                                     options={"maxfev": START_ITERATIONS}).x
    return make(x0) if excess(x0) <= 1 else None


def optimal_pid(plant: DelayPlant, start: Method, unc: Uncertainty,
                members: Sequence[DelayPlant] | None, limits: Limits,
                cost: Callable[[Method], float],
                iterations: int = OPTIMIZER_ITERATIONS) -> tuple[Method, float]:
    """The PID with the least ``cost`` (the worst-case IAE of the scenario over the family)
    within ``limits``: Kc, tau_I, tau_D and the derivative filter tau_F optimized together
    from the tuned SIMC PID ``start``, as in Grimholt and Skogestad (2018), J. Process
    Control 70, "Optimal PI and PID control of first-order plus delay processes", whose
    optimum is the least IAE at a given Ms; here the RS target and noise bound hold too.
    Every member's loop is certified by its exact-delay Nyquist.

    Parameters
    ----------
    plant : DelayPlant
        The nominal plant.
    start : Method
        An admissible PID (the tuned SIMC PID).
    unc : numpy.ndarray or control.TransferFunction
        The uncertainty magnitude of the RS margin: a :func:`member_envelope` or ``W_T``.
    members : sequence of DelayPlant
        The members whose loops are certified.
    limits : Limits
        RS target, noise gain, sensitivity peak.
    cost : callable
        ``method -> float``, the worst-case IAE (:func:`dobsyn.objective.tuning_cost`).
    iterations : int, optional
        Optimizer evaluations.

    Returns
    -------
    method : Method
        The optimal PID (never worse than ``start``).
    cost : float
        Its cost.

    References
    ----------
    C. Grimholt and S. Skogestad, "Optimal PI and PID control of first-order plus delay
    processes and evaluation of the original and improved SIMC rules", J. Process Control 70,
    2018.
    """
    t = start.tuning
    tau_d = t["tau_D"] if t["tau_D"] > 0 else 1e-2 * t["tau_I"]
    # the knobs are logs, so the gain's sign (that of the plant: reverse acting < 0) is fixed
    sign = float(np.sign(t["Kc"]))
    x0 = np.log([abs(t["Kc"]), t["tau_I"], tau_d, DERIVATIVE_FILTER * tau_d])

    def make(k: Sequence[float] | np.ndarray, members: Sequence[DelayPlant] | None = None
             ) -> Method:
        signed = [sign * k[0], *k[1:]]
        tuning = {"Kc": signed[0], "tau_I": signed[1], "tau_D": signed[2], "tau_F": signed[3]}
        return pid_method("pid", plant, pid_tf(*signed), tuning, unc, members)

    def check(m: Method) -> Method:
        knobs = [m.tuning[n] for n in ("Kc", "tau_I", "tau_D", "tau_F")]
        return make([abs(knobs[0]), *knobs[1:]], members)

    return optimize(make, x0, limits.slack, cost,
                    lambda m: (lambda c: c if c.internally_stable else None)(check(m)), iterations)


# ----------------------------------------------------- filtered Smith predictor
def fsp(plant: DelayPlant, t0: float, tf: float, unc: Uncertainty) -> Method:
    """The filtered Smith predictor of :func:`~dobsyn.synthesis.fsp.fsp_filter` (a DOB with
    ``Q = Fr C P0/(1 + C P0)``, prefilter ``C/(1 + C P0)``) in the baselines' terms.

    Parameters
    ----------
    plant : DelayPlant
        The nominal plant.
    t0 : float
        Primary closed-loop time constant, s.
    tf : float
        Robustness-filter time constant, s.
    unc : numpy.ndarray or control.TransferFunction
        The uncertainty magnitude of the RS margin: a :func:`member_envelope` or ``W_T``.

    Returns
    -------
    Method
        Filters, tuning and the limit figures.
    """
    r = fsp_filter(plant, t0, tf)
    if r is None:
        return failed_method("fsp", f"primary loop unstable at t0 = {t0:.3g} (or Q biproper)")
    return _with_prefilter(_dob_method("fsp", plant, r.qfilter, unc, r.tuning), r.prefilter)


def optimal_fsp(plant: DelayPlant, unc: Uncertainty, limits: Limits,
                cost: Callable[[Method], float],
                iterations: int = OPTIMIZER_ITERATIONS) -> tuple[Method, float]:
    """The FSP with the least ``cost`` within ``limits``
    (:func:`~dobsyn.synthesis.fsp.best_fsp`); a row with the reason when none is admissible.

    Parameters
    ----------
    plant : DelayPlant
        The nominal plant.
    unc : numpy.ndarray or control.TransferFunction
        The uncertainty magnitude of the RS margin: a :func:`member_envelope` or ``W_T``.
    limits : Limits
        RS target, noise gain, sensitivity peak.
    cost : callable
        ``(method, above) -> float`` (:func:`dobsyn.objective.tuning_cost`).
    iterations : int, optional
        Optimizer evaluations.

    Returns
    -------
    method : Method
        The best admissible FSP, or a failed row.
    cost : float
        Its cost (inf when none).
    """
    m, c = best_fsp(plant, limits.slack, cost, lambda t0, tf: fsp(plant, t0, tf, unc),
                    iterations)
    if m is None:
        return failed_method("fsp", f"no filter time constants on the start grid meet "
                             f"{limits.statement()}"), np.inf
    return m, c


# --------------------------------------------------------------------- tuning
def tune(make: Callable[[float], Method], lo: float, hi: float, limits: Limits,
         cost: Callable[[Method, float], float] | None = None,
         iters: int = 40, scan: int = 0) -> tuple[Method, bool]:
    """The smallest knob value in [lo, hi] (bisection in log) whose method meets
    ``limits``; with ``cost``, the least-cost knob from there upward
    (:func:`~dobsyn.search.least_cost_upward`).

    The figures fall as the knob (lam, tau_c) grows.  Returns the method and whether the
    limits were met; when even ``hi`` fails, the method at ``hi`` is returned with False.

    Parameters
    ----------
    make : callable
        ``knob -> Method``.
    lo, hi : float
        The knob's bracket.
    limits : Limits
        RS target, noise gain, sensitivity peak.
    cost : callable, optional
        ``(method, above) -> float`` (:func:`dobsyn.objective.tuning_cost`).
    iters : int, optional
        Bisection steps.
    scan : int, optional
        Knobs scanned for a window of admissible ones when ``hi`` fails (an unstable plant:
        :func:`~dobsyn.search.smallest_passing`).

    Returns
    -------
    method : Method
        The tuned method.
    met : bool
        Whether the limits were met.
    """
    (knob, m), ok = smallest_passing(lambda k: (k, make(k)), lambda r: limits.met(r[1]),
                                     lo, hi, iters, scan=scan)
    if ok and cost is not None:
        m, _ = least_cost_upward(make, cost, knob, m, ok=limits.met)
    return m, ok
