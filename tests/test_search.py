"""The shared searches (dobsyn.search) against results derived by hand: every tuned method
(the fixed form's lam, the PID's tau_c, the FSP and lead-lag time constants) is found by
these, so a fault here skews every comparison at once."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dobsyn.search import least_cost_upward, limit_slack, optimize, smallest_passing


class Calls:
    """``make`` that records the knobs it was asked for and returns them."""

    def __init__(self):
        self.knobs = []

    def __call__(self, k):
        self.knobs.append(k)
        return k


def test_bisection_halves_the_log_bracket_toward_the_first_passing_knob():
    """[1, 10] for "k >= 3.7": log10 brackets [0, 1] -> mid .5 fails -> [.5, 1] -> .75
    passes -> [.5, .75] -> .625 passes: three bisections give 10**.625."""
    make = Calls()
    r, passed = smallest_passing(make, lambda k: k >= 3.7, 1.0, 10.0, iters=3)
    assert passed and r == pytest.approx(10 ** 0.625, rel=1e-12)
    assert make.knobs == pytest.approx([10.0, 10 ** 0.5, 10 ** 0.75, 10 ** 0.625], rel=1e-12)


def test_bisection_converges_from_above_and_stops_at_its_ratio():
    r, passed = smallest_passing(Calls(), lambda k: k >= 3.7, 1.0, 10.0)
    assert passed and 3.7 <= r < 3.7 * 1.001
    make = Calls()   # ratio 2: after .5 (fails) and .75 (passes) the bracket is 10**.25 < 2
    r, _ = smallest_passing(make, lambda k: k >= 3.7, 1.0, 10.0, ratio=2.0)
    assert r == pytest.approx(10 ** 0.75) and len(make.knobs) == 3


def test_bisection_reports_a_bracket_whose_top_fails():
    make = Calls()
    assert smallest_passing(make, lambda k: k >= 20.0, 1.0, 10.0) == (10.0, False)
    assert make.knobs == [10.0]


def test_a_failing_top_is_scanned_for_a_window_when_asked():
    """An unstable plant's knobs pass on a window (2 to 3 here): the scan finds it, the
    bisection then closes on its lower end; without a window it reports the top's failure."""
    make = Calls()
    knob, ok = smallest_passing(make, lambda k: 2.0 <= k <= 3.0, 0.1, 100.0, 60, 1.001, scan=33)
    assert ok and knob == pytest.approx(2.0, rel=2e-3) and knob >= 2.0
    make = Calls()
    assert smallest_passing(make, lambda k: False, 1.0, 10.0, scan=5) == (10.0, False)
    assert len(make.knobs) == 1 + 5   # the top, then the scan


def test_the_upward_scan_takes_the_least_cost_and_stops_after_two_rises():
    """Knobs 1.25**k against (ln k - ln 3)**2: the nearest, 1.25**5 = 3.05, wins; 1.25**6
    and 1.25**7 rise, so the scan ends there (8 knobs made)."""
    make = Calls()
    r, c = least_cost_upward(make, lambda k, above: (math.log(k) - math.log(3.0)) ** 2,
                             1.0)
    assert r == pytest.approx(1.25 ** 5) and c == pytest.approx(math.log(1.25 ** 5 / 3) ** 2)
    assert make.knobs == pytest.approx([1.25 ** k for k in range(8)])


def test_a_single_rise_does_not_stop_the_scan_and_ties_keep_the_smaller_knob():
    costs = {0: 5.0, 1: 6.0, 2: 4.0, 3: 7.0, 4: 8.0, 5: 1.0}
    make = Calls()
    r, c = least_cost_upward(make, lambda k, above=0: costs[round(math.log2(k))], 1.0,
                             step=2.0)
    assert (r, c) == (4.0, 4.0) and make.knobs == [1.0, 2.0, 4.0, 8.0, 16.0]   # 32 unseen
    make = Calls()
    assert least_cost_upward(make, lambda k, above=0: 1.0, 1.0, step=2.0) == (1.0, 1.0)
    assert make.knobs == [1.0, 2.0, 4.0]


def test_a_cost_that_stops_above_the_best_so_far_gives_the_same_scan():
    """The scan passes its best cost as ``above``; a cost that then answers only "more"
    (any value above it, here above + 1e-9) makes the same knobs and returns the same best;
    a scan that passed a bound below its best (a planted bug) would end elsewhere."""
    costs = {0: 5.0, 1: 6.0, 2: 4.0, 3: 7.0, 4: 8.0, 5: 1.0}
    true = lambda k: costs[round(math.log2(k))]   # noqa: E731
    asked = []

    def bounded(k, above=math.inf):
        asked.append(above)
        return above + 1e-9 if true(k) > above else true(k)
    exact, bound = Calls(), Calls()
    assert least_cost_upward(bound, bounded, 1.0, step=2.0) == \
        least_cost_upward(exact, lambda k, above=0: true(k), 1.0, step=2.0) == (4.0, 4.0)
    assert bound.knobs == exact.knobs
    assert asked == [math.inf, 5.0, 5.0, 4.0, 4.0]   # the best so far, each time


def test_a_scan_on_lower_bounds_confirms_the_least_cost_of_the_knobs_it_scanned():
    """With ``bound`` (at most the cost), the scan compares bounds and computes costs only
    for the knobs of least bound until the least is a cost: here the bound of knob 4 is
    tight and least but its cost is not (bound 2, cost 9), so knob 16 (bound 3, cost 3) is
    confirmed next and wins; knob 8's bound (10) is never confirmed.  A scan that returned
    the least bound (a planted bug) would answer knob 4 at 2."""
    costs = {0: 5.0, 1: 6.0, 2: 9.0, 3: 10.0, 4: 3.0}
    bounds = {0: 5.0, 1: 6.0, 2: 2.0, 3: 10.0, 4: 3.0}
    confirmed = []

    def cost(k, above=math.inf):
        confirmed.append(k)
        return costs[round(math.log2(k))]
    make = Calls()
    r, c = least_cost_upward(make, cost, 1.0, step=2.0,
                             bound=lambda k: bounds[round(math.log2(k))])
    assert (r, c) == (16.0, 3.0)
    assert make.knobs == [1.0, 2.0, 4.0, 8.0, 16.0]   # two rises on bounds: 8, then 16
    assert confirmed == [1.0, 4.0, 16.0]   # the first knob, then the least bounds in turn
    for k, v in costs.items():   # the least cost of the knobs scanned
        assert c <= v or 2.0 ** k not in make.knobs


def test_the_scan_reuses_the_first_result_and_ends_at_its_last_step():
    make = Calls()
    r, c = least_cost_upward(make, lambda k, above=0: -k, 1.0, first=1.0, step=2.0,
                             steps=3)
    assert (r, c) == (8.0, -8.0) and make.knobs == [2.0, 4.0, 8.0]


def test_limit_slack_is_the_log_ratio_with_non_finite_figures_far_outside():
    s = limit_slack([0.5, 2.0, float("nan"), float("inf"), 1.0, 0.0],
                    [1.0, 1.0, 1.0, 1.0, float("inf"), 1.0])
    assert s[:2] == pytest.approx([math.log(2.0), math.log(0.5)])
    assert list(s[2:4]) == [-1e3, -1e3] and s[4] == 1e3 and s[5] == math.inf
    # 0/0 and an undefined limit have no ratio: far outside, never NaN
    assert list(limit_slack([0.0, 1.0], [0.0, float("nan")])) == [-1e3, -1e3]


def _bowl(k):
    return (k[0] - 2.0) ** 2 + (k[1] - 3.0) ** 2


def test_the_optimizer_finds_the_constrained_minimum():
    """min (k0 - 2)^2 + (k1 - 3)^2 subject to k0 <= 1.5 from (1, 1): (1.5, 3)."""
    r, c = optimize(lambda k: k, np.log([1.0, 1.0]), lambda k: [math.log(1.5 / k[0])], _bowl)
    assert r == pytest.approx([1.5, 3.0], abs=2e-2) and c == pytest.approx(0.25, abs=2e-2)
    assert r[0] <= 1.5


def test_the_optimizer_never_returns_worse_than_its_start_nor_an_unchecked_point():
    start = np.log([2.0, 3.0])   # the unconstrained minimum itself
    r, c = optimize(lambda k: k, start, lambda k: [0.0], _bowl)
    assert c == _bowl(np.exp(start)) and r == pytest.approx(np.exp(start), rel=1e-15)
    # a check that refuses every other point leaves the start
    r, c = optimize(lambda k: k, np.log([1.0, 1.0]), lambda k: [1.0], _bowl,
                    check=lambda k: k if np.allclose(k, 1.0) else None)
    assert r == pytest.approx([1.0, 1.0]) and c == _bowl([1.0, 1.0])
    # a check that refuses only the best point: the next admissible one, better than the start
    seen = []

    def fussy(k):
        seen.append(_bowl(k))
        return None if len(seen) == 1 else k
    r, c = optimize(lambda k: k, np.log([1.0, 1.0]), lambda k: [1.0], _bowl, check=fussy)
    assert c == _bowl(r) and seen[0] <= c < _bowl([1.0, 1.0])
    # at most the five best are checked (each check is a full certificate), then the start
    calls = []

    def sixth(k):
        calls.append(k)
        return k if len(calls) == 6 else None
    r, c = optimize(lambda k: k, np.log([1.0, 1.0]), lambda k: [1.0], _bowl, check=sixth)
    assert len(calls) == 6 and r == pytest.approx([1.0, 1.0]) and c == _bowl([1.0, 1.0])


def test_an_infeasible_or_unstable_trial_is_never_the_answer():
    """Points past the limit (k0 > 1.5) or with an infinite cost (k1 > 3.5) are refused."""
    def cost(k):
        return math.inf if k[1] > 3.5 else _bowl(k)
    r, c = optimize(lambda k: k, np.log([1.0, 1.0]), lambda k: [math.log(1.5 / k[0])], cost)
    assert r[0] <= 1.5 and r[1] <= 3.5 and math.isfinite(c)


def test_small_costs_and_large_slacks_are_not_confused():
    """Costs near 1e-3 beside slacks near 7 (an inactive limit): the unconstrained minimum."""
    r, c = optimize(lambda k: k, np.log([1.0, 1.0]), lambda k: [math.log(1e3 / k[0])],
                    lambda k: 1e-3 * _bowl(k))
    assert r == pytest.approx([2.0, 3.0], abs=2e-2) and c < 1e-5


def test_the_evaluation_budget_is_iterations_per_run():
    """At most 1 + OPTIMIZER_RESTARTS runs of ``iterations`` evaluations (plus the start):
    the tuners' cost, and what keeps a comparison's time bounded."""
    from dobsyn.search import OPTIMIZER_RESTARTS
    make = Calls()
    optimize(make, np.log([0.1, 0.1]), lambda k: [1.0], _bowl, iterations=10)
    assert 10 < len(make.knobs) <= (1 + OPTIMIZER_RESTARTS) * 10 + 1


def test_the_start_is_returned_through_the_check_or_as_it_is():
    start = np.log([2.0, 3.0])   # nothing improves on it

    def certified(k):
        return ("certified", tuple(np.round(k, 9)))
    r, _ = optimize(lambda k: k, start, lambda k: [0.0], _bowl, check=certified)
    assert r == ("certified", (2.0, 3.0))
    r, c = optimize(lambda k: k, start, lambda k: [0.0], _bowl, check=lambda k: None)
    assert r == pytest.approx([2.0, 3.0]) and c == _bowl(np.exp(start))


def _watched(monkeypatch, x0, cost, limit=1.5, iterations=6):
    """``optimize`` on ``cost`` subject to ``k0 <= limit`` from ``x0``, with each of its
    runs' starting point and how many points had been evaluated before it (scipy's minimize
    watched through the module the optimizer imports it from)."""
    import scipy.optimize
    real, starts, evaluated = scipy.optimize.minimize, [], []

    def watched(fun, x, **kw):
        starts.append((np.array(x, dtype=float), len(evaluated)))
        return real(fun, x, **kw)
    monkeypatch.setattr(scipy.optimize, "minimize", watched)

    def make(k):
        evaluated.append(np.log(k))
        return k
    optimize(make, np.log(x0), lambda k: [math.log(limit / k[0])], cost,
             iterations=iterations)
    return starts, evaluated


def test_each_restart_starts_from_the_best_admissible_point_so_far(monkeypatch):
    """Runs cut short (6 evaluations) leave the minimum unreached; each next run starts
    where the best admissible point evaluated so far is, not the start nor the runner-up."""
    starts, evaluated = _watched(monkeypatch, [0.1, 0.1], _bowl)
    assert len(starts) >= 2 and np.array_equal(starts[0][0], np.log([0.1, 0.1]))
    for x0, n in starts[1:]:
        admissible = [x for x in evaluated[:n] if np.exp(x[0]) <= 1.5]
        best = min(admissible, key=lambda x: _bowl(np.exp(x)))
        assert x0 == pytest.approx(best, rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("x0", [[0.1, 0.1], [1.4, 2.9], [1.0, 1.0]])
def test_a_restart_follows_a_run_only_while_runs_gain(monkeypatch, x0):
    """Another run after each run that lowered the best admissible cost by more than
    RESTART_GAIN of it, none after one that did not, at most OPTIMIZER_RESTARTS of them (on
    the bowl lifted by 10, so that a relative gain is not a division by almost zero)."""
    from dobsyn.search import OPTIMIZER_RESTARTS, RESTART_GAIN

    def cost(k):
        return 10.0 + _bowl(k)
    starts, evaluated = _watched(monkeypatch, x0, cost)
    marks = [n for _, n in starts] + [len(evaluated)]

    def best(n):
        return min(cost(np.exp(x)) for x in evaluated[:n] if np.exp(x[0]) <= 1.5)
    assert 1 <= len(starts) <= 1 + OPTIMIZER_RESTARTS
    for i in range(1, len(marks)):   # run i ended at marks[i]
        gained = best(marks[i]) < best(marks[i - 1]) * (1 - RESTART_GAIN)
        assert (i < len(starts)) == gained or i == 1 + OPTIMIZER_RESTARTS


def test_the_first_trial_steps_are_0_3_in_log_knobs_and_the_answer_is_precise():
    """COBYLA's first trials move each knob by 0.3 in log (35 %), the scale of a time
    constant's uncertainty; it stops at a trust radius of 1e-3, so the constrained minimum
    (1.5, 3) of the bowl is met to 2e-3."""
    make = Calls()
    r, c = optimize(make, np.log([1.0, 1.0]), lambda k: [math.log(1.5 / k[0])], _bowl)
    steps = np.diff(np.log(make.knobs[:3]), axis=0)
    assert steps.ravel() == pytest.approx([0.3, 0.0, 0.0, 0.3], abs=1e-12)
    assert r == pytest.approx([1.5, 3.0], abs=2e-3) and c == pytest.approx(0.25, abs=1e-5)


def test_large_costs_are_not_capped_below_their_range():
    """Costs of thousands (an IAE in other units): the cap that bounds an unstable trial's
    infinite cost for COBYLA sits far above them, so the minimum is still found."""
    r, c = optimize(lambda k: k, np.log([1.0, 1.0]), lambda k: [math.log(1.5 / k[0])],
                    lambda k: 1e3 * _bowl(k))
    assert r == pytest.approx([1.5, 3.0], abs=2e-3) and c == pytest.approx(250.0, rel=1e-4)


def test_the_optimizer_needs_no_gradient():
    """A cost measured by simulation is flat between its digits: on the bowl rounded to 0.1
    (zero gradient almost everywhere, so a gradient method stops at its start) the
    derivative-free search still reaches the constrained minimum's step (0.25 -> 0.2)."""
    def stairs(k):
        return math.floor(10 * _bowl(k)) / 10
    r, c = optimize(lambda k: k, np.log([1.0, 1.0]), lambda k: [math.log(1.5 / k[0])], stairs)
    assert r[0] <= 1.5 and c <= 0.3
