"""dobsyn's computations run BLAS on one thread whatever the caller set (dobsyn.threads):
the small products gain nothing from threads, and their rounding then does not depend on
the machine's core count (a borderline convex program was solved on two threads and
reported infeasible on one)."""

import importlib

import control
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


def test_design_threads_limits_and_restores():
    """design_threads(n) caps thread_limit inside its block, None lifts any cap (the
    environment's too), and the limit before it is restored after it, also after a raise."""
    from dobsyn.threads import design_threads, thread_limit
    before = thread_limit(2)
    with design_threads(None):
        assert thread_limit(2) == 2 and thread_limit(1) == 1
        try:
            with design_threads(1):
                assert thread_limit(2) == 1
                raise ValueError("out")
        except ValueError:
            pass
        assert thread_limit(2) == 2
    assert thread_limit(2) == before


def test_dobsyn_threads_in_the_environment_sets_a_new_process_limit():
    """DOBSYN_THREADS=1 limits every design of a process started with it (a user's pool of
    designs, the CLI in a script); anything but a positive integer is no limit."""
    import os
    import subprocess
    import sys
    code = "from dobsyn.threads import thread_limit; print(thread_limit(2))"
    for value, limit in (("1", "1"), ("2", "2"), ("0", "2"), ("two", "2"), ("", "2")):
        env = {**os.environ, "DOBSYN_THREADS": value}
        out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                             text=True, check=True).stdout.strip()
        assert out == limit, value


def test_quiet_blocks_of_two_threads_that_overlap_leave_the_filters_as_they_were():
    """Thread A opens a quiet block, B opens one, A closes, B warns, B closes (the convex
    candidate's solve beside the H-infinity synthesis): B's warning is still ignored, and
    after both the filters are the ones before (catch_warnings' blocks left "ignore" in
    place, or showed B's warning)."""
    import threading
    import warnings

    from dobsyn.threads import quiet_warnings
    steps = [threading.Event() for _ in range(3)]
    shown = []

    def a():
        with quiet_warnings():
            steps[0].set()
            steps[1].wait()
        steps[2].set()

    def b():
        steps[0].wait()
        with quiet_warnings():
            steps[1].set()
            steps[2].wait()
            warnings.warn("from b", UserWarning, stacklevel=1)

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        before = list(warnings.filters)
        threads = [threading.Thread(target=f) for f in (a, b)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        after = list(warnings.filters)
        shown = [str(w.message) for w in caught]
        warnings.warn("after", UserWarning, stacklevel=1)
        assert [str(w.message) for w in caught][-1] == "after"
    assert shown == [] and after == before
