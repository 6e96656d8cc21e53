"""Shipped example configurations (TOML), listed by ``dobsyn examples``."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

__all__ = ["example_names", "example_path"]


def example_names() -> list[str]:
    return sorted(p.name[:-5] for p in resources.files(__name__).iterdir()
                  if p.name.endswith(".toml"))


def example_path(name: str) -> Path:
    """Path of a shipped example; raises KeyError for an unknown name."""
    if name not in example_names():
        raise KeyError(name)
    return Path(str(resources.files(__name__) / f"{name}.toml"))
