"""The helper process (dobsyn.helper): a design whose candidates it ran is the design of one
thread to the bit, and a job it cannot run (raised, does not travel, helper gone) is said to
be unavailable, for the caller to run itself."""

from __future__ import annotations

import importlib
import operator
import os
import time
from functools import partial

import control
import numpy as np
import pytest

import dobsyn
from dobsyn.helper import UNAVAILABLE, helper
from dobsyn.threads import design_threads

helper_module = importlib.import_module("dobsyn.helper")
choice = importlib.import_module("dobsyn.synthesis.choice")

pytestmark = pytest.mark.skipif(os.name != "posix", reason="the helper needs a POSIX socket")


def _ready(timeout=120.0):
    h = helper((choice.__name__,))
    t0 = time.monotonic()
    while not h.ready():
        assert time.monotonic() - t0 < timeout, "the helper never said it was ready"
        time.sleep(0.05)
    return h


def _spec():
    return dobsyn.Spec.from_tf(control.tf([1.0], [2.0, 1.0]), 0.5)


def _figures(d):
    return (d.engine, d.selection["candidates"], d.q.num[0][0].tolist(), d.q.den[0][0].tolist())


def test_a_design_with_jobs_in_the_helper_is_the_design_of_one_thread(monkeypatch):
    """The first design of a process, with two threads, starts the helper as it begins, and
    its candidates already use it (the larger convex basis, solved beside the candidates,
    first): the engine, every candidate's row (worst IAE, limit figures) and Q's
    coefficients are those of the design on one thread, to the bit.  The fixed candidate
    waits here for the helper to be ready, so that the job is not taken by this process's
    other thread before it is."""
    with design_threads(1):
        one = dobsyn.design(_spec())
    old = helper_module._HELPER[0]
    if old is not None:   # an earlier test's: this design must start its own
        old.process.kill()
        old.process.wait()
    helper_module._HELPER[0] = None
    ran, run, fixed = [], helper_module.Helper.run, choice.best_fixed_form

    def counted(self, job):
        out = run(self, job)
        ran.append((job.args[0].func.__name__, out is not UNAVAILABLE))
        return out

    def after_the_helper(*args, **kwargs):
        _ready()
        return fixed(*args, **kwargs)
    monkeypatch.setattr(helper_module.Helper, "run", counted)
    monkeypatch.setattr(choice, "best_fixed_form", after_the_helper)
    with design_threads(2):
        two = dobsyn.design(_spec())
    assert ran[0] == ("convex_candidate", True) and "convex_iae 24" in two.stages
    assert "convex_iae 24" not in one.stages
    assert _figures(two) == _figures(one)


def test_a_job_that_raises_or_does_not_travel_is_unavailable_and_the_helper_goes_on():
    h = _ready()
    assert h.run(partial(operator.truediv, 1.0, 0.0)) is UNAVAILABLE
    assert h.run(lambda: 1) is UNAVAILABLE   # a lambda does not pickle
    assert h.run(partial(operator.pow, 2, 10)) == 1024


def test_a_state_space_travels_by_its_matrices():
    a, b, c, d = np.array([[-1.0, 2.0], [0.0, -3.0]]), np.array([[0.0], [1.0]]), \
        np.array([[1.0, 0.5]]), np.array([[0.25]])
    sys = _ready().run(partial(control.ss, a, b, c, d))
    assert isinstance(sys, control.StateSpace)
    for got, want in zip((sys.A, sys.B, sys.C, sys.D), (a, b, c, d), strict=True):
        assert np.array_equal(got, want)


def test_a_helper_gone_is_unavailable_and_replaced():
    h = _ready()
    h.process.kill()
    h.process.wait()
    assert h.run(partial(operator.add, 1, 2)) is UNAVAILABLE
    new = _ready()
    assert new is not h and new.run(partial(operator.add, 1, 2)) == 3


def test_a_forked_child_does_not_share_the_parents_helper():
    _ready()
    pid = os.fork()
    if pid == 0:   # the child: exit 0 only when it holds no helper of its parent's
        os._exit(0 if helper_module._HELPER[0] is None else 1)
    _, status = os.waitpid(pid, 0)
    assert os.waitstatus_to_exitcode(status) == 0
