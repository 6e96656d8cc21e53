"""Exceptions with the exit status the CLI maps them to."""

from __future__ import annotations

__all__ = ["DobsynError", "InputError", "InfeasibleError"]


class DobsynError(Exception):
    """Base class: ``exit_status`` is what ``dobsyn`` exits with."""

    exit_status = 1


class InputError(DobsynError, ValueError):
    """Bad input: names the field and the problem (exit status 2)."""

    exit_status = 2

    def __init__(self, field: str, problem: str):
        self.field, self.problem = field, problem
        super().__init__(f"{field}: {problem}")


class InfeasibleError(DobsynError):
    """A well-formed specification that cannot be met (exit status 3)."""

    exit_status = 3
