"""Baselines' defining properties and the comparison against a direct simulation."""

import json
import shutil

import control
import numpy as np
import pytest

import dobsyn
from dobsyn import baselines as bl
from dobsyn.cli import main
from dobsyn.compare import compare, markdown_table
from dobsyn.simulation import family_run_params, simulate_batch
from reference import tf_eval


def test_binomial_q_dc_gain_and_order():
    q = bl.binomial_q(0.5, 3)
    assert tf_eval(q.num[0][0], q.den[0][0], 0.0) == pytest.approx(1.0)
    assert len(q.den[0][0]) - 1 == 3 and len(q.num[0][0]) == 1
    np.testing.assert_allclose(np.roots(q.den[0][0]), [-2, -2, -2], atol=1e-4)


def test_allpass_q_vanishes_at_rhp_zeros_and_is_stable(process_design):
    plant = process_design.plant
    m = bl.allpass_dob(plant, 0.4, process_design.uncertainty_weight, process_design.prefilter.f)
    q = m.qfilter.q
    assert abs(tf_eval(q.num[0][0], q.den[0][0], 2.0)) < 1e-12      # RHP zero at 2
    assert tf_eval(q.num[0][0], q.den[0][0], 0.0) == pytest.approx(1.0)
    assert m.internally_stable and np.all(np.roots(m.qfilter.q_over_pn.den[0][0]).real < 0)


def test_simc_textbook_values():
    """Skogestad (2003): FOPTD k=1, tau1=10, theta=1, tau_c=theta: Kc = 5, tau_I = 8."""
    p = dobsyn.DelayPlant.from_coefficients([1.0], [10.0, 1.0], 1.0)
    r = bl.simc_rules(p)
    assert r["Kc"] == pytest.approx(5.0) and r["tau_I"] == pytest.approx(8.0)
    # half rule with an inverse-response zero: theta = delay + Tz, tau2 = T1
    proc = dobsyn.DelayPlant.from_coefficients([-0.5, 1.0], np.polymul([1, 1], [2, 1]), 0.3)
    r = bl.simc_rules(proc, tau_c=0.8)
    assert r["theta"] == pytest.approx(0.8) and r["tau1"] == pytest.approx(2.0)
    assert r["tau_D"] == pytest.approx(1.0) and r["Kc"] == pytest.approx(2.0 / 1.6)


def test_conventional_dob_flagged_internally_unstable(process_design):
    m = bl.conventional_dob(process_design.plant, 0.5, process_design.uncertainty_weight,
                            process_design.prefilter.f)
    assert not m.internally_stable
    assert "[2.0]" in m.note and m.noise_gain == float("inf")
    # the independent check: the implemented Q Pn^-1 denominator has the RHP root 2
    assert np.any(np.isclose(np.roots(m.qfilter.q_over_pn.den[0][0]), 2.0))


def test_pid_unstable_member_detected(process_design):
    """An aggressive PID destabilizes slow-delay members; the exact Nyquist says which."""
    d = process_design
    fam = d.spec.family()
    members = fam.members(fam.corner_params())
    m = bl.simc_pid(d.plant, 0.02, d.uncertainty_weight, members)
    assert not m.internally_stable
    sc = dobsyn.Scenario(t_final=60.0, dt=1e-3)
    r = simulate_batch(m.filters, d.plant, members, sc)
    flagged = [int(i) for i in m.note.split("(")[1].rstrip(")").split(",")]
    assert f"unstable for {len(flagged)} of {len(members)} family members" in m.note
    assert list(np.flatnonzero(~r.metrics["stable"])) == flagged


@pytest.fixture(scope="module")
def comparison(process_design):
    return compare(process_design, samples=4, seed=3, tradeoff=False)


def test_comparison_lists_every_method_with_the_schema(comparison):
    names = [m["name"] for m in comparison.methods]
    assert names == list(bl.METHOD_NAMES)
    for m in comparison.methods:
        for k in ["internally_stable", "robust_stability_margin", "noise_gain", "worst_iae",
                  "mean_iae", "worst_peak", "control_rms", "tuning"]:
            assert k in m
    conv = next(m for m in comparison.methods if m["name"] == "conventional_dob")
    assert conv["internally_stable"] is False and conv["worst_iae"] is None and conv["note"]
    ap = next(m for m in comparison.methods if m["name"] == "allpass_dob")
    assert ap["robust_stability_margin"] <= comparison.rs_margin + 1e-12
    assert ap["noise_gain"] <= comparison.noise_limit
    assert "| hinf_dob |" in markdown_table(comparison)


def test_the_comparison_as_a_frame_and_as_text(comparison):
    """``to_frame()`` holds comparison.json's figures, ranked; ``print`` gives a table with
    one line per method, and a row's repr is one line."""
    frame = comparison.to_frame()
    doc = {m["name"]: m for m in comparison.to_dict()["methods"]}
    assert sorted(frame.index) == sorted(doc)
    for name, row in frame.iterrows():
        for k in ("worst_iae", "noise_gain", "robust_stability_margin"):
            want = doc[name][k]
            assert (want is None and row[k] != row[k]) or row[k] == want, (name, k)
    iae = frame["worst_iae"].dropna().to_numpy()
    assert np.all(np.diff(iae) >= 0)
    lines = str(comparison).splitlines()
    assert len(lines) == len(doc) + 1 and all(any(ln.strip().startswith(n) for ln in lines)
                                              for n in doc)
    assert all("\n" not in repr(m) and m["name"] in repr(m) for m in comparison.methods)


def test_a_row_past_your_limits_says_so(process_design, comparison):
    """The engines' own designs are simulated as their engines made them; a figure past the
    user's limits is named in the row's note (on the process plant the convex bandwidth
    optimum, not held to ms, has a sensitivity peak of about 2.1 against 2)."""
    d = process_design.spec.design
    seen = []
    for m in comparison.methods:
        if not m["internally_stable"]:
            continue
        for what, value, limit in (("RS margin", m["robust_stability_margin"], d.rs_target),
                                   ("noise gain", m["noise_gain"], d.noise_gain),
                                   ("sensitivity peak", m["sensitivity_peak"], d.ms)):
            if value is not None and value > 1.001 * limit:
                seen.append(m["name"])
                assert f"{what} {value:.3g} > {limit:g}" in m["note"], (m["name"], m["note"])
    assert "convex_dob" in seen   # the premise: a row past a limit


def test_comparison_numbers_equal_a_direct_simulation(process_design, comparison):
    """allpass_dob's row: rebuild Q = A/(lam s + 1) by hand and simulate it directly."""
    d = process_design
    ap = next(m for m in comparison.methods if m["name"] == "allpass_dob")
    lam = ap["tuning"]["lam"]
    plant = d.plant
    a = plant.allpass
    q = control.tf(a.num[0][0], np.polymul(a.den[0][0], [lam, 1.0]))
    q_over_pn = control.tf(plant.den, np.polymul([lam, 1.0], np.polymul(plant.stable_num,
                                                                          plant.allpass_den)))
    filters = dobsyn.LoopFilters((q,), (q_over_pn,), d.prefilter.f, plant.delay)
    spec = d.spec
    params = family_run_params(spec, 4, 3)
    r = simulate_batch(filters, plant, spec.family().members(params), spec.simulation)
    s = r.summary()
    assert ap["worst_iae"] == pytest.approx(s["worst_iae"], rel=1e-9)
    assert ap["mean_iae"] == pytest.approx(s["mean_iae"], rel=1e-9)


@pytest.mark.slow   # in CI; the quick loop's budget (docs/development.md)
def test_the_horizon_is_set_by_the_methods_that_reject_a_step():
    """no_dob keeps the plant's offset, so its error settles on no horizon: where dobsyn
    chooses the horizon, the comparison's is one on which every other row's error has
    settled (docs/method.md Eq. 25, judged here from the rows' own trajectories), not five
    doublings (32 times the design's) for no_dob's sake."""
    from dobsyn.scenario import SETTLED

    d = dobsyn.design(dobsyn.Spec.from_tf(control.tf([1.0], [2.0, 1.0]), 0.5, engine="fixed"))
    c = compare(d, samples=1, tradeoff=False)

    def late(r):   # max |y| over the second half after the event, over max |y|, per run
        t0 = d.spec.simulation.disturbance_start
        half = r.t >= 0.5 * (t0 + r.t[-1])
        return float(np.max(np.max(np.abs(r.y[:, half]), axis=1)
                            / np.max(np.abs(r.y), axis=1)))
    runs = {k: r for k, r in c.results.items() if k != "no_dob"}
    assert len(runs) >= 4 and all(late(r) <= 2 * SETTLED for r in runs.values())  # thinned
    assert late(c.results["no_dob"]) > 0.1
    assert d.spec.simulation.horizon_reason != "given"
    assert c.results["dobsyn"].t[-1] <= 2.01 * d.spec.simulation.t_final


@pytest.mark.slow
def test_cli_compare_writes_json_table_and_figures(tmp_path, process_design_dir):
    cfg = dobsyn.examples.example_path("process")
    out = tmp_path / "o"
    shutil.copytree(process_design_dir, out)   # its design.json is reused (same config)
    # the fronts are checked on the demo's comparison (tests/test_report.py)
    assert main(["compare", str(cfg), "--out", str(out), "--samples", "2", "--no-tradeoff"]) == 0
    doc = json.loads((out / "comparison.json").read_text())
    assert [m["name"] for m in doc["methods"]] == list(bl.METHOD_NAMES)
    assert doc["tradeoff"] == {}
    for f in ["tradeoff.png", "envelope.png"]:
        data = (out / "figures" / f).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
    assert "| method |" in (out / "comparison.md").read_text()


@pytest.mark.slow
def test_cli_compare_reuses_the_design_of_the_same_config_only(tmp_path, capsys):
    """compare reads DIR/design.json back when it was made from this very configuration (no
    second synthesis), and designs again when the configuration changed."""
    cfg = tmp_path / "p.toml"
    cfg.write_text("[plant]\nnum = [1.0]\nden = [1.0, 1.0]\ndelay = 0.5\n"
                   "[design]\nengine = \"fixed\"\n[simulation]\nt_final = 10.0\n")
    out = tmp_path / "o"
    assert main(["design", str(cfg), "--out", str(out)]) == 0
    first = json.loads((out / "design.json").read_text())
    capsys.readouterr()
    assert main(["compare", str(cfg), "--out", str(out), "--samples", "1", "--no-tradeoff"]) == 0
    assert "design     read from" in capsys.readouterr().out
    doc = json.loads((out / "comparison.json").read_text())
    row = next(m for m in doc["methods"] if m["name"] == "dobsyn")
    assert row["noise_gain"] == pytest.approx(first["certificates"]["noise_gain"], rel=1e-9)
    # another configuration text: the stored design is not reused
    from dobsyn.cli import _reusable_design
    changed = dobsyn.loads_config(cfg.read_text().replace("t_final = 10.0", "t_final = 12.0"))
    assert _reusable_design(out / "design.json", changed) is None
    assert _reusable_design(out / "design.json", dobsyn.load_config(cfg)) is not None


@pytest.mark.slow
def test_a_reverse_acting_plant_is_the_same_problem():
    """-P is P with the sign of the actuator reversed (a cooling valve): the same Q up to
    rounding (Q depends on P only through Delta = P/Pn - 1 and its RHP zeros).  The
    comparison of a reversed plant (the PID baseline took log(Kc) of a negative gain and
    `dobsyn compare` exited 1) is tested in tests/test_time_units.py, in hours against the
    same plant in microseconds."""
    pos = dobsyn.Spec.from_tf(control.tf([2.0], [4.0, 1.0]), 1.0)
    neg = dobsyn.Spec.from_tf(control.tf([-2.0], [4.0, 1.0]), 1.0)
    dp, dn = dobsyn.design(pos), dobsyn.design(neg)
    assert dp.engine == dn.engine
    w = np.geomspace(1e-2, 1e2, 200)
    qp = tf_eval(dp.q.num[0][0], dp.q.den[0][0], 1j * w)
    qn = tf_eval(dn.q.num[0][0], dn.q.den[0][0], 1j * w)
    assert np.max(np.abs(qp - qn)) < 1e-3


def test_notebook_views_of_a_comparison_and_a_simulation(comparison):
    """Comparison._repr_html_: every method's row, the default's marked, best worst IAE first,
    the ratio to the best baseline worked out here; SimulationResult._repr_html_: its
    summary figures."""
    import re
    page = comparison._repr_html_()
    rows = re.findall(r"<tr( class=\"default\")?><td>([^<]+)</td>", page)
    names = [n for _, n in rows]
    assert sorted(n.replace(" (default)", "") for n in names) == sorted(bl.METHOD_NAMES)
    assert [n for c, n in rows if c] == ["dobsyn (default)"]
    iae = {m["name"]: m["worst_iae"] for m in comparison.methods}
    ranked = sorted((n for n in iae if iae[n] is not None), key=iae.get)
    assert [n.replace(" (default)", "") for n in names[:len(ranked)]] == ranked
    base = min(iae[n] for n in ("pid", "simc_pid", "fsp", "allpass_dob", "conventional_dob")
                if iae[n] is not None)
    assert f"{iae['dobsyn'] / base:.3f}</p>" in page
    sim = comparison.results["dobsyn"]
    assert f"{sim.summary()['worst_iae']:.4g}" in sim._repr_html_()
