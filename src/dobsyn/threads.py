"""BLAS on one thread for dobsyn's own computations.

Every matrix dobsyn multiplies is small (a filter's or a member's states, a few hundred
frequency points); BLAS threads only add synchronization, and with them a product's rounding
depends on how many cores the machine has.  That mattered: the convex IAE program of
``1/(s + 1)^8`` on 24 Laguerre functions was solved on a 2-thread BLAS and reported
infeasible on one, so the default design (and its worst-case IAE, 3.849 or 4.087) depended
on the machine.  The simulator's own threads (numba) are not BLAS threads and keep running
on every core.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any, TypeVar

__all__ = ["one_blas_thread"]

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
