"""The default design's speed-ups keep its choices: candidates on threads choose as one after
another, a second pass at a finer step reuses what does not depend on the step, and the
stages' seconds are recorded where a user reads them."""

from __future__ import annotations

import dataclasses
import importlib
import json
import threading

import control
import pytest

import dobsyn
from dobsyn.threads import design_threads

design_module = importlib.import_module("dobsyn.design")
choice = importlib.import_module("dobsyn.synthesis.choice")


def _spec():
    return dobsyn.Spec.from_tf(control.tf([1.0], [2.0, 1.0]), 0.5)


def _table(d):
    return [{k: v for k, v in row.items()} for row in d.selection["candidates"]]


@pytest.fixture(scope="module")
def two_threads():
    with design_threads(None):   # whatever DOBSYN_THREADS the run set
        return dobsyn.design(_spec())


def test_candidates_on_threads_choose_as_one_after_another(two_threads, monkeypatch):
    """Each candidate is deterministic and independent: on one thread (design_threads(1), a
    fleet worker's share of the cores) the candidates run one after another and the
    simulator's kernel in the caller's thread, and the engine, every candidate's worst IAE
    and limit figures, and Q's coefficients are the same to the bit.  (That design also
    never computes its settling certificate apart from the chooser's judgment of the chosen
    Q: the function it would call raises.)"""
    kernel = importlib.import_module("dobsyn.simulation.kernel")
    ran_on, compiled = set(), kernel.block_loop

    def recording(*args):
        ran_on.add(threading.current_thread().name)
        return compiled(*args)
    monkeypatch.setattr(kernel, "block_loop", recording)

    def no_run(*a, **k):
        raise AssertionError("the chosen Q's settling was judged a second time")
    monkeypatch.setattr(importlib.import_module("dobsyn.design_result"), "settled_worst_iae",
                        no_run)
    with design_threads(1):
        one = dobsyn.design(_spec())
    assert ran_on == {threading.current_thread().name}
    assert one.stages["threads"] == 1 and two_threads.stages["threads"] == 2
    assert "candidates" in one.summary() and "one after another (" in one.summary()
    assert one.engine == two_threads.engine
    assert _table(one) == _table(two_threads)
    assert one.q.num[0][0].tolist() == two_threads.q.num[0][0].tolist()
    assert one.q.den[0][0].tolist() == two_threads.q.den[0][0].tolist()


def test_the_stages_are_recorded_and_printed(two_threads, tmp_path):
    """Every candidate and stage has its seconds; the ones run one after another add up to
    no more than the whole; the summary's time line and design.json carry them."""
    st = two_threads.stages
    assert {"W_T fit", "hinf", "fixed", "fsp", "convex_iae", "candidates", "choice",
            "certificates", "step check", "settling"} <= set(st)
    serial = sum(st[k] for k in ("W_T fit", "candidates", "choice", "certificates",
                                 "step check", "settling"))
    assert 0 < serial <= two_threads.elapsed
    assert max(st[k] for k in ("hinf", "fixed", "fsp")) <= st["candidates"] + 1e-6
    line = next(x for x in two_threads.summary().splitlines() if x.startswith("time"))
    assert f"candidates {st['candidates']:.2f} on 2 threads (" in line
    assert f"fixed {st['fixed']:.2f}" in line
    path = tmp_path / "design.json"
    path.write_text(json.dumps(two_threads.to_dict()))
    assert json.loads(path.read_text())["stage_seconds"]["passes"] == 1


@pytest.mark.slow
def test_a_second_pass_at_a_finer_step_reuses_the_unstepped_parts(monkeypatch):
    """A step that proves too coarse makes the design run again at a finer one; W_T, the
    H-infinity candidate and the convex candidates (their IAE grid a whole multiple of the
    coarser step, so of the finer one) are computed once, and the result is the one a design
    configured at that finer step chooses when its convex candidates are those."""
    calls = {"hinf": 0, "fit": 0, "convex": 0}
    made: dict[int, object] = {}   # basis size -> the convex candidate of the first pass
    hinf, fit, convex, refined = (choice.hinf_dob, design_module._fitted_weight,
                                  choice.convex_candidate, design_module._refined_step)

    def counted(name, f):
        def g(*a, **k):
            calls[name] += 1
            return f(*a, **k)
        return g

    def recorded(spec, plant, members, objective, n):
        calls["convex"] += 1
        if n not in made:
            made[n] = convex(spec, plant, members, objective, n)
        return made[n]
    monkeypatch.setattr(choice, "hinf_dob", counted("hinf", hinf))
    monkeypatch.setattr(design_module, "_fitted_weight", counted("fit", fit))
    monkeypatch.setattr(choice, "convex_candidate", recorded)
    spec = _spec()
    finer = dataclasses.replace(spec.simulation, dt=spec.simulation.dt / 2,
                                dt_reason="halved by the test")
    monkeypatch.setattr(design_module, "_refined_step",
                        lambda d: dataclasses.replace(d.spec, simulation=finer)
                        if d.spec.simulation.dt > finer.dt else None)
    twice = dobsyn.design(spec)
    assert calls == {"hinf": 1, "fit": 1, "convex": len(made)} and made
    assert twice.stages["passes"] == 2
    assert "2 passes: the step was refined" in twice.summary()
    monkeypatch.setattr(design_module, "_refined_step", refined)
    at_finer = dobsyn.design(dataclasses.replace(spec, simulation=finer))
    assert calls["convex"] == 2 * len(made)   # the same sizes tried, each answered as before
    assert twice.engine == at_finer.engine and _table(twice) == _table(at_finer)


def test_what_a_design_judged_is_not_judged_again(two_threads, monkeypatch):
    """The settling certificate and the time grid computed during the design come with the
    returned Design: its summary and design.json run no simulation (on a resonant servo the
    settling is minutes of it)."""
    result = importlib.import_module("dobsyn.design_result")

    def no_run(*a, **k):
        raise AssertionError("the design's settling was simulated again")
    monkeypatch.setattr(result, "settled_worst_iae", no_run)
    monkeypatch.setattr(result, "estimate_error", no_run)
    assert "settled" in two_threads.summary() and two_threads.to_dict()["time_grid"]["settled"]


def test_the_settling_certificate_is_the_chosen_candidates_own_judgment(two_threads):
    """The engine chooser judged the chosen Q on the family's members in the objective
    scenario; the design's settling certificate is that judgment, and equals one computed
    afresh here (horizon, doublings, worst and each member's IAE, to the bit)."""
    from dobsyn.objective import objective_scenario
    from dobsyn.simulation import settled_worst_iae

    d = two_threads
    fresh = settled_worst_iae(d.qfilter, d.plant, d.spec.family().members(),
                              objective_scenario(d.spec))
    assert d.settling == fresh and len(fresh.iae) == len(d.spec.family().members())
    assert d.settling.worst_iae == d.selection["objective_value"]
