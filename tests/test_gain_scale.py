"""The defaults do not depend on the plant's gain unit, as they do not on its time unit: the
default noise bound is ``max |Q Pn^-1| <= 20/|Pn(0)|`` (docs/configuration.md), so ``k P``
gets the same Q, ``Q Pn^-1`` scaled by 1/k, the same choices and the same worst-case IAE per
unit of plant gain, from ``k = 1e-6`` (a valve in % to a flow in m3/s) to ``1e6``."""

import numpy as np
import pytest

import dobsyn
from dobsyn.errors import InputError

PLANTS = {
    "fopdt": "[plant]\nnum = [{k}]\nden = [1.0, 1.0]\ndelay = 1.0\n",
    "inverse": "[plant]\nmodel = \"{k}*(1 - 2*s)/(s + 1)**3\"\ndelay = 0.2\n",
}
W = np.geomspace(1e-3, 1e3, 400)


def _design(tmp_path, name: str, k: float):
    cfg = tmp_path / f"{name}_{k:g}.toml"
    cfg.write_text(PLANTS[name].format(k=repr(k)))
    return dobsyn.design(dobsyn.load_config(cfg))


def _resp(tf, w):
    s = 1j * w
    return np.polyval(tf.num[0][0], s) / np.polyval(tf.den[0][0], s)


@pytest.fixture(scope="module")
def unit(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("unit")
    return {name: _design(tmp, name, 1.0) for name in PLANTS}


@pytest.mark.slow
@pytest.mark.parametrize("k", [1e-4])
def test_a_small_gain_designs_at_defaults_with_the_unit_gain_q(tmp_path, unit, k):
    """``1e-4/(s + 1) e^{-s}`` exited 3 ("noise gain bound 20 < 1/|Pn(0)| = 1e+04"); it now
    designs, with the Q of ``1/(s + 1) e^{-s}``."""
    _same_design(_design(tmp_path, "fopdt", k), unit["fopdt"], k)


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(PLANTS))
@pytest.mark.parametrize("k", [1e-6, 1e3, 1e6])
def test_the_design_of_k_p_is_the_design_of_p(tmp_path, unit, name, k):
    _same_design(_design(tmp_path, name, k), unit[name], k)


def _same_design(d, ref, k):
    """The choice, Q and ``k Q Pn^-1`` of ``d`` (plant ``k P``) are those of ``ref`` (plant
    ``P``), the worst-case IAE is k times, and the bound reads as the relative rule; each
    figure recomputed here from the filters' coefficients."""
    assert d.engine == ref.engine and d.selection["chosen"] == ref.selection["chosen"]
    q, q_ref = _resp(d.q, W), _resp(ref.q, W)
    assert np.max(np.abs(q - q_ref)) <= 1e-3 * np.max(np.abs(q_ref))
    qp, qp_ref = _resp(d.q_over_pn, W) * k, _resp(ref.q_over_pn, W)
    assert np.max(np.abs(qp - qp_ref)) <= 1e-3 * np.max(np.abs(qp_ref))
    assert d.selection["objective_value"] / k == pytest.approx(
        ref.selection["objective_value"], rel=2e-3)
    assert d.spec.design.noise_gain * k == pytest.approx(20.0)
    assert d.spec.design.noise_statement.startswith("20/|Pn(0)|")
    assert d.passed


def test_an_absolute_bound_stays_available_under_its_own_key(tmp_path):
    """``noise_gain_absolute`` is the bound itself, whatever the gain; giving it with the
    relative ``noise_gain`` is refused, naming the field."""
    cfg = tmp_path / "a.toml"
    cfg.write_text("[plant]\nnum = [2.0]\nden = [1.0, 1.0]\ndelay = 1.0\n"
                   "[design]\nnoise_gain_absolute = 7.5\n")
    spec = dobsyn.load_config(cfg)
    assert spec.design.noise_gain == 7.5 and spec.design.noise_statement == "7.5 (absolute)"
    rel = dobsyn.loads_config("[plant]\nnum = [2.0]\nden = [1.0, 1.0]\ndelay = 1.0\n"
                              "[design]\nnoise_gain = 30\n")
    assert rel.design.noise_gain == pytest.approx(15.0)
    assert rel.design.noise_statement == "30/|Pn(0)| = 15"
    with pytest.raises(InputError) as e:
        dobsyn.loads_config("[plant]\nnum = [2.0]\nden = [1.0, 1.0]\ndelay = 1.0\n"
                            "[design]\nnoise_gain = 30\nnoise_gain_absolute = 7.5\n")
    assert e.value.field == "design.noise_gain_absolute"


def test_from_tf_reads_the_noise_bound_as_the_configuration_does():
    import control
    p = control.tf([4.0], [1.0, 1.0])
    assert dobsyn.Spec.from_tf(p, 1.0).design.noise_gain == pytest.approx(5.0)
    assert dobsyn.Spec.from_tf(p, 1.0, noise_gain=8).design.noise_gain == pytest.approx(2.0)
    assert dobsyn.Spec.from_tf(p, 1.0, noise_gain_absolute=8).design.noise_gain == 8


@pytest.mark.slow
def test_the_baselines_of_k_p_are_those_of_p_scaled(tmp_path, unit):
    """compare's tuned baselines follow the same invariance: the optimal PID's Kc is 1/k of
    the unit plant's, its time constants the same, and every row's worst IAE k times."""
    from dobsyn.compare import compare
    k = 1e-4
    rows = {}
    for scale, d in ((k, _design(tmp_path, "fopdt", k)), (1.0, unit["fopdt"])):
        rows[scale] = {m.name: m for m in compare(d, samples=2, tradeoff=False).methods}
    small, ref = rows[k], rows[1.0]
    for name in ("pid", "simc_pid", "fsp", "allpass_dob", "dobsyn"):
        assert small[name].worst_iae / k == pytest.approx(ref[name].worst_iae, rel=5e-3), name
    for name in ("pid", "simc_pid"):
        a, b = small[name].tuning, ref[name].tuning
        assert a["Kc"] * k == pytest.approx(b["Kc"], rel=5e-3), name
        for key in ("tau_I", "tau_D"):
            assert a[key] == pytest.approx(b[key], rel=5e-3, abs=1e-9), (name, key)
