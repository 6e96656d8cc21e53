"""Output files are written whole or not at all: a temporary name in the same
folder, then ``os.replace`` (atomic on POSIX)."""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from matplotlib.figure import Figure

_UMASK = os.umask(0)
os.umask(_UMASK)

__all__ = ["write_text_atomic", "write_json_atomic", "write_npz_atomic", "write_figure_atomic",
           "jsonable"]


def jsonable(x: Any) -> Any:
    """``inf``/``nan`` -> None (recursively) so that the JSON is strict.

    Parameters
    ----------
    x : object
        Floats, dicts, lists and tuples of them (other values pass through).

    Returns
    -------
    object
        The same structure, tuples as lists, non-finite floats as None.
    """
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    return x


def _atomic(path: str | Path, write: Callable[[str], object]) -> Path:
    """Run ``write(tmp)`` on a temporary file beside ``path``, then rename it into place."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=path.suffix, dir=path.parent)
    os.close(fd)
    try:
        write(tmp)
        os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp makes 0600; a result file is an ordinary file
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def write_text_atomic(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` through a temporary name in the same folder.

    Parameters
    ----------
    path : str or pathlib.Path
        Destination; its folder is created.
    text : str
        Content.

    Returns
    -------
    pathlib.Path
        ``path``; on any error nothing is left behind.
    """
    return _atomic(path, lambda tmp: Path(tmp).write_text(text, encoding="utf-8"))


def write_json_atomic(path: str | Path, data: Any) -> Path:
    """Write ``data`` as indented JSON through a temporary name (:func:`write_text_atomic`).

    Parameters
    ----------
    path : str or pathlib.Path
        Destination.
    data : object
        JSON-serializable data (pass it through :func:`jsonable` for strict JSON).

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    return write_text_atomic(path, json.dumps(data, indent=2, allow_nan=True) + "\n")


def write_npz_atomic(path: str | Path, **arrays: Any) -> Path:
    """Write arrays as a compressed ``.npz`` through a temporary name.

    Parameters
    ----------
    path : str or pathlib.Path
        Destination.
    **arrays : numpy.ndarray
        Named arrays (``numpy.savez_compressed``).

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    import numpy as np

    def save(tmp: str) -> None:
        with open(tmp, "wb") as f:  # a file object: savez would append .npz to a name
            np.savez_compressed(f, **arrays)
    return _atomic(path, save)


def write_figure_atomic(fig: Figure, path: str | Path, dpi: int = 120) -> Path:
    """Save a matplotlib figure as PNG through a temporary name.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure.
    path : str or pathlib.Path
        Destination.
    dpi : int, optional
        Resolution.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    return _atomic(path, lambda tmp: fig.savefig(tmp, dpi=dpi, format="png"))
