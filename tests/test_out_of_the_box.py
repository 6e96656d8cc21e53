"""Out of the box (issue 12): default uncertainty, automatic order, zero delay everywhere,
one design.json schema for both engines, problems built from python-control objects."""

import contextlib
import dataclasses
import io
import json
import re
from pathlib import Path

import control
import numpy as np
import pytest
import scipy.signal

import dobsyn
from dobsyn import baselines as bl
from dobsyn.cli import main
from reference import rk4_dob, tf_eval, verify
from test_design import PROCESS

ROOT = Path(__file__).resolve().parents[1]
PROCESS_NOMINAL_ONLY = PROCESS.split("[plant.uncertain]")[0]   # only [plant]
PN = ([-0.5, 1.0], [2.0, 3.0, 1.0])   # (-0.5 s + 1)/((s + 1)(2 s + 1)), by hand


def _default_members(num, den, tau, n=12, seed=5):
    """+-10 % gain and +-10 % delay: corners and draws, by the test's own formula."""
    rng = np.random.default_rng(seed)
    pts = [(k, e) for k in (0.9, 1.1) for e in (-0.1, 0.1)]
    pts += [(rng.uniform(0.9, 1.1), rng.uniform(-0.1, 0.1)) for _ in range(n)]
    return [(k * np.asarray(num), den, tau * (1 + e)) for k, e in pts]


# ------------------------------------------------------------ default uncertainty
@pytest.fixture(scope="module")
def nominal_only_run(tmp_path_factory):
    """``dobsyn design`` of a configuration with only [plant]: (design.json, printed summary)."""
    out = tmp_path_factory.mktemp("nominal_only")
    cfg = out / "p.toml"
    cfg.write_text(PROCESS_NOMINAL_ONLY)
    text = io.StringIO()
    with contextlib.redirect_stdout(text):
        assert main(["design", str(cfg), "--out", str(out / "o")]) == 0
    return json.loads((out / "o" / "design.json").read_text()), text.getvalue()


@pytest.fixture(scope="module")
def nominal_only(nominal_only_run):
    return nominal_only_run[0]


def test_nominal_only_config_designs_for_the_documented_default(nominal_only, capsys):
    u = nominal_only["uncertainty"]
    assert u["assumed_default"] is True
    assert u["relative"] == {"gain": 0.1, "delay": 0.1}
    assert u["intervals"]["gain_factor"] == pytest.approx([0.9, 1.1])
    assert u["intervals"]["delay_offset"] == pytest.approx([-0.03, 0.03])
    assert "assumed" in u["description"]
    # the design holds for every +-10 % gain / delay plant, checked independently
    verify(nominal_only, _default_members(*PN, 0.3), rs_target=0.8, noise_bound=20.0, n=60_000)
    # and the fitted W_T covers them (test's own Delta)
    w = np.geomspace(1e-3, 1e3, 4000)
    s = 1j * w
    wt = nominal_only["uncertainty_weight"]
    pn = tf_eval(*PN, s) * np.exp(-0.3 * s)
    for num, den, tau in _default_members(*PN, 0.3):
        delta = np.abs(tf_eval(num, den, s) * np.exp(-tau * s) / pn - 1)
        assert np.all(np.abs(tf_eval(wt["num"], wt["den"], s)) >= delta * (1 - 1e-3))


def test_summary_says_the_uncertainty_was_assumed(nominal_only_run):
    assert "+-10 % gain, +-10 % delay (assumed" in nominal_only_run[1]


def test_strict_refuses_a_config_without_uncertainty(tmp_path, capsys):
    cfg = tmp_path / "p.toml"
    cfg.write_text(PROCESS_NOMINAL_ONLY + "[uncertainty]\nstrict = true\n")
    assert main(["design", str(cfg), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("dobsyn: plant.uncertain:")
    assert not (tmp_path / "o").exists()


def test_a_delay_free_plant_gets_an_unmodelled_delay():
    spec = dobsyn.Spec.from_tf(control.tf([2.0], [0.5, 1.0]), 0.0)
    fam = spec.family()
    # delta tau in [0, 0.1 / max|p|] = [0, 0.1 * 0.5]
    assert fam.intervals["delay_offset"] == pytest.approx((0.0, 0.05))
    delays = [m.delay for m in fam.members()]
    assert min(delays) == 0.0 and max(delays) == pytest.approx(0.05)


# ------------------------------------------------------------ automatic order
def test_auto_order_designs_where_a_fixed_limit_is_too_small():
    """An FOPDT (K = 1, T = 1, tau = 0.5) needs Q of order 5 at its best bandwidth (Pade
    order 2): a limit of 3 refuses it naming max_order, the default "auto" designs it and it
    verifies."""
    spec = dobsyn.Spec.from_tf(control.tf([1.0], [1.0, 1.0]), 0.5, max_order=3, engine="hinf")
    with pytest.raises(dobsyn.InfeasibleError, match="max_order"):
        dobsyn.design(spec)
    d = dobsyn.design(dataclasses.replace(spec, design=dataclasses.replace(
        spec.design, max_order=None)))
    assert d.qfilter.order > 3 and d.passed
    verify(d.to_dict(), _default_members([1.0], [1.0, 1.0], 0.5), rs_target=0.8,
           noise_bound=20.0, n=60_000)


def test_max_order_accepts_auto_and_rejects_other_text():
    base = "[plant]\nnum = [1.0]\nden = [1.0, 1.0]\ndelay = 0.5\n[design]\n"
    assert dobsyn.loads_config(base + 'max_order = "auto"\n').design.max_order is None
    assert dobsyn.loads_config(base + "max_order = 9\n").design.max_order == 9
    with pytest.raises(dobsyn.InputError, match="design.max_order"):
        dobsyn.loads_config(base + 'max_order = "many"\n')


# ------------------------------------------------------------ zero delay
@pytest.fixture(scope="module")
def delay_free():
    return dobsyn.design(dobsyn.Spec.from_tf(control.tf([1.0], [1.0, 1.0]), 0.0))


def _nominal_step_reference(d, t, t_step):
    """y = Pn (1 - Q) d for a unit input step at t_step (no delay): scipy.signal.lsim of the
    product built here from the design's coefficients."""
    q = d.to_dict()["q"]
    num = np.polymul([1.0], np.polysub(q["den"], q["num"]))
    den = np.polymul([1.0, 1.0], q["den"])
    y = np.zeros_like(t)
    on = t >= t_step - 1e-12
    y[on] = scipy.signal.step((num, den), T=t[on] - t[on][0])[1]
    return y


def test_delay_free_nominal_loop_is_exact_to_second_order(delay_free):
    errs = []
    for dt in (0.002, 0.001):
        sc = dobsyn.Scenario(t_final=8.0, dt=dt, samples=1)
        r = dobsyn.simulate_batch(dobsyn.LoopFilters.from_design(delay_free),
                                  delay_free.plant, [delay_free.plant], sc)
        ref = _nominal_step_reference(delay_free, r.t, 1.0)
        errs.append(np.max(np.abs(r.y[0] - ref)) / np.max(np.abs(ref)))
    assert errs[1] < 2e-5
    assert 3.0 < errs[0] / errs[1] < 5.0     # the FOH's dt^2: the implicit step is exact


@pytest.mark.slow
def test_sub_dt_member_delay_matches_an_independent_rk4():
    """A member whose delay is 0.4 dt (the implicit step) against RK4 at dt/10 (the RK4
    reference needs every delay to be a whole number of its steps: taun = 2 dt here)."""
    design = dobsyn.design(dobsyn.Spec.from_tf(control.tf([1.0], [1.0, 1.0]), 0.002))
    d = design.to_dict()
    member = dobsyn.DelayPlant.from_coefficients([1.1], [1.0, 1.0], 0.0004)
    sc = dobsyn.Scenario(t_final=4.0, dt=0.001, samples=1)
    r = dobsyn.simulate_batch(dobsyn.LoopFilters.from_design(design), design.plant,
                              [member], sc)
    def step(t):
        return 1.0 if t >= 1.0 else 0.0
    t, y, _ = rk4_dob(([1.1], [1.0, 1.0], 0.0004), ((d["q"]["num"], d["q"]["den"]), 0.002),
                      (d["q_over_pn"]["num"], d["q_over_pn"]["den"]), step, lambda t: 0.0,
                      4.0, 0.0001)
    ref = np.interp(r.t, t, y)
    assert np.max(np.abs(r.y[0] - ref)) < 3e-4 * np.max(np.abs(ref))   # measured 1.3e-4


@pytest.mark.slow
def test_delay_free_plant_compares_exports_and_reports(delay_free, tmp_path):
    from dobsyn.compare import compare
    from dobsyn.report import write_report
    c = compare(delay_free, samples=3, tradeoff=False)
    rows = {m["name"]: m for m in c.methods}
    for name in ("hinf_dob", "conventional_dob", "allpass_dob", "no_dob", "simc_pid", "pid",
                 "fsp"):
        assert rows[name]["worst_iae"] is not None and np.isfinite(rows[name]["worst_iae"])
    dob = dobsyn.DiscreteDOB.from_design(delay_free, ts=0.005)
    assert dob.certificates.family_all_stable
    assert write_report(tmp_path, delay_free).exists()


@pytest.mark.slow
def test_compare_runs_every_method_on_an_fopdt():
    """The conventional DOB is valid on a minimum-phase plant and must run (its Q Pn^-1 was
    stored as an improper factor once)."""
    from dobsyn.compare import compare
    d = dobsyn.design(dobsyn.Spec.from_tf(control.tf([1.0], [1.0, 1.0]), 0.5))
    rows = {m["name"]: m for m in compare(d, samples=3, tradeoff=False).methods}
    assert rows["conventional_dob"]["internally_stable"]
    assert set(rows) == set(bl.METHOD_NAMES)
    assert all(rows[n]["worst_iae"] is not None for n in bl.METHOD_NAMES)


# ------------------------------------------------------------ one schema
def _documented_keys() -> dict[str, list[str]]:
    """The design.json reference (docs/design-json.md): ``section: key, key, ...`` lines."""
    text = (ROOT / "docs" / "design-json.md").read_text(encoding="utf-8")
    block = re.search(r"<!-- design.json keys -->\n```text\n(.*?)```", text, re.S).group(1)
    out = {}
    for line in block.strip().splitlines():
        sec, keys = line.split(":", 1)
        out[sec.strip()] = [k.strip() for k in keys.split(",") if k.strip()]
    return out


@pytest.mark.parametrize("engine", [pytest.param("best", marks=pytest.mark.slow), "hinf",
                                    "convex", "fixed"])
def test_design_json_of_every_engine_has_every_documented_key(engine, process_spec):
    spec = dataclasses.replace(process_spec, design=dataclasses.replace(
        process_spec.design, engine=engine))
    doc = json.loads(json.dumps(dobsyn.design(spec).to_dict()))
    nullable = {"config_toml", "wb", "pade_order", "pade_error", "gamma", "objective",
                "objective_value", "basis_size", "basis_pole", "solves", "refinements",
                "solve_time_s", "fit_order", "recovery_bandwidth", "lambda", "selection",
                "optimality", "measured"}   # optimality: with --optimality; measured: FRD only
    keys = _documented_keys()
    assert set(keys) >= {"top", "plant", "certificates", "synthesis", "uncertainty"}
    for sec, names in keys.items():
        part = doc if sec == "top" else doc[sec]
        for k in names:
            assert k in part, f"{sec}.{k} missing for the {engine} engine"
            assert part[k] is not None or k in nullable, f"{sec}.{k} is null ({engine})"
    rs = doc["certificates"]["robust_stability_margin"]
    assert isinstance(rs, float) and rs > 0


# ------------------------------------------------------------ from python-control
def test_process_example_from_python_objects_equals_the_toml_design(process_spec,
                                                                    process_design):
    """The shipped example's family handed over as explicit (model, delay) members gives the
    same W_T and the same Q; so does the same list written as [[plant.members]]."""
    fam = process_spec.family()
    members = fam.members()[1:]
    pn = fam.nominal
    spec = dobsyn.Spec.from_tf(control.tf(pn.num, pn.den), pn.delay,
                               members=[(control.tf(m.num, m.den), m.delay) for m in members],
                               design=process_spec.design)
    d = dobsyn.design(spec)
    q0, q1 = process_design.to_dict()["q"], d.to_dict()["q"]
    assert np.allclose(q1["num"], q0["num"], rtol=1e-8, atol=1e-12)
    assert np.allclose(q1["den"], q0["den"], rtol=1e-8, atol=1e-12)

    def fmt(v):
        return "[" + ", ".join(repr(float(x)) for x in v) + "]"
    toml = (f"[plant]\nnum = {fmt(pn.num)}\nden = {fmt(pn.den)}\ndelay = {pn.delay!r}\n"
            + "".join(f"[[plant.members]]\nnum = {fmt(m.num)}\nden = {fmt(m.den)}\n"
                      f"delay = {m.delay!r}\n" for m in members)
            + "[design]\nmax_order = 8\nengine = \"hinf\"\n")
    d2 = dobsyn.design(dobsyn.loads_config(toml))
    assert np.allclose(d2.to_dict()["q"]["num"], q0["num"], rtol=1e-8, atol=1e-12)
    assert d2.spec.family().names == ["member"]
    assert d2.certificates.family_members_checked == len(members) + 1


def test_relative_intervals_from_python_and_from_toml_agree():
    p = control.tf([-0.5, 1.0], [2.0, 3.0, 1.0])
    a = dobsyn.Spec.from_tf(p, 0.3, relative={"gain": 0.2, "delay": 0.1})
    b = dobsyn.loads_config("[plant]\nnum = [-0.5, 1.0]\nden = [2.0, 3.0, 1.0]\ndelay = 0.3\n"
                            "[uncertainty]\ngain = 0.2\ndelay = 0.1\n")
    assert not a.assumed_uncertainty and not b.assumed_uncertainty
    ma, mb = a.family().members(), b.family().members()
    assert len(ma) == len(mb) == 1 + 4 + 32
    for x, y in zip(ma, mb, strict=False):
        assert np.allclose(x.num, y.num) and x.delay == pytest.approx(y.delay)
    gains = sorted(m.dc_gain for m in ma)
    assert gains[0] == pytest.approx(0.8) and gains[-1] == pytest.approx(1.2)


@pytest.mark.parametrize("kwargs, field", [
    ({"relative": {"gian": 0.1}}, "relative.gian"),
    ({"relative": {"gain": 1.5}}, "relative.gain"),
    ({"members": ["not a model"]}, "members[0]"),
    ({"members": [(control.tf([1.0], [1.0, 0.0, 1.0]), 0.1)]}, "members[0]"),
    ({"rs_targt": 0.5}, "design.rs_targt"),
])
def test_from_tf_bad_input_names_the_field(kwargs, field):
    with pytest.raises(dobsyn.InputError) as e:
        dobsyn.Spec.from_tf(control.tf([1.0], [1.0, 1.0]), 0.1, **kwargs)
    assert e.value.field == field


def test_convex_basis_auto_moves_to_the_larger_basis_when_the_first_fails(monkeypatch,
                                                                          process_spec):
    """basis_size = "auto": when the 12-function basis cannot meet the constraints (forced
    here), the 24-function one is tried; a fixed basis_size is not retried."""
    from dobsyn.synthesis import convex
    solve = convex._ConvexProgram.solve
    monkeypatch.setattr(convex._ConvexProgram, "solve", lambda self, *a, **k: (
        (None, float("inf")) if self.opts.basis_size == 12 else solve(self, *a, **k)))
    fam = process_spec.family()
    opts = dobsyn.DesignSpec(objective="iae")
    sc = dobsyn.Scenario(disturbance=process_spec.simulation.disturbance)
    res = convex.convex_dob(fam.nominal, fam.members(), opts, scenario=sc)
    assert res.full_order == 24 and res.coefficients.size == 25
    with pytest.raises(dobsyn.InfeasibleError):
        convex.convex_dob(fam.nominal, fam.members(), dataclasses.replace(opts, basis_size=12),
                          scenario=sc)
    assert dobsyn.loads_config("[plant]\nnum = [1.0]\nden = [1.0, 1.0]\n[design]\n"
                               'basis_size = "auto"\n').design.basis_size is None


def test_the_default_horizon_and_step_come_from_the_plant(tmp_path):
    """Without t_final the horizon is 10 response times (delay + the poles' decay time
    constants) past the last event, the default disturbance at a round tenth of the response
    time; without dt the step is 1/100 of the fastest of the delay and the time constants of
    the poles and zeros (a 30 s run of the slow plant, delay 9.27 s, ended before its DOB loop
    settled); a given t_final or dt is kept, and the python-control path does the same.
    The figures are worked out here by hand."""
    text = ('[plant]\nmodel = "1.88*(1 - 6.72*s)/((8.79*s + 1)*(5.75*s + 1))"\ndelay = 9.27\n')
    cfg = tmp_path / "slow.toml"
    cfg.write_text(text)
    sc = dobsyn.load_config(cfg).simulation
    t_r = 9.27 + 8.79 + 5.75
    assert sc.disturbance[0].time == 1.0          # 10^floor(log10(2.381))
    assert sc.t_final == pytest.approx(1.0 + 10 * t_r)
    assert sc.dt == pytest.approx(5.75 / 100) and "5.75" in sc.dt_reason
    assert sc.tolerance == 1e-3
    cfg.write_text(text + "[simulation]\nt_final = 30.0\ndt = 0.01\n")
    sc = dobsyn.load_config(cfg).simulation
    assert (sc.t_final, sc.dt, sc.dt_reason, sc.tolerance) == (30.0, 0.01, "given", None)
    fast = tmp_path / "fast.toml"
    fast.write_text('[plant]\nmodel = "(1 - 0.5*s)/(s + 1)"\ndelay = 0.3\n')
    sc = dobsyn.load_config(fast).simulation
    assert sc.disturbance[0].time == pytest.approx(0.1)
    assert sc.t_final == pytest.approx(0.1 + 10 * 1.3) and sc.dt == pytest.approx(0.003)
    fast.write_text('[plant]\nmodel = "(1 - 0.5*s)/(s + 1)"\ndelay = 0.3\n'
                    '[simulation]\nsample_time = 0.01\n')
    assert dobsyn.load_config(fast).simulation.dt == pytest.approx(0.01 / 4)   # whole fraction
    spec = dobsyn.Spec.from_tf(control.tf([-6.72 * 1.88, 1.88], np.polymul([8.79, 1], [5.75, 1])),
                               9.27)
    assert spec.simulation.t_final == pytest.approx(1.0 + 10 * t_r)
    assert spec.simulation.dt == pytest.approx(5.75 / 100)
