"""A second Python process for a design's independent jobs: the cores a thread cannot use.

A design's candidates spend most of their time in Python and numpy calls on small arrays,
which hold the GIL: on two threads the process example's candidates take 3.3 s against 3.9 s
one after another.  A helper process has a GIL of its own.  It is started (``python -c``,
importing nothing of the caller's ``__main__``) when the first design that may use two
threads begins, is used from the moment it has imported the jobs' modules, and runs one job
at a time, each on one thread with BLAS on one thread, as
:func:`~dobsyn.threads.design_threads` (1) would: its results are those of the caller's own
thread to the bit.  It ends when the caller does (its end of the socket closes).

A job is a picklable callable (a module-level function or a ``functools.partial`` of one);
its result travels back pickled, a ``control.StateSpace`` by its matrices (python-control's
holds lambdas).  Whenever the helper cannot run a job (not started, busy, gone, or the job
raised), :meth:`Helper.run` says so and the caller runs the job itself.
"""

from __future__ import annotations

import copyreg
import importlib
import io
import os
import pickle
import socket
import subprocess
import sys
import threading
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

__all__ = ["Helper", "helper", "started_helper", "serve", "UNAVAILABLE"]

#: what :meth:`Helper.run` returns when the caller must run the job itself
UNAVAILABLE = object()


def _state_space(*args: Any) -> Any:
    import control
    return control.ss(*args)


def _dumps(obj: Any) -> bytes:
    """``pickle.dumps`` with ``control.StateSpace`` reduced to ``(A, B, C, D, dt)`` (only in
    this pickler: nothing global changes)."""
    import control

    buf = io.BytesIO()
    p = pickle.Pickler(buf, protocol=pickle.HIGHEST_PROTOCOL)
    p.dispatch_table = copyreg.dispatch_table.copy()
    p.dispatch_table[control.StateSpace] = lambda s: (_state_space, (s.A, s.B, s.C, s.D, s.dt))
    p.dump(obj)
    return buf.getvalue()


class Helper:
    """One helper process and the caller's end of its socket.

    Attributes
    ----------
    process : subprocess.Popen
        The helper.
    modules : tuple of str
        The modules it imported before it said it was ready.
    """

    def __init__(self, modules: Sequence[str] = ()) -> None:
        from multiprocessing.connection import Connection

        mine, theirs = socket.socketpair()
        package_root = str(Path(__file__).resolve().parents[1])
        code = (f"import sys; sys.path.insert(0, {package_root!r}); "
                f"from dobsyn.helper import serve; serve({theirs.fileno()}, {tuple(modules)!r})")
        self.process = subprocess.Popen([sys.executable, "-c", code], pass_fds=[theirs.fileno()],
                                        stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                        stderr=subprocess.DEVNULL)
        theirs.close()
        self._conn = Connection(mine.detach())
        self._busy = threading.Lock()
        self._ready = False
        self.modules = tuple(modules)

    def ready(self, wait: float = 0.0) -> bool:
        """Whether the helper has said it imported the jobs' modules, and is alive.

        Parameters
        ----------
        wait : float, optional
            Seconds to wait for its "ready" (none by default).

        Returns
        -------
        bool
            Ready for a job.
        """
        if not self._ready and self.process.poll() is None and self._conn.poll(wait):
            try:
                self._ready = self._conn.recv_bytes() == b"ready"
            except (EOFError, OSError):
                return False
        return self._ready and self.process.poll() is None

    def run(self, job: Callable[[], Any]) -> Any:
        """``job()`` computed in the helper, or :data:`UNAVAILABLE` when it is not ready,
        runs another job, is gone, or the job raised (the caller then runs it itself, and
        sees what it raises).

        Parameters
        ----------
        job : callable
            Picklable, without arguments.

        Returns
        -------
        object
            Its result, or :data:`UNAVAILABLE`.
        """
        if not self.ready() or not self._busy.acquire(blocking=False):
            return UNAVAILABLE
        try:
            message = _dumps(job)
            self._conn.send_bytes(message)
            reply = self._conn.recv_bytes()
        except (pickle.PicklingError, AttributeError, TypeError):
            return UNAVAILABLE   # a job that does not travel
        except (EOFError, OSError):
            self._ready = False   # gone
            return UNAVAILABLE
        finally:
            self._busy.release()
        try:
            ok, payload = pickle.loads(reply)
        except Exception:   # a result that does not rebuild here: the caller makes it
            return UNAVAILABLE
        return payload if ok else UNAVAILABLE


_HELPER: list[Helper | None] = [None]
_STARTING = threading.Lock()
_NO_HELPER = [False]   # a helper could not be started: none is tried again
# a forked child (a user's process pool) shares the parent's socket: it starts its own
os.register_at_fork(after_in_child=lambda: _HELPER.__setitem__(0, None))


def helper(modules: Sequence[str] = ()) -> Helper | None:
    """This process's helper, started on the first call (None where a child process cannot be
    given a socket: not POSIX).

    Parameters
    ----------
    modules : sequence of str
        Modules a new helper imports before it is ready (the jobs' own).

    Returns
    -------
    Helper or None
        The helper, perhaps not yet ready.
    """
    if os.name != "posix" or _NO_HELPER[0]:
        return None
    with _STARTING:
        h = _HELPER[0]
        if h is None or h.process.poll() is not None:
            try:
                h = _HELPER[0] = Helper(modules)
            except (OSError, ValueError):   # no interpreter to start (an embedded Python)
                _NO_HELPER[0] = True
                return None
        return h


def started_helper() -> Helper | None:
    """This process's helper if one was started (restarted, with its modules, when it is
    gone), else None: none is started here.

    Returns
    -------
    Helper or None
        The helper, perhaps not yet ready.
    """
    h = _HELPER[0]
    return None if h is None else helper(h.modules)


def serve(fd: int, modules: Sequence[str] = ()) -> None:
    """The helper's loop: import ``modules``, say "ready", then compute each job received on
    the socket ``fd`` and send back ``(True, result)``, or ``(False, None)`` when it raised;
    end at the socket's end.

    Parameters
    ----------
    fd : int
        The helper's end of the socket.
    modules : sequence of str
        Modules the jobs need.
    """
    from multiprocessing.connection import Connection

    from threadpoolctl import threadpool_limits

    from .threads import design_threads
    for name in modules:   # what the jobs need, imported before "ready"
        importlib.import_module(name)
    conn = Connection(fd)
    conn.send_bytes(b"ready")
    while True:
        try:
            job = pickle.loads(conn.recv_bytes())
        except (EOFError, OSError):
            return
        # limited after the job's modules are loaded: threadpoolctl limits the BLAS
        # libraries loaded so far (an unlimited OpenBLAS spins a second core)
        with threadpool_limits(1, user_api="blas"), design_threads(1):
            try:
                reply = _dumps((True, job()))
            except Exception:   # the caller runs it again, and sees the error itself
                reply = _dumps((False, None))
        conn.send_bytes(reply)
