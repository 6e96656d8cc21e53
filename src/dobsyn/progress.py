"""Progress of the long jobs (the design search, compare, Monte Carlo): a tqdm bar on stderr,
hidden when stderr is not a terminal (logs and tests stay clean), and the seconds each stage
of a design took (:class:`Stopwatch`)."""

from __future__ import annotations

import contextlib
import sys
import time
from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from tqdm import tqdm

__all__ = ["progress_bar", "ticker", "Stopwatch"]


def progress_bar(total: int | None, desc: str, enabled: bool = True, unit: str = "step"
                 ) -> tqdm:
    """A tqdm bar on stderr.

    Parameters
    ----------
    total : int or None
        Steps expected (None: a counter).
    desc : str
        What runs.
    enabled : bool, optional
        False: a bar that shows nothing.
    unit : str, optional
        What a step is.

    Returns
    -------
    tqdm.tqdm
        Use as a context manager; ``update(n)`` after each step.
    """
    from tqdm import tqdm
    return tqdm(total=total, desc=desc, unit=unit, file=sys.stderr, leave=False,
                disable=None if enabled else True, dynamic_ncols=True)


def ticker(bar: tqdm) -> Callable[[str], None]:
    """``tick(what)``: one step of ``bar`` done, ``what`` shown beside it.

    Parameters
    ----------
    bar : tqdm.tqdm
        The bar.

    Returns
    -------
    callable
        ``tick(what: str) -> None``.
    """
    def tick(what: str) -> None:
        bar.set_postfix_str(what, refresh=False)
        bar.update(1)
    return tick


class Stopwatch:
    """Seconds per stage of a design, summed over its passes (``with clock("name"): ...``):
    the stages of the summary's ``time`` line and design.json's ``stage_seconds``.

    Attributes
    ----------
    seconds : dict
        Stage name -> seconds, in the order the stages first ran.
    passes : int
        Passes of the design (2 when a step chosen by dobsyn proved too coarse).
    threads : int
        Threads the candidates ran on (set by the engine chooser; 1 when they did not run).
    """

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}
        self.passes = 1
        self.threads = 1

    @contextlib.contextmanager
    def __call__(self, name: str) -> Iterator[None]:
        """Time the block under ``name``, added to what that stage already took."""
        t0 = time.perf_counter()
        try:
            yield
        finally:   # a stage's own thread adds its own key: no two threads add to one
            self.seconds[name] = self.seconds.get(name, 0.0) + time.perf_counter() - t0

    def record(self) -> dict:
        """``{"passes": n, "threads": k, **seconds}``, as :attr:`dobsyn.Design.stages`.

        Returns
        -------
        dict
            The passes, the threads and each stage's seconds.
        """
        return {"passes": self.passes, "threads": self.threads, **self.seconds}
