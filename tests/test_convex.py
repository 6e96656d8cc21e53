"""The convex engine (dobsyn.synthesis.convex) against independently derived optima and the
independent verifier."""

import dataclasses

import numpy as np
import pytest

import dobsyn
from conftest import process_members
from dobsyn.options import DesignSpec
from dobsyn.synthesis.convex import convex_dob, laguerre_freqresp, laguerre_ss
from reference import tf_eval, verify

K, T, TAU = 1.0, 1.0, 0.5


def _fopdt():
    return dobsyn.DelayPlant.from_coefficients([K], [T, 1.0], TAU)


def ise_optimum() -> float:
    """min over causal Q of ||Pn e^{-tau s}(1 - Q e^{-tau s}) / s||^2 for Pn = K/(Ts + 1).

    With X = Q Pn / s causal, the error is h - (x delayed by tau), h = K(1 - e^{-t/T}) the
    step response of Pn: the delayed x can match h only from t = tau on, so the optimum
    leaves int_0^tau h^2 dt (the delay-advanced step response projected onto causal signals).
    """
    return K ** 2 * (TAU - 2 * T * (1 - np.exp(-TAU / T)) + T / 2 * (1 - np.exp(-2 * TAU / T)))


def _ise_fine(q_num, q_den):
    """The test's own ISE of the step-disturbance response: (1/pi) int |Y|^2 dw on 400k points."""
    w = np.concatenate([np.linspace(1e-6, 50, 200_000), np.geomspace(50, 1e6, 200_000)[1:]])
    s = 1j * w
    y = K / (T * s + 1) * np.exp(-s * TAU) * (1 - tf_eval(q_num, q_den, s) * np.exp(-s * TAU)) / s
    return float(np.trapezoid(np.abs(y) ** 2, w) / np.pi)


def test_laguerre_chain_realizes_the_basis():
    a, b = laguerre_ss(5, 2.0)
    assert np.allclose(a, np.tril(a)) and np.allclose(np.diag(a), -2.0)
    w = np.array([0.1, 1.0, 7.0])
    cols = np.array([[np.linalg.solve(1j * x * np.eye(5) - a, b)[k, 0] for k in range(5)]
                     for x in w])
    assert np.allclose(cols, laguerre_freqresp(5, 2.0, w)[:, 1:], rtol=1e-12)


@pytest.fixture(scope="module")
def ise_runs():
    plant = _fopdt()
    opts = DesignSpec(objective="ise", noise_gain=1e5, rolloff_frequency=400.0,
                      basis_pole=4.0, reduce=False, grid_points=600)
    return {n: convex_dob(plant, [plant], dataclasses.replace(opts, basis_size=n))
            for n in (1, 2, 4, 8, 16, 32)}


def test_ise_objective_approaches_the_projection_optimum(ise_runs):
    opt = ise_optimum()
    values = [ise_runs[n].objective_value for n in sorted(ise_runs)]
    # monotone in N
    assert all(b <= a * (1 + 1e-6) for a, b in zip(values, values[1:], strict=False))
    assert values[0] > 1.3 * opt                                           # a small basis is poor
    assert opt <= values[-1] <= 1.04 * opt                                 # and N = 32 is near it
    q = ise_runs[32].qfilter.q
    fine = _ise_fine(q.num[0][0], q.den[0][0])
    assert fine == pytest.approx(values[-1], rel=0.01)                     # the engine's quadrature
    assert fine >= opt * (1 - 1e-3)                                        # nothing beats the bound


@pytest.fixture(scope="module")
def convex_process(process_spec):
    spec = dataclasses.replace(process_spec, design=dataclasses.replace(
        process_spec.design, engine="convex"))
    return dobsyn.design(spec)


@pytest.mark.slow   # in CI; the quick loop's budget (docs/development.md)
def test_convex_process_design_passes_the_independent_verifier(convex_process):
    d = convex_process
    assert d.engine == "convex" and d.passed, d.failures()
    doc = d.to_dict()
    doc.pop("uncertainty_weight")   # the convex engine's RS claim is on the members, not W_T
    ref = verify(doc, process_members(200, seed=2026), noise_bound=20.0)
    assert ref["noise_gain"] <= 20.0 * (1 + 1e-3)
    assert ref["unstable_members"] == []
    assert ref["bandwidth"] == pytest.approx(d.certificates.disturbance_bandwidth, rel=1e-3)
    # out of sample (200 fresh draws) the RS requirement still holds, with the margin kept
    assert ref["family_worst_rs"] <= 0.8


def test_convex_constraints_hold_on_a_dense_grid_after_reduction(convex_process, process_spec):
    """The test's own 200k-point grid on the members the engine optimized on."""
    from dobsyn.spec import verification_members
    d = convex_process
    r_order = d.qfilter.q_factors[2].den[0][0].size - 1
    assert r_order < d.synthesis.full_order                  # R was reduced from the chain
    w = np.geomspace(1e-4, 1e5, 200_000)
    s = 1j * w
    q = tf_eval(d.q.num[0][0], d.q.den[0][0], s)
    qp = tf_eval(d.q_over_pn.num[0][0], d.q_over_pn.den[0][0], s)
    pn = d.plant.freqresp(w)
    worst = max(np.max(np.abs(q * (m.freqresp(w) / pn - 1)))
                for m in verification_members(process_spec))
    assert worst <= 0.8
    assert np.max(np.abs(qp)) <= 20.0
    assert abs(tf_eval(d.q.num[0][0], d.q.den[0][0], 0.0) - 1) < 1e-9
    sens = np.abs(1 - q * np.exp(-s * d.plant.delay))
    assert np.all(sens[w <= d.synthesis.wb] <= 1 / np.sqrt(2) + 1e-9)


def test_convex_bandwidth_is_at_least_the_hinf_one(convex_process, process_design):
    """Same RS target and noise bound, exact members instead of a fitted W_T: the convex
    optimum's bandwidth cannot be below what H-infinity reached (here it is 2.3x)."""
    assert (convex_process.certificates.disturbance_bandwidth
            >= process_design.certificates.disturbance_bandwidth)


def test_bad_engine_and_objective_are_one_line_errors(tmp_path, capsys):
    from dobsyn.cli import main
    from dobsyn.examples import example_path
    text = example_path("process").read_text()
    for key, val, field in (("engine", '"lmi"', "design.engine"),
                            ("objective", '"h2"', "design.objective"),
                            ("basis_size", "0", "design.basis_size")):
        cfg = tmp_path / f"{key}.toml"
        cfg.write_text(text.replace("[design]\n", f"[design]\n{key} = {val}\n"))
        assert main(["design", str(cfg), "--out", str(tmp_path / "o")]) == 2
        err = capsys.readouterr().err
        assert field in err and len(err.strip().splitlines()) == 1


class _Stalling:
    """A program whose first Clarabel solve stops for insufficient progress (cvxpy raises)
    and whose second, keeping the iterate, reports it "optimal_inaccurate"."""

    def __init__(self):
        self.calls, self.status = [], None

    def solve(self, **opts):
        import cvxpy as cp
        self.calls.append(opts)
        if not opts.get("accept_unknown"):
            raise cp.SolverError("insufficient progress")
        self.status = "optimal_inaccurate"


class _Constraint:
    def __init__(self, v):
        self.v = v

    def violation(self):
        return np.array([0.0, self.v])


@pytest.mark.parametrize("violation, kept", [(1e-9, True), (1e-3, False)])
def test_a_stalled_solve_keeps_its_iterate_only_when_it_meets_the_constraints(violation, kept):
    from dobsyn.synthesis.convex import _solved
    prob = _Stalling()
    assert _solved(prob, [_Constraint(0.0), _Constraint(violation)]) is kept
    assert [c.get("accept_unknown", False) for c in prob.calls] == [False, True]
