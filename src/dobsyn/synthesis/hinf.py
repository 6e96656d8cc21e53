"""H-infinity synthesis of the Q filter through the allpass virtual plant (docs/method.md
section 3).

Virtual plant and mixed-sensitivity problem::

    Gv = A * Pade_k(taun) * Gr,      Gr = 1/(eps s + 1)^rho

             +------------------------------- W_S ---> z1   (W_S Sv)
             |                  +------------ W_2 ---> z2   (W_2 K Sv = Q Pn^-1 / noise_gain)
             |                  |      +----- W_T/rs_target ---> z3  (W_T Tv)
    w --->(+)--e-->[ K ]---u----+->[ Gv ]--+
            ^ -                            |
            +------------------------------+

    minimize || [W_S Sv; W_2 K Sv; W_T Tv / rs_target] ||_inf       (augw + hinfsyn, SLICOT SB10AD)

Then ``R = K Sv`` and ``Q = A Gr R``, ``Q Pn^{-1} = Gr R / PM`` from factors.
``R`` alone is reduced (balanced residualization keeps R(0)); ``A`` and ``Gr`` stay
exact (docs/method.md section 6, pitfall 2).  A design is accepted by its exact-delay
weighted sensitivity: the Padé order is raised until ``max_w |W_S (1 - Q e^{-jw taun})|``
is within ``pade_tol`` of the designed level (:meth:`_BandwidthSearch.pade_error`), up to
``pade_max``; past it the bandwidth is not accepted, and the design says it stopped at the
approximation.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import ClassVar, TypeGuard

import control
import numpy as np
import scipy.linalg

from ..errors import InfeasibleError
from ..loop import QFilter
from ..lti import characteristic_band, frequency_grid, hinf_norm, rolloff_filter, tf_freqresp
from ..options import LIMIT_TOL, DesignSpec
from ..plant import DelayPlant
from ..threads import quiet_warnings
from ..units import rate
from ..weights import actuator_weight, performance_weight
from . import EngineResult

__all__ = ["HinfResult", "virtual_plant", "synthesize_r", "hinfsyn_suboptimal",
           "hinf_dob", "bandwidth_limit", "structure_order", "order_limit", "AUTO_ORDER_CAP"]

#: Hard cap of the order of Q when ``max_order`` is "auto" (None): the reduction takes the
#: smallest R that keeps the specification, so this only bounds the search.
AUTO_ORDER_CAP = 40
#: frequencies (rad/s) scanned for where |W_T| first reaches the RS target (100 per decade)
WT_SCAN = np.logspace(-6, 8, 1401)
#: bandwidths (x the bandwidth scale) of the H-infinity search before its bisection
BANDWIDTH_SCAN = np.logspace(-3, 1, 17)
#: frequency points of the engine's exact-delay checks
ENGINE_GRID_POINTS = 1500


def structure_order(plant: DelayPlant) -> int:
    """Order of the fixed factors ``A Gr`` of Q: the RHP zeros plus ``max(rho, 1)``.

    Parameters
    ----------
    plant : DelayPlant
        The nominal plant.

    Returns
    -------
    int
        ``deg A + max(rho, 1)``.
    """
    return plant.allpass.den[0][0].size - 1 + max(plant.relative_degree, 1)


def order_limit(max_order: int | None) -> int:
    """The order limit of Q in force: ``max_order``, or :data:`AUTO_ORDER_CAP` for "auto".

    Parameters
    ----------
    max_order : int or None
        ``design.max_order``.

    Returns
    -------
    int
        The limit.
    """
    return AUTO_ORDER_CAP if max_order is None else int(max_order)


@dataclass(frozen=True, kw_only=True)
class HinfResult(EngineResult):
    """The H-infinity engine's design (:func:`hinf_dob`, docs/method.md section 3), with the
    fields of :class:`~dobsyn.synthesis.EngineResult`, every one given: ``wb`` the W_S
    bandwidth designed for, ``gamma`` the level reached, ``pade_order`` and ``pade_error``
    the synthesis' Padé order and its exact-delay check, ``full_order`` the order of
    ``r_full``.

    Attributes
    ----------
    r_full : control.StateSpace
        The full-order R from SB10AD, before reduction.
    rs_margin : float
        ``||W_T Q||_inf``.
    noise_gain : float
        ``||Q Pn^-1||_inf``.
    """

    #: the engine's name in design.json and summaries (one of :data:`dobsyn.engines.ENGINES`)
    engine: ClassVar[str] = "hinf"
    # the base's optional figures, each always given by this engine
    wb: float
    gamma: float
    pade_order: int
    pade_error: float
    r_full: control.StateSpace
    rs_margin: float
    noise_gain: float

    #: what stops a design of this engine when no user limit binds (the summary's words)
    stopped_by: ClassVar[str] = "the H-infinity weights and Pade order"

    def describe(self, time_unit: str = "s") -> str:
        """The summary's words for this Q's engine: Pade order and gamma.

        Parameters
        ----------
        time_unit : str
            The model's time unit.

        Returns
        -------
        str
            The words.
        """
        return f"H-infinity, Pade order {self.pade_order}, gamma {self.gamma:.3g}"


def bandwidth_limit(plant: DelayPlant, w_t: control.TransferFunction, rs_target: float) -> float:
    """Scale of achievable bandwidth: min(smallest |xi|, 1/taun, where |W_T| reaches rs_target)
    (the limits of docs/method.md section 2 on a non-minimum-phase, delayed plant).

    Parameters
    ----------
    plant : DelayPlant
        The nominal plant.
    w_t : control.TransferFunction
        The uncertainty weight.
    rs_target : float
        The robust-stability target.

    Returns
    -------
    float
        The scale in rad/s (10 x the fastest pole when nothing limits).
    """
    lims = [abs(z) for z in plant.rhp_zeros]
    if not plant.delay_free:
        lims.append(1.0 / plant.delay)
    w = WT_SCAN
    over = np.flatnonzero(np.abs(tf_freqresp(w_t, w)) >= rs_target)
    if over.size:
        lims.append(w[over[0]])
    return float(min(lims)) if lims else float(10 * max(abs(p) for p in plant.poles))


def virtual_plant(plant: DelayPlant, rolloff: control.TransferFunction, pade_order: int
                  ) -> control.TransferFunction:
    """``Gv = A * Pade_k(taun) * Gr`` (docs/method.md Eq. 10), the plant the synthesis sees.

    Parameters
    ----------
    plant : DelayPlant
        The nominal plant (its allpass factor A and delay taun).
    rolloff : control.TransferFunction
        ``Gr = 1/(eps s + 1)^rho``.
    pade_order : int
        Order k of the Padé approximant of ``e^{-taun s}``; 0 leaves the delay out.

    Returns
    -------
    control.TransferFunction
        ``Gv``.
    """
    gv = plant.allpass * rolloff
    return gv * _pade(plant.delay, pade_order) if pade_order > 0 else gv


def _pade(delay: float, order: int) -> control.TransferFunction:
    """``Pade_k(delay)``; order 0 is 1 (no approximant)."""
    return control.tf(*control.pade(delay, order)) if order > 0 else control.tf([1.0], [1.0])


def hinfsyn_suboptimal(p: control.StateSpace, gamma_factor: float = 1.05
                       ) -> tuple[control.StateSpace, float]:
    """SLICOT SB10AD: bisect for the optimal gamma, then the central controller at
    ``gamma_factor * gamma_opt``.

    The controller at the optimum itself is ill-conditioned (poles near -1e7 rad/s,
    docs/method.md section 6 pitfall 3); a few percent above it it is not.

    Parameters
    ----------
    p : control.StateSpace
        The generalized plant, one measurement and one control input last.
    gamma_factor : float, optional
        The controller's level over the optimum.

    Returns
    -------
    k : control.StateSpace
        The central controller.
    gamma_opt : float
        The optimal level.

    References
    ----------
    K. Glover and J. C. Doyle, "State-space formulae for all stabilizing controllers that
    satisfy an H-infinity norm bound", Systems & Control Letters 11, 1988 (SLICOT SB10AD).
    """
    from slycot import sb10ad
    n, m, np_ = p.A.shape[0], p.B.shape[1], p.C.shape[0]
    # SB10AD does not balance: W_2 of a high relative degree plant (gain ~ 1/eps^rho at high
    # frequency) beside slow weights fails its rank tests unless the state is rescaled
    # (LAPACK gebal through matrix_balance; a similarity, so gamma and K's transfer function
    # are unchanged)
    _, (sc, _) = scipy.linalg.matrix_balance(p.A, permute=False, separate=True)
    args = (p.A * (1 / sc)[:, None] * sc[None, :], p.B / sc[:, None], p.C * sc[None, :], p.D)
    gam = sb10ad(n, m, np_, 1, 1, 1e6, *args, job=1, gtol=1e-4)[0]
    out = sb10ad(n, m, np_, 1, 1, gamma_factor * gam, *args, job=4)
    return control.ss(out[1], out[2], out[3], out[4]), float(gam)


def synthesize_r(gv: control.TransferFunction, ws: control.TransferFunction,
                 w2: control.TransferFunction, wt: control.TransferFunction
                 ) -> tuple[control.StateSpace, float]:
    """Mixed-sensitivity synthesis for Gv and ``R = K/(1 + Gv K)``, minimal (TB01PD); the
    interconnection is the module docstring's diagram (``control.augw``).

    Parameters
    ----------
    gv : control.TransferFunction
        The virtual plant (:func:`virtual_plant`).
    ws, w2, wt : control.TransferFunction
        ``W_S``, ``W_2`` (the noise-gain weight) and ``W_T / rs_target``.

    Returns
    -------
    r : control.StateSpace
        ``R = K Sv``.
    gamma : float
        The optimal closed-loop H-infinity level.
    """
    with quiet_warnings():
        p = control.augw(control.ss(gv), control.ss(ws), control.ss(w2), control.ss(wt))
        k, gam = hinfsyn_suboptimal(p)
        r = control.minreal(control.feedback(k, control.ss(gv)), tol=1e-9, verbose=False)
    return r, gam


def _r_tf(r: control.StateSpace) -> control.TransferFunction:
    return control.ss2tf(r)


def _normalize_dc(r: control.StateSpace) -> control.StateSpace:
    """Scale R so that Q(0) = A(0) Gr(0) R(0) = R(0) = 1 (an ``es``-sized change)."""
    return r * (1.0 / float(np.real(control.dcgain(r))))


class _BandwidthSearch:
    """Holds the fixed parts of one problem while the bandwidth is searched."""

    def __init__(self, plant: DelayPlant, w_t: control.TransferFunction, opts: DesignSpec
                 ) -> None:
        self.plant, self.w_t, self.opts = plant, w_t, opts
        self.rho = max(plant.relative_degree, 1)  # Q strictly proper: no neutral delay loop
        self.w_lim = bandwidth_limit(plant, w_t, opts.rs_target)
        w_roll = opts.rolloff_frequency or 10.0 * self.w_lim
        self.rolloff = rolloff_filter(1.0 / w_roll, self.rho)
        # W_2 = Gr (eps s + 1)^(rho_q - rho) / (PM noise_gain): biproper even when rho = 0
        self.w2 = actuator_weight(plant.minimum_phase,
                                  rolloff_filter(1.0 / w_roll, plant.relative_degree),
                                  opts.noise_gain)
        self.wt_scaled = w_t * (1.0 / opts.rs_target)
        # order 0 = no approximant (a delay negligible at the roll-off frequency)
        self.pade_order = 0 if plant.delay * w_roll < 0.05 else 2
        self.band = characteristic_band(plant)
        self.last_error = ""
        self.w = frequency_grid((self.band[0], max(self.band[1], 100 * w_roll)),
                                ENGINE_GRID_POINTS)

    def qfilter(self, r: control.StateSpace, wb: float) -> QFilter:
        """``Q = A Gr R``, on an integrating plant times the interpolation factor whose poles
        are at the bandwidth ``wb`` (docs/method.md Eq. 34)."""
        return QFilter.from_structure(self.plant, self.rolloff, _r_tf(r),
                                      lag=1.0 / (wb if wb > 0 else self.w_lim))

    def pade_error(self, qf: QFilter, ws: control.TransferFunction, k: int, gamma: float
                   ) -> float:
        """``max(0, max_w |W_S (1 - Q e^{-jw taun})| / level - 1)``, ``level = max(gamma,
        max_w |W_S (1 - Q Pade_k)|)``: how far the exact-delay weighted sensitivity of this Q
        exceeds what was designed with the Padé approximant (the controller is taken a little
        above the optimal gamma, so the designed loop itself may sit slightly over gamma).

        RS margin and noise gain do not depend on the delay's phase and are checked exactly
        anyway; the sensitivity does, so this is the check the Padé order answers to (the
        triangle bound ``|W_S Q| |e^{-jw taun} - Pade_k|`` used before is conservative).
        """
        if self.plant.delay == 0:
            return 0.0
        s = self.w
        ws_q = tf_freqresp(ws, s), qf.q_resp(s)
        exact = np.abs(ws_q[0] * (1.0 - ws_q[1] * np.exp(-1j * s * self.plant.delay)))
        designed = np.abs(ws_q[0] * (1.0 - ws_q[1] * tf_freqresp(_pade(self.plant.delay, k), s)))
        return max(0.0, float(np.max(exact) / max(gamma, float(np.max(designed)))) - 1.0)

    def solve(self, wb: float) -> HinfResult | None:
        """Design at W_S bandwidth ``wb``; raise the Padé order until the exact loop matches."""
        o = self.opts
        ws = self.ws(wb)
        while True:
            try:
                r, gam = synthesize_r(virtual_plant(self.plant, self.rolloff, self.pade_order),
                                      ws, self.w2, self.wt_scaled)
                r = _normalize_dc(r)
            except Exception as e:  # SLICOT reports failure by raising; this wb is infeasible
                self.last_error = " ".join(str(e).split())[:160]
                return None
            if not np.all(np.linalg.eigvals(r.A).real < 0):
                return None
            qf = self.qfilter(r, wb)
            err = self.pade_error(qf, ws, self.pade_order, gam)
            if err <= o.pade_tol or self.pade_order >= o.pade_max or self.plant.delay == 0:
                break
            self.pade_order += 1
        rs = hinf_norm((self.w_t,) + qf.q_factors)
        ng = hinf_norm(qf.q_over_pn_factors)
        return HinfResult(qfilter=qf, r_full=r, rolloff=self.rolloff, wb=wb, gamma=gam,
                          pade_order=self.pade_order, pade_error=err, full_order=r.nstates,
                          rs_margin=rs, noise_gain=ng)

    def ws(self, wb: float) -> control.TransferFunction:
        o = self.opts
        if o.performance_weight is not None:
            return o.performance_weight
        return performance_weight(wb, o.ms, o.es, o.disturbance_frequencies, o.peak)

    def acceptable(self, res: HinfResult | None) -> TypeGuard[HinfResult]:
        o = self.opts
        return (res is not None and res.rs_margin <= o.rs_target
                and res.noise_gain <= o.noise_gain * (1 + LIMIT_TOL)
                and res.pade_error <= o.pade_tol)

    def reduce(self, res: HinfResult) -> HinfResult | None:
        """Smallest R order whose Q stays within ``reduction_tol`` of the full one and meets
        the spec."""
        o = self.opts
        allowed = order_limit(o.max_order) - structure_order(self.plant)
        q_full = res.qfilter.q_resp(self.w)
        for n in range(1, min(allowed, res.full_order) + 1):
            if n == res.full_order:
                r = res.r_full
            else:
                try:
                    with quiet_warnings():
                        r = _normalize_dc(control.balred(res.r_full, n, method="matchdc"))
                except Exception:
                    continue
            if not np.all(np.linalg.eigvals(r.A).real < 0):
                continue
            qf = self.qfilter(r, res.wb)
            if np.max(np.abs(qf.q_resp(self.w) - q_full)) > o.reduction_tol:
                continue
            red = replace(res, qfilter=qf,
                          pade_error=self.pade_error(qf, self.ws(res.wb), res.pade_order,
                                                     res.gamma),
                          rs_margin=hinf_norm((self.w_t,) + qf.q_factors),
                          noise_gain=hinf_norm(qf.q_over_pn_factors))
            if o.bandwidth is not None or o.performance_weight is not None or self.acceptable(red):
                return red
        return None


def hinf_dob(plant: DelayPlant, w_t: control.TransferFunction, opts: DesignSpec = DesignSpec(),
             time_unit: str = "s") -> HinfResult:
    """H-infinity DOB design, bandwidth maximized under the RS target (docs/method.md section 3).

    The search scans ``wb`` geometrically over ``[1e-3, 10] x bandwidth_limit`` and bisects
    (in log wb) between the largest accepted and the next rejected value; a design is
    accepted when, exactly, ``||W_T Q||_inf <= rs_target``, ``||Q Pn^-1||_inf <= noise_gain``
    and the Padé check holds.  Raises :class:`InfeasibleError` with what limits the design.

    Parameters
    ----------
    plant : DelayPlant
        The nominal plant ``Pn e^{-taun s}``.
    w_t : control.TransferFunction
        The uncertainty weight ``W_T``.
    opts : DesignSpec, optional
        Limits and weights.
    time_unit : str, optional
        The model's time unit, for the messages.

    Returns
    -------
    HinfResult
        Q (exact A and Gr, reduced R), the bandwidth, gamma, Padé order and figures.

    Raises
    ------
    InfeasibleError
        Naming the limit that stops every bandwidth.

    References
    ----------
    The source paper, section 3; Glover and Doyle (1988) for SB10AD; docs/method.md section 3.

    Examples
    --------
    The source's synthesis for ``e^{-0.5 s}/(2 s + 1)`` with the W_T fitted over the assumed
    +-10 % gain and delay (:func:`dobsyn.design` adds the certificates and the prefilter):

    >>> import control, dobsyn
    >>> spec = dobsyn.Spec.from_tf(control.tf([1.0], [2.0, 1.0]), 0.5)
    >>> w_t = dobsyn.uncertainty_weight(spec.family()).weight
    >>> r = dobsyn.hinf_dob(spec.family().nominal, w_t, spec.design)
    >>> r.engine, r.pade_order, bool(r.rs_margin <= spec.design.rs_target)
    ('hinf', 2, True)
    """
    _precheck(plant, w_t, opts)
    eng = _BandwidthSearch(plant, w_t, opts)
    if opts.bandwidth is not None or opts.performance_weight is not None:
        res = eng.solve(float(opts.bandwidth or 0.0))
        if res is None:
            raise InfeasibleError("H-infinity synthesis failed at bandwidth "
                                  f"{opts.bandwidth} {rate(time_unit)}")
        red = eng.reduce(res)
        return red if red is not None else res

    grid = eng.w_lim * BANDWIDTH_SCAN
    results = [eng.solve(wb) for wb in grid]
    ok = [i for i, r in enumerate(results) if eng.acceptable(r)]
    if not ok:
        if all(r is None for r in results):
            raise InfeasibleError(f"H-infinity synthesis failed at every bandwidth tried "
                                  f"({eng.last_error})")
        solved = [r for r in results if r is not None]
        robust = [r.noise_gain for r in solved if r.rs_margin <= opts.rs_target]
        if robust:   # robust somewhere, never quiet enough (an unstable pole's interpolation)
            raise InfeasibleError(
                f"noise gain not met: within rs_target {opts.rs_target:.3g} the least "
                f"||Q Pn^-1||_inf over the bandwidths is {min(robust):.4g} > the bound "
                f"{opts.noise_gain:.4g}")
        raise InfeasibleError(_limit_message(plant, w_t, opts, min(r.rs_margin for r in solved),
                                             time_unit))
    i = ok[-1]
    lo, best = grid[i], results[i]
    assert best is not None   # acceptable
    if i + 1 < grid.size:
        hi = grid[i + 1]
        for _ in range(7):
            mid = np.sqrt(lo * hi)
            r = eng.solve(mid)
            if eng.acceptable(r):
                lo, best = mid, r
            else:
                hi = mid
    # reduction may cost a little margin: back off the bandwidth until a reduced R passes
    for _ in range(12):
        red = eng.reduce(best)
        if red is not None:
            return red
        lo *= 0.9
        r = eng.solve(lo)
        if eng.acceptable(r):
            best = r
    raise InfeasibleError(f"max_order: no Q of order <= {order_limit(opts.max_order)} meets the "
                          "specification" + ("; raise design.max_order" if opts.max_order else ""))


def _precheck(plant: DelayPlant, w_t: control.TransferFunction, opts: DesignSpec) -> None:
    wt0 = abs(tf_freqresp(w_t, np.array([0.0]))[0])
    if wt0 >= opts.rs_target:
        raise InfeasibleError(
            f"uncertainty size: |W_T(0)| = {wt0:.3g} >= rs_target {opts.rs_target:.3g}, so no Q "
            "with Q(0) = 1 is robustly stable (reduce the gain uncertainty or raise rs_target)")
    floor = 1.0 / abs(plant.dc_gain)
    if floor > opts.noise_gain:
        raise InfeasibleError(
            f"noise gain bound {opts.noise_gain:.3g} < 1/|Pn(0)| = {floor:.3g}, the least "
            "|Q Pn^-1| at w = 0 with Q(0) = 1 (raise design.noise_gain)")
    fixed = structure_order(plant)
    if order_limit(opts.max_order) <= fixed:
        raise InfeasibleError(
            f"design.max_order = {order_limit(opts.max_order)} leaves no room for R: A and Gr "
            f"alone have order {fixed}")


def _limit_message(plant: DelayPlant, w_t: control.TransferFunction, opts: DesignSpec,
                   best: float,
                   time_unit: str) -> str:
    parts = []
    if len(plant.rhp_zeros):
        parts.append(f"RHP zero at {min(abs(z) for z in plant.rhp_zeros):.3g} "
                     f"{rate(time_unit)}")
    if plant.delay > 0:
        parts.append(f"delay {plant.delay:.3g} {time_unit}")
    w = WT_SCAN
    over = np.flatnonzero(np.abs(tf_freqresp(w_t, w)) >= opts.rs_target)
    if over.size:
        parts.append(f"uncertainty |W_T| reaches {opts.rs_target:.3g} at {w[over[0]]:.3g} "
                     f"{rate(time_unit)}")
    return (f"robust stability not met: best ||W_T Q||_inf = {best:.4g} > rs_target "
            f"{opts.rs_target:.3g} within noise gain {opts.noise_gain:.3g}; limited by "
            + ", ".join(parts or ["the uncertainty weight"]))
