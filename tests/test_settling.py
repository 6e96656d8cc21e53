"""Judged to the end of the response (docs/method.md Eq. 25): the worst-case IAE a design
reports is the loop's, not a window's.  The convex IAE program once moved error past its
horizon (suite ah_g5_a2: 5.59 reported, 67.6 to ten times the horizon); each check here
recomputes the response itself, from design.json's coefficients, with scipy's lsim."""

import dataclasses
import json
from pathlib import Path

import control
import numpy as np
import pytest
import scipy.signal

import dobsyn
from dobsyn.loop import LoopFilters, QFilter
from dobsyn.objective import objective_scenario
from dobsyn.scenario import SETTLED
from dobsyn.simulation import settled_worst_iae, simulate_batch

SUITE = Path(__file__).resolve().parents[1] / "benchmarks" / "suite"

#: a step-test fit whose default design hid 87 % of its IAE past the window (issue 36)
STEP_FIT = """
[plant]
model = "K/(T**2*s**2 + 2*zeta*T*s + 1)"
delay = "tau"
[plant.nominal]
K = 0.997
T = 1.787
zeta = 0.877
tau = 1.365
[plant.uncertain]
K = [0.995, 0.999]
T = [1.757, 1.817]
zeta = [0.866, 0.887]
tau = [1.335, 1.396]
"""


def nominal_response(doc: dict, t: np.ndarray, t_step: float) -> np.ndarray:
    """``y = Pn e^{-tau s}(1 - Q e^{-tau s}) d`` for a unit step d at ``t_step`` (the nominal
    DOB loop's disturbance response, docs/method.md Eq. 6), from design.json's
    coefficients: the step responses of Pn and Pn Q by scipy, shifted by the delays."""
    p, q = doc["plant"], doc["q"]
    tau = p["delay"]

    def step_after(num, den, shift):
        _, g, _ = scipy.signal.lsim((num, den), np.ones_like(t), t)
        return np.interp(t - shift, t, g, left=0.0)
    return (step_after(p["num"], p["den"], t_step + tau)
            - step_after(np.polymul(p["num"], q["num"]), np.polymul(p["den"], q["den"]),
                         t_step + 2 * tau))


def late_fraction(y: np.ndarray, t: np.ndarray, t0: float, t_end: float) -> float:
    """``max |y|`` over the second half of ``[t0, t_end]`` over ``max |y|``."""
    late = np.abs(y[(t >= 0.5 * (t0 + t_end)) & (t <= t_end)])
    return float(np.max(late) / np.max(np.abs(y)))


@pytest.fixture(scope="module")
def step_fit(tmp_path_factory):
    cfg = tmp_path_factory.mktemp("fit") / "fit.toml"
    cfg.write_text(STEP_FIT)
    return cfg


@pytest.mark.slow
@pytest.mark.parametrize("name", ["step_fit", "ah_g5_a2", "ah_g2_n3", "ah_g1_T1"])
def test_the_reported_worst_iae_is_the_whole_response(name, step_fit, tmp_path):
    """Designed at defaults: the worst-case IAE the design ranks and reports holds within 1 %
    when the same Q runs to ten times its horizon on the same members, and the nominal
    response computed here has settled inside the horizon the design reports."""
    path = step_fit if name == "step_fit" else SUITE / f"{name}.toml"
    spec = dobsyn.load_config(path)
    d = dobsyn.design(spec)
    reported = d.selection["objective_value"]
    sc = objective_scenario(d.spec)
    long = dataclasses.replace(sc, t_final=10 * sc.t_final)
    members = spec.family().members()
    ten = simulate_batch(LoopFilters.from_qfilter(d.qfilter), d.plant, members, long)
    assert np.max(ten.metrics["iae"]) == pytest.approx(reported, rel=0.01)
    # independently, on the nominal: settled by the design's own horizon, and its IAE there
    # is the IAE to ten times it
    doc = json.loads(json.dumps(d.to_dict()))
    t0 = sc.disturbance_start
    h = sc.t_final / 20000
    t = np.arange(0.0, 10 * sc.t_final + h / 2, h)
    y = nominal_response(doc, t, t0)
    assert late_fraction(y, t, t0, d.settling.horizon) <= 2 * SETTLED
    inside = t <= d.settling.horizon
    assert np.trapezoid(np.abs(y[inside]), t[inside]) == pytest.approx(
        np.trapezoid(np.abs(y), t), rel=0.01)
    assert d.time_grid["settled"] is True and d.passed


@pytest.mark.slow
@pytest.mark.parametrize("basis", [12, 24])
def test_the_convex_program_counts_the_error_it_leaves_past_its_horizon(step_fit, basis):
    """The IAE program alone, on the default objective scenario: the nominal IAE it
    reports is, within 1 %, the nominal IAE to ten times the horizon computed here (it was
    1.5 against 12.1 while its horizon stayed the plant's)."""
    from dobsyn.synthesis.choice import convex_candidate
    spec = dobsyn.load_config(step_fit)
    plant = spec.model.build(spec.nominal)
    res = convex_candidate(spec, plant, spec.family().members(), "iae", basis)
    sc = objective_scenario(spec)
    qf = res.qfilter
    doc = {"plant": {"num": plant.num, "den": plant.den, "delay": plant.delay},
           "q": {"num": qf.q.num[0][0], "den": qf.q.den[0][0]}}
    h = sc.t_final / 20000
    t = np.arange(0.0, 10 * sc.t_final + h / 2, h)
    y = nominal_response(doc, t, sc.disturbance_start)
    assert res.objective_value == pytest.approx(np.trapezoid(np.abs(y), t), rel=0.01)


def _slow_tail(qf: QFilter, w: float = 0.15, zeta: float = 0.01) -> QFilter:
    """``qf`` with R times a pole pair of damping ``zeta`` at ``w`` that a zero pair of damping
    0.3 nearly cancels: Q(0) and most of Q(jw) kept, a slow ringing tail added."""
    a, gr, r = qf.q_factors
    tail = control.tf([1.0, 2 * 0.3 * w, w * w], [1.0, 2 * zeta * w, w * w])
    return dataclasses.replace(qf, q_factors=(a, gr, r * tail),
                               q_over_pn_factors=(*qf.q_over_pn_factors[:-1],
                                                  qf.q_over_pn_factors[-1] * tail))


@pytest.fixture(scope="module")
def fopdt_design():
    return dobsyn.design(dobsyn.Spec.from_tf(control.tf([1.0], [1.0, 1.0]), 1.0))


@pytest.mark.slow   # in CI; the quick loop's budget (docs/development.md)
def test_a_slow_ringing_tail_is_refused_by_the_settling_certificate(fopdt_design):
    """A planted Q whose error rings slowly past the horizon: the test's own nominal response
    shows the tail, and the design reads NOT settled, named in its failures and verdict."""
    d = fopdt_design
    bad = dataclasses.replace(d, qfilter=_slow_tail(d.qfilter))
    sc = objective_scenario(d.spec)
    doc = {"plant": {"num": d.plant.num, "den": d.plant.den, "delay": d.plant.delay},
           "q": {"num": bad.q.num[0][0], "den": bad.q.den[0][0]}}
    h = sc.t_final / 20000
    t = np.arange(0.0, 40 * sc.t_final, h)
    y = nominal_response(doc, t, sc.disturbance_start)
    assert late_fraction(y, t, sc.disturbance_start, 32 * sc.t_final) > 10 * SETTLED
    assert not bad.settling.settled and bad.settling.doublings == 5
    assert any(f.startswith("not settled") for f in bad.failures())
    assert bad.verdict()[0].startswith("NOT certified") and "not settled" in bad.verdict()[0]
    assert d.settling.settled and not any("settled" in f for f in d.failures())


def test_an_unsettled_loop_is_judged_on_a_doubled_horizon(fopdt_design):
    """A Q whose error rests only after several plant horizons: settled_worst_iae doubles the
    horizon until (25) holds (three times here), and its IAE is the IAE to 32 times the
    horizon (a single window reads a fraction of it)."""
    d = fopdt_design
    slow = _slow_tail(d.qfilter, w=0.4, zeta=0.15)
    sc = objective_scenario(d.spec)
    members = d.spec.family().members()[:3]
    s = settled_worst_iae(slow, d.plant, members, sc)
    assert s.settled and 2 <= s.doublings < 5 and s.horizon > 4 * sc.t_final
    window = settled_worst_iae(slow, d.plant, members, sc, doublings=0)
    assert not window.settled
    long = dataclasses.replace(sc, t_final=32 * sc.t_final)
    whole = simulate_batch(LoopFilters.from_qfilter(slow), d.plant, members, long)
    assert s.worst_iae == pytest.approx(np.max(whole.metrics["iae"]), rel=0.01)
    assert window.worst_iae < 0.99 * s.worst_iae


def test_a_noisy_scenario_is_judged_on_its_own_horizon(fopdt_design):
    """Noise never rests: the horizon is not doubled for it, and settling is not judged."""
    d = fopdt_design
    sc = dataclasses.replace(objective_scenario(d.spec), noise_std=0.01)
    s = settled_worst_iae(_slow_tail(d.qfilter), d.plant, [d.plant], sc)
    assert s.doublings == 0 and not s.judged and s.settled and s.horizon == sc.t_final


def test_the_first_run_may_go_longer_without_changing_the_judgment(fopdt_design):
    """``start`` (the doublings of the first run, a search's guess) changes only the cost:
    from every start the same horizon, doublings, late fraction and worst IAE, and that IAE
    is the test's own trapezoid of |y| on a run of exactly that horizon.  A guess past the
    horizon that settles is judged on the start of the longer run (a prefix that read the
    whole run would report the longer horizon's larger IAE)."""
    d = fopdt_design
    slow = _slow_tail(d.qfilter, w=0.4, zeta=0.15)
    sc = objective_scenario(d.spec)
    members = d.spec.family().members()[:3]
    ref = settled_worst_iae(slow, d.plant, members, sc)
    assert 2 <= ref.doublings < 5
    for start in range(6):
        assert settled_worst_iae(slow, d.plant, members, sc, start=start) == ref
    exact = dataclasses.replace(sc, t_final=ref.horizon)
    run = simulate_batch(LoopFilters.from_qfilter(slow), d.plant, members, exact)
    assert run.t[-1] == pytest.approx(ref.horizon)
    own = max(np.trapezoid(np.abs(y), run.t) for y in run.y)
    assert ref.worst_iae == pytest.approx(own, rel=1e-9)


def test_a_bound_stops_the_judgment_once_the_iae_passes_it(fopdt_design):
    """``above``: the first horizon whose worst IAE passes the bound ends the judgment with
    ``exceeded`` and a value between the bound and the settled IAE (an IAE only grows with
    the horizon); a bound above the settled IAE changes nothing."""
    d = fopdt_design
    slow = _slow_tail(d.qfilter, w=0.4, zeta=0.15)
    sc = objective_scenario(d.spec)
    members = d.spec.family().members()[:3]
    ref = settled_worst_iae(slow, d.plant, members, sc)
    window = settled_worst_iae(slow, d.plant, members, sc, doublings=0)
    cut = settled_worst_iae(slow, d.plant, members, sc, above=0.5 * window.worst_iae)
    assert cut.exceeded and cut.doublings == 0 and cut.horizon == sc.t_final
    assert cut.worst_iae == pytest.approx(window.worst_iae)
    assert 0.5 * window.worst_iae < cut.worst_iae < ref.worst_iae
    assert settled_worst_iae(slow, d.plant, members, sc, above=1.01 * ref.worst_iae) == ref
    assert not ref.exceeded


def test_a_loop_whose_error_grows_stops_doubling_and_is_not_settled():
    """A member of the opposite sign (gain -0.5 on ``1/(s + 1)``) under ``Q = 1/(0.2 s + 1)``:
    the loop's pole solves ``0.2 s + 1 + (k - 1) = 0`` (here, by numpy), s = 2.5 in the right
    half plane. Its error grows without bound, so one doubling shows it (the peak, at the end,
    rises more than tenfold) and no longer horizon is run; the nominal loop still settles."""
    from dobsyn.synthesis.fixed import fixed_form

    spec = dobsyn.Spec.from_tf(control.tf([1.0], [1.0, 1.0]), 0.0)
    plant, sc = spec.family().nominal, objective_scenario(spec)
    k = -0.5
    assert np.roots(np.polyadd([0.2, 1.0], [k - 1.0]))[0].real == pytest.approx(2.5)
    member = dobsyn.DelayPlant.from_coefficients([k], [1.0, 1.0], 0.0)
    qf = fixed_form(plant, 0.2, [plant]).qfilter
    s = settled_worst_iae(qf, plant, [plant, member], sc)
    assert s.growing and not s.settled and s.doublings == 1
    assert np.isfinite(s.worst_iae) and s.late_fraction == 1.0
    assert settled_worst_iae(qf, plant, [plant], sc).settled


#: a family whose worst member moves with Q: a fast Q's is (K 1.4, tau 0.8), a slow one's
#: (K 1.4, T 2, tau 1.2)
WIDE_FOPDT = """
[plant]
model = "K/(T*s + 1)"
delay = "tau"
[plant.nominal]
K = 1.0
T = 1.0
tau = 1.0
[plant.uncertain]
K = [0.6, 1.4]
T = [0.5, 2.0]
tau = [0.8, 1.2]
"""


def _member_iae(qf: QFilter, plant, members, sc, horizon: float) -> np.ndarray:
    """Each member's IAE on ``horizon``: the test's trapezoid of |y| over one run."""
    run = simulate_batch(LoopFilters.from_qfilter(qf), plant, members,
                         dataclasses.replace(sc, t_final=horizon))
    return np.array([np.trapezoid(np.abs(y), run.t) for y in run.y])


def test_a_search_screens_on_the_binding_members_and_decides_as_on_all(tmp_path, monkeypatch):
    """A bounded call of a search first judges the members that bound the last full judgment.
    After a fast Q, a slow Q's worst member is not among them: with a bound between what the
    screened members show and the family's worst, every member is judged and the call says
    "above the bound" only when the family's worst IAE is; with a bound under the screened
    figure only those three members are simulated; an unbounded call is the family's worst."""
    from dobsyn.simulation import runs, searching_worst_iae, worst_iae
    from dobsyn.synthesis.fixed import fixed_form

    cfg = tmp_path / "wide.toml"
    cfg.write_text(WIDE_FOPDT)
    spec = dobsyn.load_config(cfg)
    fam = spec.family()
    plant, members, sc = fam.nominal, fam.members(), objective_scenario(spec)
    fast, slow = (fixed_form(plant, lam, members).qfilter for lam in (0.4, 2.0))
    first = settled_worst_iae(fast, plant, members, sc)
    binding = np.argsort(_member_iae(fast, plant, members, sc, first.horizon))[::-1][:3]
    family = worst_iae(slow, plant, members, sc)
    screened = worst_iae(slow, plant, [members[i] for i in binding], sc)
    assert screened < 0.95 * family   # the slow Q's worst member is not a fast one's
    simulated = []
    real_batch = runs.simulate_batch
    monkeypatch.setattr(runs, "simulate_batch", lambda f, n, m, s: simulated.append(m)
                        or real_batch(f, n, m, s))
    for bound in (0.5 * (screened + family), 1.01 * family, 0.99 * family, 0.9 * screened):
        search = searching_worst_iae(plant, members, sc)
        assert search(fast) == pytest.approx(first.worst_iae, rel=1e-12)
        simulated.clear()
        value = search(slow, bound)
        above = family > bound
        assert (value > bound) == above, bound
        if not above:
            assert value == pytest.approx(family, rel=1e-12)
        assert {id(m) for m in simulated[0]} == {id(members[i]) for i in binding}
        assert (len(simulated) == 1) == (bound < screened)
    assert searching_worst_iae(plant, members, sc)(slow) == pytest.approx(family, rel=1e-12)
