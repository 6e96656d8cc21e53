"""Identification from step tests (issue 21): the exact response, the fit of each structure,
calibrated intervals, the structure chosen, residual tests, the family widened, the CLI and
every kind of bad record.  Records are simulated by tests/records.py (scipy, not dobsyn)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dobsyn.cli import main
from dobsyn.config import load_config, loads_config
from dobsyn.errors import InputError
from dobsyn.identification import experiment, identify
from dobsyn.identification.diagnostics import residual_tests
from dobsyn.identification.fit import fit_structure
from dobsyn.identification.response import response
from dobsyn.identification.structures import STRUCTURES
from dobsyn.identification.uncertainty import CONTAIN_FRACTION, box_corners, containment
from records import noisy, simulate_record, tf_of

#: true plants, one per structure; delays fractional in the record's sample time (0.1)
TRUTHS = {
    "p1d": {"K": 2.0, "T": 3.0, "tau": 0.45},
    "p2d_complex": {"K": 1.0, "T": 2.0, "zeta": 0.5, "tau": 1.25},
    "p2d_real": {"K": -0.8, "T": 1.5, "zeta": 1.6, "tau": 0.35},
    "p2dz_rhp": {"K": 1.5, "T": 1.2, "zeta": 0.8, "Tz": -0.7, "tau": 0.85},
    "p2dz_overshoot": {"K": 1.0, "T": 1.0, "zeta": 0.9, "Tz": 2.5, "tau": 0.55},
}


def _record(case, noise=0.01, seed=0, t_end=30.0, dt=0.1, y0=4.0):
    structure = case.split("_")[0]
    num, den = tf_of(structure, TRUTHS[case])
    t = np.arange(0.0, t_end, dt)
    u = 10.0 + np.where(t >= 1.0, 1.0, 0.0)
    return structure, t, u, noisy(simulate_record(num, den, TRUTHS[case]["tau"], t, u), noise,
                                  seed, y0)


def reads_back(r) -> None:
    """``identified.toml`` is a configuration dobsyn reads, of the identified family: the
    nominal values, the intervals or each explicit member as the identification gave them
    (the reader is dobsyn's own; what is compared is the identification's numbers)."""
    spec = loads_config(r.to_toml())
    assert {k: spec.nominal[k] for k in r.nominal.params} == r.nominal.params
    if r.family:   # the same transfer functions (the reader scales the denominator monic)
        s = 1j * np.geomspace(1e-2, 1e2, 50)
        def h(m):
            return np.polyval(m.num, s) / np.polyval(m.den, s)
        assert len(spec.members) == len(r.family)
        for read, made in zip(spec.members, r.family, strict=True):
            assert read.delay == made.delay
            assert np.allclose(h(read), h(made), rtol=1e-12, atol=0)
    else:
        assert {k: tuple(v) for k, v in spec.uncertain.items()} == \
            {k: tuple(v) for k, v in r.intervals().items()}


# --- the exact response ------------------------------------------------------------------

@pytest.mark.parametrize("hold", ["zoh", "foh"])
@pytest.mark.parametrize("tau", [0.0, 0.3, 0.35, 1.234])
def test_response_is_the_exact_delayed_response(hold, tau):
    """Against scipy on a grid 500 times finer (the delay a whole fine step): a plant with
    an RHP zero, a staircase input, fractional and whole-sample delays."""
    num, den = [-0.5, 1.0], [2.0, 3.0, 1.0]
    t = np.arange(0.0, 20.0, 0.1)
    u = np.where(t >= 1.0, 1.0, 0.0) - 0.5 * (t >= 6.0) + 0.25 * np.sin(t) * (t >= 12.0)
    ref = simulate_record(num, den, tau, t, u, hold, fine=500)
    got = response(np.array(num), np.array(den), tau, t, u - u[0], hold)
    # the reference's own roundoff over 10^5 fine steps is ~1e-8; a delay rounded to a
    # sample, or the wrong hold, is off by ~1e-2
    assert np.max(np.abs(got - ref)) < 1e-7


def test_response_on_a_nonuniform_grid():
    """Samples at irregular instants, the input held between them: against the exact
    first-order solution written out segment by segment."""
    rng = np.random.default_rng(3)
    t = np.sort(np.concatenate([[0.0], rng.uniform(0.0, 10.0, 120)]))
    u = np.where(t >= 2.0, 1.0, 0.0) + np.where(t >= 5.0, 0.5, 0.0)
    tau, a = 0.37, 1.3
    got = response(np.array([a]), np.array([1.0, a]), tau, t, u)
    # x' = a (v(t - tau) - x): the input switches at t_j + tau
    ref = np.zeros_like(t)
    for i, ti in enumerate(t):
        x, s = 0.0, 0.0
        for j in range(t.size):
            start = t[j] + tau
            end = min(t[j + 1] + tau if j + 1 < t.size else np.inf, ti)
            if start >= ti:
                break
            x = u[j] + (x - u[j]) * np.exp(-a * (end - max(start, s)))
            s = end
        ref[i] = x
    assert np.max(np.abs(got - ref)) < 1e-12


# --- recovery, calibration, structure choice ---------------------------------------------

@pytest.mark.parametrize("noise", [0.005, 0.05])
@pytest.mark.parametrize("case", list(TRUTHS))
def test_each_structure_is_recovered(case, noise):
    structure, t, u, y = _record(case, noise)
    r = identify((t, u, y), structure=structure)
    assert r.structure.name == structure
    for k, v in TRUTHS[case].items():
        est, hw = r.nominal.params[k], r.nominal.half_width[k]
        assert abs(est - v) <= 2.5 * hw, (k, est, v, hw)   # inside ~99.9 %
        if noise == 0.005:
            assert abs(est - v) <= 0.03 * max(abs(v), 0.3), (k, est, v)
    assert abs(r.nominal.offsets[0] - 4.0) < 10 * noise * abs(TRUTHS[case]["K"])
    reads_back(r)


@pytest.mark.slow
@pytest.mark.parametrize("case", ["p1d", "p2dz_rhp"])
def test_intervals_are_calibrated(case):
    """Over 50 noise realizations the 95 % intervals hold the true values 90-99 % of the time
    (pooled over the parameters; each parameter at least 85 %, the binomial spread of 50
    draws): calibrated, not merely wide."""
    structure = case.split("_")[0]
    hits = dict.fromkeys(TRUTHS[case], 0)
    n = 50
    for seed in range(n):
        _, t, u, y = _record(case, 0.02, seed=100 + seed, t_end=20.0)
        fit = fit_structure(STRUCTURES[structure], [experiment(t, u, y)])
        for k, v in TRUTHS[case].items():
            lo, hi = fit.interval(k)
            hits[k] += lo <= v <= hi
    coverage = {k: h / n for k, h in hits.items()}
    assert 0.90 <= sum(hits.values()) / (n * len(hits)) <= 0.99, coverage
    assert all(c >= 0.85 for c in coverage.values()), coverage


@pytest.mark.parametrize("case", list(TRUTHS))
def test_auto_chooses_the_true_structure(case):
    structure, t, u, y = _record(case, 0.005)
    r = identify((t, u, y))
    assert r.structure.name == structure, r.reason
    assert [c["structure"] for c in r.candidates] == ["p1d", "p2d", "p2dz"]
    assert r.tests[0].passed and r.widening == 1.0


def test_a_zero_the_data_does_not_show_gives_the_simpler_structure():
    _, t, u, y = _record("p2d_complex", 0.02)
    r = identify((t, u, y), structure="p2dz")
    assert r.structure.name == "p2d"
    assert "p2dz dropped" in r.reason


def test_a_drift_is_fitted_on_request_and_flagged_otherwise():
    case = "p1d"
    num, den = tf_of("p1d", TRUTHS[case])
    t = np.arange(0.0, 30.0, 0.1)
    u = np.where(t >= 1.0, 1.0, 0.0)
    y = noisy(simulate_record(num, den, 0.45, t, u), 0.01, 1, y0=1.0, drift=0.02, t=t)
    r = identify((t, u, y), structure="p1d", drift=True)
    assert abs(r.nominal.drifts[0] - 0.02) < 0.002
    assert abs(r.nominal.params["K"] - 2.0) < 0.05
    assert r.tests[0].passed
    assert not identify((t, u, y), structure="p1d").tests[0].passed


# --- residual tests and the family -------------------------------------------------------

def test_residual_tests_pass_white_noise_and_flag_a_structure_that_does_not_fit():
    rng = np.random.default_rng(0)
    u = np.where(np.arange(500) >= 50, 1.0, 0.0)
    assert residual_tests(rng.standard_normal(500), u).passed
    ar = np.zeros(500)
    for k in range(1, 500):
        ar[k] = 0.8 * ar[k - 1] + rng.standard_normal()
    assert not residual_tests(ar, u).white
    assert not residual_tests(rng.standard_normal(500) + 0.5 * u, u).independent


def _high_order_record(noise=0.01, seed=0):
    """A seventh-order plant with an inverse response and a dead time."""
    num = np.polymul([-0.3, 1.0], [0.08, 1.0])
    den = np.polymul(np.polymul(np.polymul([2.0, 1.0], [1.0, 1.0]),
                                np.polymul([0.4, 1.0], [0.2, 1.0])),
                     np.polymul(np.polymul([0.05, 1.0], [0.05, 1.0]), [0.05, 1.0]))
    t = np.arange(0.0, 30.0, 0.05)
    u = np.where(t >= 1.0, 1.0, 0.0)
    return (num, den, 0.5), (t, u, noisy(simulate_record(num, den, 0.5, t, u), noise, seed))


def test_a_structure_that_does_not_fit_is_flagged_and_the_better_fits_join_its_family():
    _, rec = _high_order_record()
    r = identify(rec, structure="p1d")
    assert not r.tests[0].passed
    assert "p2dz" in r.richer and "join the family" in r.reason and "--structure" in r.reason
    assert r.containment >= CONTAIN_FRACTION
    assert any("(p2dz)" in m.origin for m in r.family)
    assert "[plant.uncertain]" not in r.to_toml()
    reads_back(r)
    # the p1d box alone does not contain the record: the richer members were needed
    e = r.experiments[0]
    assert containment(box_corners(r.nominal, 1.0), e, r.nominal.offsets[0], 0.0) \
        < CONTAIN_FRACTION


def test_a_validation_record_the_family_misses_widens_it():
    """Fitted at one load, validated at another whose gain is 8 % higher: the intervals are
    widened until the validation record lies inside the family."""
    t = np.arange(0.0, 25.0, 0.1)
    u = np.where(t >= 1.0, 1.0, 0.0)
    fit = (t, u, noisy(simulate_record([1.0], [2.0, 1.0], 0.4, t, u), 0.01, 0))
    val = (t, u, noisy(simulate_record([1.08], [2.0, 1.0], 0.4, t, u), 0.01, 1))
    r = identify(fit, structure="p1d", validation=[val])
    assert r.tests[0].passed and r.widening > 1.0 and "widened" in r.reason
    assert r.containment >= CONTAIN_FRACTION
    assert r.intervals()["K"][1] >= 1.06
    plain = identify(fit, structure="p1d")
    assert plain.widening == 1.0 and plain.intervals()["K"][1] < 1.03


def test_several_records_give_one_member_each():
    recs, truths = [], [(1.0, 0.4), (1.3, 0.5), (0.8, 0.6)]
    t = np.arange(0.0, 25.0, 0.1)
    u = np.where(t >= 1.0, 1.0, 0.0)
    for i, (k, tau) in enumerate(truths):
        recs.append((t, u, noisy(simulate_record([k], [2.0, 1.0], tau, t, u), 0.01, i)))
    r = identify(recs, structure="p1d")
    fits = [(f.params["K"], f.params["tau"]) for f in r.fits]
    assert np.allclose(fits, truths, atol=0.03)
    assert len(r.family) == 3 * 7
    assert min(f[0] for f in fits) < r.nominal.params["K"] < max(f[0] for f in fits)
    text = r.to_toml()
    assert text.count("[[plant.members]]") == 21 and "[plant.uncertain]" not in text
    reads_back(r)


# --- the CLI and bad records -------------------------------------------------------------

def _write(path, t, u, y, header="t,u,y"):
    np.savetxt(path, np.column_stack([t, u, y]), delimiter=",", header=header, comments="")
    return str(path)


def test_cli_writes_a_configuration_dobsyn_design_reads(tmp_path, capsys):
    _, t, u, y = _record("p2dz_rhp", 0.01)
    f = _write(tmp_path / "step.csv", t, u, y, header="time,valve,level")
    out = tmp_path / "id"
    assert main(["identify", f, "--columns", "time,valve,level", "--out", str(out)]) == 0
    assert "p2dz" in capsys.readouterr().out
    spec = load_config(out / "identified.toml")
    assert abs(spec.nominal["Tz"] - (-0.7)) < 0.05
    assert set(spec.uncertain) == {"K", "T", "zeta", "Tz", "tau"}
    doc = json.loads((out / "identification.json").read_text())
    assert doc["structure"] == "p2dz" and doc["records"][0]["residual_tests"]["white"]
    assert (out / "figures" / "identification_0.png").stat().st_size > 10_000
    text = (out / "identified.toml").read_text()
    assert "95% interval" in text and "u0 = 10" in text


def _bad_cases(tmp_path):
    t = np.arange(0.0, 20.0, 0.1)
    u = np.where(t >= 1.0, 1.0, 0.0)
    y = noisy(simulate_record([1.0], [2.0, 1.0], 0.3, t, u), 0.01, 0)
    cases = {}
    yn = y.copy()
    yn[5:40] = np.nan   # a historian gap across the step: no piece holds it
    cases["gap"] = (_write(tmp_path / "gap.csv", t, u, yn), "none can be identified")
    ui = u.copy()
    ui[5] = np.inf
    cases["inf"] = (_write(tmp_path / "inf.csv", t, ui, y), "column u: sample 6 is inf")
    tb = t.copy()
    tb[40] = tb[38]
    cases["time"] = (_write(tmp_path / "time.csv", tb, u, y), "column t: time goes back at "
                     "row 42 (3.9 then 3.8)")
    cases["few"] = (_write(tmp_path / "few.csv", t[:10], u[:10], y[:10]), "10 samples")
    cases["flat"] = (_write(tmp_path / "flat.csv", t, np.ones_like(t), y),
                     "column u: the input never moves")
    small = noisy(simulate_record([1.0], [2.0, 1.0], 0.3, t, 0.001 * u), 0.0, 0) + \
        0.05 * np.random.default_rng(1).standard_normal(t.size)
    cases["small"] = (_write(tmp_path / "small.csv", t, u, small), "too small against the noise")
    clipped = np.minimum(y, 0.8)
    cases["clipped"] = (_write(tmp_path / "clip.csv", t, u, clipped), "clipped or saturated")
    (tmp_path / "text.csv").write_text("t,u,y\n0,0,0\n0.1,abc,0\n")
    cases["text"] = (str(tmp_path / "text.csv"), "column u: row 3: 'abc' is not a number")
    cases["missing"] = (str(tmp_path / "nope.csv"), "cannot read")
    return cases


def test_every_bad_record_is_one_line_and_exit_2(tmp_path, capsys):
    for name, (path, words) in _bad_cases(tmp_path).items():
        out = tmp_path / f"out_{name}"
        assert main(["identify", path, "--out", str(out)]) == 2, name
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and words in err and path in err, (name, err)
        assert not out.exists(), name


def test_records_that_cannot_be_one_process(tmp_path, capsys):
    t = np.arange(0.0, 20.0, 0.1)
    u = np.where(t >= 1.0, 1.0, 0.0)
    a = _write(tmp_path / "a.csv", t, u, noisy(simulate_record([1.0], [2.0, 1.0], 0.3, t, u),
                                                0.01, 0))
    b = _write(tmp_path / "b.csv", t, u, noisy(simulate_record([-1.0], [2.0, 1.0], 0.3, t, u),
                                                0.01, 1))
    assert main(["identify", a, b, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "b.csv" in err and "opposite sign" in err
    assert not (tmp_path / "o").exists()


def test_bootstrap_intervals_on_request(tmp_path):
    """Residual bootstrap: reproducible for a seed, of the Gauss-Newton intervals' size on a
    well-posed fit (within a factor 2), named in identified.toml; bad counts refused."""
    _, t, u, y = _record("p1d", 0.02)
    gn = identify((t, u, y), structure="p1d")
    b1 = identify((t, u, y), structure="p1d", bootstrap=30, seed=4)
    b2 = identify((t, u, y), structure="p1d", bootstrap=30, seed=4)
    assert b1.nominal.half_width == b2.nominal.half_width
    assert b1.nominal.params == gn.nominal.params
    for k, h in gn.nominal.half_width.items():
        assert 0.5 < b1.nominal.half_width[k] / h < 2.0, k
    assert "bootstrap, 30 resamples" in b1.to_toml()
    for bad in (-1, 1):
        with pytest.raises(InputError, match="bootstrap"):
            identify((t, u, y), structure="p1d", bootstrap=bad)


def test_an_identification_as_a_frame():
    _, t, u, y = _record("p1d", 0.01)
    r = identify((t, u, y), structure="p1d")
    f = r.to_frame()
    assert list(f.index) == list(r.nominal.params)
    for k, (lo, hi) in r.intervals().items():
        assert (f.loc[k, "value"], f.loc[k, "lower"], f.loc[k, "upper"]) == \
            (r.nominal.params[k], lo, hi)
    assert str(r) == r.summary()


def test_python_input_forms_agree():
    _, t, u, y = _record("p1d", 0.01)
    a = identify((t, u, y), structure="p1d").nominal.params
    b = identify({"t": t, "u": u, "y": y}, structure="p1d").nominal.params
    c = identify([experiment(t, u, y)], structure="p1d").nominal.params
    assert a == b == c
    with pytest.raises(InputError, match="structure"):
        identify((t, u, y), structure="p9")


def _level_record(k: float, lag: float, tau: float, dt: float = 1.0, n: int = 301,
                  seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A bump test on a level: ``K e^{-tau s}/(s (lag s + 1))`` (``K/s`` when lag is 0), a
    pulse on the valve, exact ZOH by scipy (not dobsyn's response), the delay a whole number
    of samples, seeded noise on a level of 50."""
    import scipy.signal
    t = np.arange(n) * dt
    u = np.where((t >= 20) & (t < 80), 10.0, 0.0)
    den = [lag, 1.0, 0.0] if lag else [1.0, 0.0]
    a, b, c, d, _ = scipy.signal.cont2discrete(scipy.signal.tf2ss([k], den), dt, "zoh")
    x, y = np.zeros(a.shape[0]), np.zeros(n)
    ud = np.concatenate([np.zeros(int(round(tau / dt))), u])[:n]
    for i in range(n):
        y[i] = (c @ x)[0] + d[0, 0] * ud[i]
        x = a @ x + b[:, 0] * ud[i]
    return t, u, y + 50.0 + np.random.default_rng(seed).normal(0.0, 0.02, n)


@pytest.mark.parametrize("structure, truth", [
    ("p1di", {"K": 0.05, "T": 8.0, "tau": 5.0}), ("p0di", {"K": 0.05, "tau": 5.0})])
def test_an_integrating_bump_test_is_identified_when_its_structure_is_named(structure, truth):
    """Issue 39 item 6: a record that ramps while the valve is open and never settles back
    (a level) is fitted by ``K e^{-tau s}/(s (T s + 1))`` or ``K e^{-tau s}/s``, the truth
    inside each 95 % interval; its configuration reads back with the integrator kept in every
    member of the family."""
    t, u, y = _level_record(truth["K"], truth.get("T", 0.0), truth["tau"])
    ident = identify(experiment(t, u, y), structure=structure)
    assert ident.structure.integrating and ident.structure.name == structure
    for name, value in truth.items():
        lo, hi = ident.intervals()[name]
        assert lo <= value <= hi, (name, value, lo, hi)
        assert abs(ident.nominal.params[name] / value - 1) < 0.02, (name, ident.nominal.params)
    assert "integrating process" in ident.summary()
    family = loads_config(ident.to_toml()).family()
    assert {m.integrators for m in family.members()} == {1}


def test_the_cli_offers_every_structure_identify_takes(capsys):
    from dobsyn.identification.identify import STRUCTURE_CHOICES
    assert main(["identify", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "{" + ",".join(STRUCTURE_CHOICES) + "}" in text
