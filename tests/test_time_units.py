"""Any time unit, either sign (issue 25): the design problem is invariant under P(s) -> P(a s)
(Q(s) -> Q(a s), bandwidth / a, IAE x a) and under P -> -P, and dobsyn must be too, at
defaults (a configuration with only [plant]).  Every design is also checked by the test's own
frequency responses (tests/reference.py) on its scaled family."""

import json
import re

import numpy as np
import pytest

import dobsyn
from dobsyn.cli import main
from plant_classes import nominal_toml
from reference import verify

SCALES = (1e-4, 1e-2, 1.0, 1e2, 1e4)

#: (num, den, delay) in seconds: an inverse-response process (the convex optimum wins), a
#: delay-dominant second-order lag (the filtered Smith predictor wins), a lightly damped mode
PLANTS = {
    "nmp_delay": ([-0.5, 1.0], np.polymul([1.0, 1.0], [2.0, 1.0]), 0.3),
    "sopdt": ([1.0], [0.01, 0.2, 1.0], 1.0),
    "damped": ([25.0], np.polymul([0.5, 1.0], [1.0, 2 * 0.05 * 5.0, 25.0]), 0.2),
}


def scaled(num, den, delay, a):
    """P(s/a) e^{-a tau s}: the same plant with every time multiplied by a (hand-written)."""
    def sc(c):
        return [float(x) * a ** (len(c) - 1 - i) for i, x in enumerate(c)]
    return sc(num), sc(den), delay * a


def family(num, den, delay):
    """The assumed +-10 % gain and +-10 % delay, corners and center, by hand."""
    return [(k * np.asarray(num), den, delay * e) for k in (0.9, 1.0, 1.1) for e in (0.9, 1.1)]


def _design(tmp_path, num, den, delay, name):
    cfg = tmp_path / f"{name}.toml"
    cfg.write_text(nominal_toml(num, den, delay))
    out = tmp_path / name
    assert main(["design", str(cfg), "--out", str(out)]) == 0
    return json.loads((out / "design.json").read_text()), cfg, out


@pytest.fixture(scope="module")
def designed(tmp_path_factory):
    """:func:`_design` once per plant and scale for the whole module (the tests that design
    the same plant at the same scale share it; what each adds, compare or export, goes to
    its own files in the design's folder)."""
    root, done = tmp_path_factory.mktemp("designs"), {}

    def get(num, den, delay, name):
        if name not in done:
            done[name] = _design(root, num, den, delay, name)
        return done[name]
    return get


@pytest.mark.slow
@pytest.mark.parametrize("name, scales", [("sopdt", SCALES[::4]), ("nmp_delay", SCALES[::4]),
                                          ("damped", SCALES[::4])])
def test_a_change_of_time_unit_changes_nothing_but_the_unit(name, scales, designed):
    num, den, delay = PLANTS[name]
    ref = None
    for a in scales:
        n, d, tau = scaled(num, den, delay, a)
        doc, _, _ = designed(n, d, tau, f"{name}_a{a:g}")
        verify(doc, family(n, d, tau), rs_target=0.8, noise_bound=20.0, n=20_000)
        grid = doc["time_grid"]
        assert grid["met"] and grid["dt"] < tau and grid["t_final"] / grid["dt"] <= 2e6, grid
        sel = doc["synthesis"]["selection"]
        got = (doc["synthesis"]["engine"], sel["objective_value"] / a,
               doc["performance"]["disturbance_bandwidth"] * a, grid["dt"] / a)
        ref = ref or got
        assert got[0] == ref[0], (a, got, ref)
        np.testing.assert_allclose(got[1:3], ref[1:3], rtol=0.02, err_msg=f"a = {a}")


@pytest.mark.slow
def test_compare_and_report_at_the_extreme_units_and_a_reverse_acting_plant(designed):
    """Microseconds and hours: compare (every baseline tuned) and the report run, every
    method's worst IAE scales as a; -P in hours gives the figures of P in microseconds, the
    PID's and the FSP's gains of the other sign, internally stable (a reverse-acting plant
    made `dobsyn compare` exit 1: the PID baseline took log(Kc) of a negative gain)."""
    num, den, delay = PLANTS["nmp_delay"]
    rows = {}
    for a, sign in ((1e-4, 1.0), (1e4, -1.0)):   # eight decades apart and reversed
        n, d, tau = scaled(num, den, delay, a)
        _, cfg, out = designed(sign * np.asarray(n), d, tau,
                               f"nmp_delay_a{a:g}" + ("_reversed" if sign < 0 else ""))
        report = ["--report"] if sign < 0 else []   # the report once: in hours, reversed
        assert main(["compare", str(cfg), "--out", str(out), "--samples", "3",
                     "--no-tradeoff", *report]) == 0
        if report:
            html = (out / "report.html").read_text()
            assert 'id="verdict"' in html and "Certified" in html
        methods = json.loads((out / "comparison.json").read_text())["methods"]
        rows[a, sign] = {m["name"]: m for m in methods if m["worst_iae"]}
    base, rev = rows[1e-4, 1.0], rows[1e4, -1.0]
    for m in ("dobsyn", "pid", "fsp", "allpass_dob", "simc_pid"):
        assert rev[m]["worst_iae"] / 1e4 == pytest.approx(base[m]["worst_iae"] / 1e-4,
                                                          rel=0.02), m
    for m in ("pid", "simc_pid", "fsp"):
        assert base[m]["tuning"]["Kc"] > 0 > rev[m]["tuning"]["Kc"], m
        assert rev[m]["internally_stable"], m


def test_a_thermal_process_in_seconds_designs_at_defaults(tmp_path):
    """1/(3600 s + 1) e^{-600 s}: the 1 ms default step made the design objective hold 4e7
    steps per member and be killed for memory; now the step follows the plant."""
    doc, _, _ = _design(tmp_path, [1.0], [3600.0, 1.0], 600.0, "thermal")
    g = doc["time_grid"]
    assert g["dt"] == pytest.approx(6.0) and "600 s dead time" in g["dt_reason"]
    assert g["t_final"] == pytest.approx(100.0 + 10 * 4200.0) and g["met"]
    verify(doc, family([1.0], [3600.0, 1.0], 600.0), rs_target=0.8, noise_bound=20.0, n=20_000)


@pytest.mark.slow
def test_a_current_loop_runs_on_a_grid_finer_than_its_dead_time(tmp_path):
    """1/(0.001 s + 1) e^{-0.0001 s}: the step is below the dead time and meets the error
    tolerance by step doubling (halved for the design's fast Q, and said)."""
    doc, _, out = _design(tmp_path, [1.0], [0.001, 1.0], 1e-4, "current")
    g = doc["time_grid"]
    assert g["dt"] <= 1e-6 and g["met"] and g["estimated_error"] <= g["tolerance"]
    # read back, the design keeps the step it was made at
    d = dobsyn.load_design(out / "design.json")
    assert d.spec.simulation.dt == g["dt"]


def test_time_scales_numbers_cannot_hold_are_refused(tmp_path, capsys):
    """A pole at 1e9 rad/s beside one at 1e-6 rad/s: exit 2, one line naming the plant."""
    cfg = tmp_path / "wide.toml"
    cfg.write_text(nominal_toml([1.0], [1e-3, 1e6, 1.0], 100.0))
    assert main(["design", str(cfg), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("dobsyn: plant:") and "apart" in err[0]
    assert not (tmp_path / "o").exists()


def test_a_run_that_cannot_fit_in_memory_is_refused_before_allocating():
    """Trajectories beyond a quarter of the machine's memory: exit 2 with the figure."""
    from dobsyn.loop import LoopFilters
    from dobsyn.simulation import memory_budget, simulate_batch, trajectory_bytes
    spec = dobsyn.Spec.from_tf(__import__("control").tf([1.0], [1.0, 1.0]), 0.5)
    sc = spec.simulation
    members = int(memory_budget() // trajectory_bytes(1, sc)) + 1
    plants = [spec.family().nominal] * members
    with pytest.raises(dobsyn.InputError, match="GiB of trajectories, over the"):
        simulate_batch(LoopFilters((), (), None, 0.5), plants[0], plants, sc)


@pytest.mark.slow
def test_export_proposes_a_sample_time_in_the_plant_s_own_unit(designed, capsys):
    """Without --ts the largest 1-2-5 sample time that keeps the sampled certificates is
    proposed; in microseconds it is the proposal in hours x 1e-8 and the same z-domain sections
    (the filters are discretized in their own time unit: in seconds the sections of a
    1e4 rad/s filter at 10 us deviated 12 % from the exact discretization)."""
    num, den, delay = PLANTS["nmp_delay"]
    docs = {}
    for a in (1e4, 1e-4):
        n, d, tau = scaled(num, den, delay, a)
        _, _, out = designed(n, d, tau, f"nmp_delay_a{a:g}")
        capsys.readouterr()
        assert main(["export", str(out), "--out", str(out / "fw")]) == 0
        said = capsys.readouterr().out
        assert "proposed: the largest of the 1-2-5 series" in said
        docs[a] = json.loads((out / "fw" / "dob.json").read_text())
    ts = {a: doc["ts"] for a, doc in docs.items()}
    assert ts[1e-4] == pytest.approx(1e-8 * ts[1e4])
    for path in ("q_path", "q_over_pn"):
        # the same z-domain filter, to the designs' own agreement (1e-5: solver tolerances)
        np.testing.assert_allclose(docs[1e-4][path]["sos"], docs[1e4][path]["sos"], rtol=1e-4,
                                   atol=1e-6)
    assert docs[1e-4]["q_path"]["delay_samples"] == docs[1e4]["q_path"]["delay_samples"]


@pytest.mark.parametrize("h", [1e-6, 3.0, 3600.0])
def test_in_time_unit_keeps_the_response(h):
    """G(s'/h) at w' = w h equals G(jw), by numpy's polyval on the original coefficients."""
    import control

    from dobsyn.lti import in_time_unit
    num, den = [2.0, -0.5, 1.0], np.polymul([h, 1.0], [0.1 * h * h, 0.3 * h, 1.0])
    g = in_time_unit(control.tf(num, den), h)
    w = np.geomspace(1e-3, 1e3, 50) / h
    want = np.polyval(num, 1j * w) / np.polyval(den, 1j * w)
    got = np.polyval(g.num[0][0], 1j * w * h) / np.polyval(g.den[0][0], 1j * w * h)
    np.testing.assert_allclose(got, want, rtol=1e-10)
    assert g.den[0][0][0] == 1.0 and np.max(np.abs(g.den[0][0])) < 1e3


def test_a_long_comparison_runs_in_groups_with_the_same_metrics(process_design, monkeypatch):
    """compare's runs go in groups that fit the memory budget, thinned for figures: with a
    budget of two members per group, the metrics equal one whole run's and the trajectories
    are its every k-th sample."""
    import importlib

    from dobsyn.loop import LoopFilters
    sim = importlib.import_module("dobsyn.simulation.runs")
    sc = process_design.spec.simulation
    filters = LoopFilters.from_design(process_design)
    fam = process_design.spec.family()
    plants = fam.members(fam.corner_params()[:5])
    whole = sim.simulate_batch(filters, fam.nominal, plants, sc)
    monkeypatch.setattr(sim, "memory_budget", lambda: 4 * 2 * sim.trajectory_bytes(1, sc))
    assert sim.members_per_run(sc) == 2
    thin = sim.simulate_thinned(filters, fam.nominal, plants, sc, points=1000)
    for k in whole.metrics:
        np.testing.assert_array_equal(thin.metrics[k], whole.metrics[k])
    step = -(-whole.t.size // 1000)
    np.testing.assert_array_equal(thin.y, whole.y[:, ::step])
    np.testing.assert_array_equal(thin.t, whole.t[::step])


@pytest.mark.slow
def test_the_wood_berry_walk_through_prints_minutes_everywhere(tmp_path, capsys):
    """docs/identify.md's walk-through: the shipped record's header says minutes
    (``t [min]``), and every time and rate the commands print or write is in min and rad/min;
    the task period is also given in seconds (issue 40). Only wall-clock times stay in s."""
    import re
    out = tmp_path / "id"
    assert main(["identify", "--example", "wood_berry_step", "--drift", "--out", str(out)]) == 0
    assert 'time_unit = "min"' in (out / "identified.toml").read_text()
    assert main(["design", str(out / "identified.toml"), "--out", str(out), "--report"]) == 0
    assert main(["export", str(out), "--format", "c", "--out", str(out / "c")]) == 0
    text = capsys.readouterr().out
    seconds = re.compile(r"\d s\b|rad/s")
    for line in text.splitlines():
        if line.startswith(("time ", "wrote", "report")):   # wall clock, paths
            continue
        bad = [m.group(0) for m in seconds.finditer(line) if "Ts =" not in line]
        assert not bad, line
    assert "delay 0.9019 min" in text and "rad/min" in text
    ts = float(re.search(r"Ts = ([\d.e-]+) min \(([\d.e-]+) s\)", text).group(1))
    doc = json.loads((out / "design.json").read_text())
    assert doc["time_unit"] == "min"
    dob = json.loads((out / "c" / "dob.json").read_text())
    assert dob["time_unit"] == "min" and dob["ts"] == ts and dob["ts_seconds"] == 60.0 * ts
    header = (out / "c" / "dob.h").read_text()
    assert f"{ts:.12g} min (Ts = {60 * ts:.12g} s)" in header and "rad/s" not in header
    md = (out / "report.md").read_text()
    assert "delay (min)" in md and "(rad/min)" in md and "(s)" not in md and "rad/s" not in md


def test_an_infeasible_design_names_its_figures_in_the_model_unit():
    """Issue 40 item 4: what limits a design is said in the model's time unit."""
    import control

    from dobsyn.options import DesignSpec
    from dobsyn.plant import DelayPlant
    from dobsyn.synthesis.hinf import _limit_message
    p = DelayPlant.from_tf(control.tf([-1.0, 1.0], [1.0, 1.0]), 0.5)
    text = _limit_message(p, control.tf([3.0, 0.6], [0.1, 1.0]), DesignSpec(), 0.9, "min")
    assert "RHP zero at 1 rad/min" in text and "delay 0.5 min" in text, text
    assert not re.search(r"\d s\b|rad/s", text), text
