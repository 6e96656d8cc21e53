"""Convex Q design on the exact-delay loop: the best Q a fixed basis can express.

The nominal DOB loop is affine in Q (docs/method.md Eq. 6:
``Y = Pn e^{-taun s}(1 - Q e^{-taun s}) D``),
so with

    Q = A * Gr * R,    R = c_0 + sum_{k<N} c_k L_k(s),
    L_k(s) = sqrt(2p)/(s + p) * ((s - p)/(s + p))^k      (Laguerre functions, orthonormal in H2;
                                                           Wahlberg, IEEE TAC 36(5), 1991)

every requirement below is convex in c and is imposed on a frequency grid with the delay and
every family member exact (no Padé, no fitted W_T):

* ``|Delta_p(jw) Q(jw)| <= rs_target`` for every member p: since Delta_p is a scalar this is
  ``|Q(jw)| max_p |Delta_p(jw)| <= rs_target`` (docs/method.md R3 on the members themselves);
* ``|Q(jw) Pn(jw)^{-1}| <= noise_gain`` (R4) on the grid and at w = infinity;
* ``Q(0) = 1`` (linear);
* objective ``"bandwidth"``: largest wb (bisection) with ``|1 - Q'(jw)| <= 1/sqrt 2`` on
  ``w <= wb`` (the certificates' definition of bandwidth), minimizing there the weighted
  sensitivity peak ``max |W_S (1 - Q')|`` of the H-infinity engine's W_S(wb);
* objective ``"ise"``: nominal ISE of the step-disturbance response,
  ``(1/pi) int_0^inf |Pn (1 - Q') / (jw)|^2 dw`` by Parseval (a quadratic in c), with
  ``Q'(j w_i) = 1`` at every disturbance frequency w_i (else the ISE of a sine is infinite);
* objective ``"iae"``: nominal IAE ``int |y(t)| dt`` of the response to the configured
  disturbance signals over the horizon, ``y = Pn e^{-taun s}(1 - Q e^{-taun s}) d`` (Eq. 6),
  affine in c through the time responses of the basis (a linear program in c), with the
  sensitivity peak bounded, ``|1 - Q'(jw)| <= ms``.

A and Gr are exact factors; R is realized in state space directly (the Laguerre chain is a
lower-triangular state matrix, never a sum of powers of transfer functions), reduced by
balanced truncation (R only, DC matched), and every constraint is re-checked on a dense grid;
a violation tightens the constraints, adds the offending frequencies and solves again.
Solved with cvxpy and the Clarabel interior-point solver.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any, ClassVar

import control
import numpy as np
import scipy.signal
from numpy.typing import ArrayLike

from ..errors import InfeasibleError
from ..family import envelope, with_measured_points
from ..interpolation import interpolation_error, nodes, series_at, target_series
from ..loop import QFilter
from ..lsim import foh_response
from ..lti import (
    characteristic_band,
    frequency_grid,
    hinf_norm,
    in_time_unit,
    rolloff_filter,
    series_realization,
    tf_freqresp,
)
from ..options import BANDWIDTH_LEVEL, LIMIT_TOL, DesignSpec
from ..plant import DelayPlant
from ..scenario import HORIZON_DOUBLINGS, SETTLED, Scenario, doubled, evaluate, settles
from ..stable_form import fir_applied, plant_fir, stable_part
from ..threads import quiet_warnings
from ..units import rate
from ..weights import performance_weight
from . import EngineResult
from .hinf import order_limit, structure_order

__all__ = ["ConvexResult", "convex_dob", "iae_optimum", "laguerre_ss", "laguerre_freqresp",
           "ise_step"]

IAE_POINTS = 3000   #: time samples of the IAE objective (a linear program of this size)
MARGIN = 0.97   #: constraints are imposed at this fraction of their bounds, then tightened
AUTO_BASIS = (12, 24)   #: basis sizes tried in turn for basis_size = "auto"
TIGHTEN = 0.98         #: the least tightening of the bounds after a failed reduction
TIGHTEN_FLOOR = 0.85   #: the most, in one refinement
#: the bandwidths (x the bandwidth scale) that bracket the largest feasible one
BRACKET_GRID = np.logspace(-3, 1, 9)
CHECK_POINTS = 3000   #: the dense grid every constraint is re-checked on after reduction
#: a reduced R within this of the interpolation at an integrating plant's origin keeps it
INTERPOLATION_TOL = 1e-9
STALLED_VIOLATION = 1e-6   #: the most a stalled solve's iterate may violate a constraint


@dataclass(frozen=True, kw_only=True)
class ConvexResult(EngineResult):
    """The convex engine's design (:func:`convex_dob`, docs/method.md section 11), with the
    fields of :class:`~dobsyn.synthesis.EngineResult`: ``wb`` is the bandwidth constraint
    met (objective "bandwidth"), ``gamma`` the objective's value, ``full_order`` the basis
    size; ``pade_order`` and ``pade_error`` are None (the delay is exact here).

    Attributes
    ----------
    objective_value : float
        The weighted-sensitivity peak, the nominal ISE or the nominal IAE.
    coefficients : numpy.ndarray
        The Laguerre coefficients c of the full-order R.
    r_full : control.StateSpace
        The full-order R.
    basis_pole : float
        The Laguerre pole p, rad/s.
    solve_time : float
        Seconds in the solver.
    solves : int
        Convex programs solved.
    refinements : int
        Grid refinements after a constraint was lost between points or by reduction.
    grid_points : int
        Frequencies of the last program.
    rs_margin : float
        Dense-grid ``max_p max_w |Delta_p Q'|`` (the members optimized on).
    noise_gain : float
        ``||Q Pn^-1||_inf`` (AB13DD).
    objective : str
        "bandwidth", "ise" or "iae".
    """

    #: the engine's name in design.json and summaries (one of :data:`dobsyn.engines.ENGINES`)
    engine: ClassVar[str] = "convex"
    objective_value: float
    coefficients: np.ndarray
    r_full: control.StateSpace
    basis_pole: float
    solve_time: float
    solves: int
    refinements: int
    grid_points: int
    rs_margin: float
    noise_gain: float
    objective: str = "bandwidth"

    #: what stops a design of this engine when no user limit binds (the summary's words)
    stopped_by: ClassVar[str] = "the basis"

    def describe(self, time_unit: str = "s") -> str:
        """The summary's words for this Q's engine: its objective and solves.

        Parameters
        ----------
        time_unit : str
            The model's time unit.

        Returns
        -------
        str
            The words.
        """
        return (f"convex engine ({self.objective} {self.objective_value:.4g}, "
                f"{self.solves} solves, no Pade, no W_T)")


# ------------------------------------------------------------------ the basis
def laguerre_ss(n: int, p: float) -> tuple[np.ndarray, np.ndarray]:
    """``x' = A x + B v`` with ``x_k = L_k(s) v``: A lower triangular (-p on the diagonal,
    -2p below), ``B = sqrt(2p) 1``; from ``(s + p) x_k = (s - p) x_{k-1}``.

    Parameters
    ----------
    n : int
        Number of Laguerre functions.
    p : float
        Their pole in rad/s.

    Returns
    -------
    a : numpy.ndarray
        ``(n, n)`` state matrix.
    b : numpy.ndarray
        ``(n, 1)`` input matrix.

    References
    ----------
    B. Wahlberg, "System identification using Laguerre models", IEEE Trans. Automatic
    Control 36(5), 1991.
    """
    a = -p * np.eye(n) - 2 * p * np.tril(np.ones((n, n)), -1)
    return a, np.full((n, 1), np.sqrt(2 * p))


def laguerre_freqresp(n: int, p: float, w: np.ndarray) -> np.ndarray:
    """``[1, L_0(jw), ..., L_{n-1}(jw)]`` as a (W, n + 1) array (the allpass powers have unit
    modulus, so this is well conditioned for any n).

    Parameters
    ----------
    n, p
        As :func:`laguerre_ss`.
    w : numpy.ndarray
        Frequencies in rad/s.

    Returns
    -------
    numpy.ndarray
        Complex, one row per frequency, the constant term first.
    """
    s = 1j * np.asarray(w, float)
    ap = (s - p) / (s + p)
    cols = [np.ones_like(s)] + [np.sqrt(2 * p) / (s + p) * ap ** k for k in range(n)]
    return np.stack(cols, axis=1)


def _r_ss(c: np.ndarray, p: float) -> control.StateSpace:
    a, b = laguerre_ss(c.size - 1, p)
    return control.ss(a, b, c[None, 1:], [[c[0]]])


def ise_step(plant: DelayPlant, q_resp: np.ndarray, w: np.ndarray) -> float:
    """``(1/pi) int |Pn (1 - Q e^{-jw taun}) / (jw)|^2 dw`` by the trapezoid rule on ``w``
    (log grid; the segment [0, w_0] taken at its end value): the nominal ISE of a unit
    step disturbance by Parseval.

    Parameters
    ----------
    plant : DelayPlant
        The nominal plant.
    q_resp : numpy.ndarray
        ``Q(jw)`` on ``w``.
    w : numpy.ndarray
        Increasing frequencies in rad/s.

    Returns
    -------
    float
        The ISE.
    """
    y = _ise_integrand(plant, q_resp, w)
    return float((np.trapezoid(y, w) + w[0] * y[0]) / np.pi)


def _ise_integrand(plant: DelayPlant, q_resp: np.ndarray, w: np.ndarray) -> np.ndarray:
    return np.abs(plant.freqresp(w) * (1 - q_resp * np.exp(-1j * w * plant.delay)) / (1j * w)) ** 2


# ------------------------------------------------------------------ the problem
def _solved(prob: Any, cons: list) -> bool:
    """Whether Clarabel solves ``prob`` ("inaccurate" solutions are re-checked anyway).  A
    solve that stops for insufficient progress (Clarabel 0.11 on the 32-function ISE
    program, at a relative gap of 5e-4) is run again keeping its last iterate
    (``accept_unknown``), which counts only when it violates no constraint by more than
    :data:`STALLED_VIOLATION` (the constraints are scaled near 1): a stall on an infeasible
    program stays a failure."""
    import cvxpy as cp
    with quiet_warnings():
        try:
            prob.solve(solver=cp.CLARABEL)
        except cp.SolverError:
            try:
                prob.solve(solver=cp.CLARABEL, accept_unknown=True)
            except cp.SolverError:
                return False
            if prob.status == "optimal_inaccurate" and max(
                    float(np.max(k.violation(), initial=0.0)) for k in cons) > STALLED_VIOLATION:
                return False
    return prob.status in ("optimal", "optimal_inaccurate")


class _ConvexProgram:
    """The fixed data of one design; ``solve(wb)`` is one convex program."""

    def __init__(self, plant: DelayPlant, members: Sequence[DelayPlant], opts: DesignSpec,
                 scenario: Scenario = Scenario()):
        self.plant, self.opts, self.scenario = plant, opts, scenario
        self.rho = max(plant.relative_degree, 1)
        lims = [abs(z) for z in plant.rhp_zeros] + ([] if plant.delay_free else [1 / plant.delay])
        self.w_lim = float(min(lims)) if lims else float(max(abs(p) for p in plant.poles))
        self.w_roll = opts.rolloff_frequency or 10 * self.w_lim
        self.rolloff = rolloff_filter(1 / self.w_roll, self.rho)
        self.p = opts.basis_pole or self.w_lim
        if opts.basis_size is None:
            raise ValueError("basis_size: convex_dob resolves 'auto' before the program")
        self.n: int = opts.basis_size
        self.members = list(members)
        band = characteristic_band(plant)
        self.band = (band[0], max(band[1], 100 * self.w_roll))
        self.w = with_measured_points(frequency_grid(self.band, opts.grid_points), members)
        # the optimum sits on its constraints: keep a margin for the grid gaps and the reduction
        self.scale_rs, self.scale_noise, self.scale_sens = MARGIN, MARGIN, MARGIN
        # Gr / PM at infinity (biproper), for the noise gain's high-frequency limit
        one = control.tf([1.0], [1.0])
        gp = QFilter.from_structure(plant, self.rolloff, one).q_over_pn_factors[0]
        num, den = gp.num[0][0], gp.den[0][0]
        self.gp_inf = abs(num[0] / den[0]) if num.size == den.size else 0.0
        self.gp = gp
        self.solves = 0
        self._env: np.ndarray | None = None
        self._basis: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def envelope(self) -> np.ndarray:
        """``max_p |Delta_p(jw)|`` on the current grid (recomputed only when the grid grows)."""
        if self._env is None or self._env.size != self.w.size:
            self._env = envelope(self.plant, self.members, self.w)
        return self._env

    def add_points(self, w_new: ArrayLike) -> None:
        self.w = np.unique(np.concatenate([self.w, np.atleast_1d(w_new)]))

    def solve(self, wb: float | None, feasibility: bool = False
              ) -> tuple[np.ndarray | None, float]:
        """Optimal c at bandwidth constraint wb (objective "bandwidth"), or the ISE / IAE
        optimum."""
        import cvxpy as cp
        if wb is not None and self.opts.objective == "bandwidth":
            self.add_points([wb])   # the bandwidth edge itself is constrained
        o, w, n = self.opts, self.w, self.n
        # columns of unit DC gain (p/(s + p) ((s - p)/(s + p))^k): the coefficients do not
        # scale with sqrt(p), so the program is as well conditioned in hours as in ms
        unit = np.concatenate([[1.0], np.full(n, np.sqrt(self.p / 2))])
        phi = laguerre_freqresp(n, self.p, w) * unit
        ag = tf_freqresp(self.plant.allpass, w) * tf_freqresp(self.rolloff, w)
        qm = ag[:, None] * phi                          # Q(jw) = qm @ c
        qpm = tf_freqresp(self.gp, w)[:, None] * phi    # Q Pn^-1 (jw) = qpm @ c
        delay = np.exp(-1j * w * self.plant.delay)
        c = cp.Variable(n + 1)
        cons = [(laguerre_freqresp(n, self.p, np.array([0.0]))[0].real * unit) @ c == 1.0]
        rows, target = self.interpolation_rows()
        if rows.size:
            cons.append(rows @ c == target)

        def mag_le(mat: np.ndarray, bound: Any, offset: np.ndarray | None = None) -> Any:
            """|offset + mat c| <= bound, elementwise, as second-order cones."""
            re = mat.real @ c + (0 if offset is None else offset.real)
            im = mat.imag @ c + (0 if offset is None else offset.imag)
            return cp.SOC(bound, cp.vstack([re, im]))  # columns are the cones

        env = self.envelope()
        keep = env > 1e-12
        if np.any(keep):
            cons.append(mag_le(qm[keep] * env[keep, None],
                               np.full(keep.sum(), o.rs_target * self.scale_rs)))
        # |Q Pn^-1| over its bound, near 1 in any gain unit (a plant of gain 1e-4 has
        # |Q Pn^-1| near 1e4: unscaled, the interior-point solver reported it infeasible)
        cons.append(mag_le(qpm / o.noise_gain, np.full(w.size, self.scale_noise)))
        if self.gp_inf > 0:
            cons.append(cp.abs(self.gp_inf / o.noise_gain * c[0]) <= self.scale_noise)
        one = np.ones(w.size, dtype=complex)
        sens = -(qm * delay[:, None])                  # 1 - Q' = one + sens @ c
        if o.objective == "iae":
            cons.append(mag_le(sens, np.full(w.size, o.ms * self.scale_sens), one))
            t, y0, basis = self.time_basis()
            # IAE in the basis' time unit 1/p and the open-loop peak's unit: the same figure,
            # near 1, in any time and gain unit
            ys = float(np.max(np.abs(y0), initial=0.0)) or 1.0
            obj = cp.norm1((y0 - (basis * unit) @ c) / ys) * ((t[1] - t[0]) * self.p)
        elif o.objective == "ise":
            for wi in o.disturbance_frequencies:
                row = laguerre_freqresp(n, self.p, np.array([wi]))[0] * unit
                val = (tf_freqresp(self.plant.allpass, np.array([wi]))[0]
                       * tf_freqresp(self.rolloff, np.array([wi]))[0]
                       * np.exp(-1j * wi * self.plant.delay))
                cons += [(val * row).real @ c == 1.0, (val * row).imag @ c == 0.0]
            pn = self.plant.freqresp(w)
            base = pn * delay / (1j * w)               # Y = base (1 - Q')
            wt = np.gradient(w)                        # trapezoid-like weights on the grid
            wt[0] += w[0]
            g = np.sqrt(wt / np.pi)[:, None]
            ya, yb = (g[:, 0] * base), (g * base[:, None] * sens)
            # ISE = ||y||^2: minimize the norm (one second-order cone, better conditioned
            # for the interior-point solver than the square)
            obj = cp.norm(cp.hstack([yb.real @ c + ya.real, yb.imag @ c + ya.imag]))
        else:
            if wb is None:
                raise ValueError("objective 'bandwidth': solve needs the bandwidth wb")
            low = w <= wb
            if np.any(low):
                cons.append(mag_le(sens[low], np.full(low.sum(), BANDWIDTH_LEVEL * self.scale_sens),
                                   one[low]))
            ws = performance_weight(wb, o.ms, o.es, o.disturbance_frequencies, o.peak)
            wsr = tf_freqresp(ws, w)
            gam = cp.Variable()
            cons.append(mag_le(sens * wsr[:, None], cp.hstack([gam] * w.size), wsr * one))
            obj = gam
        prob = cp.Problem(cp.Minimize(0 if feasibility and o.objective == "bandwidth" else obj),
                          cons)
        self.solves += 1
        if not _solved(prob, cons) or c.value is None:
            return None, np.inf
        value = float(obj.value) if not feasibility or o.objective != "bandwidth" else 0.0
        if o.objective == "ise":
            value = value ** 2
        elif o.objective == "iae":
            value *= ys / self.p
        return np.asarray(c.value, float) * unit, value

    def time_basis(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(t, y0, B)`` with the nominal disturbance response ``y = y0 - B c`` on a grid of
        at most :data:`IAE_POINTS` points, computed once: column k the response of
        ``Pn A Gr L_k e^{-2 taun s}`` (k = 0 the constant term), ``y0 = Pn e^{-taun s} d``.

        On a plant with integrators or unstable poles each is computed in the stable
        realisation (Eq. 30-32), exact on the program's feasible set (which meets Eq. 28):
        ``Pn (1 - Q') = Pn_E (1 - Q_s e^{-taun s} - H)`` with ``Pn_E = N/(Ds E)``, so
        ``y0 = Pn_E e^{-taun s} (d - H d)`` and the columns are
        ``Pn_E Q_s,k e^{-2 taun s} d``, every block stable (``Q_s,k`` from
        :func:`~dobsyn.stable_form.stable_part`, one input column for all k); ``Pn_E = Pn``,
        ``H = 0`` and ``Q_s,k = Q_k`` for a stable plant."""
        if self._basis is None:
            t = self.iae_grid()
            d = evaluate(self.scenario.disturbance, t)
            plant, tau = self.plant, self.plant.delay
            pn_e = control.tf(plant.num, plant.stabilised_den)
            z = _lsim(pn_e, d, t)
            # A Gr, then the Laguerre chain: outputs [A Gr, L_0 .. L_{n-1}] of one state space
            ta, tb, tc, td = series_realization([plant.allpass, self.rolloff])
            la, lb = laguerre_ss(self.n, self.p)
            nt, n = ta.shape[0], self.n
            a = np.block([[ta, np.zeros((nt, n))], [lb @ tc, la]])
            b = np.concatenate([tb[:, 0], lb[:, 0] * td[0, 0]])
            c = np.block([[tc, np.zeros((1, n))], [np.zeros((n, nt)), np.eye(n)]])
            dd = np.concatenate([td[0], np.zeros(n)])[:, None]
            y_fir, fir = d, plant_fir(plant)
            if fir is not None:
                b = stable_part(a, b, fir)
                y_fir = d - fir_applied(d, fir, tau, t[1] - t[0])
            cols = scipy.signal.lsim((a, b[:, None], c, dd), z, t)[1].reshape(t.size, -1)
            y0 = _shift(_lsim(pn_e, y_fir, t), t, tau)
            basis = np.column_stack([_shift(col, t, 2 * tau) for col in cols.T])
            self._basis = (t, y0, basis)
        return self._basis

    def iae_grid(self) -> np.ndarray:
        """At most :data:`IAE_POINTS` + 1 samples over the horizon, a whole multiple of dt
        (the responses are exact for inputs linear between samples; the final design is
        judged by the exact simulator).  A design that refines dt to dt / 2^k reuses this
        program's optimum: the grid is one the finer step resolves too, though not always
        the one it would choose (docs/design.md gives the difference on the suite)."""
        sc = self.scenario
        h = sc.dt * max(1, int(np.ceil(sc.t_final / sc.dt / IAE_POINTS)))
        return np.arange(int(round(sc.t_final / h)) + 1) * h

    def nominal_response(self, qf: QFilter) -> tuple[np.ndarray, np.ndarray]:
        """``(t, y)``: ``y = Pn e^{-taun s}(1 - Q e^{-taun s}) d`` on the basis grid (any Q;
        on an integrating or unstable plant in the stable realisation, as
        :meth:`time_basis`)."""
        t = self.iae_grid()
        d = evaluate(self.scenario.disturbance, t)
        pn_e = control.tf(self.plant.num, self.plant.stabilised_den)
        sf, y_fir = qf.stable_form, d
        if sf is not None:
            y_fir = d - fir_applied(d, sf.fir, sf.delay, t[1] - t[0])
        yq = d
        for f in ((sf.q_s,) if sf is not None else qf.q_factors) + (pn_e,):
            yq = _lsim(f, yq, t)
        return t, (_shift(_lsim(pn_e, y_fir, t), t, self.plant.delay)
                   - _shift(yq, t, 2 * self.plant.delay))

    def nominal_iae(self, qf: QFilter) -> float:
        """IAE of :meth:`nominal_response` on the basis grid (any Q)."""
        t, y = self.nominal_response(qf)
        return float(np.trapezoid(np.abs(y), t))

    def nominal_settled(self, qf: QFilter) -> bool:
        """Whether the nominal error of ``qf`` rests over the second half of the program's
        time after the first disturbance: ``|y| <= SETTLED max |y|`` there (docs/method.md
        Eq. 25), the rule the default design's candidates are judged by."""
        t, y = self.nominal_response(qf)
        t0 = min(self.scenario.disturbance_start, t[-1])
        late = np.abs(y[t >= 0.5 * (t0 + t[-1])])
        return bool(np.max(late, initial=0.0) <= SETTLED * np.max(np.abs(y), initial=0.0))

    def qfilter(self, r: control.StateSpace) -> QFilter:
        """``Q = A Gr R``; on an integrating plant, when R (reduced) has lost the
        interpolation the program imposed, times the factor that restores it (poles at the
        basis pole, docs/method.md Eq. 34)."""
        qf = QFilter.from_structure(self.plant, self.rolloff, _tf(r))
        if interpolation_error(self.plant, qf.q_factors) <= INTERPOLATION_TOL:
            return qf
        return QFilter.from_structure(self.plant, self.rolloff, _tf(r), lag=1.0 / self.p)

    def interpolation_rows(self) -> tuple[np.ndarray, np.ndarray]:
        """``(rows, target)`` of the interpolation at the plant's poles at the origin and in
        the right half-plane as linear equalities ``rows @ c = target`` (docs/method.md Eq.
        28; at the origin j = 1 .. m, j = 0 being the program's ``Q(0) = 1``): row j holds
        the j-th Taylor coefficient at the node of ``A Gr`` times each unit-DC basis function
        (a complex node gives its real and imaginary parts); no rows for a stable plant."""
        p, plant = self.p, self.plant
        cols = [control.tf([1.0], [1.0])]
        for k in range(self.n):   # the unit-DC columns p/(s + p) ((s - p)/(s + p))^k
            cols.append(control.tf(p * np.poly(np.full(k, p)), np.poly(np.full(k + 1, -p))))
        rows, target = [], []
        for at, order in nodes(plant):
            series = np.array([series_at([plant.allpass, self.rolloff, col], order, at)
                               for col in cols]).T
            goal = target_series(plant.delay, at, order)
            for j in range(1 if at == 0 else 0, order + 1):
                for part in ((np.real, np.imag) if at.imag else (np.real,)):
                    rows.append(part(series[j]))
                    target.append(float(part(goal[j])))
        return np.array(rows).reshape(-1, self.n + 1), np.array(target)

    def check(self, qf: QFilter, wb: float | None, w_dense: np.ndarray, env: np.ndarray
              ) -> tuple[bool, list, np.ndarray]:
        """Every constraint on the dense grid (``env`` the members' envelope there); returns
        (ok, frequencies where one fails, excess): ``excess`` is each constraint's figure
        over its bound (RS, noise gain, sensitivity), above 1 where it fails."""
        o = self.opts
        q = qf.q_resp(w_dense)
        rs = np.abs(q) * env
        bad = list(w_dense[rs > o.rs_target])
        qp = np.abs(qf.q_over_pn_resp(w_dense))
        bad += list(w_dense[qp > o.noise_gain])
        s = np.abs(1 - q * np.exp(-1j * w_dense * self.plant.delay))
        sens = 0.0
        if o.objective == "bandwidth" and wb is not None:
            low = w_dense <= wb
            bad += list(w_dense[low & (s > BANDWIDTH_LEVEL * (1 + 1e-9))])
            sens = float(np.max(s[low], initial=0.0)) / BANDWIDTH_LEVEL
        if o.objective == "iae":
            bad += list(w_dense[s > o.ms])
            sens = float(np.max(s)) / o.ms
        noise = hinf_norm(qf.q_over_pn_factors)
        stable = np.all(np.real(qf.q_factors[2].poles()) < 0)
        excess = np.array([np.max(rs) / o.rs_target, max(noise, np.max(qp)) / o.noise_gain, sens])
        return (not bad and noise <= o.noise_gain * (1 + LIMIT_TOL) and bool(stable)), bad, excess


def _lsim(sys: control.TransferFunction, u: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Response of a proper SISO transfer function to ``u`` (linear between samples)."""
    num, den = np.trim_zeros(sys.num[0][0], "f"), np.trim_zeros(sys.den[0][0], "f")
    if den.size == 1:
        return u * num[-1] / den[0] if num.size == 1 else u * 0.0
    h = t[1] - t[0]   # in the grid's time unit (lti.in_time_unit)
    return foh_response(in_time_unit(sys, h), u, 1.0)


def _shift(sig: np.ndarray, t: np.ndarray, tau: float) -> np.ndarray:
    """``sig(t - tau)``, zero before tau (linear interpolation between samples)."""
    return np.interp(t - tau, t, sig, left=0.0) if tau > 0 else sig


def _tf(r: control.StateSpace) -> control.TransferFunction:
    t = control.ss2tf(r)
    return control.tf(t.num[0][0], t.den[0][0])


def _reduce(prob: _ConvexProgram, c: np.ndarray, wb: float | None, w_dense: np.ndarray,
            env_dense: np.ndarray) -> tuple[QFilter | None, Any]:
    """Smallest R (balanced truncation of the Laguerre realization, DC matched) that keeps
    every constraint on the dense grid and the objective: for "bandwidth" the sensitivity
    bound up to wb is one of the constraints; for "ise" the ISE may grow by reduction_tol
    (relative).  Returns (QFilter, R), or (None, (frequencies where constraints failed, the
    excess of the highest order tried: :meth:`_ConvexProgram.check`))."""
    o = prob.opts
    fixed = structure_order(prob.plant)
    r_full = _r_ss(c, prob.p)
    if o.objective == "ise":
        ag = tf_freqresp(prob.plant.allpass, prob.w) * tf_freqresp(prob.rolloff, prob.w)
        ise_full = ise_step(prob.plant, ag * (laguerre_freqresp(c.size - 1, prob.p, prob.w) @ c),
                            prob.w)
    elif o.objective == "iae":
        iae_full = prob.nominal_iae(prob.qfilter(r_full))
    last_bad: tuple = ([], np.ones(3))
    # reduced in the time unit 1/p, R(p s') = C (s' - A/p)^-1 B/p + D, and scaled back: the
    # truncation then does not depend on the units the plant is written in
    p = prob.p
    r_unit = control.ss(r_full.A / p, r_full.B / p, r_full.C, r_full.D)
    for n in range(1, min(max(order_limit(o.max_order) - fixed, 1), r_full.nstates) + 1):
        try:
            with quiet_warnings():
                r = control.balred(r_unit, n, method="matchdc") if n < r_full.nstates else r_unit
        except Exception:
            continue
        r = control.ss(r.A * p, r.B * p, r.C, r.D)
        dc = float(np.real(control.dcgain(r)))
        if dc == 0 or not np.all(np.linalg.eigvals(r.A).real < 0):
            continue
        r = r * (1.0 / dc)
        qf = prob.qfilter(r)
        if o.objective == "ise" and ise_step(prob.plant, qf.q_resp(prob.w), prob.w) > (
                1 + o.reduction_tol) * ise_full:
            continue
        ok, bad, excess = prob.check(qf, wb, w_dense, env_dense)
        if ok and o.objective == "iae" and prob.nominal_iae(qf) > (1 + o.reduction_tol) * iae_full:
            continue
        if ok:
            return qf, r
        last_bad = (bad, excess)
    return None, last_bad


def _bracket(feasible: Callable[[float], bool], grid: np.ndarray
             ) -> tuple[float | None, float | None]:
    """``(lo, hi)``: adjacent points of the increasing ``grid``, ``lo`` the largest feasible
    and ``hi`` the next (None beyond the ends), searched outward from the middle point:
    feasibility falls with the bandwidth, and the edge lies near the middle (the bandwidth
    scale), so this takes two or three programs where a scan from below takes six."""
    i = len(grid) // 2
    if feasible(grid[i]):
        while i + 1 < len(grid) and feasible(grid[i + 1]):
            i += 1
        return float(grid[i]), (float(grid[i + 1]) if i + 1 < len(grid) else None)
    while i > 0 and not feasible(grid[i - 1]):
        i -= 1
    return (float(grid[i - 1]) if i > 0 else None), float(grid[i])


def iae_optimum(plant: DelayPlant, members: Sequence[DelayPlant], opts: DesignSpec,
                scenario: Scenario, qfilter: QFilter | None = None) -> tuple[float, float | None]:
    """The ``"iae"`` program's optimum on ``opts.basis_size`` Laguerre functions at full
    order, every constraint at its bound on the grid (no margin, no reduction, no
    realization: the figure, not a filter), its horizon doubled until the optimum's nominal
    error settles in it (docs/method.md Eq. 25), and the nominal IAE of ``qfilter`` on the
    same time grid (:meth:`_ConvexProgram.nominal_iae`) to compare it with.

    Parameters
    ----------
    plant, members, opts, scenario
        As :func:`convex_dob` (``opts.basis_size`` an int).
    qfilter : QFilter, optional
        A filter whose nominal IAE is wanted on the same grid.

    Returns
    -------
    optimum : float
        The least nominal IAE of the scenario the basis reaches under the limits.
    own : float or None
        ``qfilter``'s nominal IAE on the same grid.

    Raises
    ------
    InfeasibleError
        When the program has no solution.
    """
    for k in range(HORIZON_DOUBLINGS + 1):
        prob = _ConvexProgram(plant, members, replace(opts, objective="iae"), scenario)
        prob.scale_rs = prob.scale_noise = prob.scale_sens = 1.0
        c, value = prob.solve(None)
        if c is None:
            raise InfeasibleError(f"convex engine: the IAE program on {opts.basis_size} "
                                  "functions has no solution")
        # an optimum that leaves error past the horizon is no bound on the whole response
        if (k == HORIZON_DOUBLINGS or not settles(scenario)
                or prob.nominal_settled(prob.qfilter(_r_ss(c, prob.p)))):
            break
        scenario = doubled(scenario)
    return float(value), (None if qfilter is None else prob.nominal_iae(qfilter))


def convex_dob(plant: DelayPlant, members: Sequence[DelayPlant],
               opts: DesignSpec = DesignSpec(),
               verify_members: Sequence[DelayPlant] | None = None,
               scenario: Scenario = Scenario(), time_unit: str = "s") -> ConvexResult:
    """Convex DOB design (module docstring).

    Parameters
    ----------
    plant : DelayPlant
        The nominal plant.
    members : sequence of DelayPlant
        The family's sampled plants the constraints hold for, exactly.
    opts : DesignSpec, optional
        Limits, objective, basis and grid.  ``basis_size = None`` tries :data:`AUTO_BASIS` in
        turn until one meets every constraint after reduction.
    verify_members : sequence of DelayPlant, optional
        Those re-checked after reduction on a dense grid (default: ``members``).
    scenario : Scenario, optional
        The disturbances, horizon and step of the ``"iae"`` objective.
    time_unit : str, optional
        The model's time unit, for the messages.

    Returns
    -------
    ConvexResult
        Q (exact A and Gr, reduced R), the bandwidth met, the objective and the solver's
        figures.

    Raises
    ------
    InfeasibleError
        No Q meets the limits, or none of order <= max_order keeps them after reduction.
    ValueError
        An unknown objective.
    """
    if opts.objective not in ("bandwidth", "ise", "iae"):
        raise ValueError(f"unknown objective {opts.objective!r}")
    if opts.basis_size is None:
        for n in AUTO_BASIS:
            try:
                return convex_dob(plant, members, replace(opts, basis_size=n), verify_members,
                                  scenario, time_unit)
            except InfeasibleError as e:
                last = e
        raise last
    if opts.objective != "iae" or not settles(scenario):
        return _convex_on(plant, members, opts, verify_members, scenario, time_unit)[0]
    # the IAE program counts the error inside its horizon only, and a Q that moves error
    # past it wins there: the horizon is doubled until the nominal error has settled in it
    for _ in range(HORIZON_DOUBLINGS):
        res, prob = _convex_on(plant, members, opts, verify_members, scenario, time_unit)
        if prob.nominal_settled(res.qfilter):
            return res
        scenario = doubled(scenario)
    return _convex_on(plant, members, opts, verify_members, scenario, time_unit)[0]


def _convex_on(plant: DelayPlant, members: Sequence[DelayPlant], opts: DesignSpec,
               verify_members: Sequence[DelayPlant] | None, scenario: Scenario,
               time_unit: str) -> tuple[ConvexResult, _ConvexProgram]:
    """:func:`convex_dob` on one horizon of ``scenario``; the result and its program."""
    t0 = time.perf_counter()
    prob = _ConvexProgram(plant, members, opts, scenario)
    w_dense = with_measured_points(frequency_grid(prob.band, CHECK_POINTS),
                                   list(verify_members or members))
    env_dense = envelope(plant, list(verify_members or members), w_dense)

    wb = opts.bandwidth
    if opts.objective == "bandwidth" and wb is None:
        lo, hi = _bracket(lambda wb: prob.solve(wb, feasibility=True)[0] is not None,
                          prob.w_lim * BRACKET_GRID)
        if lo is None:
            raise InfeasibleError("convex engine: no Q meets the RS target and noise bound even at "
                                  f"bandwidth {prob.w_lim * 1e-3:.3g} {rate(time_unit)}")
        if hi is not None:
            while hi / lo > 1.01:
                mid = np.sqrt(lo * hi)
                c, _ = prob.solve(mid, feasibility=True)
                lo, hi = (mid, hi) if c is not None else (lo, mid)
        wb = lo
    refinements = 0
    for refinements in range(12):
        c, val = prob.solve(wb)
        if c is None:
            if opts.objective == "bandwidth" and opts.bandwidth is None and wb is not None:
                wb *= 0.98          # tightened constraints: step the bandwidth back
                continue
            raise InfeasibleError("convex engine: the constraints cannot be met "
                                  f"(objective {opts.objective}, bandwidth {wb})")
        r_full = _r_ss(c, prob.p)
        if opts.reduce:
            qf, r = _reduce(prob, c, wb, w_dense, env_dense)
        else:
            qf = prob.qfilter(r_full)
            ok, bad, excess = prob.check(qf, wb, w_dense, env_dense)
            qf, r = (qf, r_full) if ok else (None, (bad, excess))
        if qf is not None:
            rs = float(np.max(np.abs(qf.q_resp(w_dense)) * env_dense))
            if opts.objective == "ise":
                val = ise_step(plant, qf.q_resp(prob.w), prob.w)
            elif opts.objective == "iae":
                val = prob.nominal_iae(qf)
            return ConvexResult(
                qfilter=qf, rolloff=prob.rolloff, wb=wb, gamma=float(val),
                objective_value=float(val), coefficients=c, r_full=r_full,
                full_order=int(c.size - 1), basis_pole=prob.p,
                solve_time=time.perf_counter() - t0, solves=prob.solves,
                refinements=refinements, grid_points=int(prob.w.size), rs_margin=rs,
                noise_gain=hinf_norm(qf.q_over_pn_factors), objective=opts.objective), prob
        # a constraint was lost between the grid points or by the reduction: refine, tighten
        bad, excess = r
        prob.add_points(bad)
        # tighten each bound by what the reduced filter exceeds it by (at least TIGHTEN):
        # a reduction that overshoots the noise gain by 15 % is not cured by 2 % steps
        step = np.clip(1.0 / np.maximum(excess, 1e-300), TIGHTEN_FLOOR, TIGHTEN)
        prob.scale_rs *= step[0]
        prob.scale_noise *= step[1]
        prob.scale_sens *= step[2]
        if opts.objective == "bandwidth" and opts.bandwidth is None and wb is not None:
            wb *= 0.97      # the maximized bandwidth edge is the hardest part to reduce
    raise InfeasibleError(f"max_order: convex engine: no Q of order <= "
                          f"{order_limit(opts.max_order)} keeps every constraint after "
                          "reduction; raise design.max_order or basis_size")
