"""BLAS on one thread for dobsyn's own computations, and how many threads a design may use.

Every matrix dobsyn multiplies is small (a filter's or a member's states, a few hundred
frequency points); BLAS threads only add synchronization, and with them a product's rounding
depends on how many cores the machine has.  That mattered: the convex IAE program of
``1/(s + 1)^8`` on 24 Laguerre functions was solved on a 2-thread BLAS and reported
infeasible on one, so the default design (and its worst-case IAE, 3.849 or 4.087) depended
on the machine.  The simulator's own threads (numba) are not BLAS threads and keep running
on every core, unless :func:`design_threads` says otherwise.

A design runs its candidates on two threads and the simulator's kernel on numba's; their
Python work takes turns on the GIL.  From the second design of a process on, one of the two
threads hands its candidates to a helper process with a GIL of its own
(:mod:`dobsyn.helper`).  Where the cores are already shared out (the
fleet's worker processes, one a core; a user's own pool of designs) a design uses fewer
threads: :func:`design_threads` in a process, or the environment variable
``DOBSYN_THREADS`` (a positive integer) for every design of a process and its children.
The results are the same, each step being deterministic and independent of the others.
"""

from __future__ import annotations

import contextlib
import functools
import os
import threading
import warnings
from collections.abc import Callable, Iterator
from typing import Any, TypeVar

__all__ = ["one_blas_thread", "design_threads", "thread_limit", "quiet_warnings"]

def _from_environment() -> int | None:
    """``DOBSYN_THREADS``, a positive integer (anything else: no limit)."""
    text = os.environ.get("DOBSYN_THREADS", "").strip()
    return int(text) if text.isdigit() and int(text) >= 1 else None


_LIMIT: list[int | None] = [_from_environment()]   # this process's limit on a design's threads

F = TypeVar("F", bound=Callable[..., Any])


def one_blas_thread(fn: F) -> F:
    """``fn`` run with every BLAS library limited to one thread (threadpoolctl), restored
    after it returns or raises.

    Parameters
    ----------
    fn : callable
        The computation.

    Returns
    -------
    callable
        The same call under the limit.
    """
    @functools.wraps(fn)
    def limited(*args: Any, **kwargs: Any) -> Any:
        from threadpoolctl import threadpool_limits
        with threadpool_limits(1, user_api="blas"):
            return fn(*args, **kwargs)
    return limited  # type: ignore[return-value]


def thread_limit(wanted: int) -> int:
    """``wanted`` threads, at most the limit :func:`design_threads` set in this process.

    Parameters
    ----------
    wanted : int
        The threads a step would use (the candidates', the kernel's).

    Returns
    -------
    int
        At least 1.

    Examples
    --------
    >>> with design_threads(None):
    ...     thread_limit(2)
    2
    >>> with design_threads(1):
    ...     thread_limit(2)
    1
    """
    limit = _LIMIT[0]
    return max(1, wanted if limit is None else min(wanted, limit))


@contextlib.contextmanager
def design_threads(n: int | None) -> Iterator[None]:
    """Within the block, every design in this process uses at most ``n`` threads for its
    candidates and the simulator's kernel (None: no limit, whatever ``DOBSYN_THREADS``
    says); restored after it.  Process-wide: meant for a worker process that runs one
    design at a time.

    Parameters
    ----------
    n : int or None
        The most threads, at least 1.

    Yields
    ------
    None
        The block runs under the limit.
    """
    before = _LIMIT[0]
    _LIMIT[0] = None if n is None else max(1, int(n))
    try:
        yield
    finally:
        _LIMIT[0] = before


_QUIET = threading.Lock()
_QUIET_STATE: list = [0, None]   # blocks open in any thread, the filters before the first


@contextlib.contextmanager
def quiet_warnings() -> Iterator[None]:
    """Warnings ignored within the block, in a way that threads can share.

    ``warnings.catch_warnings`` saves and restores the process-wide filter list, so two
    threads' blocks that overlap without nesting (the convex candidate's long solve
    beside the H-infinity candidate's synthesis) restore each other's state: the later
    one's warnings were shown, and "ignore every warning" could outlive the design.  Here
    the first block open in any thread saves the filters and the last one to close
    restores them; while any is open, every thread's warnings are ignored (the filters are
    the process's).

    Yields
    ------
    None
        The block runs with warnings ignored.
    """
    with _QUIET:
        if _QUIET_STATE[0] == 0:
            _QUIET_STATE[1] = warnings.filters   # as catch_warnings: the list kept aside
            warnings.filters = list(warnings.filters)
            warnings.simplefilter("ignore")
        _QUIET_STATE[0] += 1
    try:
        yield
    finally:
        with _QUIET:
            _QUIET_STATE[0] -= 1
            if _QUIET_STATE[0] == 0:
                warnings.filters = _QUIET_STATE[1]
                # as catch_warnings does: the modules' registries of shown warnings are stale
                getattr(warnings, "_filters_mutated", lambda: None)()
