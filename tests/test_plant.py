"""DelayPlant (dobsyn.plant): RHP zeros and the allpass factor, the exact-delay frequency
response, invalid plants refused."""

import re

import numpy as np
import pytest

import dobsyn
from dobsyn.errors import InputError
from dobsyn.plant import DelayPlant

W = np.logspace(-3, 3, 400)


def ev(num, den, w):
    s = 1j * w
    return np.polyval(num, s) / np.polyval(den, s)


def check_factorization(p: DelayPlant, expected_rhp):
    got = np.sort_complex(p.rhp_zeros)
    np.testing.assert_allclose(got, np.sort_complex(np.asarray(expected_rhp, complex)), atol=1e-6)
    a = p.allpass
    A = ev(a.num[0][0], a.den[0][0], W)
    np.testing.assert_allclose(np.abs(A), 1.0, rtol=1e-9)              # allpass
    assert ev(a.num[0][0], a.den[0][0], np.array([0.0]))[0] == pytest.approx(1.0)  # A(0) = 1
    pm = p.minimum_phase
    assert np.all(np.roots(pm.num[0][0]).real < 0)                    # PM minimum phase
    np.testing.assert_allclose(A * ev(pm.num[0][0], pm.den[0][0], W), ev(p.num, p.den, W),
                               rtol=1e-8)                              # Pn = A PM


def test_real_rhp_zero():
    p = DelayPlant.from_coefficients([-0.5, 1.0], np.polymul([1, 1], [2, 1]), 0.3)
    check_factorization(p, [2.0])
    assert p.relative_degree == 1 and p.dc_gain == pytest.approx(1.0)


def test_complex_rhp_pair():
    # zeros 1 +- 2j and a stable zero at -3
    num = np.real(np.poly([1 + 2j, 1 - 2j, -3]))
    den = np.real(np.poly([-1, -2, -4, -5]))
    p = DelayPlant.from_coefficients(num, den, 0.1)
    check_factorization(p, [1 + 2j, 1 - 2j])
    assert p.relative_degree == 1
    assert p.dc_gain == pytest.approx(num[-1] / den[-1])


def test_repeated_rhp_zero():
    num = np.polymul([-1, 3], [-1, 3])           # (3 - s)^2
    den = np.real(np.poly([-1, -2, -6]))
    p = DelayPlant.from_coefficients(num, den, 0.0)
    check_factorization(p, [3, 3])
    assert len(p.rhp_zeros) == 2


def test_minimum_phase_plant_has_unit_allpass():
    p = DelayPlant.from_coefficients([1.0], [1.0, 1.0], 0.5)
    assert p.rhp_zeros.size == 0
    assert np.allclose(p.allpass.num[0][0], p.allpass.den[0][0])


def test_frequency_response_carries_exact_delay():
    p = DelayPlant.from_coefficients([1.0], [1.0, 1.0], 0.7)
    w = np.array([0.0, 1.0, 10.0, 1000.0])
    np.testing.assert_allclose(p.freqresp(w), np.exp(-0.7j * w) / (1j * w + 1), rtol=1e-14)


@pytest.mark.parametrize("num,den,delay,msg", [
    ([1, 0, 0], [1, 1], 0.0, "improper plant"),
    ([1], [1, 0, 1], 0.0, "pole on the imaginary axis at "),
    ([1], [1, 0, 0, 0], 0.0, "integrating plant: pole at 0 of multiplicity 3"),
    ([1, 0, 4], [1, 2, 3, 1], 0.0, "zero on the imaginary axis"),
    ([1], [1, 1], -0.1, "must be a finite number >= 0"),
    ([1], [1, 1], float("nan"), "must be a finite number >= 0"),
    ([float("inf")], [1, 1], 0.0, "finite numbers"),
    ([0.0], [1, 1], 0.0, "numerator is zero"),
])
def test_invalid_plants(num, den, delay, msg):
    with pytest.raises(InputError, match=msg):
        DelayPlant.from_coefficients(num, den, delay)


def test_rotary_model_function_matches_the_shipped_example():
    import dobsyn
    from dobsyn.examples import example_path
    from dobsyn.models import rotary_arm_plant
    p = rotary_arm_plant()
    q = dobsyn.load_config(example_path("rotary")).family().nominal
    w = np.logspace(-1, 3, 300)
    np.testing.assert_allclose(p.freqresp(w), q.freqresp(w), rtol=1e-9)
    np.testing.assert_allclose(np.sort(np.real(p.rhp_zeros)), [31.6866, 147.9101], atol=1e-3)
    assert p.dc_gain == pytest.approx(1.0) and p.relative_degree == 2


def _sensitivity_floor(p: float, tau: float, zeros: tuple = ()) -> float:
    """The test's own ``e^{p tau}/|A(p)| - 1`` (docs/method.md 15.2)."""
    a = np.prod([abs(z - p) / abs(z + p) for z in zeros]) if zeros else 1.0
    return float(np.exp(p * tau) / a - 1.0)


@pytest.mark.parametrize("zeros", [(), (3.0,)])
def test_no_interpolating_q_goes_below_the_sensitivity_floor(zeros):
    """Every stable Q with the interpolation at the unstable pole (Q(p) = e^{p tau}) and a
    zero at each RHP zero has ``max_w |1 - Q e^{-jw tau}|`` at or above the floor dobsyn
    refuses a plant by: Q = c A(s) ((p + a)/(s + a))^k over a spread of a and k, each peak
    measured by the test on a dense grid."""
    p, tau = 1.0, 1.0
    w = np.concatenate([[0.0], np.geomspace(1e-4, 1e4, 40000)])
    s = 1j * w
    allpass = np.prod([(z - s) / (z + s) for z in zeros], axis=0) if zeros else 1.0
    a_p = np.prod([(z - p) / (z + p) for z in zeros]) if zeros else 1.0
    floor = _sensitivity_floor(p, tau, zeros)
    peaks = []
    for a in (0.5, 1.0, 3.0, 10.0, 100.0):
        for k in (1, 2, 4):
            q = np.exp(p * tau) / a_p * allpass * ((p + a) / (s + a)) ** k
            peaks.append(float(np.max(np.abs(1 - q * np.exp(-1j * w * tau)))))
    assert min(peaks) >= floor * (1 - 1e-6), (min(peaks), floor)


@pytest.mark.parametrize("num, den, delay, status, words", [
    ([1.0], [1.0, 0.0, 4.0], 0.4, 2, "pole on the imaginary axis at 0+2j "),
    ([1.0], [1.0, 0.0, 0.0, 0.0], 5.0, 2, "integrating plant: pole at 0 of multiplicity 3"),
    ([1.0], [1.0, -1.0], 2.0, 3,
     f"forces max |1 - Q e^(-jw tau)| >= {_sensitivity_floor(1, 2):.4g}"),
    ([-1.0, 3.0], [1.0, -1.0], 1.0, 3,
     f"RHP zero(s) at 3 forces max |1 - Q e^(-jw tau)| >= {_sensitivity_floor(1, 1, (3,)):.4g}"),
])
def test_an_unstable_plant_is_refused_by_the_bound_that_rules_it_out(num, den, delay, status,
                                                                     words, tmp_path, capsys):
    """Issue 39 item 1: exit 3 naming the bound when no design could meet ms (2 by default),
    exit 2 for a pole on the axis or a third integrator; the same from Python, and ms raised
    past the bound accepts the plant."""
    import control

    from dobsyn.cli import main
    from dobsyn.errors import InfeasibleError, InputError
    cfg = tmp_path / "p.toml"
    cfg.write_text(f"[plant]\nnum = {num}\nden = {den}\ndelay = {delay}\n")
    assert main(["design", str(cfg), "--out", str(tmp_path / "o")]) == status
    err = capsys.readouterr().err
    assert words in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "o").exists()
    error = InfeasibleError if status == 3 else InputError
    with pytest.raises(error, match=re.escape(words.strip())):
        dobsyn.Spec.from_tf(control.tf(num, den), delay)
    if status == 3:   # ms raised past the bound: the problem is accepted
        assert dobsyn.Spec.from_tf(control.tf(num, den), delay, ms=10.0).design.ms == 10.0
