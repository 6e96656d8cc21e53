"""The weights (dobsyn.weights): makeweight, the performance weight's shape, and the fitted
W_T over-bounding the members' envelope computed here."""

import numpy as np
import pytest

import dobsyn
from conftest import PROCESS_NOMINAL, process_members
from dobsyn.weights import makeweight, performance_weight, resonant_peak
from reference import process_plant, tf_eval


def test_makeweight_passes_through_its_three_points():
    w = makeweight(0.1, 2.0, 5.0)
    n, d = w.num[0][0], w.den[0][0]
    assert abs(tf_eval(n, d, 0.0)) == pytest.approx(0.1)
    assert abs(tf_eval(n, d, 2j)) == pytest.approx(1.0)
    assert abs(tf_eval(n, d, 1e9j)) == pytest.approx(5.0, rel=1e-6)
    with pytest.raises(ValueError):
        makeweight(0.5, 1.0, 0.9)


def test_performance_weight_shape_and_peaks():
    ws = performance_weight(0.5, ms=2.0, es=1e-4, disturbance_frequencies=[1.5], peak=20.0)
    n, d = ws.num[0][0], ws.den[0][0]
    assert abs(tf_eval(n, d, 0.0)) == pytest.approx(1e4)
    assert abs(tf_eval(n, d, 1e8j)) == pytest.approx(0.5, rel=1e-4)
    base = performance_weight(0.5, ms=2.0, es=1e-4)
    ratio = abs(tf_eval(n, d, 1.5j)) / abs(tf_eval(base.num[0][0], base.den[0][0], 1.5j))
    assert ratio == pytest.approx(20.0, rel=1e-9)
    r = resonant_peak(3.0, 10.0)
    assert abs(tf_eval(r.num[0][0], r.den[0][0], 300j)) == pytest.approx(1.0, rel=1e-3)


def test_fitted_weight_overbounds_independent_envelope(process_spec):
    fit = dobsyn.uncertainty_weight(process_spec.family(), process_spec.weight_order)
    n, d = fit.weight.num[0][0], fit.weight.den[0][0]
    assert np.all(np.roots(d).real < 0), "W_T unstable"
    assert np.all(np.roots(n).real < 0), "W_T not minimum phase"
    # the test's own envelope over the family's corners, on a grid the fit never saw
    fam = process_spec.family()
    corners = [process_plant(**p) for p in fam.corner_params()]
    w = np.geomspace(5e-3, 3e2, 7919)
    s = 1j * w
    pn_num, pn_den, taun = process_plant(**PROCESS_NOMINAL)
    pn = tf_eval(pn_num, pn_den, s) * np.exp(-s * taun)
    env = np.max([np.abs(tf_eval(a, b, s) * np.exp(-s * t) / pn - 1) for a, b, t in corners],
                 axis=0)
    wt = np.abs(tf_eval(n, d, s))
    assert np.all(wt >= env * (1 - 1e-6))
    # and it is not absurdly loose: within 6 dB of the envelope on average
    assert np.mean(20 * np.log10(wt / np.maximum(env, 1e-4))) < 6.0
    assert fit.min_ratio_dense >= 1.0


def test_fit_on_random_draws_covers_random_draws_mostly(process_spec):
    """Out-of-sample draws may exceed a fit to samples; the design certificate then checks them."""
    fit = dobsyn.uncertainty_weight(process_spec.family(), 4)
    w = np.geomspace(5e-3, 3e2, 2000)
    s = 1j * w
    pn_num, pn_den, taun = process_plant(**PROCESS_NOMINAL)
    pn = tf_eval(pn_num, pn_den, s) * np.exp(-s * taun)
    wt = np.abs(tf_eval(fit.weight.num[0][0], fit.weight.den[0][0], s))
    for a, b, t in process_members(60, seed=7):
        env = np.abs(tf_eval(a, b, s) * np.exp(-s * t) / pn - 1)
        assert np.max(env / wt) < 1.05


def test_a_first_order_fit_is_as_tight_as_a_brute_force_search():
    """W_T = k (s/z + 1)/(s/p + 1) over a delay's envelope ``|e^{-0.1 jw} - 1|`` floored at
    0.05: the fit's mean log excess on its grid is within 0.005 dB of the least found by the
    test's own search (a 300 x 300 grid of log z, log p, then a 100 x 100 grid around its
    best, k lifted until |W_T| >= envelope); a wrong or mis-scaled gradient given to the
    optimizer leaves it looser."""
    w = np.geomspace(1e-2, 1e3, 300)
    env = np.maximum(np.abs(np.exp(-0.1j * w) - 1.0), 0.05)
    fit = dobsyn.fit_uncertainty_weight(w, env, w, env, max_order=1)
    n, d = fit.weight.num[0][0], fit.weight.den[0][0]
    excess = np.mean(20 * np.log10(np.abs(tf_eval(n, d, 1j * w)) / env))

    def search(z_axis, p_axis):
        lz, lp = (v.ravel()[:, None] for v in np.meshgrid(z_axis, p_axis))
        shape = 0.5 * (np.log1p((w / np.exp(lz)) ** 2) - np.log1p((w / np.exp(lp)) ** 2))
        lifted = shape + np.max(np.log(env) - shape, axis=1, keepdims=True)
        cost = np.mean(20 / np.log(10) * (lifted - np.log(env)), axis=1)
        i = np.argmin(cost)
        return cost[i], lz[i, 0], lp[i, 0]
    axis = np.linspace(np.log(w[0]) - 3, np.log(w[-1]) + 3, 300)
    _, z0, p0 = search(axis, axis)
    step = axis[1] - axis[0]
    best, _, _ = search(np.linspace(z0 - step, z0 + step, 100),
                        np.linspace(p0 - step, p0 + step, 100))
    assert fit.order == 1 and np.all(np.abs(tf_eval(n, d, 1j * w)) >= env * (1 - 1e-9))
    assert best - 0.05 <= excess <= best + 0.005, (excess, best)
