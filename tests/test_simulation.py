"""Exact-delay simulation: accuracy against independent references, metrics, seeds, executors."""

import dataclasses
import json
import subprocess
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import control
import numpy as np
import pytest

import dobsyn
from dobsyn.cli import main
from dobsyn.errors import InputError
from dobsyn.loop import LoopFilters
from dobsyn.scenario import Scenario, Signal
from dobsyn.simulation import run_metrics, run_simulation, simulate_batch
from reference import process_plant, rk4_dob

STEP_D = (Signal("step", time=1.0, value=1.0),)


@pytest.fixture(scope="module")
def filters(process_design):
    return LoopFilters.from_design(process_design)


def plant_of(member):
    num, den, tau = member
    return dobsyn.DelayPlant.from_coefficients(num, den, tau)


def shifted_step(sys, t, delay):
    _, y = control.step_response(sys, t)
    return np.interp(t - delay, t, y, left=0.0)


def test_nominal_identity_eq6(process_design, filters):
    """Nominal loop: y = Pn e^{-taun s}(1 - Q e^{-taun s}) d, built here from shifted responses."""
    d = process_design
    sc = Scenario(t_final=30.0, dt=1e-3, disturbance=STEP_D)
    r = simulate_batch(filters, d.plant, [d.plant], sc)
    t = r.t
    tau = d.plant.delay
    y_ref = (shifted_step(d.plant.tf, t, tau + 1.0)
             - shifted_step(d.plant.tf * d.q, t, 2 * tau + 1.0))
    assert np.max(np.abs(r.y[0] - y_ref)) <= 1e-6 * np.max(np.abs(y_ref))


@pytest.mark.parametrize("member", [
    dict(K=1.2, Tz=0.6, T1=0.8, T2=2.0, tau=0.4),       # perturbed corner
    dict(K=0.9, Tz=0.45, T1=1.1, T2=2.0, tau=0.3004),   # fractional delay: 300.4 steps of dt
])
def test_perturbed_matches_rk4_reference(process_design, filters, member):
    d = process_design
    pl = process_plant(**member)
    q = ((d.q.num[0][0], d.q.den[0][0]), d.plant.delay)
    qp = (d.q_over_pn.num[0][0], d.q_over_pn.den[0][0])
    tr, yr, _ = rk4_dob(pl, q, qp, lambda t: 1.0 if t >= 1.0 else 0.0, lambda t: 0.0, 6.0, 2e-4)
    sc = Scenario(t_final=6.0, dt=1e-3, disturbance=STEP_D)
    r = simulate_batch(filters, d.plant, [plant_of(pl)], sc)
    assert np.max(np.abs(r.y[0] - np.interp(r.t, tr, yr))) <= 1e-6 * np.max(np.abs(yr))


def test_reference_step_nominal_follows_target(process_design, filters):
    """Nominally M = 1, so y = Pn e^{-taun s} F r = A f e^{-taun s} r exactly (prefilter jump
    included)."""
    d = process_design
    sc = Scenario(t_final=15.0, dt=1e-3, reference=(Signal("step", time=0.5, value=1.0),),
                  disturbance=())
    r = simulate_batch(filters, d.plant, [d.plant], sc)
    y_ref = shifted_step(d.plant.allpass * dobsyn.lti.rolloff_filter(
        d.prefilter.lam, d.plant.relative_degree), r.t, 0.5 + d.plant.delay)
    assert np.max(np.abs(r.y[0] - y_ref)) <= 1e-6 * np.max(np.abs(y_ref))
    assert np.max(np.abs(r.y_target - y_ref)) <= 1e-6 * np.max(np.abs(y_ref))


def test_digital_controller_matches_sampled_data_reference(process_design, filters):
    """DOB at Ts = 10 ms: the test's own sampled-data loop (plant exact ZOH at dt; controller
    from scipy as the digital DOB is stated: R's zero beyond the Nyquist frequency (pi/Ts =
    314 rad/s) residualized, Q step-invariant with a 30-sample delay, Q Pn^-1 by Tustin
    prewarped at the design bandwidth)."""
    import scipy.signal as sig
    d = process_design
    ts, dt, T = 0.01, 1e-3, 6.0
    member = process_plant(K=1.1, Tz=0.55, T1=0.9, T2=2.0, tau=0.35)
    sc = Scenario(t_final=T, dt=dt, sample_time=ts, disturbance=STEP_D)
    r = simulate_batch(filters, d.plant, [plant_of(member)], sc)
    # reference: (s - z) -> (-z) for the zero of R faster than pi/Ts
    a_, gr, rr = d.qfilter.q_factors
    fast = [z for z in np.roots(rr.num[0][0]) if abs(z) > np.pi / ts and z.real < 0]
    assert len(fast) == 1
    r_num = np.real(np.polydiv(rr.num[0][0], np.poly(fast))[0]) * (-fast[0].real)
    gr_pm = d.qfilter.q_over_pn_factors[0]
    q_num = np.polymul(np.polymul(a_.num[0][0], gr.num[0][0]), r_num)
    q_den = np.polymul(np.polymul(a_.den[0][0], gr.den[0][0]), rr.den[0][0])
    qp_num, qp_den = np.polymul(gr_pm.num[0][0], r_num), np.polymul(gr_pm.den[0][0], rr.den[0][0])
    wb = d.certificates.disturbance_bandwidth
    P = sig.cont2discrete(sig.tf2ss(member[0], member[1]), dt, method="zoh")
    Qd = sig.cont2discrete(sig.tf2ss(q_num, q_den), ts, method="zoh")
    Rd = sig.cont2discrete(sig.tf2ss(qp_num, qp_den),
                           2 * np.tan(wb * ts / 2) / wb, method="gbt", alpha=0.5)
    n, r_every = int(round(T / dt)), int(round(ts / dt))
    m_p, m_q = int(round(member[2] / dt)), int(round(d.plant.delay / ts))
    xp, xq, xr = (np.zeros(m[0].shape[0]) for m in (P, Qd, Rd))
    u, uc, y = np.zeros(n + 1), np.zeros(n // r_every + 1), np.zeros(n + 1)
    def dist(k):
        return 1.0 if k * dt >= 1.0 - 1e-12 else 0.0
    for k in range(n + 1):
        y[k] = (P[2] @ xp)[0]
        if k % r_every == 0:
            j = k // r_every
            dhat = (Rd[2] @ xr + Rd[3][:, 0] * y[k])[0] - (Qd[2] @ xq)[0]
            uc[j] = -dhat
            xr = Rd[0] @ xr + Rd[1][:, 0] * y[k]
            xq = Qd[0] @ xq + Qd[1][:, 0] * (uc[j - m_q] if j >= m_q else 0.0)
        u[k] = uc[k // r_every]
        v = (u[k - m_p] if k >= m_p else 0.0) + (dist(k - m_p) if k >= m_p else 0.0)
        xp = P[0] @ xp + P[1][:, 0] * v
    assert np.max(np.abs(r.y[0] - y)) <= 1e-9 * np.max(np.abs(y))
    np.testing.assert_allclose(r.u[0], u, atol=1e-9 * np.max(np.abs(u)))


def test_metrics_hand_checkable_signals():
    t = np.linspace(0, 20, 20001)
    e = np.exp(-t)
    m = run_metrics(t, np.vstack([e, np.where((t >= 1) & (t < 3), 2.0, 0.0)]), np.zeros_like(t),
                    np.vstack([np.full_like(t, 0.5), -np.ones_like(t)]), t_dist=0.0)
    assert m["iae"][0] == pytest.approx(1 - np.exp(-20), rel=1e-6)
    assert m["ise"][0] == pytest.approx(0.5 * (1 - np.exp(-40)), rel=1e-6)
    assert m["peak"][0] == pytest.approx(1.0)
    assert m["settling_time"][0] == pytest.approx(np.log(20), abs=2e-3)
    assert m["u_rms"][0] == pytest.approx(0.5) and m["u_peak"][0] == pytest.approx(0.5)
    assert m["stable"][0]
    assert m["iae"][1] == pytest.approx(4.0, abs=5e-3) and m["peak"][1] == 2.0
    grow = run_metrics(t, np.exp(0.3 * t)[None, :], np.zeros_like(t), np.zeros((1, t.size)), 0.0)
    assert not grow["stable"][0]
    blow = run_metrics(t, np.full((1, t.size), np.inf), np.zeros_like(t), np.zeros((1, t.size)),
                       0.0)
    assert not blow["stable"][0] and blow["iae"][0] == float("inf")


def hand_loop(plant, lam):
    """Q = 1/(lam s + 1), Q Pn^-1 = Q D/N for a minimum-phase plant (no RHP zero)."""
    q = control.tf([1.0], [lam, 1.0])
    q_over_pn = control.tf(plant.den, np.polymul([lam, 1.0], plant.num))
    return LoopFilters((q,), (q_over_pn,), control.tf([1.0], [1.0]), plant.delay)


@pytest.mark.parametrize("num,den", [([1.0], [1.0]), ([1.0], [2.0, 1.0])])
def test_iae_pure_delay_and_first_order(num, den):
    """y = P e^{-tau s}(1 - Q e^{-tau s}) d >= 0 has area d (tau + lam) for any stable P with
    P(0) = 1."""
    tau, lam, dv = 0.25, 0.5, 0.7
    plant = dobsyn.DelayPlant.from_coefficients(num, den, tau)
    sc = Scenario(t_final=40.0, dt=1e-3, disturbance=(Signal("step", time=1.0, value=dv),))
    r = simulate_batch(hand_loop(plant, lam), plant, [plant], sc)
    assert r.metrics["iae"][0] == pytest.approx(dv * (tau + lam), rel=1e-5)
    assert np.min(r.y[0]) >= -1e-12                     # y >= 0, so IAE is its area
    if den == [1.0]:               # pure delay: y = d on [t0 + tau, t0 + 2 tau)
        assert r.metrics["peak"][0] == pytest.approx(dv, rel=1e-9)
    assert r.metrics["stable"][0]


def test_noise_reproducible_and_chunking_invariant(process_design, filters):
    d = process_design
    fam = d.spec.family()
    plants = fam.members(fam.sample_params(5, seed=4))
    sc = Scenario(t_final=4.0, dt=1e-3, disturbance=STEP_D, noise_std=0.01, noise_seed=3)
    a = simulate_batch(filters, d.plant, plants, sc)
    b = simulate_batch(filters, d.plant, plants, sc, chunk=2)
    np.testing.assert_array_equal(a.y, b.y)
    c = simulate_batch(filters, d.plant, plants, Scenario(**{**sc.__dict__, "noise_seed": 4}))
    assert np.max(np.abs(c.y - a.y)) > 1e-4


@pytest.mark.parametrize("limits", [dict(noise_std=0.01, noise_seed=2),
                                    dict(sample_time=4e-3, u_max=0.5)])
def test_a_member_has_the_same_trajectory_in_any_block(process_design, filters, limits):
    """The kernel advances blocks of members over the threads (19 members: 16 and 3 on two
    threads); each member's trajectory is the one it has alone, its noise stream and its
    rows of y and u its own, whatever block and thread it lands in."""
    from dobsyn.simulation.assemble import simulate_members
    fam = process_design.spec.family()
    plants = fam.members(fam.sample_params(19, seed=6))
    sc = Scenario(t_final=3.0, dt=1e-3, disturbance=STEP_D, **limits)
    y, u = simulate_members(plants, filters, sc, parallel=True)
    for i, plant in enumerate(plants):
        alone = simulate_members([plant], filters, sc, first=i)
        np.testing.assert_array_equal(y[i], alone[0][0])
        np.testing.assert_array_equal(u[i], alone[1][0])


def test_process_pool_executor_gives_the_same_result(process_design, filters):
    d = process_design
    fam = d.spec.family()
    plants = fam.members(fam.sample_params(6, seed=5))
    sc = Scenario(t_final=3.0, dt=1e-3, disturbance=STEP_D, noise_std=0.005)
    local = simulate_batch(filters, d.plant, plants, sc)
    with ProcessPoolExecutor(max_workers=2) as ex:
        remote = simulate_batch(filters, d.plant, plants, sc, executor=ex, chunk=3)
    np.testing.assert_array_equal(local.y, remote.y)
    assert local.to_records() == remote.to_records()


def test_diverging_member_reported_not_raised(process_design, filters):
    d = process_design
    far = plant_of(process_plant(K=3.0, Tz=1.5, T1=0.3, T2=2.0, tau=1.2))
    sc = Scenario(t_final=40.0, dt=1e-3, disturbance=STEP_D)
    r = simulate_batch(filters, d.plant, [d.plant, far], sc)
    assert r.metrics["stable"][0] and not r.metrics["stable"][1]
    assert r.summary()["fraction_stable"] == 0.5


PROC = Path(dobsyn.__file__).parent / "examples" / "process.toml"


@pytest.mark.slow
def test_cli_simulate_writes_results_and_trajectories(tmp_path, capsys):
    cfg = tmp_path / "p.toml"
    cfg.write_text(PROC.read_text().replace("t_final = 30.0", "t_final = 5.0"))
    out = tmp_path / "o"
    assert main(["simulate", str(cfg), "--out", str(out), "--samples", "3", "--seed", "1",
                 "--save-trajectories"]) == 0
    doc = json.loads((out / "simulation.json").read_text())
    assert (out / "design.json").exists()
    n = 1 + 16 + 3
    assert doc["summary"]["samples"] == n and len(doc["samples"]) == n
    assert doc["samples"][0]["params"]["K"] == 1.0   # sample 0 is nominal
    z = np.load(out / "trajectories.npz")
    assert z["y"].shape == (n, 5001) and z["u"].shape == (n, 5001) and z["t"].shape == (5001,)
    assert list(z["param_names"]) == ["K", "Tz", "T1", "tau"] and z["params"].shape == (n, 4)
    # the same run again reads design.json and reproduces the metrics
    assert main(["simulate", str(cfg), "--out", str(out), "--samples", "3", "--seed", "1"]) == 0
    again = json.loads((out / "simulation.json").read_text())
    assert again["samples"] == doc["samples"]


@pytest.mark.parametrize("edit,msg", [
    (("dt = 0.001", "dt = 0.0"), "simulation.dt: must be > 0"),
    (("t_final = 30.0", "t_final = 0.0001"), "simulation.t_final"),
    (("dt = 0.001", "dt = -0.5"), "simulation.dt"),
    (('type = "step", time = 10.0', 'type = "pulse", time = 10.0'), "unknown signal type 'pulse'"),
    (("dt = 0.001", "dt = 0.001\nsamples = 0"), "simulation.samples"),
    (("dt = 0.001", "dt = 0.001\nsample_time = 0.0015"), "simulation.sample_time"),
])
def test_cli_simulate_bad_input(tmp_path, capsys, edit, msg):
    cfg = tmp_path / "p.toml"
    cfg.write_text(PROC.read_text().replace(*edit))
    out = tmp_path / "o"
    assert main(["simulate", str(cfg), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert msg in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_cli_simulate_rejects_foreign_design_json(process_design, tmp_path, capsys):
    """A well-formed design.json of another plant family (its fingerprint) is refused."""
    out = tmp_path / "o"
    out.mkdir()
    (out / "design.json").write_text(json.dumps({**process_design.to_dict(),
                                                 "spec_fingerprint": "0000"}))
    assert main(["simulate", str(PROC), "--out", str(out)]) == 2
    assert "designed for another plant family" in capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir()) == ["design.json"]
    assert main(["simulate", str(PROC), "--out", str(out), "--samples", "0"]) == 2


@pytest.mark.slow
def test_benchmark_runs_and_prints_its_ratio():
    bench = Path(__file__).parent.parent / "benchmarks" / "bench_simulate.py"
    r = subprocess.run([sys.executable, str(bench), "--members", "8", "--baseline-members", "1",
                        "--t-final", "1.0"], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    assert "ratio" in r.stdout and "python-control" in r.stdout


def test_signals_evaluate_as_documented():
    t = np.array([0.0, 1.0, 2.0, 3.0])
    assert list(Signal("step", time=1.0, value=2.0)(t)) == [0, 2, 2, 2]
    assert list(Signal("ramp", time=1.0, slope=0.5)(t)) == [0, 0, 0.5, 1.0]
    np.testing.assert_allclose(Signal("sine", time=1.0, amplitude=2.0, frequency=np.pi / 2)(t),
                               [0, 0, 2, 0], atol=1e-12)
    np.testing.assert_allclose(Signal("array", t=(0.5, 2.5), values=(1.0, 3.0))(t),
                               [0, 1.5, 2.5, 3.0])


def test_saturation_limits_the_applied_command_and_recovers(process_design, filters):
    """The command's positive excursion (0.34) is clipped at 0.2; the loop still rejects d."""
    d = process_design
    free_sc = Scenario(t_final=40.0, dt=1e-3, disturbance=(Signal("step", time=1.0, value=1.0),))
    sc = Scenario(**{**free_sc.__dict__, "u_min": -1.5, "u_max": 0.2})
    free = simulate_batch(filters, d.plant, [d.plant], free_sc)
    sat = simulate_batch(filters, d.plant, [d.plant], sc)
    assert np.max(free.u[0]) > 0.3
    assert np.max(sat.u[0]) <= 0.2 + 1e-12
    assert sat.metrics["stable"][0] and abs(sat.y[0, -1]) < 1e-3
    assert sat.metrics["iae"][0] != pytest.approx(free.metrics["iae"][0], rel=1e-3)


def _exact_nominal(d, t):
    """The nominal loop's response to STEP_D from shifted rational step responses (Eq. 6)."""
    tau = d.plant.delay
    return shifted_step(d.plant.tf, t, tau + 1.0) - shifted_step(d.plant.tf * d.q, t, 2 * tau + 1.0)


def test_error_estimate_matches_the_exact_error(process_design, filters):
    """The step-doubling estimate is the true error (against the exact response) within a
    factor 1.5, at three steps (the delays whole multiples of each, so that the reference's
    shifts are exact); the true error falls as dt^2."""
    from dobsyn.simulation import estimate_error
    d = process_design
    true, est = [], []
    for dt in (5e-3, 2.5e-3, 1.25e-3):
        sc = Scenario(t_final=20.0, dt=dt, disturbance=STEP_D)
        r = simulate_batch(filters, d.plant, [d.plant], sc)
        y_ref = _exact_nominal(d, r.t)
        true.append(np.max(np.abs(r.y[0] - y_ref)) / np.max(np.abs(y_ref)))
        est.append(estimate_error(filters, d.plant, sc))
    for a, b in zip(true, est, strict=False):
        assert a / 1.5 <= b <= 1.5 * a, (a, b)
    assert true[0] / true[2] == pytest.approx(16.0, rel=0.25)


def test_a_tolerance_halves_dt_until_the_exact_error_meets_it(process_design, filters, tmp_path):
    from dobsyn.simulation import MAX_HALVINGS, accurate_scenario
    d = process_design
    sc = Scenario(t_final=20.0, dt=5e-3, disturbance=STEP_D, tolerance=2e-6)
    sc2, acc = accurate_scenario(filters, d.plant, sc)
    assert acc.met and acc.halvings >= 1 and sc2.dt == pytest.approx(5e-3 / 2 ** acc.halvings)
    r = simulate_batch(filters, d.plant, [d.plant], sc2)
    y_ref = _exact_nominal(d, r.t)
    assert np.max(np.abs(r.y[0] - y_ref)) <= 2e-6 * np.max(np.abs(y_ref))
    # one halving short of it, the exact error is above the tolerance: dt was not halved idly
    r = simulate_batch(filters, d.plant, [d.plant], dataclasses.replace(sc2, dt=2 * sc2.dt))
    y_ref = _exact_nominal(d, r.t)
    assert np.max(np.abs(r.y[0] - y_ref)) > 2e-6 * np.max(np.abs(y_ref)) * 0.9
    # unreachable: reported as not met, never a silent pass
    _, acc = accurate_scenario(filters, d.plant, Scenario(t_final=5.0, dt=5e-3,
                                                          disturbance=STEP_D, tolerance=1e-15))
    assert acc.met is False and acc.halvings == MAX_HALVINGS


def test_cli_simulate_reports_the_accuracy(tmp_path):
    from dobsyn.examples import example_path
    cfg = tmp_path / "p.toml"
    cfg.write_text(example_path("process").read_text().replace(
        "t_final = 30.0\ndt = 0.001\n", "t_final = 30.0\ndt = 0.004\ntolerance = 1e-7\n")
        .replace("[design]\n", "[design]\nengine = \"hinf\"\n"))   # the seed's engine: fast
    assert main(["simulate", str(cfg), "--out", str(tmp_path / "o"), "--samples", "2"]) == 0
    acc = json.loads((tmp_path / "o" / "simulation.json").read_text())["accuracy"]
    assert acc["met"] and acc["estimated_error"] <= 1e-7 and acc["dt"] < 0.004
    cfg.write_text(cfg.read_text().replace("tolerance = 1e-7", "tolerance = 0.5"))
    assert main(["simulate", str(cfg), "--out", str(tmp_path / "o2")]) == 2


def _freq(a, b, c, s):
    return np.array([(c @ np.linalg.solve(si * np.eye(a.shape[0]) - a, b))[0, 0] for si in s])


@pytest.mark.parametrize("den", [
    np.convolve([1, 0.2, 25], [1, 3]),                       # lightly damped pair, a real pole
    np.convolve(np.convolve([1, 40], [1, 40]), [1, 0.4, 4]),  # a double pole: one Jordan block
    np.convolve([1, 2.0, 1.0 + 1e-9], np.convolve([1, 1.0], [1, 5, 100])),  # a near-double pole
])
def test_block_diagonal_keeps_the_transfer_function(den):
    """The block-diagonal realization the simulator steps has the original frequency response
    (evaluated here by direct solves), A zero outside the reported blocks, and a double
    pole kept in one block (splitting it would need an unbounded transformation)."""
    from dobsyn.lti import block_diagonal
    n = len(den) - 1
    a = np.diag(np.ones(n - 1), -1)
    a[0] = -np.asarray(den[1:], float)
    b, c = np.eye(n)[:, :1], np.arange(1.0, n + 1)[None, :]
    a2, b2, c2, sizes = block_diagonal(a, b, c)
    s = 1j * np.geomspace(0.01, 1e3, 60)
    ref = _freq(a, b, c, s)
    assert np.max(np.abs(_freq(a2, b2, c2, s) - ref) / np.abs(ref)) < 1e-10
    ends = np.cumsum(sizes)
    mask = np.zeros((n, n), bool)
    for lo, hi in zip(ends - sizes, ends, strict=False):
        mask[lo:hi, lo:hi] = True
    assert sizes.sum() == n and np.all(a2[~mask] == 0.0)
    poles = np.roots(den)
    for lo, hi in zip(ends - sizes, ends, strict=False):
        block_poles = np.linalg.eigvals(a2[lo:hi, lo:hi])
        # every repeated (or nearly repeated) pole lies in one block with its twin
        for p in block_poles:
            twins = np.sum(np.abs(poles - p) < 1e-3 * (1 + abs(p)))
            assert np.sum(np.abs(block_poles - p) < 1e-3 * (1 + abs(p))) == twins


def test_lightly_damped_loop_with_repeated_filter_poles_matches_the_exact_response():
    """A lightly damped plant with a RHP zero, and Q = F Pn with F a double pole and a
    complex pair: Q Pn^{-1} = F, so nominally M = 1 and y = Pn e^{-tau s}(1 - Q e^{-tau s}) d
    for any stable F (docs/method.md Eq. 6), built here from shifted step responses.  The
    simulator steps both filters block-diagonalized; the error falls as dt^2."""
    pn = control.tf([-25.0, 75.0], np.convolve([1, 0.2, 25], [1, 3]))
    f = control.tf([1.0], np.convolve(np.convolve([0.05, 1], [0.05, 1]), [0.01, 0.1, 1]))
    tau = 0.05
    plant = dobsyn.DelayPlant.from_coefficients(pn.num[0][0], pn.den[0][0], tau)
    filters = LoopFilters((pn, f), (f,), control.tf([1.0], [1.0]), tau)
    errs = []
    for dt in (1e-3, 2.5e-4):
        sc = Scenario(t_final=8.0, dt=dt, disturbance=STEP_D)
        r = simulate_batch(filters, plant, [plant], sc)
        y_ref = shifted_step(pn, r.t, tau + 1.0) - shifted_step(pn * pn * f, r.t, 2 * tau + 1.0)
        errs.append(np.max(np.abs(r.y[0] - y_ref)) / np.max(np.abs(y_ref)))
    assert errs[1] < 2e-6, errs
    assert errs[0] / errs[1] == pytest.approx(16.0, rel=0.3), errs


def test_a_simulation_as_frames(filters, process_spec):
    """One row per run (its member's parameters and metrics), and the trajectories by time."""
    r = run_simulation(filters, process_spec, samples=2, seed=1)
    m = r.to_frame()
    assert len(m) == len(r.params) and np.array_equal(m["iae"].to_numpy(), r.metrics["iae"])
    for k in r.params[0]:
        assert m[k].tolist() == [p[k] for p in r.params]
    tr = r.to_frame("trajectories")
    assert np.array_equal(tr.index.to_numpy(), r.t)
    assert np.array_equal(tr[("y", 1)].to_numpy(), r.y[1])
    assert np.array_equal(tr[("u", 0)].to_numpy(), r.u[0])
    assert "worst_iae" in str(r)
    with pytest.raises(InputError, match="kind"):
        r.to_frame("rows")


@pytest.mark.parametrize("f", [0.0, 0.37])
def test_block_steps_equal_one_exponential_of_the_whole_system(f):
    """The filters' steps taken block by block (one batched exponential per block size) equal
    the FOH and split-ZOH steps of the whole system, each from one Van Loan exponential
    written here."""
    import scipy.linalg

    from dobsyn.simulation.assemble import block_steps
    rng = np.random.default_rng(7)
    blocks = [np.array([[-0.5]]), np.array([[-1.0, 3.0], [-3.0, -1.0]]), np.array([[-20.0]])]
    a = scipy.linalg.block_diag(*blocks)
    b = rng.standard_normal((a.shape[0], 1))
    h, n = 0.01, a.shape[0]

    def van_loan(t):   # (e^{At}, int_0^t e^{As} ds B, int_0^t e^{As} (t - s)/t ds B)
        big = np.zeros((n + 2, n + 2))
        big[:n, :n], big[:n, n], big[n, n + 1] = a * t, b[:, 0] * t, 1.0
        e = scipy.linalg.expm(big)
        return e[:n, :n], e[:n, n:n + 1], e[:n, n + 1:]
    phi, gam, lam = van_loan(h)
    p1, gam1, _ = van_loan(f * h) if f else (np.eye(n), np.zeros((n, 1)), None)
    p2, gam2, _ = van_loan((1 - f) * h)
    want = (phi, gam - lam, lam, p2 @ gam1, gam2)
    got = block_steps(a, b, np.array([1, 2, 1]), h, f)
    for w, g in zip(want, got, strict=True):
        np.testing.assert_allclose(g, w, rtol=1e-12, atol=1e-15)


def test_filters_kept_for_the_next_run_are_never_another_loops(process_design, filters):
    """The filters at dt kept between runs on a thread: runs of two loops in turn, and of one
    loop at two steps, give each run's trajectory to the bit as in a fresh thread (which
    keeps nothing), and the two loops' runs differ."""
    from concurrent.futures import ThreadPoolExecutor

    d = process_design
    other = LoopFilters.from_qfilter(dataclasses.replace(
        d.qfilter, q_factors=(*d.qfilter.q_factors[:-1], d.qfilter.q_factors[-1] * 0.5)))
    sc = Scenario(t_final=6.0, dt=1e-2, disturbance=STEP_D)
    runs = [(filters, sc), (other, sc), (filters, sc), (filters, dataclasses.replace(sc, dt=5e-3))]
    in_turn = [simulate_batch(f, d.plant, [d.plant], s).y[0] for f, s in runs]
    for (f, s), y in zip(runs, in_turn, strict=True):
        with ThreadPoolExecutor(1) as fresh:
            alone = fresh.submit(simulate_batch, f, d.plant, [d.plant], s).result().y[0]
        assert np.array_equal(y, alone)
    assert np.max(np.abs(in_turn[0] - in_turn[1])) > 1e-3
