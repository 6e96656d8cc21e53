"""Design from measured frequency responses (issue 22): the measurements are the family.

The data are made in the tests (tests/servo_data.py, numpy alone) from known servo plants with a
lightly damped resonance that moves between positions, an RHP zero and a dead time, with 2 %
complex noise; every design is checked on the true plants by the independent verifier
(tests/reference.py), not by the code under test.
"""

from __future__ import annotations

import dataclasses
import io
import json
from contextlib import redirect_stderr, redirect_stdout

import control
import numpy as np
import pytest

import dobsyn
from dobsyn.cli import main
from dobsyn.config import load_config
from dobsyn.identification import identify_frd, measurement, read_frd
from dobsyn.identification.frequency import fit_frequency_model, vector_fit
from dobsyn.measured import measured_plant
from dobsyn.spec import Spec
from reference import verify
from servo_data import POSITIONS, TAU, Z, grid, measure, servo, servo_tf


def _run(argv):
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        rc = main(argv)
    return rc, out.getvalue(), err.getvalue()


def _write(path, w, h, kind="reim"):
    """A CSV as a servo analyzer writes it (rad/s re/im, or Hz with dB or linear magnitude)."""
    w, h = [float(x) for x in w], [complex(x) for x in h]
    if kind == "reim":
        rows = ["w,re,im"] + [f"{a!r},{b.real!r},{b.imag!r}" for a, b in zip(w, h, strict=False)]
    elif kind == "db":
        rows = ["f,mag_db,phase_deg,coh"] + [
            f"{a / (2 * np.pi)!r},{20 * float(np.log10(abs(b)))!r},"
            f"{float(np.degrees(np.angle(b)))!r},0.98"
            for a, b in zip(w, h, strict=False)]
    else:
        rows = ["f,mag,phase_deg"] + [
            f"{a / (2 * np.pi)!r},{abs(b)!r},{float(np.degrees(np.angle(b)))!r}"
            for a, b in zip(w, h, strict=False)]
    path.write_text("\n".join(rows) + "\n")
    return path


# ----------------------------------------------------------------- the fit
def test_vector_fit_returns_a_rational_response_it_is_given():
    w = np.logspace(-1, 2, 80)
    num, den = [2.0, -3.0, 40.0], np.polymul([1.0, 1.0], [1.0, 0.4, 16.0])
    h = np.polyval(num, 1j * w) / np.polyval(den, 1j * w)
    fn, fd = vector_fit(w, h, 3)
    assert np.allclose(fd, den, rtol=1e-6) and np.allclose(fn, num, rtol=1e-6)


def test_the_fit_finds_delay_rhp_zero_and_resonance_under_noise():
    w = grid()
    for (wr, zeta), h in zip(POSITIONS, measure(w, 0.02, seed=4), strict=True):
        f = fit_frequency_model([measurement(w, h)])
        zeros, poles = np.roots(f.num), np.roots(f.den)
        pair = poles[np.argmax(np.abs(poles.imag))]
        assert f.order == 3
        assert abs(f.delay - TAU) < 0.05 * TAU
        assert np.sum(zeros.real > 0) == 1 and abs(zeros[zeros.real > 0][0] - Z) < 0.05 * Z
        assert abs(abs(pair) - wr) < 0.005 * wr
        assert abs(-pair.real / abs(pair) - zeta) < 0.2 * zeta
        assert f.fit_percent[0] > 97.0


def test_the_readers_of_each_format_agree(tmp_path):
    w = grid()
    h = measure(w, 0.02, seed=2)[0]
    a = read_frd(_write(tmp_path / "a.csv", w, h, "reim"))
    b = read_frd(_write(tmp_path / "b.csv", w, h, "db"))
    c = read_frd(_write(tmp_path / "c.csv", w, h, "mag"))
    assert np.array_equal(a.h, h) and np.array_equal(a.w, w)
    for m in (b, c):
        assert np.allclose(m.w, w, rtol=1e-12) and np.allclose(m.h, h, rtol=1e-9)
    assert np.allclose(b.coherence, 0.98)


def test_a_measured_member_is_its_data_at_the_points_and_bounded_between():
    w = grid()
    h = measure(w, 0.02, seed=3)[1]
    f = fit_frequency_model([measurement(w, h)])
    m = measured_plant(f.num, f.den, f.delay, w, h)
    assert np.allclose(m.freqresp(w), h, rtol=1e-12)
    model = np.polyval(f.num, 1j * w) / np.polyval(f.den, 1j * w) * np.exp(-1j * w * f.delay)
    e = np.abs(h / model - 1)
    mid = np.sqrt(w[:-1] * w[1:])   # between-point bound: the larger neighboring residual
    fm = np.polyval(f.num, 1j * mid) / np.polyval(f.den, 1j * mid) * np.exp(-1j * mid * f.delay)
    assert np.allclose(m.response_radius(mid), np.maximum(e[:-1], e[1:]) * np.abs(fm))
    lin = measured_plant(f.num, f.den, f.delay, w, h, between="linear")
    assert np.allclose(lin.freqresp(w), h, rtol=1e-12) and not np.any(lin.response_radius(mid))


# ----------------------------------------------------------------- designs on the true plants
@pytest.fixture(scope="module")
def servo_designs():
    """The servo designed on its measurements, with and without the between-point rule."""
    w = grid()
    data = [(w, h) for h in measure(w, 0.02, seed=1)]
    return {between: dobsyn.design(Spec.from_frd(data, between=between, engine="convex"))
            for between in ("linear", "model")}


@pytest.mark.slow
def test_a_resonance_between_two_points_breaks_the_design_without_the_bound(servo_designs):
    """The resonances sit between measured points (tests/servo_data.py grid): interpolating
    the data alone misses their peaks, and the design is unstable on the true plant."""
    truth = [servo_tf(*p) for p in POSITIONS]
    with pytest.raises(AssertionError, match="Nyquist|worst"):
        verify(servo_designs["linear"].to_dict(), truth, rs_target=0.8, noise_bound=20.0)


@pytest.mark.slow
def test_with_the_bound_the_design_holds_on_every_true_plant(servo_designs):
    d = servo_designs["model"]
    doc = d.to_dict()
    out = verify(doc, [servo_tf(*p) for p in POSITIONS], rs_target=0.8, noise_bound=20.0,
                 n=400_000)
    assert out["family_worst_rs"] <= 0.8 and not out["unstable_members"]
    measured = doc["uncertainty"]["measured"]
    assert measured["between"] == "model" and "larger residual" in measured["rule"]
    assert len(measured["members"]) == 3 and d.passed
    # at every measured point the data itself, recomputed here from design.json alone
    q, p = doc["q"], doc["plant"]
    for m in measured["members"]:
        s = 1j * np.asarray(m["w"])
        h = np.asarray(m["re"]) + 1j * np.asarray(m["im"])
        pn = np.polyval(p["num"], s) / np.polyval(p["den"], s) * np.exp(-s * p["delay"])
        qd = np.polyval(q["num"], s) / np.polyval(q["den"], s) * np.exp(-s * p["delay"])
        assert np.max(np.abs((h / pn - 1) * qd)) <= 0.8 * (1 + 1e-6)
    # each true plant's peak is within the member's estimate plus its stated bound
    wd = np.geomspace(100.0, 2000.0, 200_000)
    qp = np.abs(d.qfilter.q_prime(wd))
    pn = d.plant.freqresp(wd)
    for (wr, zeta), m in zip(POSITIONS, d.spec.members, strict=True):
        est = np.abs(m.freqresp(wd) / pn - 1) * qp + m.response_radius(wd) / np.abs(pn) * qp
        true = np.abs(servo(wd, wr, zeta) / pn - 1) * qp
        assert np.max(true) <= 1.02 * np.max(est)


# ----------------------------------------------------------------- files, objects, design.json
@pytest.mark.slow
def test_files_and_frequency_response_objects_give_the_same_family(tmp_path):
    w = grid(points_per_decade=12)
    data = measure(w, 0.02, seed=5)
    files = [str(_write(tmp_path / f"pos{i}.csv", w, h)) for i, h in enumerate(data)]
    rc, text, err = _run(["identify", *files, "--out", str(tmp_path / "id")])
    assert rc == 0, err
    from_files = load_config(tmp_path / "id" / "identified.toml")
    from_objects = Spec.from_frd([control.frd(h, w) for h in data])
    assert from_files.fingerprint() == from_objects.fingerprint()
    a, b = (dobsyn.design(dataclasses.replace(s, design=dataclasses.replace(
        s.design, engine="fixed"))) for s in (from_files, from_objects))
    assert np.array_equal(a.q.num[0][0], b.q.num[0][0])
    assert np.array_equal(a.q.den[0][0], b.q.den[0][0])
    doc = json.loads((tmp_path / "id" / "identification.json").read_text())
    assert doc["kind"] == "frequency_response" and len(doc["measurements"]) == 3
    assert (tmp_path / "id" / "figures" / "identification_2.png").exists()
    ident = identify_frd([read_frd(f) for f in files])
    frame = ident.to_frame()
    assert list(frame.index) == files and frame["points"].tolist() == [w.size] * 3
    assert frame["nominal_fit_percent"].tolist() == list(ident.nominal.fit_percent)
    assert str(ident) == ident.summary()


@pytest.mark.slow   # in CI; the quick loop's budget (docs/development.md)
def test_a_design_json_keeps_the_measurements_it_was_made_from(tmp_path):
    w = grid(points_per_decade=12)
    for i, h in enumerate(measure(w, 0.02, seed=6)):
        _write(tmp_path / f"m{i}.csv", w, h, "db")
    cfg = tmp_path / "servo.toml"
    cfg.write_text("[plant]\n" + "".join(f'[[plant.frd]]\nfile = "m{i}.csv"\n' for i in range(3))
                   + "[design]\nengine = \"fixed\"\n[simulation]\nt_final = 0.2\ndt = 2e-5\n")
    rc, _, err = _run(["design", str(cfg), "--out", str(tmp_path / "o")])
    assert rc == 0, err
    for i in range(3):
        (tmp_path / f"m{i}.csv").unlink()   # design.json must stand alone now
    rc, _, err = _run(["export", str(tmp_path / "o"), "--ts", "1e-4", "--out",
                       str(tmp_path / "x")])
    assert rc == 0, err
    assert (tmp_path / "x" / "dob.c").exists()


# ----------------------------------------------------------------- bad data
def _bad_cases(w, h):
    yield "not increasing", "w,re,im\n" + "".join(
        f"{a},{b.real},{b.imag}\n" for a, b in zip(w[::-1], h, strict=False)), "increase"
    yield "not positive", "w,re,im\n" + "".join(
        f"{a - w[3]},{b.real},{b.imag}\n" for a, b in zip(w, h, strict=False)), "positive"
    rows = [f"{a},{'nan' if k == 5 else b.real},{b.imag}\n"
            for k, (a, b) in enumerate(zip(w, h, strict=True))]
    yield "nan", "w,re,im\n" + "".join(rows), "not finite"
    yield "one point", f"w,re,im\n{w[0]},{h[0].real},{h[0].imag}\n", "at least"
    yield "text", "w,re,im\n1,x,2\n", "not a number"
    yield "no response", "w,gain\n1,2\n", "needs columns"


def test_bad_data_exit_2_naming_the_file_and_nothing_is_written(tmp_path):
    w = grid(points_per_decade=10)
    h = measure(w, 0.0)[0]
    for name, text, words in _bad_cases(w, h):
        f = tmp_path / f"{name.replace(' ', '_')}.csv"
        f.write_text(text)
        rc, _, err = _run(["identify", str(f), "--out", str(tmp_path / "o")])
        lines = err.strip().splitlines()
        assert rc == 2 and len(lines) == 1 and str(f) in lines[0] and words in lines[0], (name,
                                                                                          err)
    good = _write(tmp_path / "good.csv", w, h)
    far = _write(tmp_path / "far.csv", w * 1e4, h)
    flipped = _write(tmp_path / "flipped.csv", w, -h)
    louder = _write(tmp_path / "louder.csv", w, 100 * h)
    for other, words in ((far, "overlap"), (flipped, "phase"), (louder, "gain")):
        rc, _, err = _run(["identify", str(good), str(other), "--out", str(tmp_path / "o")])
        assert rc == 2 and str(other) in err and words in err, err
    assert not (tmp_path / "o").exists()


def test_bad_frd_tables_in_a_configuration_exit_2_naming_the_field(tmp_path):
    cases = {
        '[[plant.frd]]\nw = [1.0, 2.0]\nre = [1.0]\nim = [0.0, 0.0]\n': "plant.frd[0].im",
        '[[plant.frd]]\nre = [1.0]\nim = [0.0]\n': "plant.frd[0]",
        '[[plant.frd]]\nfile = "none.csv"\n': "none.csv",
        '[[plant.frd]]\nw = [1.0]\nre = [1.0]\nim = [0.0]\nbogus = 1\n': "plant.frd[0].bogus",
        '[uncertainty]\nbetween = "spline"\n[[plant.frd]]\nfile = "x.csv"\n':
            "uncertainty.between",
    }
    for body, field in cases.items():
        cfg = tmp_path / "c.toml"
        cfg.write_text("[plant]\n" + body if not body.startswith("[uncertainty]")
                       else body.replace("[[plant.frd]]", "[plant]\n[[plant.frd]]"))
        rc, _, err = _run(["design", str(cfg), "--out", str(tmp_path / "o")])
        assert rc == 2 and field in err and len(err.strip().splitlines()) == 1, (body, err)


def test_identify_frd_refuses_measurements_of_other_plants():
    w = grid(points_per_decade=10)
    h = measure(w, 0.0)[0]
    with pytest.raises(dobsyn.InputError, match="phase"):
        identify_frd([measurement(w, h, name="a"), measurement(w, -h, name="b")])


# ----------------------------------------------------------------- an integrating plant

#: a motor's position measured at three loads: K e^{-tau s}/(s (T s + 1)), true values
MOTOR_LOADS = ((1.0, 2.0, 0.3), (1.3, 2.4, 0.33), (0.8, 1.7, 0.28))


def _motor_measurements(noise: float = 0.01):
    """The motor's responses at 60 points, 0.03-30 rad/s, with 1 % complex noise (seeded)."""
    rng = np.random.default_rng(3)
    w = np.logspace(-1.5, 1.5, 60)
    s = 1j * w
    return [measurement(w, k * np.exp(-tau * s) / (s * (t * s + 1)) * (
        1 + noise * (rng.standard_normal(w.size) + 1j * rng.standard_normal(w.size))),
        name=f"load {i}") for i, (k, t, tau) in enumerate(MOTOR_LOADS)]


def test_an_integrating_plant_is_fitted_with_its_integrator_when_said():
    """Said (integrators = 1): each load's model has one pole at the origin, its delay and
    lag within 5 % of the truth and a fit above 95 %; not said, the fits are poor and the
    summary names the likely cause (the low end falls 20 dB a decade at -90 degrees)."""
    ms = _motor_measurements()
    plain = identify_frd(ms)
    assert min(f.fit_percent[0] for f in plain.fits) < 90
    assert "integrators = 1" in plain.summary()
    ident = identify_frd(ms, integrators=1)
    assert "integrators" not in ident.summary().split("\n", 1)[1]
    for f, (k, t, tau) in zip(ident.fits, MOTOR_LOADS, strict=True):
        assert f.integrators == 1 and f.den[-1] == 0.0 and f.fit_percent[0] > 95
        lag = np.roots(f.den[:-1])
        assert lag.size == 1 and lag[0] == pytest.approx(-1 / t, rel=0.05)
        assert f.delay == pytest.approx(tau, rel=0.05)
        assert f.num[-1] / f.den[-2] == pytest.approx(k, rel=0.05)   # the rate gain
    assert ident.members[0].integrators == 1 and ident.nominal.order == 2
    assert "integrators = 1" in ident.to_toml()


@pytest.mark.slow   # a default design; in CI
def test_a_design_from_an_integrating_plants_measurements_holds_on_the_true_plants():
    """Designed from the three measurements (integrators = 1): on each true plant the test's
    own exact-delay Nyquist is stable and Q(0) = 1 (tests/reference.py), and the test's own
    RK4 of the loop returns a step load's error to rest (no offset: the interpolation at the
    origin, Eq. 28, holds for members whose gain, lag and delay all differ)."""
    from reference import rk4_dob

    d = dobsyn.design(Spec.from_frd(_motor_measurements(), integrators=1))
    assert d.passed and d.plant.integrators == 1
    true = [([k], [t, 1.0, 0.0], tau) for k, t, tau in MOTOR_LOADS]
    out = verify(d.to_dict(), true, rs_target=0.8)
    assert not out["unstable_members"] and out["family_worst_rs"] <= 0.8
    q, qp = d.qfilter.q, d.qfilter.q_over_pn
    for num, den, tau in true:
        t, y, _ = rk4_dob((num, den, tau), ((q.num[0][0], q.den[0][0]), d.plant.delay),
                          (qp.num[0][0], qp.den[0][0]), lambda t: 1.0 if t >= 0 else 0.0,
                          lambda t: 0.0, 80.0, 0.005)
        peak = np.max(np.abs(y))
        assert peak > 0.1 and np.max(np.abs(y[t > 70.0])) <= 1e-3 * peak


def test_integrators_in_a_configuration_are_checked(tmp_path):
    """``[plant] integrators`` with inline measurements reads them as integrating; refused
    (exit 2, one line naming the field): without measurements, beside a member model that
    has no pole at the origin, out of range; ``--integrators`` on a step test."""
    m = _motor_measurements()[0]
    inline = (f"[[plant.frd]]\nw = {[float(x) for x in m.w]!r}\n"
              f"re = {[float(x) for x in m.h.real]!r}\nim = {[float(x) for x in m.h.imag]!r}\n")
    cfg = tmp_path / "c.toml"
    cfg.write_text("[plant]\nintegrators = 1\n" + inline)
    assert load_config(cfg).family().nominal.integrators == 1
    cases = {"[plant]\nnum = [1.0]\nden = [1.0, 1.0]\nintegrators = 1\n": "plant.integrators",
             "[plant]\nintegrators = 1\n" + inline + "num = [1.0]\nden = [2.0, 1.0]\n":
                 "plant.frd[0].den",
             "[plant]\nintegrators = 3\n" + inline: "plant.integrators"}
    for body, field in cases.items():
        cfg.write_text(body)
        rc, _, err = _run(["design", str(cfg), "--out", str(tmp_path / "o")])
        assert rc == 2 and field in err and len(err.strip().splitlines()) == 1, (body, err)
    step = tmp_path / "step.csv"
    step.write_text("t,u,y\n" + "".join(f"{k * 0.1!r},{float(k >= 10)!r},{0.01 * k!r}\n"
                                          for k in range(50)))
    rc, _, err = _run(["identify", str(step), "--integrators", "1", "--out",
                       str(tmp_path / "i")])
    assert rc == 2 and "--integrators" in err and not (tmp_path / "i").exists()
