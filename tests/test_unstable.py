"""Open-loop unstable plants with dead time (issue 39): the interpolation at the unstable pole
(docs/method.md Eq. 28, 34), the internally stable realisation (Eq. 30-32) and the Nyquist
count, each against an oracle written here (closed forms, a Bromwich integral of the loop's
own transfer function, the roots of the closed loop's quasi-polynomial)."""

import dataclasses
import math

import control
import numpy as np
import pytest

import dobsyn
from ccompile import compile_dob
from dobsyn.cli import main
from dobsyn.designfile import read_design
from dobsyn.digital.sampled import certify_sampled
from dobsyn.errors import InputError
from dobsyn.interpolation import interpolation_factor
from dobsyn.loop import LoopFilters, QFilter
from dobsyn.lti import rolloff_filter
from dobsyn.simulation.assemble import simulate_members
from dobsyn.stable_form import held_weights, linear_weights, stable_part
from dobsyn.synthesis.fixed import fixed_form
from reference import sampled_loop_poles, zoh_delay_plant
from st_interpreter import FunctionBlock

REACTOR = "[plant]\nnum = [1.0]\nden = [1.0, -1.0]\ndelay = 0.4\n"


def _reactor(k: float = 1.0, tau: float = 0.4) -> dobsyn.DelayPlant:
    return dobsyn.DelayPlant.from_tf(control.tf([k], [1.0, -1.0]), tau)


def _poly(tf: control.TransferFunction) -> tuple[np.ndarray, np.ndarray]:
    return np.asarray(tf.num[0][0], float), np.asarray(tf.den[0][0], float)


@pytest.mark.parametrize("den, tau", [
    ([1.0, -1.0], 0.4),                              # e^{-0.4 s}/(s - 1)
    ([0.5, -0.5, -1.0], 0.5),                        # e^{-0.5 s}/((s - 1)(0.5 s + 1))
    (np.polymul([1.0, -0.4, 1.04], [1.0, 0.0]), 0.3),   # a pair at 0.2 +- 1j and an integrator
])
def test_the_factor_meets_the_interpolation_at_every_unstable_pole(den, tau):
    """``Q0 Phi`` equals ``e^{p tau}`` at each unstable pole and ``tau^j`` in its j-th
    derivative at the origin (``j <= m``): evaluated here from the polynomials, the derivative
    by the quotient rule on numpy's own polynomial derivatives."""
    p = dobsyn.DelayPlant.from_tf(control.tf([1.0], den), tau)
    q0 = rolloff_filter(0.3, 2)
    phi = interpolation_factor(p, [q0], 0.3)
    num = np.polymul(q0.num[0][0], phi.num[0][0])
    dq = np.polymul(q0.den[0][0], phi.den[0][0])
    for pole in np.roots(den):
        if pole.real > 1e-9:
            assert abs(np.polyval(num, pole) / np.polyval(dq, pole) - np.exp(pole * tau)) < 1e-9
    assert np.polyval(num, 0.0) / np.polyval(dq, 0.0) == pytest.approx(1.0, abs=1e-12)
    if den[-1] == 0:   # Q'(0) = tau
        d1 = (np.polyval(np.polyder(num), 0) * np.polyval(dq, 0)
              - np.polyval(num, 0) * np.polyval(np.polyder(dq), 0)) / np.polyval(dq, 0) ** 2
        assert d1 == pytest.approx(tau, abs=1e-9)


def test_the_reactor_fixed_form_is_the_literature_filter():
    """``(beta s + 1)/(lam s + 1)^2`` with ``beta = (lam + 1)^2 e^{0.4} - 1`` on
    ``e^{-0.4 s}/(s - 1)`` (docs/method.md 15.1, n = 2, T = 1), written out by hand."""
    lam = 0.5
    q = fixed_form(_reactor(), lam, [_reactor()]).qfilter.q
    num, den = _poly(q)
    num = np.trim_zeros(num, "f") / den[0]
    beta = (lam + 1) ** 2 * math.exp(0.4) - 1
    np.testing.assert_allclose(num, np.array([beta, 1.0]) / lam ** 2, rtol=1e-12)
    np.testing.assert_allclose(den / den[0], np.array([lam ** 2, 2 * lam, 1.0]) / lam ** 2,
                               rtol=1e-12)


def test_the_stable_part_leaves_only_the_unstable_poles_residue():
    """``Q E/Du - Q_s = c/(s - p)`` with ``c = Q(p) E(p)`` for ``Du = s - p``: checked at
    points off the axis (the residue by hand)."""
    q = control.tf([2.0, 1.0], [1.0, 3.0, 2.0])
    ss = control.ss(q)
    fir = control.tf([-2.0], [1.0, -1.0])       # (Du - E)/Du, Du = s - 1, E = s + 1
    b = stable_part(np.asarray(ss.A), np.asarray(ss.B)[:, 0], fir)
    c = np.asarray(ss.C)[0]
    for s in (0.3 + 2j, -4.0 + 0.5j, 7j):
        qs = c @ np.linalg.solve(s * np.eye(2) - np.asarray(ss.A), b)
        qv = np.polyval([2.0, 1.0], s) / np.polyval([1.0, 3.0, 2.0], s)
        residue = (2.0 + 1.0) / (1.0 + 3.0 + 2.0) * 2.0   # Q(1) E(1)
        assert abs(qv * (s + 1) / (s - 1) - qs - residue / (s - 1)) < 1e-12


def test_the_fir_weights_integrate_the_impulse_response():
    """``h = -2 e^t`` for ``(Du - E)/Du = -2/(s - 1)``: the held weights are its integrals
    over each sample (the last cut at tau), the linear weights sum to its integral."""
    fir, tau, ts = control.tf([-2.0], [1.0, -1.0]), 0.45, 0.1
    edges = np.minimum(np.arange(6) * ts, tau)
    want = -2 * (np.exp(edges[1:]) - np.exp(edges[:-1]))
    np.testing.assert_allclose(held_weights(fir, tau, ts), want, rtol=1e-12)
    assert linear_weights(fir, tau, 0.01).sum() == pytest.approx(-2 * (np.exp(tau) - 1),
                                                                  rel=1e-12)


def _bromwich_step(g, t: np.ndarray, w_max: float = 4000.0, n: int = 400_001) -> np.ndarray:
    """The unit-step response of a causal, stable ``g(jw)`` (analytic in the right half-plane):
    ``y(t) = (2/pi) int_0^inf Re g(jw) sin(w t)/w dw`` on a uniform grid."""
    w = np.linspace(1e-9, w_max, n)
    re = np.real(g(w))
    return np.array([np.trapezoid(re * np.sin(w * x) / w, w) for x in t]) * 2 / np.pi


def _sim(filters: LoopFilters, members, t_final: float, dt: float = 0.002):
    sc = dobsyn.Scenario(t_final=t_final, dt=dt,
                         disturbance=(dobsyn.Signal(type="step", time=0.0, value=1.0),))
    return sc.time(), simulate_members(members, filters, sc)[0]


def test_the_reactor_load_response_is_the_loops_own_transfer_function():
    """The simulated nominal load response of the stable realisation is ``Pn e^{-tau s}(1 - Q
    e^{-tau s})`` applied to a step (a Bromwich integral of that transfer function, written
    here), its integral is ``P(0)(tau - Q'(0))`` (the ``s -> 0`` limit), and every +-10 %
    member settles over a long horizon."""
    lam, tau = 0.5, 0.4
    p = _reactor()
    qf = fixed_form(p, lam, [p]).qfilter
    num, den = _poly(qf.q)

    def g(w):
        s = 1j * w
        return (np.exp(-tau * s) / (s - 1)
                * (1 - np.polyval(num, s) / np.polyval(den, s) * np.exp(-tau * s)))
    t, y = _sim(LoopFilters.from_qfilter(qf), [p], 30.0)
    probe = np.array([0.5, 1.0, 1.5, 2.5, 4.0])
    want = _bromwich_step(g, probe)
    got = np.interp(probe, t, y[0])
    assert np.max(np.abs(got - want)) < 2e-3 * np.max(np.abs(y[0])), (got, want)
    dq0 = (num[-2] * den[-1] - num[-1] * den[-2]) / den[-1] ** 2   # Q'(0)
    assert np.trapezoid(y[0], t) == pytest.approx(-1.0 * (tau - dq0), rel=1e-6)
    members = [_reactor(k, tau * d) for k in (0.9, 1.1) for d in (0.9, 1.1)]
    _, ym = _sim(LoopFilters.from_qfilter(qf), members, 60.0)
    assert np.all(np.abs(ym[:, -100:]) < 1e-6 * np.max(np.abs(ym), axis=1, keepdims=True))


def test_the_two_filter_loop_hides_a_growing_mode_the_stable_form_does_not():
    """Fig. 1 as it stands (``Q Pn^-1`` on y, ``Q e^{-tau s}`` on u) cancels the unstable pole
    between its filters and drifts away over 40 s; the realisation of Eq. 30-32 stays at rest."""
    p = _reactor()
    qf = fixed_form(p, 0.5, [p]).qfilter
    literal = LoopFilters(tuple(qf.q_factors), tuple(qf.q_over_pn_factors),
                          control.tf([0.0], [1.0]), qf.delay)
    _, y_literal = _sim(literal, [p], 40.0, 0.001)
    _, y_stable = _sim(LoopFilters.from_qfilter(qf), [p], 40.0, 0.001)
    assert np.max(np.abs(y_literal[0, -1000:])) > 1.0
    assert np.max(np.abs(y_stable[0, -1000:])) < 1e-9


def _closed_loop_rhp_roots(q, member, nominal, radius=25.0) -> int:
    """The test's own count of the closed-loop poles with Re s > 0 of the DOB around
    ``member``: the roots of ``Dq Nn Dm - Nq Nn Dm e^{-tau s} + Nq Dn Nm e^{-tau_m s}`` (the
    loop ``1 + K Pm e^{-tau_m s}``, ``K = Q Pn^-1/(1 - Q e^{-tau s})``, cleared of
    denominators) by Newton from a grid over the right half of a disc, less the nominal's
    unstable pole, which the interpolation makes a root (the mode the realisation cancels)."""
    nq, dq = _poly(q)
    nn, dn, tau = nominal.num, nominal.den, nominal.delay
    nm, dm, tm = member.num, member.den, member.delay
    terms = [(np.polymul(np.polymul(dq, nn), dm), 0.0),
             (-np.polymul(np.polymul(nq, nn), dm), tau),
             (np.polymul(np.polymul(nq, dn), nm), tm)]

    def f(s):
        return sum(np.polyval(c, s) * np.exp(-d * s) for c, d in terms)

    def df(s):
        return sum((np.polyval(np.polyder(c), s) - d * np.polyval(c, s)) * np.exp(-d * s)
                   for c, d in terms)
    re, im = np.meshgrid(np.linspace(-0.2, radius, 70), np.linspace(-radius, radius, 140))
    s = (re + 1j * im).ravel()
    for _ in range(100):
        with np.errstate(all="ignore"):
            s = s - f(s) / df(s)
    scale = max(np.max(np.abs(c)) for c, _ in terms)
    ok = np.isfinite(s) & (np.abs(f(s)) < 1e-9 * scale * (1 + np.abs(s)) ** 4)
    roots: list[complex] = []
    for r in s[ok]:
        if r.real > 1e-7 and all(abs(r - x) > 1e-6 for x in roots):
            roots.append(complex(r))
    return sum(1 for r in roots if abs(r - 1.0) > 1e-5)


@pytest.mark.parametrize("gain, delay", [(1.0, 1.0), (0.8, 1.1), (1.2, 0.9), (0.5, 1.0),
                                         (2.2, 1.0), (1.0, 1.8)])
def test_the_nyquist_certificate_counts_the_closed_loops_unstable_poles(gain, delay):
    """The certificate's verdict per member (``M = 1 + Q' Delta`` winding, docs/method.md
    15.5) against the quasi-polynomial's roots found here, on members inside and outside the
    gain and delay margins of the fixed form at lam = 1."""
    p = _reactor()
    qf = fixed_form(p, 1.0, [p]).qfilter
    m = _reactor(gain, 0.4 * delay)
    c = dobsyn.certify(qf, dobsyn.Spec.from_tf(control.tf([1.0], [1.0, -1.0]), 0.4).family(),
                       None, [m])
    want = _closed_loop_rhp_roots(qf.q, m, p)
    assert c.family_all_stable == (want == 0), (gain, delay, want)


def test_a_q_without_the_interpolation_at_the_pole_is_flagged_and_diverges():
    """A Q that misses ``Q(1) = e^{0.4}`` fails the certificates (the interpolation and every
    member's loop). Its controller ``K = Q Pn^-1/(1 - Q e^{-0.4 s})`` then vanishes at the
    plant's pole (``1 - Q(1) e^{-0.4}`` is not 0), an unstable cancellation whatever the
    realisation; against a member whose pole moved to 1.05 the closed loop's quasi-polynomial
    has a root in the right half-plane, where the fixed form's has none."""
    p = _reactor()
    qf = QFilter.from_structure(p, rolloff_filter(0.5, 1), control.tf([1.0], [1.0]))
    spec = dobsyn.Spec.from_tf(control.tf([1.0], [1.0, -1.0]), 0.4)
    c = dobsyn.certify(qf, spec.family(), None, [p])
    text = " ".join(c.failures())
    assert "interpolation" in text and "Nyquist fails" in text
    nq, dq = _poly(qf.q)
    q1 = np.polyval(nq, 1.0) / np.polyval(dq, 1.0)
    assert abs(1 - q1 * math.exp(-0.4)) > 0.1
    moved = dobsyn.DelayPlant.from_tf(control.tf([1.0], [1.0, -1.05]), 0.4)
    assert _closed_loop_rhp_roots(qf.q, moved, p) >= 1
    assert _closed_loop_rhp_roots(fixed_form(p, 1.0, [p]).qfilter.q, moved, p) == 0


def test_a_member_with_another_number_of_unstable_poles_is_refused():
    with pytest.raises(InputError, match="unstable pole") as e:
        dobsyn.Spec.from_tf(control.tf([1.0], [1.0, 1.0]), 0.1,
                            members=[(control.tf([1.0], [1.0, -1.0]), 0.1)])
    assert e.value.field == "plant.members[0]"


@pytest.mark.slow
def test_the_reactor_designs_and_compares_at_defaults(tmp_path, capsys):
    """``e^{-0.4 s}/(s - 1)`` from the issue: design and compare exit 0, the design's
    certificates hold, and dobsyn's worst-case IAE is below every baseline that meets the
    same limits (the PID tuned to them by the Nyquist count with the pole counted)."""
    import json
    cfg = tmp_path / "r.toml"
    cfg.write_text(REACTOR)
    assert main(["design", str(cfg), "--out", str(tmp_path / "d")]) == 0
    doc = json.loads((tmp_path / "d" / "design.json").read_text())
    cert = doc["certificates"]
    assert cert["family_all_stable"] and cert["interpolation"] < 1e-6
    assert cert["realisation_stable"]
    assert main(["compare", str(cfg), "--out", str(tmp_path / "c")]) == 0
    rows = {m["name"]: m for m in json.loads(
        (tmp_path / "c" / "comparison.json").read_text())["methods"]}
    ours = rows["dobsyn"]["worst_iae"]
    met = [m for n, m in rows.items() if n != "dobsyn" and m["worst_iae"] is not None
           and m["internally_stable"] and not m.get("exceeds")]
    assert rows["pid"]["worst_iae"] is not None
    assert all(ours <= m["worst_iae"] for m in met), {n: m["worst_iae"] for n, m in rows.items()}


def _closed_loop(step, member, ts, t_final):
    """A DOB's ``step(y, u_r) -> u`` against the member sampled exactly (ZOH, delay buffer),
    unit step load at t = ts: the output at every sample."""
    phi, ga, gb, c, m = zoh_delay_plant((member.num, member.den, member.delay), ts)
    n = int(round(t_final / ts))
    x, v, y = np.zeros(phi.shape[0]), np.zeros(n + m + 2), np.zeros(n)
    for k in range(n):
        y[k] = float(c @ x)
        v[k + m + 1] = step(y[k], 0.0) + (1.0 if k >= 1 else 0.0)
        x = phi @ x + ga * v[k] + gb * v[k + 1]   # u[k-m-1], u[k-m] shifted by m + 1
    return y


def _c_dob(tmp_path, dob):
    """The exported C, compiled with a driver that reads y per line and prints u."""
    import subprocess
    exe = compile_dob(tmp_path, dob, r"""
#include <stdio.h>
#include "dob.h"
int main(void) {
    dob_state_t s; double y;
    dob_init(&s);
    while (scanf("%lf", &y) == 1) {
        printf("%.17g\n", (double) dob_step(&s, y, 0.0));
        fflush(stdout);
    }
    return 0;
}
""")
    proc = subprocess.Popen([str(exe)], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            text=True)

    def step(y, u_r):
        proc.stdin.write(f"{float(y)!r}\n")
        proc.stdin.flush()
        return float(proc.stdout.readline())
    return proc, step


@pytest.mark.slow
def test_the_exported_dob_of_the_reactor_settles_on_every_corner(tmp_path, capsys):
    """``e^{-0.4 s}/(s - 1)``: design with its report and export at defaults (exit 0); the DOB
    exported at the proposed Ts, run by the test on each corner of the +-10 % family, stays
    bounded and returns to 0 after the step load; the C code (compiled here) and the
    Structured Text (interpreted here) give the Python DOB's commands; the whole sampled loop's
    eigenvalues (its state written out here, FIR included) lie inside the unit circle, and
    with the FIR removed they do not (the stored sections alone hide the pole)."""
    import json
    cfg = tmp_path / "r.toml"
    cfg.write_text(REACTOR)
    out = tmp_path / "out"
    for cmd in (["design", str(cfg), "--report"], ["export", str(out / "design.json")],
                ["export", str(out / "design.json"), "--format", "st"]):
        assert main([cmd[0], *cmd[1:], "--out", str(out)]) == 0, capsys.readouterr().err
    capsys.readouterr()
    ts = json.loads((out / "dob.json").read_text())["ts"]
    fam = dobsyn.loads_config(REACTOR).family()
    dob = dobsyn.DiscreteDOB.from_file(out / "design.json", ts)
    df = dob.filters
    assert df.fir_weights.size == math.ceil(0.4 / ts - 1e-9)
    for member in fam.members(fam.corner_params()):
        dob.reset()
        y = _closed_loop(dob.step, member, ts, 60.0)
        peak = float(np.max(np.abs(y)))
        assert 0 < peak < 5 and abs(y[-1]) <= 1e-6 * peak, (member.num, member.delay, y[-1])
        poles = sampled_loop_poles(df.q_sos, df.q_delay, df.qp_sos,
                                   (member.num, member.den, member.delay), ts, df.fir_stored)
        assert np.max(np.abs(poles)) < 1.0
    nominal = fam.nominal
    plant = (nominal.num, nominal.den, nominal.delay)
    flipped = sampled_loop_poles(df.q_sos, df.q_delay, df.qp_sos, plant, ts, -df.fir_stored)
    assert np.max(np.abs(flipped)) > 1.0   # a FIR of the wrong sign is caught
    cut = dobsyn.DiscreteDOB(dataclasses.replace(df, fir_weights=np.zeros(0)))
    y = _closed_loop(cut.step, nominal, ts, 60.0)   # without it: no integral action
    assert abs(y[-1]) > 1e-2 * np.max(np.abs(y))
    bad = certify_sampled(cut.filters, nominal, [nominal], read_design(
        out / "design.json").continuous, with_roundoff=False)
    assert any(f.startswith("DC gains") for f in bad.failures())
    dob.reset()
    want = _closed_loop(dob.step, nominal, ts, 20.0)
    proc, c_step = _c_dob(tmp_path / "c", dob)
    try:
        got = _closed_loop(c_step, nominal, ts, 20.0)
    finally:
        proc.stdin.close()
        proc.wait()
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * np.max(np.abs(want)))
    fb = FunctionBlock((out / "dob.st").read_text())
    got = _closed_loop(lambda y, u_r: float(fb(y=y, u_r=u_r, manual=False, u_manual=0.0,
                                                  reset=False).vars["u"]), nominal, ts, 5.0)
    np.testing.assert_allclose(got, want[:got.size], rtol=0, atol=1e-12 * np.max(np.abs(want)))


def _rising(k: float = 1.0, tau: float = 0.2) -> dobsyn.DelayPlant:
    """``k e^{-tau s}/(s (s - 0.2))``: an integrator and an unstable pole."""
    return dobsyn.DelayPlant.from_tf(control.tf([k], [1.0, -0.2, 0.0]), tau)


def _w_slope(g, theta=(1e-4, 1e-5)) -> float:
    """How fast ``|1 - G(e^{j theta})|`` falls with theta near z = 1 (its log-log slope
    between the two angles): at least m + 1 when ``1 - G = O((z - 1)^{m+1})``."""
    a, b = (abs(1.0 - g(np.exp(1j * t))) for t in theta)
    return math.log(a / b) / math.log(theta[0] / theta[1])


def test_the_sampled_dob_of_an_integrator_with_an_unstable_pole_settles_without_offset():
    """On ``e^{-0.2 s}/(s (s - 0.2))`` the fixed form at lam = 1 sampled at 20 ms, its
    integrator and its unstable pole both moved by the stable realisation (Du = s (s - 0.2)):
    the deployed Q path (sections and the FIR, evaluated here) has ``Hq(1) = 1``, and ``R_E``
    feeds y back at DC, so on every corner of the +-10 % gain and delay family the test's own
    exact ZOH loop returns to rest after a step load (within 1e-6 of its peak over 300 s), and
    the sampled certificates hold. With the FIR's weights at the origin's part left out (a
    mutation) ``Hq(1) != 1`` and the loop keeps an offset."""
    from dobsyn.digital import discretize
    p = _rising()
    qf = fixed_form(p, 1.0, [p]).qfilter
    ts = 0.02
    df = discretize(LoopFilters.from_qfilter(qf), ts)

    def hq(z: complex) -> complex:
        sec = np.prod([np.polyval(r[:3][::-1], 1 / z) / np.polyval(r[3:][::-1], 1 / z)
                       for r in df.q_sos])
        fir = sum(wi * z ** -(1 + i) for i, wi in enumerate(df.fir_stored))
        return complex(z ** -df.q_delay * sec + fir)
    assert abs(hq(1.0) - 1) < 1e-9 and _w_slope(hq) > 0.9
    assert df.continuous.fir.den[0][0].tolist() == pytest.approx([1.0, -0.2, 0.0])
    dob = dobsyn.DiscreteDOB(df)
    members = [_rising(k, 0.2 * d) for k in (0.9, 1.1) for d in (0.9, 1.1)]
    for member in [p, *members]:
        dob.reset()
        y = _closed_loop(dob.step, member, ts, 300.0)
        peak = float(np.max(np.abs(y)))
        assert 0 < peak < 5 and abs(y[-1]) <= 1e-6 * peak, (member.num, member.delay, y[-1])
    cont = dobsyn.certify(qf, dobsyn.Spec.from_tf(p.tf, p.delay).family(), None, members)
    c = certify_sampled(df, p, members, cont.to_dict(), with_roundoff=False)
    assert c.family_all_stable and c.failures() == [], c.failures()
    num, den = df.continuous.fir.num[0][0], df.continuous.fir.den[0][0]
    residue = np.polyval(num, 0.0) / np.polyval(den[:-1], 0.0)   # of (Du - E)/Du at s = 0
    origin_part = held_weights(control.tf([residue], [1.0, 0.0]), p.delay, ts)
    cut = dobsyn.DiscreteDOB(dataclasses.replace(df, fir_weights=df.fir_weights - origin_part))
    y = _closed_loop(cut.step, p, ts, 200.0)
    assert abs(y[-1]) > 1e-3 * np.max(np.abs(y))


def test_a_diverging_member_is_reported_with_the_time_it_left_its_bound():
    """A member at 2.5 times the reactor's gain (past the fixed form's upper gain margin) is
    reported unstable with the time its error first passed 10 times its early peak, found here
    from the trajectory; its record carries numbers or None, never NaN."""
    from dobsyn.simulation import simulate_batch
    from dobsyn.simulation.metrics import metric_records
    p = _reactor()
    qf = fixed_form(p, 1.0, [p]).qfilter
    sc = dobsyn.Scenario(t_final=30.0, dt=0.004,
                         disturbance=(dobsyn.Signal(type="step", time=0.1, value=1.0),))
    r = simulate_batch(LoopFilters.from_qfilter(qf), p, [p, _reactor(2.5)], sc)
    assert list(r.metrics["stable"]) == [True, False]
    e = np.abs(r.y[1])
    after = r.t >= 0.1
    early = np.max(e[after][:int(after.sum()) // 5])
    want = r.t[after][np.argmax(e[after] > 10 * early)]
    assert r.metrics["diverged_at"][1] == pytest.approx(want)
    assert math.isinf(r.metrics["diverged_at"][0])
    s = r.summary()
    assert s["unstable"] == 1 and s["first_diverged_at"] == pytest.approx(want)
    recs = metric_records(r.metrics, [{}, {}])
    assert recs[0]["metrics"]["diverged_at"] is None
    assert recs[1]["metrics"]["diverged_at"] == pytest.approx(want)
    values = [v for rec in recs for v in rec["metrics"].values() if isinstance(v, float)]
    assert not any(math.isnan(v) for v in values)


def test_a_member_growing_too_slowly_for_the_horizon_is_reported_unstable(tmp_path, capsys):
    """At 0.5 times the reactor's gain the fixed form's loop has a closed-loop root in the
    right half-plane (the quasi-polynomial's, found here) but its error grows by less than
    twice a fifth of a 30 s run, so the trajectory alone reads it bounded; the Monte Carlo
    reports it unstable all the same (by the loop's Nyquist count), still within its bound
    (no diverged_at), in both runners, while 0.6 times the gain (no such root) stays stable.
    """
    from dobsyn.simulation.metrics import run_metrics
    p = _reactor()
    qf = fixed_form(p, 1.0, [p]).qfilter
    assert _closed_loop_rhp_roots(qf.q, _reactor(0.5), p) >= 1
    assert _closed_loop_rhp_roots(qf.q, _reactor(0.6), p) == 0
    sc = dobsyn.Scenario(t_final=30.0, dt=0.004,
                         disturbance=(dobsyn.Signal(type="step", time=0.1, value=1.0),))
    spec = dobsyn.Spec.from_tf(control.tf([1.0], [1.0, -1.0]), 0.4, simulation=sc,
                               members=[(control.tf([k], [1.0, -1.0]), 0.4) for k in (0.5, 0.6)])
    lf = LoopFilters.from_qfilter(qf)
    r = dobsyn.run_simulation(lf, spec)
    n = r.t.size
    fifths = [np.max(np.abs(r.y[:, k * n // 5:(k + 1) * n // 5]), axis=1) for k in (3, 4)]
    grown = fifths[1] / fifths[0]
    k05 = [i for i, m in enumerate(spec.family().members()) if m.num[-1] == 0.5]
    assert len(k05) == 1 and 1.0 < grown[k05[0]] < 2.0   # growing, under the trajectory's test
    alone = run_metrics(r.t, r.y, r.y_target, r.u, 0.1)["stable"]
    assert alone.all()
    want = [m.num[-1] != 0.5 for m in spec.family().members()]
    assert r.metrics["stable"].tolist() == want
    mc = dobsyn.monte_carlo(lf, spec)
    assert mc.metrics["stable"].tolist() == want
    for s in (r.summary(), mc.summary()):
        assert s["unstable"] == 1 and s["still_bounded"] == 1 and s["first_diverged_at"] is None
    assert r.to_records()[k05[0]]["metrics"]["diverged_at"] is None
    from dobsyn.cli import _unstable_line
    line = _unstable_line(r.summary(), "s")
    assert line.startswith("1 of 3 plants: 1 still within") and "Nyquist" in line
    assert "diverge" not in line


def test_an_unstable_plant_with_limits_gets_its_saturation_note():
    """Limits on an unstable plant: a note that a load well inside the range may not come
    back, and a load whose ``u = -d`` is outside the range diverges in any loop."""
    from dobsyn.scenario import saturation_notes
    p = _reactor()
    inside = dobsyn.Scenario(u_min=-1.5, u_max=1.5,
                             disturbance=(dobsyn.Signal(type="step", time=0.1, value=1.0),))
    outside = dataclasses.replace(inside, disturbance=(
        dobsyn.Signal(type="step", time=0.1, value=2.0),))
    assert "unstable plant with actuator limits" in saturation_notes(p, inside)[0]
    assert "outside the actuator range" in saturation_notes(p, outside)[0]
    assert saturation_notes(p, dataclasses.replace(inside, u_min=-math.inf,
                                                   u_max=math.inf)) == []


def _random_unstable(i: int) -> tuple[str, float, float]:
    """Draw i: ``k e^{-tau s}/((s - p)(T s + 1))`` (the lag on half the draws), times ``1/s``
    on the odd draws (an integrator and an unstable pole), ``p`` over 1.5 decades, ``p tau``
    in [0.05, 0.6], ``T p`` in [0.03, 1], either sign of k (a config, p and tau)."""
    rng = np.random.default_rng(1000 + i)
    p = 10 ** rng.uniform(-1.0, 0.5)
    tau = rng.uniform(0.05, 0.6) / p
    lag = 10 ** rng.uniform(-1.5, 0.0) / p if rng.uniform() < 0.5 else 0.0
    k = 10 ** rng.uniform(-1.0, 1.0) * rng.choice([-1.0, 1.0])
    den = np.polymul([1.0, -p], [lag, 1.0]) if lag else np.array([1.0, -p])
    den = np.polymul(den, [1.0, 0.0]) if i % 2 else den
    text = (f"[plant]\nnum = [{float(k)!r}]\nden = {[float(x) for x in den]}\n"
            f"delay = {float(tau)!r}\n")
    return text, p, tau


@pytest.mark.slow
@pytest.mark.parametrize("i", range(4))
def test_a_random_unstable_plant_designs_and_its_export_settles_or_names_its_limit(
        i, tmp_path, capsys):
    """Random unstable dead-time plants, half with an integrator as well (cases not tuned
    for): design exits 0, or 3 naming a limit in one line; a design exports at the proposed
    Ts, and the exported DOB, run by the test on every corner of the +-10 % family in its own
    exact sampled loop, settles."""
    import json
    text, p, tau = _random_unstable(i)
    cfg = tmp_path / "p.toml"
    cfg.write_text(text)
    out = tmp_path / "out"
    rc = main(["design", str(cfg), "--out", str(out)])
    err = capsys.readouterr().err
    assert rc in (0, 3), err
    if rc == 3:
        assert len(err.strip().splitlines()) == 1 and "limit" in err
        return
    assert main(["export", str(out / "design.json"), "--out", str(out)]) == 0
    capsys.readouterr()
    ts = json.loads((out / "dob.json").read_text())["ts"]
    dob = dobsyn.DiscreteDOB.from_file(out / "design.json", ts)
    fam = dobsyn.loads_config(text).family()
    for member in fam.members(fam.corner_params()):
        dob.reset()
        y = _closed_loop(dob.step, member, ts, 60 * (tau + 1 / p))
        peak = float(np.max(np.abs(y)))
        assert np.all(np.isfinite(y)) and abs(y[-1]) <= 1e-6 * peak, (text, member.delay)
