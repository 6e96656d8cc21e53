"""The four pitfalls of docs/method.md section 6, reproduced and guarded against."""

import dataclasses
import warnings

import control
import numpy as np
import pytest

import dobsyn
from dobsyn import QFilter, certify
from dobsyn.lti import rolloff_filter
from dobsyn.options import DesignSpec
from dobsyn.synthesis.hinf import _BandwidthSearch, hinfsyn_suboptimal, virtual_plant
from reference import tf_eval


def shifted_step(sys, t, delay):
    """Exact step response of a rational system delayed by ``delay`` (no Padé anywhere)."""
    _, y = control.step_response(sys, t)
    return np.interp(t - delay, t, y, left=0.0)


# -- pitfall 1: Padé products in the loop ------------------------------------------------
def test_certificates_never_touch_pade(process_design, monkeypatch):
    """Padé is a synthesis device only: certification must run with control.pade unavailable."""
    def no_pade(*a, **k):
        raise AssertionError("Padé used outside the synthesis")
    monkeypatch.setattr(control, "pade", no_pade)
    d = process_design
    c = certify(d.qfilter, d.spec.family(), d.uncertainty_weight)
    assert c.family_all_stable
    assert c.noise_gain == pytest.approx(d.certificates.noise_gain, rel=1e-9)


def test_loop_sensitivity_uses_the_exact_delay(process_design):
    d = process_design
    w = np.geomspace(1e-3, 1e3, 2001)
    s = 1j * w
    exact = 1 - tf_eval(d.q.num[0][0], d.q.den[0][0], s) * np.exp(-s * d.plant.delay)
    np.testing.assert_allclose(dobsyn.loop.sensitivity(d.qfilter, w), exact, rtol=1e-9, atol=1e-12)


def test_nominal_disturbance_response_from_exact_shifts(process_design):
    """Eq. (6): y = Pn e^{-taun s} (1 - Q e^{-taun s}) d, i.e. two shifted rational step responses.
    The bandwidth certificate is consistent with it: y returns to 0 (Q(0) = 1)."""
    d = process_design
    t = np.linspace(0, 60, 60001)
    tau = d.plant.delay
    y = shifted_step(d.plant.tf, t, tau) - shifted_step(d.plant.tf * d.q, t, 2 * tau)
    assert abs(y[-1]) < 1e-6
    assert np.max(np.abs(y)) < 1.0


# -- pitfall 2: reducing the whole Q moves its RHP zero ------------------------------------
def test_reducing_whole_q_breaks_internal_stability_ours_keeps_it(process_design):
    d = process_design
    plant = d.plant
    # the pitfall: balanced truncation of all of Q, then the plain inverse
    q_whole = control.ss2tf(control.balred(control.ss(d.q), d.qfilter.order - 1, method="matchdc"))
    moved = np.roots(q_whole.num[0][0])
    assert np.min(np.abs(moved - 2.0)) > 1e-6          # the zero at 2 has moved
    bad = certify(QFilter.from_q(plant, q_whole), d.spec.family())
    assert not bad.q_over_pn_stable
    # the project: A kept exact, so Q vanishes at 2 to rounding and Q Pn^-1 is stable
    num = d.q.num[0][0]
    scale = np.sum(np.abs(num) * 2.0 ** np.arange(num.size)[::-1])
    assert abs(np.polyval(num, 2.0)) <= 1e-12 * scale
    assert np.all(np.roots(d.q_over_pn.den[0][0]).real < 0)


# -- pitfall 3: near-optimal / near-zero control weight gives huge, fast Q Pn^-1 ------------
def test_optimal_central_controller_is_ill_conditioned_ours_is_not(process_spec):
    fam = process_spec.family()
    w_t = dobsyn.uncertainty_weight(fam).weight
    eng = _BandwidthSearch(fam.nominal, w_t, DesignSpec(noise_gain=20.0))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        p = control.augw(control.ss(virtual_plant(fam.nominal, eng.rolloff, 4)),
                         control.ss(eng.ws(0.6)), control.ss(eng.w2), control.ss(eng.wt_scaled))
        k_opt, _, g_opt, _ = control.hinfsyn(p, 1, 1)
        k_sub, g_sub = hinfsyn_suboptimal(p)
    assert np.max(np.abs(np.linalg.eigvals(k_opt.A))) > 1e5       # the pitfall
    assert np.max(np.abs(np.linalg.eigvals(k_sub.A))) < 1e3       # ours
    assert g_sub == pytest.approx(g_opt, rel=1e-3)


def test_noise_gain_bound_is_what_keeps_q_over_pn_small(process_spec):
    tight = dobsyn.design(process_spec)
    loose_spec = dataclasses.replace(process_spec, design=dataclasses.replace(
        process_spec.design, noise_gain=1e4, bandwidth=tight.synthesis.wb))
    loose = dobsyn.design(loose_spec)
    s = 1j * np.geomspace(1e-3, 1e5, 20001)
    def ng(d):
        return np.max(np.abs(tf_eval(d.q_over_pn.num[0][0], d.q_over_pn.den[0][0], s)))
    assert ng(tight) <= 20.0 * 1.001
    def fast(d):
        return np.max(np.abs(np.roots(d.q_over_pn.den[0][0])))
    assert fast(loose) > 10 * fast(tight)     # a near-zero control weight: far faster modes


# -- pitfall 4: a tuned low-pass allpass Q is competitive on easy plants ---------------------
def allpass_lambda_for_margin(plant, w_t, target):
    """Smallest lam with ||W_T A/(lam s + 1)^rho||_inf <= target (bisection, test's own grid)."""
    s = 1j * np.geomspace(1e-4, 1e4, 40001)
    a = tf_eval(plant.allpass.num[0][0], plant.allpass.den[0][0], s)
    wt = tf_eval(w_t.num[0][0], w_t.den[0][0], s)
    rho = plant.relative_degree
    lo, hi = 1e-4, 1e3
    for _ in range(80):
        mid = np.sqrt(lo * hi)
        if np.max(np.abs(wt * a / (mid * s + 1) ** rho)) <= target:
            hi = mid
        else:
            lo = mid
    return hi


def test_allpass_q_competitive_on_steps_hinf_wins_on_periodic(process_spec):
    spec = dataclasses.replace(process_spec, design=dataclasses.replace(
        process_spec.design, disturbance_frequencies=(1.0,)))
    d = dobsyn.design(spec)
    plant = d.plant
    lam = allpass_lambda_for_margin(plant, d.uncertainty_weight,
                                    d.certificates.robust_stability_margin)
    q_ap = plant.allpass * rolloff_filter(lam, plant.relative_degree)
    t = np.linspace(0, 80, 80001)
    tau = plant.delay
    def iae(q):
        return np.trapezoid(np.abs(shifted_step(plant.tf, t, tau)
                                            - shifted_step(plant.tf * q, t, 2 * tau)), t)
    # easy plant, step disturbance: the tuned fixed form is competitive (pitfall 4)
    assert iae(q_ap) < 1.5 * iae(d.q)
    # periodic disturbance at 1 rad/s: |1 - Q'| is where the H-infinity design pays off
    s = 1j * 1.0
    def att(q):
        return abs(1 - tf_eval(q.num[0][0], q.den[0][0], s) * np.exp(-s * tau))
    assert att(d.q) < 0.2 * att(q_ap)
