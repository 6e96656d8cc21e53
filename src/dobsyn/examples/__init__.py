"""Shipped example configurations (TOML) and step-test records (CSV, for ``dobsyn
identify``), listed by ``dobsyn examples``.

``wood_berry_step.csv``: Wood and Berry's distillation column, reflux to top composition
``12.8 e^{-s} / (16.7 s + 1)`` (minutes; Chem. Eng. Sci. 28, 1973), a 0.1 lb/min reflux step
at 10 min, 0.04 mol % noise, 0.001 mol %/min drift (made by tests/test_example_record.py;
docs/identify.md walks through it).

``servo_1.csv`` .. ``servo_3.csv``: a servo's frequency response at three positions (a motor
on a compliant shaft, the resonance at 450, 500 and 560 rad/s, damping 0.02-0.04, a
non-collocated sensor's RHP zero at 2000 rad/s, a 0.2 ms delay), stepped sine from 1.6 Hz to
1.6 kHz, 20 points per decade, f / mag_db / phase_deg / coh as a servo analyzer writes them
(made by tests/test_example_servo.py; docs/frequency.md walks through them:
``dobsyn identify --example servo``).
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

__all__ = ["example_names", "example_path", "data_names", "data_path", "data_group"]


def _names(suffix: str) -> list[str]:
    return sorted(p.name[:-len(suffix)] for p in resources.files(__name__).iterdir()
                  if p.name.endswith(suffix))


def _path(name: str, suffix: str) -> Path:
    if name not in _names(suffix):
        raise KeyError(name)
    return Path(str(resources.files(__name__) / f"{name}{suffix}"))


def example_names() -> list[str]:
    """Names of the shipped example configurations (``dobsyn examples``).

    Returns
    -------
    list of str
        Sorted names, e.g. ``["process", "rotary", ...]``.
    """
    return _names(".toml")


def example_path(name: str) -> Path:
    """Path of a shipped example configuration.

    Parameters
    ----------
    name : str
        One of :func:`example_names`.

    Returns
    -------
    pathlib.Path
        The TOML file.

    Raises
    ------
    KeyError
        For an unknown name.
    """
    return _path(name, ".toml")


def data_names() -> list[str]:
    """Names of the shipped step-test records (CSV).

    Returns
    -------
    list of str
        Sorted names, e.g. ``["wood_berry_step"]``.
    """
    return _names(".csv")


def data_path(name: str) -> Path:
    """Path of a shipped step-test record.

    Parameters
    ----------
    name : str
        One of :func:`data_names`.

    Returns
    -------
    pathlib.Path
        The CSV file.

    Raises
    ------
    KeyError
        For an unknown name.
    """
    return _path(name, ".csv")


def data_group(name: str) -> list[Path]:
    """The shipped data files of a name: ``NAME.csv``, or every ``NAME_*.csv`` (the
    measurements of one plant).

    Parameters
    ----------
    name : str
        A data set name.

    Returns
    -------
    list of pathlib.Path
        The CSV files, sorted.

    Raises
    ------
    KeyError
        When no file has that name.
    """
    if name in data_names():
        return [data_path(name)]
    group = [n for n in data_names() if n.startswith(name + "_")]
    if not group:
        raise KeyError(name)
    return [data_path(n) for n in group]
