"""Each certificate against an independent computation, including designs made bad on purpose."""

import control
import numpy as np
import pytest

from dobsyn import QFilter, certify
from dobsyn.lti import rolloff_filter
from reference import nyquist_encirclements, process_plant, tf_eval, verify


def allpass_q(plant, lam, gain=1.0):
    """Q = gain * A(s)/(lam s + 1)^rho: the fixed-form NMP DOB of earlier work."""
    return QFilter.from_structure(plant, rolloff_filter(lam, plant.relative_degree),
                                  control.tf([gain], [1.0]))


def as_json(qf, plant, w_t=None):
    d = {"plant": {"num": list(plant.num), "den": list(plant.den), "delay": plant.delay,
                   "rhp_zeros": [[z.real, z.imag] for z in plant.rhp_zeros]},
         "q": {"num": list(qf.q.num[0][0]), "den": list(qf.q.den[0][0])},
         "q_over_pn": {"num": list(qf.q_over_pn.num[0][0]), "den": list(qf.q_over_pn.den[0][0])}}
    if w_t is not None:
        d["uncertainty_weight"] = {"num": list(w_t.num[0][0]), "den": list(w_t.den[0][0])}
    return d


@pytest.fixture(scope="module")
def fam(process_spec):
    return process_spec.family()


def members_of(fam):
    return [process_plant(**p) for p in fam.member_params()]


def test_robust_fixed_form_certificates_match_reference(fam):
    plant = fam.nominal
    qf = allpass_q(plant, 1.5)
    w_t = control.tf([0.5, 0.2], [0.25, 1.0])
    c = certify(qf, fam, w_t)
    ref = verify(as_json(qf, plant, w_t), members_of(fam))
    assert c.q_stable and c.q_over_pn_stable and c.q_over_pn_proper
    assert c.dc_gain == pytest.approx(1.0, abs=1e-12)
    assert c.family_all_stable
    assert c.family_worst_rs == pytest.approx(ref["family_worst_rs"], rel=1e-3)
    assert c.robust_stability_margin == pytest.approx(ref["rs_margin"], rel=1e-4)
    assert c.noise_gain == pytest.approx(ref["noise_gain"], rel=1e-4)
    assert c.disturbance_bandwidth == pytest.approx(ref["bandwidth"], rel=1e-3)
    assert c.failures() == []


def test_aggressive_q_is_flagged_non_robust(fam):
    """A fast allpass Q destabilizes part of the family: the exact Nyquist must say which."""
    plant = fam.nominal
    qf = allpass_q(plant, 0.02)
    c = certify(qf, fam)
    members = members_of(fam)
    s = 1j * np.concatenate([np.linspace(0, 2e4, 400_000), np.geomspace(1e-4, 2e4, 20_000)])
    s.sort()
    q = tf_eval(qf.q.num[0][0], qf.q.den[0][0], s) * np.exp(-s * plant.delay)
    pn = tf_eval(plant.num, plant.den, s) * np.exp(-s * plant.delay)
    ref_unstable = [i for i, (a, b, t) in enumerate(members)
                    if nyquist_encirclements(1 + q * (tf_eval(a, b, s) * np.exp(-s * t) / pn - 1))]
    assert ref_unstable, "test premise: some member must be unstable"
    assert not c.family_all_stable
    assert list(c.family_unstable_members) == ref_unstable
    assert c.family_worst_rs > 1
    assert any("Nyquist" in f for f in c.failures())


def test_conventional_dob_is_internally_unstable(fam):
    """Plain Pn^{-1} on an NMP plant: Q Pn^{-1} has the RHP zero as a pole."""
    plant = fam.nominal
    qf = QFilter.from_q(plant, control.tf([1.0], [0.5, 1.0]))
    c = certify(qf, fam)
    assert not c.q_over_pn_stable
    poles = np.roots(qf.q_over_pn.den[0][0])
    assert np.any(np.isclose(poles, 2.0))
    assert any("internal stability" in f for f in c.failures())


def test_dc_gain_not_one_is_flagged(fam):
    c = certify(allpass_q(fam.nominal, 1.5, gain=0.9), fam)
    assert c.dc_gain == pytest.approx(0.9)
    assert any("Q(0)" in f for f in c.failures())


def test_rs_target_and_noise_bound_are_enforced_in_failures(fam):
    qf = allpass_q(fam.nominal, 1.5)
    c = certify(qf, fam, control.tf([0.5, 0.2], [0.25, 1.0]))
    assert any("RS margin" in f for f in c.failures(rs_target=0.5 * c.robust_stability_margin))
    assert any("noise gain" in f for f in c.failures(noise_gain=0.5 * c.noise_gain))


def test_recovery_bandwidth_matches_definition(fam):
    """|Delta (1 - Q')/M| first reaches 0.1 at the reported frequency, for the worst member."""
    plant = fam.nominal
    qf = allpass_q(plant, 1.5)
    c = certify(qf, fam)
    w = np.geomspace(1e-4, c.recovery_bandwidth * 1.5, 20_000)
    s = 1j * w
    q = tf_eval(qf.q.num[0][0], qf.q.den[0][0], s) * np.exp(-s * plant.delay)
    pn = tf_eval(plant.num, plant.den, s) * np.exp(-s * plant.delay)
    err = np.zeros_like(w)
    for a, b, t in members_of(fam):
        p = tf_eval(a, b, s) * np.exp(-s * t)
        pc = p / (1 + q * (p / pn - 1))
        err = np.maximum(err, np.abs(pc / pn - 1))
    first = w[np.flatnonzero(err >= 0.1)[0]]
    assert c.recovery_bandwidth == pytest.approx(first, rel=2e-3)


def test_each_failed_certificate_is_one_line_naming_it(fam):
    """``failures`` of a certified design with one certificate turned false at a time: one
    line each, worded as the report and the CLI print it (a mutant that appended None,
    dropped a line or changed its words passed every other test); a figure at its limit
    passes."""
    import dataclasses

    from dobsyn.options import LIMIT_TOL
    good = certify(allpass_q(fam.nominal, 1.5), fam, control.tf([0.5, 0.2], [0.25, 1.0]))
    assert good.failures() == []
    improper = "Q Pn^-1 is improper (relative degree R2 fails)"
    cases = [({"q_stable": False}, "Q is unstable"),
             ({"q_over_pn_stable": False}, "Q Pn^-1 is unstable (internal stability R1 fails: "
              "Q does not vanish at the RHP zeros, or Pn^-1 is used directly)"),
             ({"q_proper": False}, improper),
             ({"q_over_pn_proper": False}, improper),
             ({"dc_gain": 0.9}, "Q(0) = 0.9 != 1"),
             ({"family_all_stable": False, "family_unstable_members": (3, 5)},
              "exact-delay Nyquist fails for members [3, 5]"),
             ({"robust_stability_margin": 1.23456}, "RS margin ||W_T Q||_inf = 1.235 > 1"),
             ({"noise_gain": 30.0}, "noise gain 30 > 20")]
    for change, line in cases:
        assert dataclasses.replace(good, **change).failures(noise_gain=20.0) == [line], change
    at_limit = dataclasses.replace(good, robust_stability_margin=0.8,
                                   noise_gain=20.0 * (1 + LIMIT_TOL))
    assert at_limit.failures(rs_target=0.8, noise_gain=20.0) == []
    assert dataclasses.replace(at_limit, noise_gain=20.00004).failures(
        rs_target=0.8, noise_gain=20.0) == ["noise gain 20.00004 > 20"]
    assert dataclasses.replace(good, robust_stability_margin=0.8 + 1e-9).failures(
        rs_target=0.8) == ["RS margin ||W_T Q||_inf = 0.800000001 > 0.8"]


def test_the_remaining_figures_match_a_dense_grid(fam):
    """The sensitivity peak max |1 - Q'| and the least |M| = |1 + Q' Delta_p| over the
    members, on the test's own dense grid; the count checked; no W_T, no RS margin."""
    plant = fam.nominal
    qf = allpass_q(plant, 1.5)
    members = members_of(fam)
    c = certify(qf, fam)
    s = 1j * np.concatenate([[0.0], np.geomspace(1e-4, 1e4, 200_000)])
    q = tf_eval(qf.q.num[0][0], qf.q.den[0][0], s) * np.exp(-s * plant.delay)
    pn = tf_eval(plant.num, plant.den, s) * np.exp(-s * plant.delay)
    m = [np.min(np.abs(1 + q * (tf_eval(a, b, s) * np.exp(-s * t) / pn - 1)))
         for a, b, t in members]
    assert c.sensitivity_peak == pytest.approx(np.max(np.abs(1 - q)), rel=1e-4)
    assert c.family_min_abs_m == pytest.approx(min(m), rel=1e-3)
    assert c.family_members_checked == len(members) and c.robust_stability_margin is None


@pytest.mark.filterwarnings("ignore::RuntimeWarning")   # Q evaluated at its own pole, w = 0
def test_a_q_with_a_pole_at_the_origin_or_an_improper_q_over_pn_is_not_certified(fam):
    """Q = A/(s (s + 1)) has a pole on the axis: not stable (a strict inequality); Q Pn^-1
    with more zeros than poles has no finite noise gain, and no member can be counted
    stable then."""
    plant = fam.nominal
    marginal = QFilter.from_structure(plant, rolloff_filter(1.5, plant.relative_degree),
                                      control.tf([1.0], [1.0, 0.0]))
    c = certify(marginal, fam)
    assert not c.q_stable and not c.q_over_pn_stable   # Q Pn^-1 keeps the pole at 0
    assert any("Q is unstable" in f for f in c.failures())
    improper = QFilter.from_structure(plant, control.tf([1.0], [1.0]), control.tf([1.0], [1.0]))
    assert improper.q_over_pn.num[0][0].size > improper.q_over_pn.den[0][0].size
    c = certify(improper, fam)
    assert c.q_proper   # Q = A itself: biproper is proper
    assert not c.q_over_pn_proper and c.noise_gain == float("inf")
    assert list(c.family_unstable_members) == list(range(c.family_members_checked))


def test_the_members_given_are_the_members_checked_and_the_record_is_kept(fam):
    """certify on a chosen list of members: counted and indexed in that list; the recovery
    bandwidth needs two plants to differ (None on the nominal alone); the synthesis record
    (gamma, Pade order and error) is kept as given."""
    plant = fam.nominal
    qf = allpass_q(plant, 0.02)   # unstable on part of the family (the test above)
    members = fam.members()
    c_all = certify(qf, fam)
    bad = list(c_all.family_unstable_members)
    picked = [members[bad[0]], plant]
    c = certify(qf, fam, members=picked, gamma=1.25, pade_order=3, pade_error=1e-4)
    assert c.family_members_checked == 2 and list(c.family_unstable_members) == [0]
    assert (c.gamma, c.pade_order, c.pade_error) == (1.25, 3, 1e-4)
    assert c.recovery_bandwidth is not None
    assert certify(allpass_q(plant, 1.5), fam, members=[plant]).recovery_bandwidth is None
    assert certify(allpass_q(plant, 1.5), fam, members=[members[bad[0]]]).recovery_bandwidth \
        is None   # one member, even off the nominal: no family to recover over


def test_a_measured_member_is_certified_with_its_between_point_bound(fam):
    """A member known by ten measured points (model rule): its Delta is the residual
    e_k = h_k / F(j w_k) - 1 interpolated in log w, and anywhere it may be off by
    r = max(|e_k|, |e_k+1|) |F| / |Pn| (docs/method.md, measured members).  The RS figure is
    max |Q'| (|Delta| + r) and |M| is bounded below by |1 + Q' Delta| - |Q'| r, computed here
    on the test's own grid; with the bound, an aggressive Q is refused on this member that
    the same points joined linearly (no bound) would pass."""
    from dobsyn.measured import measured_plant

    plant = fam.nominal
    a, b, tau = members_of(fam)[-1]
    w_data = np.geomspace(0.02, 20.0, 10)
    h = tf_eval(a, b, 1j * w_data) * np.exp(-1j * w_data * tau)
    e = h / (tf_eval(plant.num, plant.den, 1j * w_data) * np.exp(-1j * w_data * plant.delay)) - 1

    w = np.union1d(np.geomspace(1e-4, 1e4, 200_000), w_data)
    lw = np.log(w_data)
    delta = (np.interp(np.log(w), lw, e.real) + 1j * np.interp(np.log(w), lw, e.imag))
    pair = np.maximum(np.abs(e[:-1]), np.abs(e[1:]))
    k = np.clip(np.searchsorted(w_data, w, side="right") - 1, 0, pair.size - 1)
    r = np.where(np.isin(w, w_data), np.maximum(pair[k], pair[np.clip(k - 1, 0, None)]), pair[k])
    r = np.where(w < w_data[0], abs(e[0]), np.where(w > w_data[-1], abs(e[-1]), r))

    for lam, stable in ((0.2, True), (0.07, False)):
        qf = allpass_q(plant, lam)
        q = (tf_eval(qf.q.num[0][0], qf.q.den[0][0], 1j * w) * np.exp(-1j * w * plant.delay))
        member = measured_plant(plant.num, plant.den, plant.delay, w_data, h)
        c = certify(qf, fam, members=[plant, member])
        assert c.family_worst_rs == pytest.approx(np.max(np.abs(q) * (np.abs(delta) + r)),
                                                  rel=1e-3)
        least = min(1.0, np.min(np.abs(1 + q * delta) - np.abs(q) * r))
        assert c.family_min_abs_m == pytest.approx(least, rel=1e-3, abs=1e-4)
        assert c.family_all_stable is stable and c.family_unstable_members == (() if stable
                                                                               else (1,))
        joined = measured_plant(plant.num, plant.den, plant.delay, w_data, h, between="linear")
        assert certify(qf, fam, members=[plant, joined]).family_all_stable
