"""The lti helpers checked one by one against independent implementations (issue 20 item 5):
scipy's matrix exponential and quadrature, scipy.signal's ZOH/FOH discretizations,
python-control's frequency responses, analytic resonance peaks, and winding numbers counted
from root locations; edge cases included (repeated poles, a pole at the origin, delays
below one step or a whole number of steps up to rounding)."""

from __future__ import annotations

import types
import warnings

import control
import numpy as np
import pytest
import scipy.integrate
import scipy.linalg
import scipy.signal

from dobsyn import lti
from dobsyn.lti import (
    balanced_realization,
    block_diagonal,
    characteristic_band,
    companion_realizations,
    discretize_foh,
    discretize_zoh_split,
    expm_blocks,
    hinf_norm,
    polyval,
    series_block_diagonal,
    series_realization,
    split_delay,
    tf_freqresp,
    trim_leading,
    winding_number,
)

#: (A, B): distinct real poles, a complex pair, a repeated pole (Jordan block), a pole at 0
SYSTEMS = {
    "distinct": (np.array([[-1.0, 0.0], [0.0, -3.0]]), np.array([[1.0], [2.0]])),
    "complex": (np.array([[0.0, 1.0], [-4.0, -0.4]]), np.array([[0.0], [1.0]])),
    "repeated": (np.array([[-2.0, 1.0, 0.0], [0.0, -2.0, 1.0], [0.0, 0.0, -2.0]]),
                 np.array([[0.0], [0.0], [1.0]])),
    "integrator": (np.array([[0.0, 1.0], [0.0, -1.0]]), np.array([[0.0], [1.0]])),
}


def _integral(a, b, lo, hi, weight=lambda s: 1.0):
    """int_lo^hi e^{A s} weight(s) ds B by adaptive quadrature."""
    val, _ = scipy.integrate.quad_vec(lambda s: scipy.linalg.expm(a * s) @ b * weight(s), lo, hi,
                                      epsabs=1e-13, epsrel=1e-12)
    return val


@pytest.mark.parametrize("name", list(SYSTEMS))
def test_expm_blocks_against_expm_and_quadrature(name):
    a, b = SYSTEMS[name]
    h = 0.37
    phi, gam, lam = expm_blocks(a, b, h)
    np.testing.assert_allclose(phi, scipy.linalg.expm(a * h), rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(gam, _integral(a, b, 0, h), rtol=1e-10, atol=1e-13)
    np.testing.assert_allclose(lam, _integral(a, b, 0, h, lambda s: (h - s) / h), rtol=1e-10,
                               atol=1e-13)


def test_expm_blocks_stacks_systems_and_steps():
    a1, b1 = SYSTEMS["distinct"]
    a2, b2 = SYSTEMS["complex"]
    phi, gam, _ = expm_blocks(np.stack([a1, a2]), np.stack([b1, b2]), np.array([0.1, 0.7]))
    for k, (a, b, h) in enumerate(((a1, b1, 0.1), (a2, b2, 0.7))):
        np.testing.assert_allclose(phi[k], scipy.linalg.expm(a * h), rtol=1e-12)
        np.testing.assert_allclose(gam[k], _integral(a, b, 0, h), rtol=1e-10, atol=1e-13)


def _run(phi, g0, g1, c, v):
    x = np.zeros(phi.shape[0])
    out = []
    for k in range(v.size - 1):
        out.append(c @ x)
        x = phi @ x + (g0 @ [v[k]]) + (g1 @ [v[k + 1]])
    return np.array(out)


@pytest.mark.parametrize("name", list(SYSTEMS))
def test_discretize_foh_against_scipy_cont2discrete(name):
    a, b = SYSTEMS[name]
    c = np.ones((1, a.shape[0]))
    h = 0.05
    v = np.random.default_rng(1).standard_normal(200)
    v[0] = 0.0   # at rest: scipy's FOH state is x - G1 v, the same only when v(0) = 0
    phi, g0, g1 = discretize_foh(a, b, h)
    ours = _run(phi, g0, g1, c[0], v)
    ad, bd, cd, dd, _ = scipy.signal.cont2discrete((a, b, c, np.zeros((1, 1))), h, "foh")
    _, ref, _ = scipy.signal.dlsim((ad, bd, cd, dd, h), v)
    np.testing.assert_allclose(ours, ref[:-1, 0], rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("alpha", [0.0, 0.3, 1.0])
@pytest.mark.parametrize("name", list(SYSTEMS))
def test_discretize_zoh_split_against_two_zoh_steps(name, alpha):
    """The input switches at alpha h: scipy's ZOH over alpha h with the old value, then over
    (1 - alpha) h with the new one."""
    a, b = SYSTEMS[name]
    h = 0.2
    phi, ga, gb = discretize_zoh_split(a, b, h, alpha)
    n = a.shape[0]
    c, d = np.eye(n), np.zeros((n, 1))

    def zoh(t):
        if t == 0:
            return np.eye(n), np.zeros((n, 1))
        ad, bd, *_ = scipy.signal.cont2discrete((a, b, c, d), t, "zoh")
        return ad, bd
    a1, b1 = zoh(alpha * h)
    a2, b2 = zoh((1 - alpha) * h)
    np.testing.assert_allclose(phi, a2 @ a1, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(ga, a2 @ b1, rtol=1e-10, atol=1e-13)
    np.testing.assert_allclose(gb, b2, rtol=1e-10, atol=1e-13)


def test_split_delay_edge_cases():
    m, f = split_delay(np.array([0.0, 0.03, 0.3, 0.35, 1.0 - 1e-13]), 0.1)
    np.testing.assert_array_equal(m, [0, 0, 3, 3, 10])        # 0.3 / 0.1 = 2.9999999999999996
    np.testing.assert_allclose(f, [0.0, 0.3, 0.0, 0.5, 0.0], atol=1e-9)


def test_tf_freqresp_against_python_control():
    sys = control.tf([-0.5, 1.0], [2.0, 3.0, 1.0])
    w = np.geomspace(1e-3, 1e3, 200)
    ref = control.frequency_response(sys, w)
    np.testing.assert_allclose(tf_freqresp(sys, w), ref.magnitude * np.exp(1j * ref.phase),
                               rtol=1e-12)


def test_companion_realizations_have_the_transfer_function():
    num = np.array([[0.0, -0.5, 1.0], [1.0, 0.2, 3.0]])
    den = np.array([[2.0, 3.0, 1.0], [1.0, 0.4, 4.0]])
    a, b, c, d = companion_realizations(num, den)
    for k in range(2):
        for s in (0.3j, 1.0 + 2.0j, 10j):
            g = c[k] @ np.linalg.solve(s * np.eye(2) - a[k], b[k]) + d[k]
            assert abs(g[0, 0] - np.polyval(num[k], s) / np.polyval(den[k], s)) < 1e-12


@pytest.mark.parametrize("zeta", [0.5, 0.05, 0.001])
def test_hinf_norm_finds_the_resonance_peak(zeta):
    """``1/(s^2 + 2 zeta s + 1)`` peaks at ``1/(2 zeta sqrt(1 - zeta^2))`` (500 for
    zeta = 0.001, a peak a plain grid misses); python-control's AB13DD norm agrees."""
    h = control.tf([1.0], [1.0, 2 * zeta, 1.0])
    exact = 1.0 / (2 * zeta * np.sqrt(1 - zeta ** 2))
    assert hinf_norm([h]) == pytest.approx(exact, rel=1e-6)
    assert float(control.linfnorm(control.ss(h))[0]) == pytest.approx(exact, rel=1e-6)
    # a product of factors is the norm of the product
    lag = control.tf([1.0], [0.1, 1.0])
    peak = np.max(np.abs(tf_freqresp(h * lag, np.linspace(0.99, 1.01, 200001)
                                     * np.sqrt(1 - 2 * zeta ** 2))))
    assert hinf_norm([h, lag]) == pytest.approx(peak, rel=1e-5)


@pytest.mark.parametrize("rhp", [0, 1, 2, 3])
def test_winding_number_counts_the_right_half_plane_zeros(rhp):
    """``M = p/q`` with ``q`` stable and monic ``p`` of the same degree: going up the
    imaginary axis, M winds once clockwise about 0 per right-half-plane zero of p."""
    rng = np.random.default_rng(rhp)
    zeros = np.concatenate([rng.uniform(0.2, 5.0, rhp), -rng.uniform(0.2, 5.0, 4 - rhp)])
    poles = -rng.uniform(0.2, 5.0, 4)
    p, q = np.poly(zeros), np.poly(poles)
    n, m_min = winding_number(lambda w: np.polyval(p, 1j * w) / np.polyval(q, 1j * w),
                              (1e-3, 1e4))
    assert n == -rhp
    assert m_min > 0


@pytest.mark.parametrize("order", [2, 6, 12])
def test_block_diagonal_keeps_the_response_of_a_repeated_pole(order):
    """Q = A Gr R with a Laguerre R of ``order`` functions (an ``order``-fold pole): its real
    Schur block is so non-normal that the block form lost 59 % of Q(jw) at order 12 (and the
    simulated IAE changed 7x with the BLAS thread count); the block form must keep the
    response of the factors, computed here by numpy polynomials."""
    p = 2000.0
    c = np.random.default_rng(order).standard_normal(order + 1)
    den = np.poly(np.full(order, -p))
    num = c[0] * den
    for k in range(order):   # sqrt(2p) (s - p)^k (s + p)^(order - 1 - k)
        term = np.sqrt(2 * p) * np.polymul(np.poly(np.full(k, p)),
                                           np.poly(np.full(order - 1 - k, -p)))
        num = np.polyadd(num, c[k + 1] * term)
    factors = [control.tf([1.0], [1 / 2050, 1.0]), control.tf([1.0], [1 / 20500 ** 2,
                                                                      2 / 20500, 1.0]),
               control.tf(num, den)]
    a, b, cc, d = series_realization(factors)
    na, nb, nc, sizes = block_diagonal(a, b, cc)
    w = np.geomspace(10.0, 1e6, 200)
    s = 1j * w
    ref = (np.polyval(num, s) / np.polyval(den, s) / (s / 2050 + 1) / (s / 20500 + 1) ** 2
           - d[0, 0])
    got = np.array([(nc @ np.linalg.solve(1j * x * np.eye(na.shape[0]) - na, nb))[0, 0]
                    for x in w])
    assert np.max(np.abs(got - ref) / np.max(np.abs(ref))) < 1e-8
    assert sizes.sum() == order + 3


def test_block_diagonal_splits_distinct_poles_and_keeps_a_repeated_one_whole():
    """Poles -1, -2, -3 +- 4j and -5 three times, realized as a cascade of factors (as dobsyn
    builds Q): one block per real pole, one 2x2 for the pair, one 3x3 for the triple pole;
    nothing outside the blocks; the response that of the polynomials."""
    num, den = [1.0, 2.0, 10.0], np.poly([-1.0, -2.0, -3 + 4j, -3 - 4j, -5.0, -5.0, -5.0]).real
    factors = [control.tf([1.0], [1.0, 1.0]), control.tf([1.0], [1.0, 2.0]),
               control.tf(num, [1.0, 6.0, 25.0]), control.tf([1.0], np.poly([-5.0] * 3))]
    a, b, c, _ = series_realization(factors)
    na, nb, nc, sizes = block_diagonal(a, b, c)
    assert sorted(sizes) == [1, 1, 2, 3]
    edges = np.cumsum([0, *sizes])
    outside = np.ones_like(na, dtype=bool)
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        outside[lo:hi, lo:hi] = False
    assert np.all(na[outside] == 0.0)
    s = 1j * np.geomspace(0.1, 100.0, 40)
    got = np.array([(nc @ np.linalg.solve(x * np.eye(7) - na, nb))[0, 0] for x in s])
    np.testing.assert_allclose(got, np.polyval(num, s) / np.polyval(den, s), rtol=1e-9)


def _full_ladder(a: np.ndarray, condmax: float = 100.0, steps: int = 8):
    """Every rung of the MB03RD ladder, as block_diagonal's docstring states the choice:
    of the transformations with cond <= condmax, the least sum of squared block sizes, the
    smallest pmax on a tie; the Schur form whole when none passes."""
    from slycot import mb03rd
    _, (scale, _) = scipy.linalg.matrix_balance(a, permute=False, separate=True)
    ab = a * (1 / scale)[:, None] * scale[None, :]
    schur, z = scipy.linalg.schur(ab)
    best = (a.shape[0] ** 2, None, [a.shape[0]])
    for k in range(steps + 1):
        blocks, t, sizes, _ = mb03rd(a.shape[0], schur.copy(), z.copy(),
                                     pmax=condmax ** (k / steps))
        cost = int(np.sum(np.asarray(sizes) ** 2))
        if np.linalg.cond(t) <= condmax and cost < best[0]:
            best = (cost, blocks, list(sizes))
    return best


def test_block_diagonal_takes_the_ladders_choice_when_it_stops_early():
    """The ladder of pmax stops at a rung that splits the spectrum into its real eigenvalues
    and complex pairs (no later rung can cost less); on random cascades of real poles,
    complex pairs and near-repeated poles the blocks are those of every rung tried, to the
    bit (a bound of least cost set too high would stop on a rung that a later one beats)."""
    rng = np.random.default_rng(7)
    stopped_late = 0
    for _ in range(150):
        factors = []
        for _ in range(int(rng.integers(2, 6))):
            kind, p = rng.integers(3), rng.uniform(0.1, 10.0)
            if kind == 0:
                factors.append(control.tf([1.0], [1.0, p]))
            elif kind == 1:
                factors.append(control.tf([1.0], [1.0, 2 * 0.3 * p, p * p]))
            else:   # a cluster: poles within a few per cent, hard to split well
                factors.append(control.tf([1.0], np.poly([-p, -p * (1 + rng.uniform(0, 0.05))])))
        a, b, c, _ = series_realization(factors)
        cost, blocks, sizes = _full_ladder(a)
        na, _, _, got = block_diagonal(a, b, c)
        assert list(got) == sizes
        if blocks is not None and len(sizes) > 1:
            np.testing.assert_array_equal(np.diag(na), np.diag(blocks))
        stopped_late += cost > len(sizes) and len(sizes) > 1
    assert stopped_late > 10   # cases where no rung reached the least cost: every rung tried


def _convex_like_factors(seed: int) -> tuple[list, np.ndarray, np.ndarray]:
    """An allpass, a fivefold rolloff and an R of order 18 with distinct, lightly damped
    poles from 0.4 to 7.8 rad/s (the convex engine's R on simc_lhp_zero, whose companion
    form MB03RD left in one block of 17), and R's polynomials."""
    rng = np.random.default_rng(seed)
    w, z = np.sort(rng.uniform(0.5, 7.0, 8)), rng.uniform(0.05, 0.25, 8)
    pair = -z * w + 1j * w * np.sqrt(1 - z ** 2)
    den = np.poly(np.concatenate([pair, pair.conj(), [-0.85, -7.8]])).real
    zeros = np.concatenate([rng.uniform(-3, -0.2, 6), -0.5 + 1j * rng.uniform(1, 6, 6)])
    num = np.poly(np.concatenate([zeros, zeros[6:].conj()])).real
    num = num * den[-1] / num[-1]
    return ([control.tf([-1.0, 3.3], [1.0, 3.3]), control.tf([1.0], np.poly([-33.3] * 5)),
             control.tf(num, den)], num, den)


def _blocks_only(a: np.ndarray, sizes: np.ndarray) -> bool:
    edges = np.cumsum([0, *sizes])
    outside = np.ones_like(a, dtype=bool)
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        outside[lo:hi, lo:hi] = False
    return bool(np.all(a[outside] == 0.0))


@pytest.mark.parametrize("seed", range(4))
def test_series_block_diagonal_splits_a_high_order_factor(seed):
    """From the factors' companion forms MB03RD leaves R's distinct poles in one block of 12
    or more (the simulator's step costs sum n_i^2); from the balanced cascade of balanced
    factors every real pole and pair is a block of its own, the rolloff's fivefold pole one
    block, nothing outside the blocks, and the response that of numpy's polynomials."""
    factors, num, den = _convex_like_factors(seed)
    a, b, c, d = series_realization(factors)
    assert max(block_diagonal(a, b, c)[3]) >= 12   # the case this is for
    na, nb, nc, nd, sizes = series_block_diagonal(factors)
    assert sorted(sizes)[-2:] == [2, 5] and sizes.sum() == 24
    assert _blocks_only(na, sizes)
    s = 1j * np.geomspace(0.01, 1e3, 300)
    ref = (np.polyval(num, s) / np.polyval(den, s) * (3.3 - s) / (3.3 + s)
           / (s + 33.3) ** 5)
    got = (nc @ np.linalg.solve(s[:, None, None] * np.eye(24) - na, nb))[:, 0, 0] + nd[0, 0]
    assert np.max(np.abs(got - ref)) < 1e-8 * np.max(np.abs(ref))
    assert nd[0, 0] == d[0, 0]


def test_balanced_realization_has_equal_diagonal_gramians():
    """The Gramians of balanced_realization's (A, B, C), from scipy's Lyapunov solver, are
    equal and diagonal (to 1e-8 of the largest Hankel singular value), and its response is
    the companion form's; a non-minimal or unstable realization gives None."""
    factors, _, _ = _convex_like_factors(0)
    a, b, c, _ = series_realization(factors[2:])
    ba, bb, bc = balanced_realization(a, b, c)
    wc = scipy.linalg.solve_continuous_lyapunov(ba, -bb @ bb.T)
    wo = scipy.linalg.solve_continuous_lyapunov(ba.T, -bc.T @ bc)
    scale = np.max(np.abs(wc))
    assert np.max(np.abs(wc - wo)) < 1e-8 * scale
    assert np.max(np.abs(wc - np.diag(np.diag(wc)))) < 1e-8 * scale
    s = 1j * np.geomspace(0.01, 100.0, 50)
    resp = [(cc @ np.linalg.solve(s[:, None, None] * np.eye(18) - aa, bb_))[:, 0, 0]
            for aa, bb_, cc in ((a, b, c), (ba, bb, bc))]
    assert np.max(np.abs(resp[1] - resp[0])) < 1e-8 * np.max(np.abs(resp[0]))
    cancel = series_realization([control.tf(np.poly([-2.0, -1.0]), np.poly([-2.0, -3.0, -4.0]))])
    assert balanced_realization(*cancel[:3]) is None
    assert balanced_realization(np.array([[1.0]]), np.ones((1, 1)), np.ones((1, 1))) is None


def test_series_block_diagonal_keeps_the_companion_route_when_the_other_fails(monkeypatch):
    """A balanced start whose response is off by 1e-6 (a planted error), or none (a
    factor that is not minimal), leaves block_diagonal's own blocks, to the bit."""
    factors, _, _ = _convex_like_factors(1)
    first = block_diagonal(*series_realization(factors)[:3])
    real = lti.balanced_realization

    def off(a, b, c):
        out = real(a, b, c)
        return None if out is None else (out[0], out[1] * (1 + 1e-6), out[2])
    monkeypatch.setattr(lti, "balanced_realization", off)
    got = series_block_diagonal(factors)
    for x, y in zip(first, got[:3] + got[4:], strict=True):
        np.testing.assert_array_equal(x, y)
    monkeypatch.setattr(lti, "balanced_realization", lambda a, b, c: None)
    got = series_block_diagonal(factors)
    np.testing.assert_array_equal(first[3], got[4])


def test_characteristic_band_by_hand_and_a_roundoff_zero_widens_it_no_further():
    """Roots 1 (plant), 1 and 2 (Q's poles), 2 and 0.001 (Q's zeros), the delay corner 1/0.5:
    (0.001/100, 2 x 100).  A numerator's leading coefficient of -2e-15 (a reduced filter's
    roundoff) adds a zero near 5e14 rad/s that widened the band to 5e16 (and scipy warned
    that the coefficients were badly conditioned): now the same band, and no warning."""
    plant = types.SimpleNamespace(poles=np.array([-1.0]), zeros=np.array([]), delay=0.5)

    def band(num):
        q = control.tf(num, [1.0, 3.0, 2.0])
        return characteristic_band(plant, types.SimpleNamespace(q_factors=[q],
                                                                 q_over_pn_factors=[]))
    clean = np.polymul([1.0, 2.0], [1.0, 1e-3])
    assert band(clean) == pytest.approx((1e-5, 200.0), rel=1e-12)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert band(np.concatenate([[-2e-15], clean])) == pytest.approx((1e-5, 200.0),
                                                                         rel=1e-12)


def test_polyval_and_trim_leading_are_numpys_to_the_bit():
    """lti.polyval is numpy.polyval's Horner recursion (the same rounding), trim_leading
    numpy.trim_zeros(c, "f"), on random coefficients and points, leading zeros included."""
    rng = np.random.default_rng(3)
    for n in range(1, 12):
        c = rng.standard_normal(n) * 10.0 ** rng.uniform(-6, 6, n)
        s = 1j * np.geomspace(1e-3, 1e4, 50) + rng.standard_normal(50)
        np.testing.assert_array_equal(polyval(c, s), np.polyval(c, s))
        np.testing.assert_array_equal(polyval(c, s.real), np.polyval(c, s.real))
        padded = np.concatenate([np.zeros(int(rng.integers(0, 3))), c, np.zeros(2)])
        np.testing.assert_array_equal(trim_leading(padded), np.trim_zeros(padded, "f"))
    assert trim_leading(np.zeros(3)).size == 0


def test_block_diagonal_check_points_miss_every_eigenvalue():
    """Poles -20, -9.979 and -3: the check beside -20 (``-20 + 10 + 1e-3 r``, r = 21) fell
    exactly on -9.979, a singular resolvent (a Q of Skogestad's high-order plant exited 1
    with "Singular matrix"); the block form must come back with the response of the
    factors, computed here from the poles."""
    poles = [-20.0, -20 + 10 + 21e-3, -3.0]
    factors = [control.tf([1.0], [1.0, -p]) for p in poles]
    a, b, c, _ = series_realization(factors)
    na, nb, nc, sizes = block_diagonal(a, b, c)
    assert sorted(sizes) == [1, 1, 1]
    s = 1j * np.geomspace(0.1, 100.0, 30)
    got = np.array([(nc @ np.linalg.solve(x * np.eye(3) - na, nb))[0, 0] for x in s])
    np.testing.assert_allclose(got, 1 / np.prod([s - p for p in poles], axis=0), rtol=1e-9)


def _rhp_roots(d: np.ndarray, n: np.ndarray, tau: float, radius: float) -> int:
    """The test's own count of the roots with Re s > 0 of ``D(s) + N(s) e^{-tau s}``
    (QPmR-style: Newton from a grid of starts over the right half of the disc that holds
    them all, the roots deduplicated), independent of the argument principle."""
    dd, dn = np.polyder(d), np.polyder(n)

    def q(s):
        return np.polyval(d, s) + np.polyval(n, s) * np.exp(-tau * s)

    def dq(s):
        e = np.exp(-tau * s)
        return np.polyval(dd, s) + (np.polyval(dn, s) - tau * np.polyval(n, s)) * e

    re, im = np.meshgrid(np.linspace(-0.5, radius, 60), np.linspace(-radius, radius, 120))
    s = (re + 1j * im).ravel()
    for _ in range(80):
        with np.errstate(all="ignore"):
            s = s - q(s) / dq(s)
    ok = np.isfinite(s) & (np.abs(q(s)) < 1e-9 * (1 + np.abs(s) ** len(d)))
    roots: list[complex] = []
    for r in s[ok]:
        if r.real > 1e-7 and all(abs(r - x) > 1e-6 for x in roots):
            roots.append(complex(r))
    return len(roots)


@pytest.mark.parametrize("case", ["unstable first order", "double integrator",
                                  "unstable resonance"])
def test_closed_loop_rhp_poles_match_the_quasi_polynomials_roots(case):
    """Nyquist with the open loop's unstable poles counted and the origin indented
    (lti.closed_loop_rhp_poles), against the roots of the closed loop's characteristic
    quasi-polynomial found by the test's own search, over gains on both sides of each
    stability boundary (issue 39 items 3 and 7)."""
    from dobsyn.lti import closed_loop_rhp_poles
    tau = 0.2 if case == "unstable resonance" else 0.4
    if case == "unstable first order":   # e^{-0.4 s}/(s - 1), proportional K
        den, num_of, k_open, gains = [1.0, -1.0], (lambda k: [k]), 0, (0.5, 0.9, 1.2, 2.0,
                                                                       3.2, 3.5, 6.0)
    elif case == "double integrator":   # e^{-0.4 s}/s^2, PD K (s + 1)
        den, num_of, k_open, gains = [1.0, 0.0, 0.0], (lambda k: [k, k]), 2, (0.1, 0.5, 1.0,
                                                                               2.0, 4.0)
    else:   # e^{-0.2 s}/(s^2 - 0.4 s + 4), PD K (s + 1)
        den, num_of, k_open, gains = [1.0, -0.4, 4.0], (lambda k: [k, k]), 0, (
            0.2, 0.5, 1.0, 2.0, 4.0, 8.0)
    open_rhp = [p for p in np.roots(den) if p.real > 0]
    counts = []
    for k in gains:
        num = np.array(num_of(k))
        def loop(w, num=num):
            s = 1j * w
            return np.polyval(num, s) * np.exp(-tau * s) / np.polyval(den, s)
        got, margin = closed_loop_rhp_poles(loop, (1e-3, 1e3), open_rhp, integrators=k_open,
                                            at_zero=num[-1] if k_open else None)
        want = _rhp_roots(np.array(den), num, tau, radius=20.0)
        assert margin > 0 and got == want, (case, k, got, want)
        counts.append(got)
    assert 0 in counts and max(counts) > 0, counts   # both sides of a boundary were tried


def test_lsim_responses_against_scipy_and_compiled_once():
    """zoh_response and foh_response of a lag with a complex pair against scipy.signal's
    exact discretizations (cont2discrete, dlsim), and the compiled recursion they share has
    one signature whatever the layout of the step's matrices (a view of the exponential
    compiled it a second time, half a second of a first design)."""
    from dobsyn import lsim
    sys = control.tf([2.0, 1.0], [1.0, 1.2, 4.0])
    a, b, c, d = (np.asarray(m, float) for m in scipy.signal.tf2ss([2.0, 1.0], [1.0, 1.2, 4.0]))
    t = np.arange(0.0, 6.0, 0.01)
    x = np.sin(1.3 * t) + (t > 1.0)
    lag = control.tf([1.0], [0.5, 1.0])   # one state: its step's slices are contiguous
    a1, b1, c1, d1 = (np.asarray(m, float) for m in scipy.signal.tf2ss([1.0], [0.5, 1.0]))
    for method, got, abcd in (("zoh", lsim.zoh_response((a, b, c, d), x, 0.01), (a, b, c, d)),
                              ("foh", lsim.foh_response(sys, x, 0.01), (a, b, c, d)),
                              ("zoh", lsim.zoh_response((a1, b1, c1, d1), x, 0.01),
                               (a1, b1, c1, d1)),
                              ("foh", lsim.foh_response(lag, x, 0.01), (a1, b1, c1, d1))):
        ad, bd, cd, dd, _ = scipy.signal.cont2discrete(abcd, 0.01, method=method)
        ref = scipy.signal.dlsim((ad, bd, cd, dd, 0.01), x)[1][:, 0]
        np.testing.assert_allclose(got, ref, atol=1e-10 * np.max(np.abs(ref)))
    assert len(lsim._run_lti.signatures) == 1, lsim._run_lti.signatures
