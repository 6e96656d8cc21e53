"""The model's time unit: what every printed time and rate is written in.

A model identified from data in minutes has its delay in minutes and its rates in rad/min,
and so does everything designed from it: dobsyn never rescales time (docs/method.md section 9
keeps designs invariant under the unit). The unit is only named: ``[plant] time_unit`` (s by
default), or the unit of the data ``dobsyn identify`` read. A controller's task period is
given in seconds beside it (:func:`seconds`), since that is what a PLC is set in.
"""

from __future__ import annotations

from .errors import InputError

__all__ = ["TIME_UNITS", "checked_time_unit", "rate", "seconds", "with_seconds"]

#: Seconds per unit.
TIME_UNITS = {"ms": 1e-3, "s": 1.0, "min": 60.0, "h": 3600.0}


def checked_time_unit(value: object, field: str = "plant.time_unit") -> str:
    """``value`` if it is a known unit.

    Parameters
    ----------
    value : object
        What the user gave.
    field : str
        Named in the message.

    Returns
    -------
    str
        One of :data:`TIME_UNITS`.

    Raises
    ------
    InputError
        Not one of them.

    Examples
    --------
    >>> checked_time_unit("min")
    'min'
    """
    if not isinstance(value, str) or value not in TIME_UNITS:
        raise InputError(field, f"must be one of {', '.join(TIME_UNITS)}, got {value!r}")
    return value


def rate(unit: str) -> str:
    """The unit of a frequency: ``rad/s``, ``rad/min``...

    Parameters
    ----------
    unit : str
        A time unit.

    Returns
    -------
    str
        ``rad/<unit>``.

    Examples
    --------
    >>> rate("min")
    'rad/min'
    """
    return f"rad/{unit}"


def seconds(value: float, unit: str) -> float:
    """A time in ``unit`` in seconds.

    Parameters
    ----------
    value : float
        The time.
    unit : str
        Its unit.

    Returns
    -------
    float
        In seconds.

    Examples
    --------
    >>> seconds(0.1, "min")
    6.0
    """
    return value * TIME_UNITS[unit]


def with_seconds(value: float, unit: str, spec: str = ".4g") -> str:
    """``0.1 min (6 s)``: a time in its unit, and in seconds when the unit is another.

    Parameters
    ----------
    value : float
        The time.
    unit : str
        Its unit.
    spec : str
        The number's format.

    Returns
    -------
    str
        The text.

    Examples
    --------
    >>> with_seconds(0.1, "min"), with_seconds(0.25, "s")
    ('0.1 min (6 s)', '0.25 s')
    """
    text = f"{value:{spec}} {unit}"
    return text if unit == "s" else f"{text} ({seconds(value, unit):{spec}} s)"
