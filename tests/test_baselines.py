"""The strong baselines against published values and independent computations.

* the half rule with a LHP numerator zero against Skogestad's own example;
* the filtered Smith predictor on an FOPDT against its closed-form disturbance response;
* the optimal PID against an optimum found here by brute force with this file's own
  delay-buffer simulation and frequency response (not the code under test).
"""

from __future__ import annotations

import numpy as np
import pytest

import dobsyn
from dobsyn import baselines as bl
from dobsyn.reduction import half_rule
from dobsyn.scenario import Scenario, Signal
from dobsyn.search import optimize
from dobsyn.simulation import simulate_batch, worst_iae


def test_half_rule_with_a_lhp_zero_matches_skogestad():
    """Skogestad (2003), section 3: (-0.3s+1)(0.08s+1)/((2s+1)(s+1)(0.4s+1)(0.2s+1)(0.05s+1)^3):
    the zero 0.08 cancels against 0.2 (rule T3, 0.12 left), theta = 0.3 + 0.2 + 0.12 + 0.15
    = 0.77, tau1 = 2, tau2 = 1 + 0.4/2 = 1.2; first order: theta = 1.47, tau1 = 2.5."""
    num = np.polymul([-0.3, 1], [0.08, 1])
    den = np.polymul(np.polymul([2, 1], [1, 1]), np.polymul([0.4, 1], [0.2, 1]))
    for _ in range(3):
        den = np.polymul(den, [0.05, 1])
    p = dobsyn.DelayPlant.from_coefficients(num, den, 0.0)
    r2, r1 = half_rule(p, 2), half_rule(p, 1)
    assert (r2.theta, r2.tau1, r2.tau2, r2.k) == pytest.approx((0.77, 2.0, 1.2, 1.0))
    assert (r1.theta, r1.tau1) == pytest.approx((1.47, 2.5))
    # SIMC with tau_c = theta: Kc = tau1/(k 2 theta), tau_I = min(tau1, 8 theta), tau_D = tau2
    s = bl.simc_rules(p)
    assert (s["Kc"], s["tau_I"], s["tau_D"]) == pytest.approx((2 / 1.54, 2.0, 1.2))


def test_half_rule_lhp_zero_larger_than_every_lag():
    """Rule T1: (T0 s + 1)/(tau0 s + 1) ~ T0/tau0 when T0 >= tau0 >= theta (gain raised)."""
    p = dobsyn.DelayPlant.from_coefficients([4.0, 1.0], np.polymul([2.0, 1.0], [1.0, 1.0]), 0.1)
    r = half_rule(p, 1)
    assert r.k == pytest.approx(4.0 / 2.0) and r.tau1 == pytest.approx(1.0)
    assert r.theta == pytest.approx(0.1)


def test_fsp_matches_its_closed_form_on_an_fopdt():
    """Normey-Rico and Camacho (2007): with the PI cancelling the lag, C P0/(1 + C P0) =
    1/(t0 s + 1), and beta = T (1 - (1 - t0/T)(1 - tf/T) e^{-L/T}).  The input-step response
    is then y = K/(Ts+1) e^{-Ls}/s - K (beta s + 1)/((Ts+1)(tf s+1)(t0 s+1)) e^{-2Ls}/s,
    evaluated here by residues."""
    K, T, L, t0, tf = 2.0, 5.0, 1.5, 2.0, 0.7
    plant = dobsyn.DelayPlant.from_coefficients([K], [T, 1.0], L)
    m = bl.fsp(plant, t0, tf, bl.member_envelope(plant, [plant]))
    beta = T * (1 - (1 - t0 / T) * (1 - tf / T) * np.exp(-L / T))
    assert m.tuning["beta"] == pytest.approx(beta, rel=1e-12)
    assert m.internally_stable
    sc = Scenario(t_final=40.0, dt=1e-3, disturbance=(Signal("step", time=0.0, value=1.0),))
    r = simulate_batch(m.filters, plant, [plant], sc)
    t = r.t

    def step_residues(num, poles, tt):
        # y(t) = sum_i num(p_i)/D'(p_i) e^{p_i t} for D = prod (s - p_i), distinct poles
        out = np.zeros_like(tt)
        for i, pi in enumerate(poles):
            others = np.prod([pi - pj for j, pj in enumerate(poles) if j != i])
            out += np.real(np.polyval(num, pi) / others * np.exp(pi * tt))
        return np.where(tt >= 0, out, 0.0)

    lead = 1.0 / (T * tf * t0)      # monic denominator of the second term
    y1 = step_residues([K / T], [0.0, -1 / T], t - L)
    y2 = step_residues(np.array([beta, 1.0]) * K * lead, [0.0, -1 / T, -1 / tf, -1 / t0], t - 2 * L)
    ref = y1 - y2
    assert np.max(np.abs(r.y[0] - ref)) < 1e-5 * np.max(np.abs(ref))
    # and the slow mode e^{-t/T} is gone: after the transient y has settled to zero
    assert abs(ref[-1]) < 1e-6 and abs(r.y[0][-1]) < 1e-5


def _pid_lead_lag_iae(kc, ti, td, tf, delay, t_final=25.0, dt=1e-3):
    """IAE of y for a unit input-disturbance step at t = 0, plant e^{-delay s}/(s + 1), series
    PID ``Kc (ti s + 1)(td s + 1)/(ti s (tf s + 1))`` (td = 0: a PI), vectorised over the
    arrays, each first-order state advanced exactly over dt for its held input (so a fast
    derivative filter stays stable), with a delay buffer: this test's own simulation."""
    kc, ti, td, tf = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (kc, ti, td, tf)))
    n = int(round(delay / dt))
    buf = np.zeros((n + 1,) + kc.shape)
    x = np.zeros(kc.shape)          # plant state, y = x
    xf = np.zeros(kc.shape)         # lead-lag state
    xi = np.zeros(kc.shape)         # integral of the lead-lag output
    iae = np.zeros(kc.shape)
    lead = np.where(td > 0, td / tf, 1.0)
    a_f, a_p = np.exp(-dt / tf), np.exp(-dt)
    for k in range(int(round(t_final / dt))):
        e = -x
        v = lead * e + (1 - lead) * xf
        u = kc * (v + xi / ti)
        buf[k % (n + 1)] = u + 1.0                 # disturbance at the plant input
        delayed = buf[(k + 1) % (n + 1)] if k >= n else 0.0
        iae += np.abs(x) * dt
        x = a_p * x + (1 - a_p) * delayed
        xf = a_f * xf + (1 - a_f) * e
        xi = xi + dt * v
    return iae


def _iae_extrapolated(*args, dt=1e-3):
    """The held-input simulation is first order in dt: Richardson's 2 I(dt/2) - I(dt)
    (dt well below the lead-lag's tau_F, where the first-order term dominates)."""
    return 2 * _pid_lead_lag_iae(*args, dt=dt / 2) - _pid_lead_lag_iae(*args, dt=dt)


def _peak_sensitivity(kc, ti, td, tf, delay):
    w = np.logspace(-3, 3, 6000)
    s = 1j * w
    c = kc * (ti * s + 1) / (ti * s) * ((td * s + 1) / (tf * s + 1) if td > 0 else 1.0)
    return float(np.max(np.abs(1 / (1 + c * np.exp(-delay * s) / (s + 1)))))


@pytest.mark.slow
def test_optimal_pid_reaches_the_brute_force_optimum_within_ms():
    """e^{-s}/(s+1), Ms <= 1.6 (the noise and RS limits slack): the optimized PID is at
    least as good as the best PI on a 41 x 41 grid and within 1 % of the best PID on a
    four-dimensional grid, both searched here with this test's own simulation, and within Ms
    by this test's own frequency response.  As Grimholt and
    Skogestad (2018) found for FOPDT plants, the optimal PID beats the optimal PI clearly at
    the same Ms; the optimizer never returns worse than its SIMC start."""
    delay, ms = 1.0, 1.6
    plant = dobsyn.DelayPlant.from_coefficients([1.0], [1.0, 1.0], delay)
    limits = bl.Limits(rs_target=10.0, noise_gain=1e3, ms=ms)
    env = bl.member_envelope(plant, [plant])
    sc = Scenario(t_final=25.0, dt=2e-3, disturbance=(Signal("step", time=0.0, value=1.0),))
    def cost(m, above=np.inf):   # the tuner's scan passes its best so far; exact here
        return worst_iae(m.filters, plant, [plant], sc)
    start, ok = bl.tune(lambda tc: bl.simc_pid(plant, tc, env, None), 1e-2, 1e2, limits, cost)
    assert ok
    start = bl.simc_pid(plant, start.tuning["tau_c"], env, [plant])
    best, value = bl.optimal_pid(plant, start, env, [plant], limits, cost)
    assert value <= cost(start) + 1e-12          # never worse than the start
    t = best.tuning
    own = float(_iae_extrapolated(t["Kc"], t["tau_I"], t["tau_D"], t["tau_F"], delay,
                                  dt=delay / np.ceil(delay / min(1e-3, t["tau_F"] / 20))))
    assert own == pytest.approx(value, rel=2e-3)   # the two simulations agree
    assert _peak_sensitivity(t["Kc"], t["tau_I"], t["tau_D"], t["tau_F"], delay) <= ms * 1.002
    # the brute-force PI optimum at the same Ms
    kc, ti = np.meshgrid(np.linspace(0.1, 1.2, 41), np.linspace(0.3, 2.0, 41))
    peaks = np.array([[_peak_sensitivity(a, b, 0.0, 1.0, delay)
                       for a, b in zip(r1, r2, strict=True)]
                      for r1, r2 in zip(kc, ti, strict=True)])
    iae = _iae_extrapolated(kc, ti, 0.0, 1.0, delay)
    pi_best = float(np.min(np.where(peaks <= ms, iae, np.inf)))
    assert np.isfinite(pi_best)
    assert own <= pi_best * 0.9    # the derivative action is worth over 10 % here
    # the brute-force PID optimum at the same Ms: a 9 x 9 x 7 x 2 grid screened with this
    # test's simulation at dt = 1 ms, its best five re-simulated with Richardson's step
    # (a tuner stopped early, at its SIMC start, is 13 % above it)
    grid = np.stack(np.meshgrid(np.geomspace(0.3, 0.8, 9), np.geomspace(0.4, 1.2, 9),
                                np.geomspace(0.2, 0.9, 7), [0.005, 0.01]), -1).reshape(-1, 4)
    grid = grid[[_peak_sensitivity(*g, delay) <= ms for g in grid]]
    screen = _pid_lead_lag_iae(*grid.T, delay)
    top = grid[np.argsort(screen)[:5]]
    pid_best = float(np.min(_iae_extrapolated(*top.T, delay, dt=delay / np.ceil(delay / min(
        1e-3, top[:, 3].min() / 20)))))
    assert own <= pid_best * 1.01


def test_optimizer_keeps_a_start_that_cannot_be_improved():
    """A cost that rises everywhere away from the start: optimize returns the start itself."""
    plant = dobsyn.DelayPlant.from_coefficients([1.0], [1.0, 1.0], 1.0)
    env = bl.member_envelope(plant, [plant])
    def make(k):
        return bl.fsp(plant, k[0], k[1], env)
    x0 = np.log([1.0, 0.5])
    def cost(m):
        return (np.log(m.tuning["t0"]) ** 2 + np.log(m.tuning["tf"] / 0.5) ** 2)
    m, c = optimize(make, x0, bl.Limits(10.0, 1e3, 10.0).slack, cost, None, 40)
    assert c == 0.0 and m.tuning["t0"] == pytest.approx(1.0)


def test_fsp_row_is_stable_exactly_when_its_primary_loop_is():
    """The FSP row is internally stable exactly when this test's own characteristic
    polynomial of the primary loop (SIMC PI on the delay-free NMP model) is Hurwitz."""
    num, den = [-2.0, 1.0], np.polymul([1.0, 1.0], [0.5, 1.0])
    plant = dobsyn.DelayPlant.from_coefficients(num, den, 0.5)
    for t0 in (1e-3, 0.3, 3.0):
        m = bl.fsp(plant, t0, 0.1, bl.member_envelope(plant, [plant]))
        # independent: tau_I s D + Kc (tau_I s + 1) N with the SIMC PI of the delay-free model
        r = half_rule(dobsyn.DelayPlant.from_coefficients(num, den, 0.0), 1)
        kc, ti = r.tau1 / (r.k * (t0 + r.theta)), min(r.tau1, 4 * (t0 + r.theta))
        char = np.polyadd(np.polymul([ti, 0.0], den), kc * np.polymul([ti, 1.0], num))
        assert np.any(np.roots(char).real >= 0) == (not m.internally_stable)
