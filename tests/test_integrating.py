"""Integrating plants (issue 39): the interpolation at the origin (docs/method.md Eq. 28, 34,
35) checked against closed forms and the tests' own simulations, a filter made without it
flagged, and the exported DOB run in a loop written here."""

import dataclasses
import json
import math

import control
import numpy as np
import pytest

import dobsyn
from dobsyn.cli import main
from dobsyn.designfile import read_design
from dobsyn.digital.discretization import zoh_sampler
from dobsyn.digital.realization import roundoff
from dobsyn.digital.sampled import certify_sampled
from dobsyn.errors import InputError
from dobsyn.loop import QFilter
from dobsyn.lti import rolloff_filter
from dobsyn.synthesis.fixed import fixed_form
from reference import rk4_dob, zoh_delay_plant

LEVEL = "[plant]\nmodel = \"K/s\"\ndelay = \"tau\"\n[plant.nominal]\nK = 0.2\ntau = 5.0\n" \
        "[plant.uncertain]\nK = [0.18, 0.22]\ntau = [4.5, 5.5]\n"
MOTOR = "[plant]\nmodel = \"K/(s*(T*s + 1))\"\ndelay = \"tau\"\n[plant.nominal]\nK = 1.0\n" \
        "T = 1.0\ntau = 0.5\n[plant.uncertain]\nK = [0.9, 1.1]\nT = [0.9, 1.1]\n" \
        "tau = [0.45, 0.55]\n"
POSITION = "[plant]\nmodel = \"K/s^2\"\ndelay = \"tau\"\n[plant.nominal]\nK = 1.0\ntau = 0.2\n" \
    "[plant.uncertain]\nK = [0.9, 1.1]\ntau = [0.18, 0.22]\n"


def _integrator(k: float, tau: float) -> dobsyn.DelayPlant:
    return dobsyn.DelayPlant.from_tf(control.tf([k], [1.0, 0.0]), tau)


def _load_response(plant, qf, t_final, h=0.01):
    """The test's own RK4 of the continuous DOB loop under a unit step load at t = 0."""
    q, qp = qf.q, qf.q_over_pn
    return rk4_dob((plant.num, plant.den, plant.delay),
                   ((q.num[0][0], q.den[0][0]), plant.delay),
                   (qp.num[0][0], qp.den[0][0]), lambda t: 1.0 if t >= 0 else 0.0,
                   lambda t: 0.0, t_final, h)


def test_the_fixed_form_on_an_integrator_is_the_zhong_filter():
    """``Q = ((2 lam + tau) s + 1)/(lam s + 1)^2`` for ``K e^{-tau s}/s`` (Zhong and
    Normey-Rico 2002), written out by hand."""
    p = _integrator(0.2, 5.0)
    q = fixed_form(p, 2.0, [p]).qfilter.q
    num, den = np.trim_zeros(q.num[0][0], "f"), q.den[0][0]
    np.testing.assert_allclose(num / den[0], np.array([9.0, 1.0]) / 4.0, rtol=1e-12)
    np.testing.assert_allclose(den / den[0], [1.0, 1.0, 0.25], rtol=1e-12)


@pytest.mark.parametrize("lam", [0.3, 1.0])
def test_the_zhong_load_integral_is_the_closed_form(lam):
    """``int y dt = K (L^2/2 + 2 lam L + lam^2)`` for a unit step load (the ``s -> 0`` limit of
    ``P (1 - Q e^{-Ls})/s``), and the output returns to 0: measured on the test's own RK4."""
    k, tau = 0.5, 1.0
    p = _integrator(k, tau)
    qf = fixed_form(p, lam, [p]).qfilter
    runs = [_load_response(p, qf, 40.0 + 40 * lam, h) for h in (0.01, 0.005)]
    # the reference interpolates the delay line linearly (O(h^2)): Richardson on two steps
    def extrapolated(f):
        return (4 * f(*runs[1][:2]) - f(*runs[0][:2])) / 3
    peak = float(np.max(np.abs(runs[1][1])))
    assert abs(extrapolated(lambda t, y: y[-1])) < 1e-6 * peak
    integral = extrapolated(lambda t, y: float(np.sum(0.5 * (y[1:] + y[:-1])) * (t[1] - t[0])))
    assert integral == pytest.approx(k * (tau ** 2 / 2 + 2 * lam * tau + lam ** 2), rel=1e-5)


def test_a_q_without_the_interpolation_is_flagged_and_leaves_the_offset():
    """``Q = 1/(lam s + 1)`` on ``K e^{-tau s}/s`` misses ``Q'(0) = tau``: the certificates say
    so, and the test's own loop settles at ``K (lam + tau)``, the limit of
    ``K (1 - Q e^{-tau s})/s`` at 0."""
    k, tau, lam = 0.5, 1.0, 0.5
    p = _integrator(k, tau)
    bad = QFilter.from_structure(p, rolloff_filter(lam, 1), control.tf([1.0], [1.0]))
    spec = dobsyn.Spec.from_tf(p.tf, tau)
    fails = dobsyn.certify(bad, spec.family(), None, [p]).failures()
    assert any("interpolation at the plant's integrators" in f for f in fails), fails
    good = fixed_form(p, lam, [p]).qfilter
    assert dobsyn.certify(good, spec.family(), None, [p]).failures() == []
    _, y, _ = _load_response(p, bad, 40.0)
    assert y[-1] == pytest.approx(k * (lam + tau), rel=1e-4)


def test_a_member_must_keep_the_integrators():
    text = LEVEL.split("[plant.uncertain]")[0] + \
        "[[plant.members]]\nnum = [0.2]\nden = [10.0, 1.0]\ndelay = 5.0\n"
    with pytest.raises(InputError, match=r"plant.members\[0\].*pole\(s\) at the origin"):
        dobsyn.loads_config(text).family().members()


def _closed_loop(dob, member, ts, t_final):
    """The exported DOB against the member sampled exactly (ZOH, delay buffer), unit step load
    at t = ts: the output at every sample."""
    phi, ga, gb, c, m = zoh_delay_plant((member.num, member.den, member.delay), ts)
    n = int(round(t_final / ts))
    x, v, y = np.zeros(phi.shape[0]), np.zeros(n + m + 2), np.zeros(n)
    dob.reset()
    for k in range(n):
        y[k] = float(c @ x)
        v[k + m + 1] = dob.step(y[k], 0.0) + (1.0 if k >= 1 else 0.0)
        x = phi @ x + ga * v[k] + gb * v[k + 1]   # u[k-m-1], u[k-m] shifted by m + 1
    return y


@pytest.mark.slow
@pytest.mark.parametrize("text, settle, single", [(LEVEL, 600.0, True), (MOTOR, 120.0, True),
                                                  (POSITION, 30.0, False)])
def test_the_exported_dob_of_an_integrating_plant_settles_on_every_corner(text, settle, single,
                                                                          tmp_path, capsys):
    """A level, a motor's position and a force-driven position (two integrators): design,
    compare, report and export at defaults (exit 0; the first two in single precision too); the
    DOB exported at the proposed Ts, run by the test on each corner of the +-10 % family, stays
    bounded and returns to 0 after the step load (no offset). Without the stable realisation's
    FIR, or as Fig. 1's two filters without the sampled correction (Eq. 35), the same loop
    keeps an offset and the sampled certificates say so."""
    cfg = tmp_path / "plant.toml"
    cfg.write_text(text)
    out = tmp_path / "out"
    for cmd in (["design", str(cfg), "--report"], ["compare", str(cfg)],
                ["export", str(out / "design.json")]):
        assert main([cmd[0], *cmd[1:], "--out", str(out)]) == 0, capsys.readouterr().err
    capsys.readouterr()
    comparison = json.loads((out / "comparison.json").read_text())
    rows = {r["name"]: r for r in comparison["methods"]}
    assert rows["conventional_dob"]["note"].startswith("not for an integrating plant")
    ts = json.loads((out / "dob.json").read_text())["ts"]
    spec = dobsyn.loads_config(text)
    fam = spec.family()
    dob = dobsyn.DiscreteDOB.from_file(out / "design.json", ts)
    for member in fam.members(fam.corner_params()):
        y = _closed_loop(dob, member, ts, settle)
        peak = float(np.max(np.abs(y)))
        assert 0 < peak < 10 * abs(member.static_gain) * member.rest_time ** 2
        assert abs(y[-1]) <= 1e-6 * peak, (member.delay, y[-1], peak)
    assert dob.filters.fir_weights.size > 0   # the stable realisation (Eq. 30), y fed back
    if single:   # the double integrator's sections leave the unit circle in float32
        _single_precision_export_orders_its_sections(out, capsys)
    cut = dobsyn.DiscreteDOB(dataclasses.replace(dob.filters, fir_weights=np.zeros(0)))
    y = _closed_loop(cut, fam.nominal, ts, settle)   # without its FIR, Hq(1) != 1
    assert abs(y[-1]) > 1e-3 * float(np.max(np.abs(y)))
    bad = certify_sampled(cut.filters, fam.nominal, [fam.nominal],
                          read_design(out / "design.json").continuous, with_roundoff=False)
    assert any(f.startswith("DC gains") for f in bad.failures())
    import dobsyn.digital.discretization as disc
    fig1 = dataclasses.replace(read_design(out / "design.json").qfilter, stable_form=None)
    orig = disc.origin_zeros
    try:   # Fig. 1's two filters without the sampled correction (Eq. 35)
        disc.origin_zeros = lambda factors: 0
        plain = dobsyn.DiscreteDOB(dobsyn.discretize(dobsyn.LoopFilters.from_qfilter(fig1), ts))
    finally:
        disc.origin_zeros = orig
    y = _closed_loop(plain, fam.nominal, ts, settle)   # about half a sample of the hold's lag
    assert abs(y[-1]) > 1e-4 * float(np.max(np.abs(y)))
    assert "interpolation at the integrators" in " ".join(certify_sampled(
        plain.filters, fam.nominal, [fam.nominal], read_design(out / "design.json").continuous,
        with_roundoff=False).failures())


def _single_precision_export_orders_its_sections(out, capsys):
    """The Structured Text export in single precision exits 0 (a PLC's REAL), and its
    ``Q Pn^-1`` sections are those of the exact discretization in another order (the same
    response, evaluated here) whose roundoff bound is at most the given order's."""
    assert main(["export", str(out / "design.json"), "--format", "st", "--precision",
                 "single", "--out", str(out / "single")]) == 0, capsys.readouterr().err
    capsys.readouterr()
    ts = json.loads((out / "single" / "dob.json").read_text())["ts"]
    dob = dobsyn.DiscreteDOB.from_file(out / "design.json", ts, precision="single")
    given = dobsyn.discretize(read_design(out / "design.json").filters, ts).realized(
        dob.filters.form, "single")
    stored = dob.filters.qp_sos
    assert sorted(map(tuple, stored)) == sorted(map(tuple, given.qp_sos))
    zi = np.exp(-1j * np.linspace(1e-3, np.pi, 50))

    def resp(sos):
        return np.prod([np.polyval(r[:3][::-1], zi) / np.polyval(r[3:][::-1], zi) for r in sos],
                       axis=0)
    np.testing.assert_allclose(resp(stored), resp(given.qp_sos), rtol=1e-12)
    nominal = read_design(out / "design.json").spec.family().nominal
    def bound(df):
        return roundoff(df.q_sections, df.q_delay, df.qp_sections, zoh_sampler(nominal, ts), ts,
                        df.fir_stored).bound(1.0, 1.0, 1.0)
    assert bound(dob.filters) <= bound(given) <= 1.0


def test_the_sampled_interpolation_factor_meets_eq_35():
    """Fig. 1's two filters of the Zhong filter at 0.1 s (the stable realisation set aside:
    ``Q Pn^-1`` keeps the plant's zero at the origin): the deployed Hq's w-series (written out
    here from the sections) starts 1, 0 with the correction and not without it."""
    p = _integrator(1.0, 1.0)
    qf = dataclasses.replace(fixed_form(p, 0.5, [p]).qfilter, stable_form=None)
    lf = dobsyn.LoopFilters.from_qfilter(qf)
    df = dobsyn.discretize(lf, 0.1)

    def first_order_term(sos, delay):   # -dH/dw at w = 0, H(z^-1 = 1 - w), by differences
        def h(w):
            zi = 1 - w
            out = zi ** delay
            for b0, b1, b2, _, a1, a2 in sos:
                out *= (b0 + b1 * zi + b2 * zi ** 2) / (1 + a1 * zi + a2 * zi ** 2)
            return out
        e = 1e-6
        return (h(e) - h(-e)) / (2 * e), h(0.0)

    slope, dc = first_order_term(df.q_sos, df.q_delay)
    assert dc == pytest.approx(1.0, abs=1e-9) and abs(slope) < 1e-6 * (1 + df.q_delay)
    import dobsyn.digital.discretization as disc
    orig = disc.origin_zeros
    try:
        disc.origin_zeros = lambda factors: 0
        plain = dobsyn.discretize(lf, 0.1)
    finally:
        disc.origin_zeros = orig
    slope, _ = first_order_term(plain.q_sos, plain.q_delay)
    assert abs(slope) > 0.1, slope   # about half a sample of the hold's lag
    assert math.isfinite(slope)


@pytest.mark.parametrize("side, factors", [("lower", (0.8, 1.25)), ("upper", (0.9, 1.1))])
def test_the_gain_margins_bound_the_gains_the_tests_own_loop_survives(side, factors):
    """A DOB around an integrator has a lower and an upper gain margin: the loop with the
    plant's gain times ``k`` just inside each margin settles and just outside it grows, in the
    test's own RK4 (its last third against the peak of the first: a settled loop keeps only
    the reference's O(h^2) offset there)."""
    k0, tau, lam = 0.5, 1.0, 0.5
    p = _integrator(k0, tau)
    qf = fixed_form(p, lam, [p]).qfilter
    c = dobsyn.certify(qf, dobsyn.Spec.from_tf(p.tf, tau).family(), None, [p])
    margin = c.gain_margin_lower if side == "lower" else c.gain_margin_upper
    assert 0.1 < margin < 10 and c.gain_margin_lower < 1 < c.gain_margin_upper
    grows = []
    for f in factors:
        member = _integrator(k0 * margin * f, tau)
        t, y, _ = _load_response_of(member, p, qf, 150.0)
        grows.append(bool(np.max(np.abs(y[t >= 100])) > np.max(np.abs(y[t < 50]))))
    assert grows == ([True, False] if side == "lower" else [False, True]), (margin, grows)


def _load_response_of(member, nominal, qf, t_final, h=0.02):
    """:func:`_load_response` of the DOB built on ``nominal`` acting on ``member``."""
    q, qp = qf.q, qf.q_over_pn
    return rk4_dob((member.num, member.den, member.delay),
                   ((q.num[0][0], q.den[0][0]), nominal.delay),
                   (qp.num[0][0], qp.den[0][0]), lambda t: 1.0 if t >= 0 else 0.0,
                   lambda t: 0.0, t_final, h)


def _saturated_level(dob, load, ts, t_final=400.0):
    """The level's nominal sampled exactly (ZOH, delay buffer) under ``dob`` saturated at
    +-1.5, a step load ``load`` at t = 1: the output at every sample."""
    plant = dobsyn.loads_config(LEVEL).family().nominal
    phi, ga, gb, c, m = zoh_delay_plant((plant.num, plant.den, plant.delay), ts)
    n = int(t_final / ts)
    x, v, y = np.zeros(phi.shape[0]), np.zeros(n + m + 2), np.zeros(n)
    for k in range(n):
        y[k] = float(c @ x)
        v[k + m + 1] = float(np.clip(dob.step(y[k], 0.0), -1.5, 1.5)) + load * (k * ts >= 1)
        x = phi @ x + ga * v[k] + gb * v[k + 1]
    return y


@pytest.mark.parametrize("load, drifts", [(1.4, False), (1.6, True)])
def test_a_load_beyond_the_actuator_range_of_an_integrator_is_said_to_drift(load, drifts, tmp_path,
                                                                            capsys):
    """``dobsyn simulate`` of the level with saturation at +-1.5 notes, in one line, a load whose
    ``u = -d`` is outside the range (1.6), and nothing for one inside it (1.4): the test's own
    loop (the exported DOB, saturated, against the ZOH-sampled nominal) keeps ramping after
    the first and returns to rest after the second, though its command sat at the limit
    (the stable realisation feeds y back at DC). Fig. 1's two filters, the same Q, keep the
    offset the saturation left (the mutation: the realisation at the origin undone)."""
    text = LEVEL + ("[simulation]\nsaturation = { min = -1.5, max = 1.5 }\n"
                    f"disturbance = {{ type = \"step\", time = 1.0, value = {load} }}\n")
    cfg = tmp_path / "sat.toml"
    cfg.write_text(text)
    out = tmp_path / "out"
    assert main(["simulate", str(cfg), "--out", str(out), "--samples", "1"]) == 0
    said = [line for line in capsys.readouterr().out.splitlines() if line.startswith("note")]
    assert len(said) == int(drifts) and all("outside the actuator range" in x for x in said)
    ts = 0.02
    dob = dobsyn.DiscreteDOB.from_file(out / "design.json", ts, -1.5, 1.5)
    assert dob.filters.fir_weights.size == 250   # the FIR over the 5 s delay
    y = _saturated_level(dob, load, ts)
    assert np.max(np.abs(y)) > 1.0   # the command sat at its limit
    if drifts:
        assert abs(y[-1] - y[y.size // 2]) > 1.0, (y[y.size // 2], y[-1])
        return
    assert abs(y[-1]) <= 1e-6 * np.max(np.abs(y)), y[-1]
    qf = dataclasses.replace(read_design(out / "design.json").qfilter, stable_form=None)
    fig1 = dobsyn.DiscreteDOB(dobsyn.discretize(dobsyn.LoopFilters.from_qfilter(qf), ts),
                              -1.5, 1.5)
    assert abs(_saturated_level(fig1, load, ts)[-1]) > 0.1
