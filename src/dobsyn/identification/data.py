"""Step-test records: the checked experiment, refusing what cannot be identified, with one
line naming the experiment, the column and the problem (files and tables are read by
:mod:`.recording`).

A record is a test that starts at rest: the input at its first sample is the operating
point ``u0``, and the output settles there at ``y0`` (estimated with the model).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from ..errors import InputError
from .response import HOLDS

__all__ = ["Experiment", "experiment", "experiments_from", "noise_level", "MIN_SAMPLES",
           "MIN_RESPONSE_TO_NOISE"]

#: Fewer samples than this leave nothing to test the fit on.
MIN_SAMPLES = 20
#: The output must move at least this many noise standard deviations.
MIN_RESPONSE_TO_NOISE = 5.0
#: An extreme value held this many samples in a row (and this fraction of the record)
#: while the rest is noisy is a clipped or saturated output.
CLIP_RUN, CLIP_FRACTION = 5, 0.02


@dataclass(frozen=True)
class Experiment:
    """One step test.

    Attributes
    ----------
    name : str
        The file it came from, or ``experiment N``: named in every message about it.
    t, u, y : numpy.ndarray
        Sample times (increasing, any unit: the model's time unit is the data's), the
        input applied and the output measured.
    hold : str
        How the input went between samples: ``zoh`` (held, a controller's output) or
        ``foh`` (linear).
    notes : tuple of str
        What was done to the data as read (:func:`~.recording.read_record`): gaps filled,
        pieces split, the delimiter and decimal mark found; empty for arrays.
    signals : tuple of str
        The names of the time, input and output columns.
    units : tuple
        Their units (None where the data gives none).
    time_unit : str or None
        The unit of ``t`` when the data says it (timestamps, ``time_unit``), else None: the
        model's time unit is the data's.

    Examples
    --------
    One record from arrays (time, input, output), the input held between samples:

    >>> import numpy as np, dobsyn
    >>> t = np.arange(0.0, 10.0, 0.1)
    >>> e = dobsyn.Experiment("bump", t, np.where(t >= 1.0, 1.0, 0.0), np.zeros_like(t))
    >>> e.name, e.t.size, e.hold
    ('bump', 100, 'zoh')
    """

    name: str
    t: np.ndarray
    u: np.ndarray
    y: np.ndarray
    hold: str = "zoh"
    notes: tuple[str, ...] = ()
    signals: tuple[str, ...] = ("t", "u", "y")
    units: tuple[str | None, ...] = (None, None, None)
    time_unit: str | None = None

    @property
    def u0(self) -> float:
        """The operating point of the input: its value at rest, at the first sample."""
        return float(self.u[0])

    @property
    def v(self) -> np.ndarray:
        """Input deviation from the operating point."""
        return self.u - self.u0


def noise_level(y: np.ndarray) -> float:
    """Standard deviation of white measurement noise, without a model: the median absolute
    second difference (``y[k+1] - 2 y[k] + y[k-1]`` has variance ``6 sigma^2`` for white
    noise; a smooth response adds almost nothing) over 0.6745 (the normal MAD).

    Parameters
    ----------
    y : numpy.ndarray
        A sampled signal.

    Returns
    -------
    float
        The noise estimate.
    """
    d2 = np.diff(y, 2)
    return float(np.median(np.abs(d2 - np.median(d2))) / 0.6745 / np.sqrt(6.0))


def experiment(t: ArrayLike, u: ArrayLike, y: ArrayLike, *, name: str = "experiment 1",
               hold: str = "zoh",
               columns: Sequence[str] = ("t", "u", "y")) -> Experiment:
    """A checked :class:`Experiment` from arrays.

    Parameters
    ----------
    t, u, y : array_like
        Sample times, input, output (one value per sample).
    name : str
        Named in messages.
    hold : {"zoh", "foh"}
        How the input went between samples.
    columns : sequence of str
        Names of the three columns in messages.

    Returns
    -------
    Experiment
        The record, if it can be identified.

    Raises
    ------
    InputError
        NaN or infinite values, time not increasing, too few samples, an input that never
        moves, a clipped output, or an output that does not move beyond the noise.
    """
    if hold not in HOLDS:
        raise InputError("hold", f"must be one of {', '.join(HOLDS)}, got {hold!r}")
    arrays = []
    for col, x in zip(columns, (t, u, y), strict=True):
        try:
            a = np.asarray(x, dtype=float).ravel()
        except (TypeError, ValueError):
            raise InputError(f"{name}, column {col}", "must be numbers") from None
        bad = np.flatnonzero(~np.isfinite(a))
        if bad.size:
            raise InputError(f"{name}, column {col}", f"sample {bad[0] + 1} is {a[bad[0]]} "
                             "(every value must be a finite number)")
        arrays.append(a)
    t, u, y = arrays
    tc, uc, yc = (f"{name}, column {c}" for c in columns)
    if not t.size == u.size == y.size:
        raise InputError(name, f"columns of different lengths ({t.size}, {u.size}, {y.size})")
    if t.size < MIN_SAMPLES:
        raise InputError(name, f"{t.size} samples; at least {MIN_SAMPLES} are needed")
    back = np.flatnonzero(np.diff(t) <= 0)
    if back.size:
        raise InputError(tc, f"time does not increase at sample {back[0] + 2} "
                         f"({t[back[0]]:g} then {t[back[0] + 1]:g})")
    if np.ptp(u) <= 1e-12 * max(1.0, float(np.max(np.abs(u)))):
        raise InputError(uc, "the input never moves: there is nothing to identify")
    _check_clipped(y, yc)
    sigma = noise_level(y)
    w = max(5, t.size // 50)
    smooth = np.convolve(y, np.ones(w) / w, mode="valid")
    if np.ptp(smooth) < MIN_RESPONSE_TO_NOISE * sigma:
        raise InputError(yc, f"the response ({np.ptp(smooth):.3g}) is too small against the "
                         f"noise (standard deviation {sigma:.3g}); make a larger step")
    return Experiment(name, t, u, y, hold)


def _check_clipped(y: np.ndarray, fld: str) -> None:
    """A run of identical extreme values in an otherwise noisy signal is a rail."""
    inner = (y[1:] != y.max()) & (y[1:] != y.min())
    if np.mean(np.diff(y)[inner] == 0) > 0.5:   # quantized or held data: repeats are normal
        return
    for value, side in ((y.max(), "upper"), (y.min(), "lower")):
        at = np.concatenate([[False], y == value, [False]])
        edges = np.flatnonzero(np.diff(at.astype(int)))
        longest = int(np.max(edges[1::2] - edges[0::2]))
        if longest >= max(CLIP_RUN, CLIP_FRACTION * y.size):
            raise InputError(fld, f"the output sits at {value:g} for {longest} samples in a "
                             f"row: clipped or saturated at its {side} limit; use a record "
                             "inside the sensor's range")


def _one_record(data: object) -> bool:
    """``(t, u, y)``: a tuple of three one-dimensional arrays of numbers."""
    return (isinstance(data, tuple) and len(data) == 3
            and all(np.ndim(x) == 1 and np.asarray(x).dtype.kind in "iuf" for x in data))


def experiments_from(data: Sequence | Mapping, hold: str = "zoh") -> list[Experiment]:
    """Experiments from what a Python user holds.

    Parameters
    ----------
    data : Experiment, tuple, mapping or DataFrame, or a sequence of them
        Experiment objects, ``(t, u, y)`` tuples of arrays, or mappings / pandas
        DataFrames with ``t``, ``u``, ``y`` columns.
    hold : {"zoh", "foh"}
        How the input went between samples (for the ones that are not Experiments).

    Returns
    -------
    list of Experiment
        Checked as :func:`experiment` checks, named ``experiment N``.
    """
    if isinstance(data, (Experiment, Mapping)) or hasattr(data, "columns") or _one_record(data):
        data = [data]
    out = []
    for i, d in enumerate(data):
        name = f"experiment {i + 1}"
        if isinstance(d, Experiment):
            out.append(d)
        elif isinstance(d, Mapping) or hasattr(d, "columns"):
            try:
                t, u, y = (np.asarray(d[c]) for c in ("t", "u", "y"))
            except KeyError as e:
                raise InputError(name, f"has no column {e}") from None
            out.append(experiment(t, u, y, name=name, hold=hold))
        elif isinstance(d, (tuple, list)) and len(d) == 3:
            out.append(experiment(*d, name=name, hold=hold))
        else:
            raise InputError(name, "must be an Experiment, a (t, u, y) tuple or a table with "
                             "t, u, y columns")
    if not out:
        raise InputError("experiments", "none given")
    return out
