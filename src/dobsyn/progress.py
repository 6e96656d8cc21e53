"""Progress display of the long jobs (the design search, compare, Monte Carlo): a tqdm bar on
stderr, hidden when stderr is not a terminal (logs and tests stay clean)."""

from __future__ import annotations

import sys
from collections.abc import Callable

__all__ = ["progress_bar", "ticker"]


def progress_bar(total: int | None, desc: str, enabled: bool = True, unit: str = "step"):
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


def ticker(bar) -> Callable[[str], None]:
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
