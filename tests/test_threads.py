"""dobsyn's computations run BLAS on one thread whatever the caller set (dobsyn.threads):
the small products gain nothing from threads, and their rounding then does not depend on
the machine's core count (a borderline convex program was solved on two threads and
reported infeasible on one)."""

import importlib

import control
import numpy as np
from threadpoolctl import threadpool_info, threadpool_limits

import dobsyn
from dobsyn.threads import one_blas_thread


def _blas_threads() -> set[int]:
    return {i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"}


def test_the_limit_holds_inside_and_is_restored_after_a_raise():
    @one_blas_thread
    def inside():
        seen.append(_blas_threads())
        raise ValueError("out")
    seen: list = []
    with threadpool_limits(2, user_api="blas"):
        before = _blas_threads()
        assert 2 in before   # the premise: a BLAS the caller set to two threads
        try:
            inside()
        except ValueError:
            pass
        assert seen == [{1}] and _blas_threads() == before


def test_a_design_runs_blas_on_one_thread(monkeypatch):
    design_module = importlib.import_module("dobsyn.design")
    seen = []
    members = design_module.verification_members

    def recording(*args, **kwargs):
        seen.append(_blas_threads())
        return members(*args, **kwargs)
    monkeypatch.setattr(design_module, "verification_members", recording)
    with threadpool_limits(2, user_api="blas"):
        before = _blas_threads()
        assert 2 in before
        d = dobsyn.design(dobsyn.Spec.from_tf(control.tf([1.0], [1.0, 1.0]), 0.5,
                                              engine="hinf"))
        assert _blas_threads() == before
    assert d.passed and seen and all(s == {1} for s in seen)


def _rows_done(_):
    import numpy as np

    from dobsyn.simulation import kernel
    out = np.zeros(40)
    kernel.on_threads(lambda lo, hi: out.__setitem__(slice(lo, hi), 1.0), 40, 8)
    return float(out.sum())


def test_a_forked_child_runs_the_simulator_threads_of_its_own():
    """The simulator's threads start once per process: a child forked after the parent ran
    them (a user's process pool on Linux) inherits the pool without its threads and must
    start its own (it waited forever on the inherited one)."""
    import multiprocessing

    assert _rows_done(0) == 40.0   # the parent's pool is running
    with multiprocessing.get_context("fork").Pool(2) as pool:
        assert pool.map_async(_rows_done, range(2)).get(timeout=120) == [40.0, 40.0]


def test_a_design_on_one_thread_is_the_same_design_made_in_this_thread(monkeypatch):
    """Under design_threads(1) (a fleet worker's share of the cores) the candidates run one
    after another and the simulator's kernel in the caller's thread; the design is the one
    made on the threads, Q and every candidate's figures to the bit."""
    import threading

    from dobsyn.simulation import kernel
    from dobsyn.threads import design_threads
    spec = dobsyn.Spec.from_tf(control.tf([1.0], [2.0, 1.0]), 0.4)
    free = dobsyn.design(spec)
    ran_on = set()
    compiled = kernel.block_loop

    def recording(*args):
        ran_on.add(threading.current_thread().name)
        return compiled(*args)
    monkeypatch.setattr(kernel, "block_loop", recording)
    with design_threads(1):
        one = dobsyn.design(spec)
    assert ran_on == {threading.current_thread().name}
    assert one.stages["threads"] == 1 and free.stages["threads"] == 2
    assert one.engine == free.engine
    assert one.selection["candidates"] == free.selection["candidates"]
    for a, b in ((one.qfilter.q, free.qfilter.q), (one.qfilter.q_over_pn, free.qfilter.q_over_pn)):
        np.testing.assert_array_equal(a.num[0][0], b.num[0][0])
        np.testing.assert_array_equal(a.den[0][0], b.den[0][0])
    monkeypatch.undo()
    with design_threads(1):
        pass
    from dobsyn.threads import thread_limit
    assert thread_limit(2) == 2   # restored after the block
