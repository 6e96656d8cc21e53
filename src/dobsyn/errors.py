"""Exceptions with the exit status the CLI maps them to."""

from __future__ import annotations

__all__ = ["DobsynError", "InputError", "InfeasibleError"]


class DobsynError(Exception):
    """Base class: ``exit_status`` is what ``dobsyn`` exits with.

    Examples
    --------
    Every error dobsyn raises on purpose is one, with the CLI's exit status:

    >>> import dobsyn
    >>> [e.exit_status for e in (dobsyn.DobsynError, dobsyn.InputError, dobsyn.InfeasibleError)]
    [1, 2, 3]
    """

    exit_status = 1


class InputError(DobsynError, ValueError):
    """Bad input: names the field and the problem (exit status 2).

    Examples
    --------
    A negative dead time, named by its field:

    >>> import dobsyn
    >>> try:
    ...     dobsyn.loads_config("[plant]\\nnum = [1.0]\\nden = [2.0, 1.0]\\ndelay = -1.0")
    ... except dobsyn.InputError as e:
    ...     print(e.field, "|", e.problem)
    plant.delay | must be >= 0, got -1
    """

    exit_status = 2

    def __init__(self, field: str, problem: str):
        # one line whatever the user's text held (a cell or header with a line break)
        self.field, self.problem = _one_line(field), _one_line(problem)
        super().__init__(f"{self.field}: {self.problem}")


def _one_line(text: str) -> str:
    """``text`` with its line breaks written as ``\\n``: a message stays one line."""
    return str(text).replace("\r", "\\r").replace("\n", "\\n")


class InfeasibleError(DobsynError):
    """A well-formed specification that cannot be met (exit status 3).

    Examples
    --------
    Raised by :func:`dobsyn.design` when no Q meets the limits; the message names the one that
    stops it, and ``dobsyn design`` exits with 3:

    >>> import dobsyn
    >>> issubclass(dobsyn.InfeasibleError, dobsyn.DobsynError), dobsyn.InfeasibleError.exit_status
    (True, 3)
    """

    exit_status = 3
