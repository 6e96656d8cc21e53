"""The discrete DOB (dobsyn.digital): discretization, sampled-loop certificates, saturation,
C export compiled with the system's cc, and the export command."""

import json
import shutil
import subprocess

import control
import numpy as np
import pytest
import scipy.linalg
import scipy.signal as sig

import dobsyn
from ccompile import compile_dob
from conftest import process_members
from dobsyn.cli import main
from dobsyn.digital import DiscreteDOB, certify_sampled, discretize
from dobsyn.errors import InfeasibleError, InputError
from dobsyn.export import c_source
from dobsyn.loop import LoopFilters
from dobsyn.scenario import Scenario, Signal
from dobsyn.simulation import simulate_batch
from dobsyn.spec import verification_members
from reference import process_plant, sampled_loop_poles, sos_ss, zoh_delay_plant


@pytest.fixture(scope="module")
def filters(process_design):
    return LoopFilters.from_design(process_design)


def _step_response(num, den, t):
    """Continuous step response at times t (0 for t < 0), by one matrix exponential each."""
    a, b, c, d = sig.tf2ss(num, den)
    n = a.shape[0]
    out = np.zeros(t.size)
    for i, ti in enumerate(t):
        if ti > 0:
            big = np.zeros((n + 1, n + 1))
            big[:n, :n], big[:n, n:] = a * ti, b * ti
            out[i] = (c @ scipy.linalg.expm(big)[:n, n])[0]
    return out


def test_q_path_is_the_step_invariant_equivalent_with_the_fractional_delay(process_design, filters):
    """taun = 0.3 s at Ts = 6.5 ms is 46.154 samples: the impulse response of the deployed Q
    path must be s(k Ts - taun) - s((k-1) Ts - taun), s the continuous step response of Q."""
    ts = 0.0065
    df = discretize(filters, ts)
    # Nyquist 483 rad/s is above R's fastest zero (395 or 451 rad/s, by the solvers' version)
    assert df.removed_modes == ()
    n = 1500
    x = np.zeros(n)
    x[0] = 1.0
    h = sig.sosfilt(df.q_sos, np.concatenate([np.zeros(df.q_delay), x])[:n])
    q = process_design.q
    s = _step_response(q.num[0][0], q.den[0][0], np.arange(-1, n) * ts - process_design.plant.delay)
    expect = np.diff(s)
    assert np.max(np.abs(h - expect)) <= 1e-9 * np.max(np.abs(expect))


def test_q_over_pn_is_tustin_prewarped_at_the_bandwidth(process_design, filters):
    ts = 0.005
    df = discretize(filters, ts)
    wb = process_design.certificates.disturbance_bandwidth
    assert df.prewarp == pytest.approx(wb, rel=1e-9)
    theta = np.linspace(1e-4, np.pi - 1e-3, 500)
    w_analog = wb * np.tan(theta / 2) / np.tan(wb * ts / 2)
    qpn = process_design.q_over_pn
    expect = np.polyval(qpn.num[0][0], 1j * w_analog) / np.polyval(qpn.den[0][0], 1j * w_analog)
    got = sig.sosfreqz(df.qp_sos, worN=theta)[1]
    assert np.max(np.abs(got - expect) / np.abs(expect)) <= 1e-8
    # exact at the bandwidth itself
    g_wb = sig.sosfreqz(df.qp_sos, worN=[wb * ts])[1][0]
    want = np.polyval(qpn.num[0][0], 1j * wb) / np.polyval(qpn.den[0][0], 1j * wb)
    assert g_wb == pytest.approx(want, rel=1e-9)


@pytest.mark.filterwarnings("ignore::scipy.linalg.LinAlgWarning")  # the plain Tustin below
def test_fast_modes_are_residualized_before_tustin(process_design):
    """docs/method.md pitfall 3: R with poles near -5e6 rad/s.  Plain Tustin at 10 ms puts them at
    z = -0.99992 (a mode at the Nyquist rate); dobsyn residualizes them first."""
    qf = process_design.qfilter
    a_, gr, r = qf.q_factors
    fast = control.tf([1 / 2e3, 1], [1 / 5e6, 1]) * control.tf([1 / 3e3, 1], [1 / 5e6, 1])
    bad = dobsyn.QFilter.from_structure(process_design.plant, gr, r * fast)
    lf = LoopFilters(bad.q_factors, bad.q_over_pn_factors, process_design.prefilter.f, bad.delay)
    ts = 0.01
    plain = sig.cont2discrete(sig.tf2ss(bad.q_over_pn.num[0][0], bad.q_over_pn.den[0][0]), ts,
                              method="bilinear")
    assert np.min(np.abs(np.linalg.eigvals(plain[0]) + 1)) < 1e-3   # the pitfall, reproduced
    df = discretize(lf, ts)
    removed = np.sort(np.abs(df.removed_modes))
    assert removed[-2:] == pytest.approx([5e6, 5e6]) and np.all(removed > np.pi / ts)
    poles = sig.sos2zpk(df.qp_sos)[1]
    assert np.min(np.abs(poles + 1)) > 0.1 and np.all(np.abs(poles) < 1)
    assert df.realization_error < 1e-8


def test_sampled_certificates_agree_with_closed_loop_eigenvalues(process_design, filters):
    """Good Ts (0.1 s): every member stable.  Deliberately bad Ts (0.8 s): the members the
    certificates flag are exactly those whose sampled closed loop has a pole outside the unit
    circle (test's own state matrix of plant ZOH + delay lines + the exported sections)."""
    members = process_members(n_random=8, seed=5)
    plants = [dobsyn.DelayPlant.from_coefficients(*m) for m in members]
    cont = {"noise_gain": 14.2, "family_worst_rs": 0.74, "disturbance_bandwidth": 0.46}
    for ts, expect_some_unstable in ((0.1, False), (0.8, True)):
        df = discretize(filters, ts)
        cert = certify_sampled(df, process_design.plant, plants, cont)
        radius = [np.max(np.abs(sampled_loop_poles(df.q_sos, df.q_delay, df.qp_sos, m, ts)))
                  for m in members]
        truly_unstable = [i for i, r in enumerate(radius) if r >= 1]
        assert list(cert.family_unstable_members) == truly_unstable
        assert bool(truly_unstable) == expect_some_unstable
        assert all(abs(r - 1) > 1e-6 for r in radius)   # no borderline member


def test_a_failing_sample_time_is_refused_and_a_good_one_reports_its_loss(process_design):
    with pytest.raises(InfeasibleError, match="sample time 0.2 s.*RS target"):
        DiscreteDOB.from_design(process_design, 0.2)
    dob = DiscreteDOB.from_design(process_design, 0.01)
    c = dob.certificates
    assert c.family_all_stable and c.failures(0.8, 20.0) == []
    assert c.continuous_family_worst_rs == pytest.approx(
        process_design.certificates.family_worst_rs)
    assert 0 <= c.margin_loss < 0.01 and c.q_dc == pytest.approx(1, abs=1e-9)
    assert c.loop_dc == pytest.approx(1, abs=1e-9)
    assert c.family_members_checked == len(verification_members(process_design.spec))
    for bad in (0.0, -0.01, float("nan"), float("inf")):
        with pytest.raises(InputError, match="^ts:"):
            DiscreteDOB.from_design(process_design, bad)
    with pytest.raises(InputError, match="below the RHP zero at 2"):
        DiscreteDOB.from_design(process_design, 1.6)   # Nyquist 1.96 rad/s < 2


def _loop_with_dob(dob, member, ts, n, d_of_k, u_limits=(-np.inf, np.inf)):
    """The test's own sampled loop: plant ZOH (fractional delay exact), input disturbance held."""
    F, Ga, Gb, c, m = zoh_delay_plant(member, ts)
    x = np.zeros(F.shape[0])
    u_hist = np.zeros(n + m + 2)   # applied input (command + disturbance) at k, offset m + 1
    y = np.zeros(n)
    u = np.zeros(n)
    for k in range(n):
        y[k] = c @ x
        u[k] = dob.step(y[k], 0.0)
        assert u_limits[0] <= u[k] <= u_limits[1]
        u_hist[k + m + 1] = u[k] + d_of_k(k)
        x = F @ x + Ga * u_hist[k] + Gb * u_hist[k + 1]   # u[k-m-1], u[k-m]
    return y, u


def test_discrete_dob_step_matches_the_simulators_digital_mode(process_design, filters):
    ts = 0.01
    dob = DiscreteDOB.from_design(process_design, ts, verify=False)
    member = process_plant(K=1.1, Tz=0.55, T1=0.9, T2=2.0, tau=0.35)
    n = 800
    y, u = _loop_with_dob(dob, member, ts, n, lambda k: 1.0 if k >= 100 else 0.0)
    sc = Scenario(t_final=(n - 1) * ts, dt=ts, sample_time=ts,
                  disturbance=(Signal("step", time=1.0, value=1.0),))
    r = simulate_batch(filters, process_design.plant,
                       [dobsyn.DelayPlant.from_coefficients(*member)], sc)
    assert np.max(np.abs(r.y[0] - y)) <= 1e-9 * np.max(np.abs(y))
    dob.reset()
    y2, _ = _loop_with_dob(dob, member, ts, n, lambda k: 1.0 if k >= 100 else 0.0)
    assert np.array_equal(y, y2)     # reset() returns to rest


def test_saturation_uses_the_applied_command_and_does_not_wind_up(process_design):
    """A unit input-disturbance pulse with |u| <= 0.8: the DOB cannot cancel it and sits at the
    limit.  When the pulse ends, feeding the applied command to Q recovers with an undershoot
    no larger than the unsaturated loop's, whatever the time spent saturated; feeding the
    unsaturated command winds the estimate up and the undershoot grows with that time."""
    ts, n, lim = 0.01, 4000, 0.8
    member = process_plant(1.0, 0.5, 1.0, 2.0, 0.3)
    under = {}
    for end in (1100, 2100):
        def dist(k, end=end):
            return 1.0 if 100 <= k < end else 0.0
        for name, kw in (("linear", {}), ("applied", dict(u_min=-lim, u_max=lim)),
                         ("unsaturated", dict(u_min=-lim, u_max=lim))):
            dob = DiscreteDOB.from_design(process_design, ts, verify=False, **kw)
            dob.antiwindup = name != "unsaturated"
            y, u = _loop_with_dob(dob, member, ts, n, dist,
                                  (-lim, lim) if kw else (-np.inf, np.inf))
            if name == "applied":
                assert np.sum(np.abs(u) == lim) > 0.8 * (end - 100)   # at the limit
                assert abs(y[-1]) < 1e-3                               # recovered
            under[name, end] = -np.min(y[end:])
    for end in (1100, 2100):
        assert under["applied", end] <= under["linear", end]
        assert under["unsaturated", end] >= 2 * under["applied", end]
    assert under["applied", 2100] <= 1.05 * under["applied", 1100]        # no growth
    assert under["unsaturated", 2100] >= 1.2 * under["unsaturated", 1100]  # winds up


@pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler (cc) on this machine")
def test_exported_c_matches_python_over_10000_samples(process_design, tmp_path):
    dob = DiscreteDOB.from_design(process_design, 0.01, u_min=-1.5, u_max=1.5, verify=False)
    assert "#include <math.h>" not in c_source(dob) and "malloc" not in c_source(dob)
    exe = compile_dob(tmp_path, dob, r"""
#include <stdio.h>
#include "dob.h"
static dob_state_t state;   /* static allocation: the struct is complete in dob.h */
int main(void) {
    double y, ur;
    dob_init(&state);
    while (scanf("%lf %lf", &y, &ur) == 2) printf("%.17g\n", dob_step(&state, y, ur));
    return 0;
}
""")
    rng = np.random.default_rng(7)
    n = 10_000
    y = 0.3 * np.cumsum(rng.standard_normal(n)) / np.sqrt(n) + 0.05 * rng.standard_normal(n)
    ur = np.where(np.arange(n) % 2000 < 1000, 0.5, -0.5)
    lines = "".join(f"{a!r} {b!r}\n" for a, b in zip(y.tolist(), ur.tolist(), strict=False))
    out = subprocess.run([str(exe)], input=lines, capture_output=True, text=True, check=True)
    u_c = np.array([float(v) for v in out.stdout.split()])
    u_py = np.array([dob.step(a, b) for a, b in zip(y, ur, strict=False)])
    assert u_c.size == n
    assert np.any(np.abs(u_py) == 1.5)          # saturation exercised
    assert np.max(np.abs(u_c - u_py)) <= 1e-9


def test_sections_reproduce_the_state_space_filters(process_design, filters):
    """The test's own realization of the sections equals the state-space forms the simulator
    runs (impulse responses)."""
    df = discretize(filters, 0.01)
    n = 3000
    for sos, ss, delay in ((df.qp_sos, df.qp_ss, 0), (df.q_sos, None, df.q_delay)):
        A, B, C, D = sos_ss(sos)
        h_sos = np.zeros(n)
        x = np.zeros(A.shape[0])
        for k in range(n):
            v = 1.0 if k == delay else 0.0
            h_sos[k] = C @ x + D * v
            x = A @ x + B * v
        if ss is None:   # Q path: x+ = Phi x + Ga v[k-m-1] + Gb v[k-m]
            phi, ga, gb, cq, m = df.q_ss
            xs, h = np.zeros(phi.shape[0]), np.zeros(n)
            def v(j):
                return 1.0 if j == 0 else 0.0
            for k in range(n):
                h[k] = cq[0] @ xs
                xs = phi @ xs + ga[:, 0] * v(k - m - 1) + gb[:, 0] * v(k - m)
        else:
            a, b, c, d = ss
            xs, h = np.zeros(a.shape[0]), np.zeros(n)
            for k in range(n):
                vk = 1.0 if k == 0 else 0.0
                h[k] = c[0] @ xs + d[0, 0] * vk
                xs = a @ xs + b[:, 0] * vk
        assert np.max(np.abs(h_sos - h)) <= 1e-10 * np.max(np.abs(h))


# ------------------------------------------------------------------- CLI
@pytest.fixture(scope="module")
def design_file(process_design_dir):
    return process_design_dir / "design.json"


def test_export_writes_c_and_json(design_file, tmp_path, process_best):
    out = tmp_path / "fw"
    assert main(["export", str(design_file), "--ts", "0.01", "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["dob.c", "dob.h", "dob.json"]
    doc = json.loads((out / "dob.json").read_text())
    ref = DiscreteDOB.from_design(process_best, 0.01, verify=False)   # what the CLI designed
    assert doc["ts"] == 0.01 and doc["q_path"]["delay_samples"] == ref.filters.q_delay
    np.testing.assert_allclose(doc["q_path"]["sos"], ref.filters.q_sos, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(doc["q_over_pn"]["sos"], ref.filters.qp_sos, rtol=1e-12, atol=1e-15)
    assert doc["sampled_certificates"]["family_all_stable"] is True
    assert "typedef struct dob_state" in (out / "dob.h").read_text()
    # the JSON round trip: a DiscreteDOB from the file runs the same filter (Q rebuilt from
    # the stored factors, so equal to rounding: the sections agree to ~1e-15)
    again = DiscreteDOB.from_file(design_file, 0.01, verify=False)
    np.testing.assert_allclose(again.filters.q_sos, ref.filters.q_sos, rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(again.filters.qp_sos, ref.filters.qp_sos, rtol=1e-12, atol=1e-12)
    json_only = tmp_path / "js"
    assert main(["export", str(design_file), "--ts", "0.01", "--out", str(json_only),
                 "--format", "json"]) == 0
    assert [p.name for p in json_only.iterdir()] == ["dob.json"]


@pytest.mark.parametrize("args, status, text", [
    (["--ts", "0"], 2, "ts: the sample time must be a positive"),
    (["--ts", "-1"], 2, "ts: the sample time must be a positive"),
    (["--ts", "nan"], 2, "ts: the sample time must be a positive"),
    (["--ts", "abc"], 2, "argument --ts: invalid float value"),
    (["--ts", "2.0"], 2, "ts: 2 s is too long"),
    (["--ts", "0.5"], 3, "sampled loop fails"),
    (["--ts", "0.01", "--u-min", "1", "--u-max", "0"], 2, "u_max: must exceed u_min"),
])
def test_export_bad_input(design_file, tmp_path, capsys, args, status, text):
    out = tmp_path / "fw"
    assert main(["export", str(design_file), "--out", str(out)] + args) == status
    err = capsys.readouterr().err
    assert text in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not out.exists()


@pytest.mark.parametrize("edit, text", [
    (lambda d: d.update(schema=99), "schema: is 99"),
    (lambda d: d.pop("q_factors"), "q_factors.allpass: is missing"),
    (lambda d: d.pop("config_toml"), "has no config_toml"),
    (lambda d: d.update(spec_fingerprint="0" * 16), "another plant family"),
])
def test_export_rejects_a_foreign_or_broken_design_file(design_file, tmp_path, capsys, edit, text):
    doc = json.loads(design_file.read_text())
    edit(doc)
    bad = tmp_path / "design.json"
    bad.write_text(json.dumps(doc))
    out = tmp_path / "fw"
    assert main(["export", str(bad), "--ts", "0.01", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert text in err and len(err.strip().splitlines()) == 1
    assert not out.exists()
