"""The plant-expression parser (dobsyn.expr): arithmetic, parameters, removable factors,
batched evaluation and every kind of text refused (never evaluated)."""

import numpy as np
import pytest

from dobsyn.errors import InputError
from dobsyn.expr import cancel_common, names_in, parse_rational, parse_scalar, polynomial_roots
from dobsyn.family import PlantModel


def coeffs(text, **params):
    return parse_rational(text, params).row(0)


def test_arithmetic_and_parameters():
    num, den = coeffs("K*(-Tz*s + 1)/((T1*s + 1)*(T2*s + 1))", K=2.0, Tz=0.5, T1=1.0, T2=2.0)
    # monic denominator: (s + 1)(2 s + 1)/2 = s^2 + 1.5 s + 0.5
    np.testing.assert_allclose(den, [1.0, 1.5, 0.5])
    np.testing.assert_allclose(num, [-0.5, 1.0])


def test_powers_pi_and_unary():
    num, den = coeffs("-(s + pi)**2 / s**-1 / (s + 1)**3")
    np.testing.assert_allclose(num, -np.polymul([1, 0], np.polymul([1, np.pi], [1, np.pi])))
    np.testing.assert_allclose(den, np.poly([-1, -1, -1]))


def test_caret_is_power():
    assert np.allclose(coeffs("s^2 + 1")[0], [1, 0, 1])


def test_scalar_expression_of_parameters():
    assert parse_scalar("2*tau + 0.1", {"tau": 0.3}, "plant.delay") == pytest.approx(0.7)
    with pytest.raises(InputError, match="plant.delay: must not depend on s"):
        parse_scalar("tau*s", {"tau": 0.3}, "plant.delay")


def test_removable_factor_closed_loop_around_integrator():
    m = PlantModel(model="(1/s)/(1 + a/s)")
    p = m.build({"a": 2.0})
    np.testing.assert_allclose(p.den, [1.0, 2.0])
    np.testing.assert_allclose(p.num, [1.0])
    assert p.cancelled == 1 and p.order == 1


def test_removable_factor_found_by_roots():
    # (s+1)(s+3)/((s+1)(s+2)(s+4)) written expanded: only root matching can see it
    p = PlantModel(num=(1.0, 4.0, 3.0), den=(1.0, 7.0, 14.0, 8.0)).build({})
    assert p.order == 2 and p.cancelled == 1
    np.testing.assert_allclose(np.sort(p.poles.real), [-4, -2], rtol=1e-9)


def test_cancel_common_keeps_gain():
    num, den, k = cancel_common(np.array([2.0, 2.0]), np.array([1.0, 3.0, 2.0]))
    assert k == 1
    np.testing.assert_allclose(num, [2.0]) and np.testing.assert_allclose(den, [1.0, 2.0])


def test_batch_evaluation_equals_one_by_one():
    """Arrays of parameter values evaluate every member in one walk."""
    text = "K*(1 + (a + s)/(s + 2))/(s**2 + b*s + 1)"
    ks, a, b = np.array([1.0, 2.0, 0.5]), np.array([0.1, 0.2, 0.3]), np.array([1.0, 1.5, 2.5])
    batch = parse_rational(text, {"K": ks, "a": a, "b": b})
    for i in range(3):
        num, den = parse_rational(text, {"K": ks[i], "a": a[i], "b": b[i]}).row(0)
        bn, bd = batch.row(i)
        np.testing.assert_allclose(bn, num, rtol=1e-14)
        np.testing.assert_allclose(bd, den, rtol=1e-14)


def test_names():
    assert names_in("K*exp1 + s + pi", "f") == {"K", "exp1"}


@pytest.mark.parametrize("text", [
    "__import__('os').system('true')", "s.real", "lambda: 1", "f(s)", "s if 1 else 2",
    "[1, 2]", "1 @ 2", "'abc'", "s**s", "s**0.5", "True", "s // 2", "s % 2", "1 +", "",
    "s ** 100", "x[0]", "{1: 2}", "(1, 2)",
])
def test_rejected_text(text):
    with pytest.raises(InputError) as e:
        parse_rational(text, {"x": 1.0})
    assert str(e.value).startswith("plant.model: ")
    assert "\n" not in str(e.value)


def test_unknown_parameter_named():
    with pytest.raises(InputError, match="unknown parameter 'Kx'"):
        parse_rational("Kx*s", {"K": 1.0})


def test_division_by_zero():
    with pytest.raises(InputError, match="division by zero"):
        parse_rational("1/(s - s)", {})


def test_deep_nesting_is_an_input_error():
    with pytest.raises(InputError):
        parse_rational("(" * 5000 + "s" + ")" * 5000, {})


def test_polynomial_roots_batched_as_np_roots():
    """Mixed lengths, real and complex roots, and the cases left to np.roots (a zero leading
    or trailing coefficient, a constant, a line): each equal to np.roots of the same row."""
    rng = np.random.default_rng(4)
    polys = [np.poly(rng.uniform(-5, -0.1, 4)), np.poly([-1, -2 + 3j, -2 - 3j]),
             rng.standard_normal(6), [0.0, 1.0, 3.0, 2.0], [1.0, 2.0, 0.0], [2.0], [1.0, 4.0],
             np.convolve([1, 0.2, 25], [1, 3])]
    for p, r in zip(polys, polynomial_roots(polys), strict=False):
        ref = np.roots(p)
        assert r.dtype.kind == ref.dtype.kind and r.shape == ref.shape
        assert np.allclose(np.sort_complex(r), np.sort_complex(ref), rtol=1e-12, atol=1e-14)


def test_family_members_keep_their_roots():
    """Members built a family at once carry the poles and zeros of their own coefficients."""
    model = PlantModel(model="k*(1 - z*s)/((T*s + 1)*(s*s/w/w + 0.2*s/w + 1))", delay=0.1)
    params = [dict(k=1.0 + 0.1 * i, z=0.5 + 0.01 * i, T=2.0 - 0.1 * i, w=3.0 + i) for i in range(5)]
    for m in model.build_many(params):
        assert np.allclose(np.sort_complex(m.poles), np.sort_complex(np.roots(m.den)), rtol=1e-10)
        assert np.allclose(np.sort_complex(m.zeros), np.sort_complex(np.roots(m.num)), rtol=1e-10)
