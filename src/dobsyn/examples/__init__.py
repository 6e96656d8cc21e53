"""Shipped example configurations (TOML), listed by ``dobsyn examples``."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

__all__ = ["example_names", "example_path"]


def example_names() -> list[str]:
    """Names of the shipped example configurations (``dobsyn examples``).

    Returns
    -------
    list of str
        Sorted names, e.g. ``["process", "rotary", ...]``.
    """
    return sorted(p.name[:-5] for p in resources.files(__name__).iterdir()
                  if p.name.endswith(".toml"))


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
    if name not in example_names():
        raise KeyError(name)
    return Path(str(resources.files(__name__) / f"{name}.toml"))
