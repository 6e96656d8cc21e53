"""The default engine "best" (issue 11): the least worst-case IAE among the H-infinity, fixed
form and convex-IAE candidates within every limit, checked against the test's own fixed-form
scan and the independent verifier."""

import dataclasses

import control
import numpy as np
import pytest

import dobsyn
from conftest import process_members
from dobsyn.objective import objective_scenario
from dobsyn.simulation import worst_iae
from reference import tf_eval, verify


def test_the_best_design_is_the_least_worst_iae_of_its_candidates(process_best):
    sel = process_best.selection
    feasible = [c for c in sel["candidates"] if c["feasible"]]
    assert {c["name"] for c in sel["candidates"]} == {"hinf", "fixed", "fsp", "convex_iae"}
    assert sel["objective_value"] == min(c["worst_iae"] for c in feasible)
    # and the number is what the chosen Q does on the family (same members, same scenario)
    spec = process_best.spec
    members = spec.family().members()
    assert worst_iae(process_best.qfilter, process_best.plant, members,
                     objective_scenario(spec)) == pytest.approx(sel["objective_value"], rel=1e-9)


def test_no_fixed_form_within_the_limits_does_better(process_best):
    """The test's own scan of Q = A(s)/(lam s + 1) (A written by hand for the zero at 2),
    limits checked on its own grid over the design's members; every admissible lam's worst
    IAE is at least the default design's."""
    spec = process_best.spec
    fam = spec.family()
    members = fam.members()
    sc = objective_scenario(spec)
    w = np.geomspace(1e-3, 1e3, 20000)
    s = 1j * w
    pn = tf_eval([-0.5, 1.0], [2.0, 3.0, 1.0], s) * np.exp(-0.3 * s)
    env = np.max([np.abs(m.freqresp(w) / pn - 1) for m in members], axis=0)
    admissible = []
    for lam in np.geomspace(0.05, 3.0, 40):
        q = (-s + 2) / (s + 2) / (lam * s + 1)
        qp = q / tf_eval([-0.5, 1.0], [2.0, 3.0, 1.0], s)
        if (np.max(env * np.abs(q)) <= 0.8 and np.max(np.abs(qp)) <= 20.0
                and np.max(np.abs(1 - q * np.exp(-0.3 * s))) <= 2.0):
            admissible.append(lam)
    assert len(admissible) > 5
    plant = process_best.plant
    best_fixed = np.inf
    for lam in admissible[:8]:   # the fastest ones: IAE grows with lam beyond the optimum
        qf = dobsyn.QFilter((control.tf([-1.0, 2.0], np.polymul([1.0, 2.0], [lam, 1.0])),),
                            (control.tf([2.0, 3.0, 1.0], np.polymul([lam, 1.0], [0.5, 1.0])),),
                            0.3)
        best_fixed = min(best_fixed, worst_iae(qf, plant, members, sc))
    assert process_best.selection["objective_value"] <= best_fixed * (1 + 1e-3)


def test_the_best_design_verifies_on_fresh_members_within_ms(process_best):
    d = process_best.to_dict()
    ref = verify(d, process_members(200, seed=77), rs_target=0.8, noise_bound=20.0,
                 n=100_000)
    assert ref["family_worst_rs"] <= 0.8
    w = np.geomspace(1e-4, 1e4, 200_000)
    s = 1j * w
    q = tf_eval(d["q"]["num"], d["q"]["den"], s) * np.exp(-0.3 * s)
    assert np.max(np.abs(1 - q)) <= 2.0 * (1 + 1e-3)      # the sensitivity bound ms = 2
    assert d["synthesis"]["requested_engine"] == "best"
    assert d["synthesis"]["selection"]["chosen"] == d["synthesis"]["selection"]["candidates"][
        [c["name"] for c in d["synthesis"]["selection"]["candidates"]].index(
            d["synthesis"]["selection"]["chosen"])]["name"]
    assert d["synthesis"]["limits"], "the process design ends on a limit the user set"


def test_a_design_past_the_sensitivity_bound_is_flagged(process_best):
    """The same Q judged against ms = 1.5 (its peak is about 1.9) must fail its certificates."""
    spec = dataclasses.replace(process_best.spec, design=dataclasses.replace(
        process_best.spec.design, ms=1.5))
    bad = dataclasses.replace(process_best, spec=spec)
    assert any("sensitivity peak" in f for f in bad.failures())
    assert process_best.passed


def test_delay_dominant_fopdt_beats_the_fixed_form_and_the_seed():
    """FOPDT with delay/lag 0.5 (+-10 % gain and delay): the default design's worst IAE is
    below the H-infinity design's and the best fixed form's (both among its candidates)."""
    d = dobsyn.design(dobsyn.Spec.from_tf(control.tf([1.0], [1.0, 1.0]), 0.5))
    vals = {c["name"]: c["worst_iae"] for c in d.selection["candidates"]}
    assert d.selection["objective_value"] < 0.9 * vals["hinf"]
    assert d.selection["objective_value"] <= vals["fixed"]
    assert d.passed


@pytest.mark.slow   # in CI; the quick loop's budget (docs/development.md)
def test_engine_fixed_is_the_best_candidate_alone_and_verifies(process_best):
    """engine = "fixed" returns the "fixed" candidate of engine "best" (same Q, same worst IAE),
    verified independently on fresh members; its Q is A(s)/(lam s + 1) for the zero at 2, times
    the lead-lag when that refinement won."""
    spec = dataclasses.replace(process_best.spec, design=dataclasses.replace(
        process_best.spec.design, engine="fixed"))
    d = dobsyn.design(spec)
    cand = next(c for c in process_best.selection["candidates"] if c["name"] == "fixed")
    assert d.engine == "fixed"
    assert worst_iae(d.qfilter, d.plant, spec.family().members(),
                     objective_scenario(spec)) == pytest.approx(cand["worst_iae"], rel=1e-9)
    doc = d.to_dict()
    verify(doc, process_members(200, seed=78), rs_target=0.8, noise_bound=20.0, n=100_000)
    lam = d.synthesis.lam
    w = np.geomspace(1e-3, 1e3, 2000)
    s = 1j * w
    hand = (-s + 2) / (s + 2) / (lam * s + 1)
    if d.synthesis.lead is not None:   # the lead-lag refinement won: (alpha s + 1)/(gamma s + 1)
        alpha, gamma = d.synthesis.lead
        hand = hand * (alpha * s + 1) / (gamma * s + 1)
        assert doc["synthesis"]["lead"] == [alpha, gamma]
    assert np.max(np.abs(tf_eval(doc["q"]["num"], doc["q"]["den"], s) - hand)) < 1e-9
    assert not d.failures()


@pytest.mark.slow
def test_the_lead_lag_beats_every_equal_time_constant_form_on_a_delay_dominant_plant(tmp_path):
    """e^{-s}/(0.1 s + 1)^2 (Astrom and Hagglund's G1, T = 0.1): engine "fixed" refines the
    form with a lead-lag, ``Q = (alpha s + 1)/((lam s + 1)^2 (gamma s + 1))``.  Checked here:
    Q is that product (evaluated by hand), it keeps every limit on this test's own grid, and
    its worst IAE is over 1 % below that of every admissible ``1/(lam s + 1)^2`` of this
    test's own scan (the same members and scenario)."""
    cfg = tmp_path / "g1.toml"
    cfg.write_text('[plant]\nmodel = "1/(0.1*s + 1)**2"\ndelay = 1.0\n[design]\nengine = "fixed"\n')
    spec = dobsyn.load_config(cfg)
    d = dobsyn.design(spec)
    assert d.passed and d.synthesis.lead is not None
    lam, (alpha, gamma) = d.synthesis.lam, d.synthesis.lead
    w = np.geomspace(1e-3, 1e3, 20000)
    s = 1j * w
    doc = d.to_dict()
    hand = (alpha * s + 1) / ((lam * s + 1) ** 2 * (gamma * s + 1))
    q = tf_eval(doc["q"]["num"], doc["q"]["den"], s)
    assert np.max(np.abs(q - hand)) < 1e-9
    fam = spec.family()
    members = fam.members()
    pn = 1 / (0.1 * s + 1) ** 2 * np.exp(-s)
    env = np.max([np.abs(m.freqresp(w) / pn - 1) for m in members], axis=0)

    def admissible(q):
        return (np.max(env * np.abs(q)) <= 0.8 * (1 + 1e-3)
                and np.max(np.abs(q * (0.1 * s + 1) ** 2)) <= 20.0 * (1 + 1e-3)
                and np.max(np.abs(1 - q * np.exp(-s))) <= 2.0 * (1 + 1e-3))
    assert admissible(hand)
    sc = objective_scenario(spec)
    ours = worst_iae(d.qfilter, d.plant, members, sc)
    plain = []
    for lam_ in np.geomspace(0.02, 1.0, 30):
        if admissible(1 / (lam_ * s + 1) ** 2):
            qf = dobsyn.QFilter((control.tf([1.0], np.polymul([lam_, 1.0], [lam_, 1.0])),),
                                (control.tf(np.polymul([0.1, 1.0], [0.1, 1.0]),
                                            np.polymul([lam_, 1.0], [lam_, 1.0])),), 1.0)
            plain.append(worst_iae(qf, d.plant, members, sc))
    assert len(plain) > 5
    assert ours < 0.99 * min(plain), (ours, min(plain))


def test_a_candidate_past_any_limit_is_not_admissible(process_best):
    """``meets_limits``, the default engine's test of each candidate, against this test's own
    figures of the chosen Q on the same members (numpy only, 100,000 points): with one limit
    put 10 % below the test's figure the candidate is refused, with every limit 10 % above
    it, accepted."""
    from dobsyn.synthesis.choice import meets_limits
    d0, doc = process_best.spec.design, process_best.to_dict()
    members = process_best.members
    w = np.geomspace(1e-4, 1e4, 100_000)
    s = 1j * w
    p = doc["plant"]
    pn = tf_eval(p["num"], p["den"], s) * np.exp(-p["delay"] * s)
    q = tf_eval(doc["q"]["num"], doc["q"]["den"], s)
    env = np.max([np.abs(tf_eval(m.num, m.den, s) * np.exp(-m.delay * s) / pn - 1)
                  for m in members], axis=0)
    figures = {"rs_target": float(np.max(env * np.abs(q))),
               "noise_gain": float(np.max(np.abs(tf_eval(doc["q_over_pn"]["num"],
                                                          doc["q_over_pn"]["den"], s)))),
               "ms": float(np.max(np.abs(1 - q * np.exp(-p["delay"] * s))))}
    for key, value in figures.items():
        tight = dataclasses.replace(d0, **{key: 0.9 * value})
        assert not meets_limits(process_best.plant, process_best.qfilter, members, tight)[0], key
    loose = dataclasses.replace(d0, **{k: 1.1 * v for k, v in figures.items()})
    assert meets_limits(process_best.plant, process_best.qfilter, members, loose)[0]
