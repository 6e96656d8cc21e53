"""The process example end to end, and bad input / infeasible specifications through the CLI."""

import json
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import dobsyn
from conftest import process_members
from dobsyn.cli import main
from reference import verify

PROCESS = textwrap.dedent("""
    [plant]
    model = "K*(-Tz*s + 1)/((T1*s + 1)*(T2*s + 1))"
    delay = "tau"
    [plant.nominal]
    K = 1.0
    Tz = 0.5
    T1 = 1.0
    T2 = 2.0
    tau = 0.3
    [plant.uncertain]
    K = [0.8, 1.2]
    Tz = [0.4, 0.6]
    T1 = [0.8, 1.2]
    tau = [0.2, 0.4]
    """)


@pytest.fixture(scope="module")
def cli_design(tmp_path_factory):
    out = tmp_path_factory.mktemp("design")
    cfg = out / "p.toml"
    cfg.write_text(PROCESS + '[design]\nengine = "hinf"\n')   # the source's method
    assert main(["design", str(cfg), "--out", str(out / "o")]) == 0
    return json.loads((out / "o" / "design.json").read_text())


def test_design_json_has_the_documented_keys(cli_design):
    d = cli_design
    for k in ["dobsyn_version", "plant", "q", "q_over_pn", "prefilter", "uncertainty_weight",
              "certificates", "performance"]:
        assert k in d
    for k in ["num", "den", "delay", "rhp_zeros", "relative_degree"]:
        assert k in d["plant"]
    for k in ["q_stable", "q_over_pn_stable", "q_over_pn_proper", "dc_gain",
              "robust_stability_margin", "family_worst_rs", "family_members_checked",
              "family_all_stable", "gamma"]:
        assert k in d["certificates"]
    assert d["plant"]["rhp_zeros"] == [[pytest.approx(2.0), 0.0]]
    assert d["plant"]["relative_degree"] == 1


@pytest.mark.slow   # in CI; the quick loop's budget (docs/development.md)
def test_process_design_passes_independent_verification(cli_design):
    d = cli_design
    ref = verify(d, process_members(200, seed=2026), rs_target=0.8, noise_bound=20.0)
    c = d["certificates"]
    assert c["robust_stability_margin"] == pytest.approx(ref["rs_margin"], rel=1e-3)
    assert c["noise_gain"] == pytest.approx(ref["noise_gain"], rel=1e-3)
    assert d["performance"]["disturbance_bandwidth"] == pytest.approx(ref["bandwidth"], rel=1e-2)
    # the RS target is used, not wasted: the bandwidth search pushed to within 5 % of it
    assert 0.76 <= c["robust_stability_margin"] <= 0.8
    assert ref["family_worst_rs"] < 0.8


def test_prefilter_gives_allpass_times_f(process_design):
    """Nominal y/r = A f e^{-taun s}: F Pn = A f, and C/(1 + C Pn) = F."""
    d = process_design
    pre, plant = d.prefilter, d.plant
    s = 1j * np.geomspace(1e-3, 1e3, 500)
    def ev(t):
        return np.polyval(t.num[0][0], s) / np.polyval(t.den[0][0], s)
    pn = np.polyval(plant.num, s) / np.polyval(plant.den, s)
    lam = pre.lam
    a = ev(plant.allpass)
    np.testing.assert_allclose(ev(pre.f) * pn, a / (lam * s + 1), rtol=1e-9)
    c = ev(pre.controller)
    np.testing.assert_allclose(c / (1 + c * pn), ev(pre.f), rtol=1e-7)
    assert np.all(np.roots(pre.f.den[0][0]).real < 0)


def test_summary_is_printed(process_design_dir):
    out = (process_design_dir / "summary.txt").read_text()
    for word in ["RHP zeros: 2", "bandwidth", "||W_T Q||", "||Q Pn^-1||", "time"]:
        assert word in out


BAD = [
    ("model = \"K/(s+1)\"\n[plant.nominal]\nK = 1.0\nKK = 2.0\n",
     "plant.nominal.KK: unknown parameter"),
    ("model = \"K/(s+1)\"\n", "plant.nominal: missing nominal value for parameter 'K'"),
    ("model = \"K/(s+1)\"\n[plant.nominal]\nK = 1.0\n[plant.uncertain]\nK = [1.2, 0.8]\n",
     "plant.uncertain.K: interval low 1.2 > high 0.8"),
    ("model = \"K/(s+1)\"\n[plant.nominal]\nK = nan\n[plant.uncertain]\nK = [0.8, 1.2]\n",
     "plant.nominal.K: must be finite"),
    ("model = \"s**2/(s+1)\"\n[plant.uncertain]\n", "improper plant"),
    ("model = \"1/(s**2 + 1)\"\n", "pole on the imaginary axis"),
    ("model = \"(s**2 + 1)/(s+1)**3\"\n", "zero on the imaginary axis"),
    ("model = \"1/(s+1)\"\ndelay = -0.1\n", "plant.delay: must be >= 0"),
    ("model = \"1/(s+1)\"\ndelay = \"-tau\"\n[plant.nominal]\ntau = 0.1\n",
     "must be a finite number >= 0"),
    ("model = \"__import__('os')\"\n", "plant.model:"),
    ("model = \"1/(s+1)\"\n[plant.uncertain]\nK = [0.8, 1.2]\n",
     "plant.uncertain.K: missing nominal value"),
    ("num = [1]\n", "plant: needs model"),
    ("model = \"1/(s+1)\"\nfoo = 1\n", "plant.foo: unknown key"),
]


@pytest.mark.parametrize("body,msg", BAD)
def test_bad_input_exit_2_one_line_nothing_written(tmp_path, capsys, body, msg):
    cfg = tmp_path / "bad.toml"
    tail = ("" if "[uncertainty]" in body
            else "\n[uncertainty]\nweight = { num = [0.5, 0.2], den = [0.25, 1.0] }\n")
    cfg.write_text("[plant]\n" + body + tail)
    out = tmp_path / "out"
    assert main(["design", str(cfg), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert msg in err
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert not out.exists()


@pytest.mark.parametrize("section,msg", [
    ("[design]\nrs_target = 1.5\n", "design.rs_target: must be < 1"),
    ("[design]\nnoise_gain = -1\n", "design.noise_gain: must be > 0"),
    ("[design]\nbandwidth = \"fast\"\n", "design.bandwidth"),
    ("[design]\nmax_order = 2.5\n", "design.max_order: must be an integer"),
    ("[design]\ndisturbance_frequencies = [1.5, -2]\n", "design.disturbance_frequencies[1]"),
    ("[uncertainty]\nweight = { num = [1], den = [1, -1] }\n",
     "uncertainty.weight: weight must be stable"),
    ("[nonsense]\n", "nonsense: unknown key"),
    ("this is not toml", "config: invalid TOML"),
])
def test_bad_sections(tmp_path, capsys, section, msg):
    cfg = tmp_path / "bad.toml"
    cfg.write_text(PROCESS + section)
    assert main(["design", str(cfg), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert msg in err and not (tmp_path / "out").exists()


def test_missing_file_exit_2(tmp_path, capsys):
    assert main(["design", str(tmp_path / "nope.toml"), "--out", str(tmp_path / "o")]) == 2
    assert "config: cannot read" in capsys.readouterr().err


@pytest.mark.parametrize("old,new,msg", [
    pytest.param("K = [0.8, 1.2]", "K = [0.1, 2.0]", "uncertainty size",   # |Delta(0)| = 0.9
                 marks=pytest.mark.slow),                                      # > rs_target
    ("tau = [0.2, 0.4]", "tau = [0.2, 0.4]\n[design]\nnoise_gain = 0.5", "noise gain bound"),
])
def test_infeasible_exit_3(tmp_path, capsys, old, new, msg):
    cfg = tmp_path / "inf.toml"
    cfg.write_text(PROCESS.replace(old, new))
    out = tmp_path / "out"
    assert main(["design", str(cfg), "--out", str(out)]) == 3
    err = capsys.readouterr().err
    assert msg in err and "Traceback" not in err
    assert not out.exists()


def test_fixed_bandwidth_too_high_is_flagged_not_written(tmp_path, capsys):
    """A design deliberately made non-robust: certificates fail, exit 3, nothing written."""
    cfg = tmp_path / "fast.toml"
    cfg.write_text(PROCESS + "[design]\nbandwidth = 20.0\nnoise_gain = 1000.0\nmax_order = 12\n")
    out = tmp_path / "out"
    assert main(["design", str(cfg), "--out", str(out)]) == 3
    err = capsys.readouterr().err
    assert "certificates" in err
    assert not out.exists()


def test_console_script_runs_without_traceback(tmp_path):
    cfg = tmp_path / "bad.toml"
    cfg.write_text("[plant]\nmodel = \"1/(s**2 + 1)\"\n")
    r = subprocess.run([sys.executable, "-m", "dobsyn.cli", "design", str(cfg)],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "Traceback" not in r.stderr and "imaginary axis" in r.stderr


def test_user_weights_override(tmp_path):
    """A user W_S replaces the bandwidth search; a user W_T replaces the fit."""
    cfg = tmp_path / "w.toml"
    cfg.write_text(PROCESS + "[uncertainty]\nweight = { num = [0.5, 0.2], den = [0.25, 1.0] }\n"
                   "[design]\nperformance_weight = { num = [0.5, 0.2], den = [1.0, 0.0002] }\n")
    d = dobsyn.design(dobsyn.load_config(cfg))
    np.testing.assert_allclose(d.performance_weight.den[0][0], [1.0, 0.0002])
    np.testing.assert_allclose(d.uncertainty_weight.num[0][0], [0.5, 0.2])
    assert d.weight_fit is None
    assert d.passed, d.failures()


def test_plant_from_python_control_objects():
    import control
    p = dobsyn.DelayPlant.from_tf(control.ss(control.tf([-1.0, 2.0], [1.0, 3.0, 2.0])), 0.2)
    np.testing.assert_allclose(np.real(p.rhp_zeros), [2.0])
    assert p.delay == 0.2 and p.relative_degree == 1
