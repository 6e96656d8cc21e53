"""Bump tests found in a long record: the input's steps, and a window around each from rest
before it to the settled response.

A day of historian data holds a few deliberate steps of the input among hours of operation.
:func:`find_steps` proposes the windows:

1. **steps**: sample-to-sample changes of the input larger than ``STEP_NOISE`` times its
   noise (the median-absolute second difference, :func:`~.data.noise_level`) and than
   ``STEP_FRACTION`` of the largest change; changes closer than ``MERGE`` samples are one
   step (a ramp over a few samples);
2. **settled**: after a step, the output smoothed over ``SMOOTH`` samples is settled at the
   first sample, once it has left the level before the step by more than ``SETTLE_BAND`` of
   its largest deviation from it (the dead time is not rest), from which it moves less than
   that band over a stretch as long as the time since the step;
3. **window**: from rest before the step (a stretch of ``PRE_FRACTION`` of the response's
   length, not before the previous step's window) to ``POST_FACTOR`` times the settling time,
   not past the next step; a step whose response has not settled when the next step comes
   shares one window with it (one experiment with two changes of the input).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .data import noise_level

__all__ = ["StepWindow", "find_steps", "STEP_NOISE", "STEP_FRACTION", "MERGE", "SMOOTH",
           "SETTLE_BAND", "PRE_FRACTION", "POST_FACTOR"]

STEP_NOISE = 10.0
STEP_FRACTION = 0.2
MERGE = 3
SMOOTH = 9
SETTLE_BAND = 0.05
PRE_FRACTION = 0.25
POST_FACTOR = 1.5
#: Fewest samples of rest kept before a step.
MIN_PRE = 10


@dataclass(frozen=True)
class StepWindow:
    """One proposed experiment.

    Attributes
    ----------
    start, end : int
        Its samples ``[start, end)`` in the record.
    steps : tuple of int
        The samples at which the input steps inside it.
    settled : bool
        Whether the output settled before the window's end (False: cut by the next step
        or the record's end).
    """

    start: int
    end: int
    steps: tuple[int, ...]
    settled: bool


def _steps(u: np.ndarray) -> list[int]:
    """First sample after each step of the input."""
    d = np.abs(np.diff(u))
    if not d.size or d.max() == 0:
        return []
    sigma = noise_level(u) if u.size > 3 else 0.0
    big = np.flatnonzero((d > STEP_NOISE * sigma) & (d > STEP_FRACTION * d.max())) + 1
    out: list[int] = []
    for k in big:
        if out and k - out[-1] <= MERGE:
            continue
        out.append(int(k))
    return out


def _smooth(y: np.ndarray) -> np.ndarray:
    w = min(SMOOTH, y.size)
    pad = np.concatenate([np.full(w // 2, y[0]), y, np.full(w - 1 - w // 2, y[-1])])
    return np.convolve(pad, np.ones(w) / w, mode="valid")


def _settled_at(ys: np.ndarray, k: int, stop: int, level: float) -> int | None:
    """First sample after ``k`` from which ``ys`` moves less than the band for as long as
    the time since ``k``; None when it does not before ``stop``."""
    dev = np.abs(ys[k:stop] - level)
    if dev.size < 2 or dev.max() == 0:
        return None
    band = SETTLE_BAND * dev.max()
    moved = int(np.flatnonzero(dev > band)[0])   # the dead time: not settled before it
    gap = max(1.0, float(moved))
    while True:   # candidates 10 % apart: a window's end needs no finer settling time
        j = k + int(np.ceil(gap))
        gap *= 1.1
        if j + max(MIN_PRE, j - k) >= stop:
            return None
        if np.ptp(ys[j:j + max(MIN_PRE, j - k) + 1]) <= band:
            return j


def find_steps(t: np.ndarray, u: np.ndarray, y: np.ndarray) -> list[StepWindow]:
    """The windows of the bump tests in a record, as the module docstring describes.

    Parameters
    ----------
    t : numpy.ndarray
        Sample times (increasing).
    u, y : numpy.ndarray
        Input and output, finite.

    Returns
    -------
    list of StepWindow
        In time order; empty when the input never steps.

    Examples
    --------
    One step at sample 100 of a first-order response (time constant 20 samples):

    >>> import numpy as np
    >>> t = np.arange(600.0)
    >>> u = np.where(t >= 100, 1.0, 0.0)
    >>> y = np.where(t >= 100, 1 - np.exp(-(t - 100) / 20.0), 0.0)
    >>> w, = find_steps(t, u, y)
    >>> w.steps, w.settled, w.start < 100 < w.end < 600
    ((100,), True, True)
    """
    steps = _steps(u)
    ys = _smooth(np.asarray(y, dtype=float))
    groups: list[list[int]] = []
    ends: list[tuple[int, bool]] = []
    for i, k in enumerate(steps):
        stop = steps[i + 1] if i + 1 < len(steps) else u.size
        level = float(np.median(ys[max(0, k - MIN_PRE):k])) if k > 0 else float(ys[0])
        j = _settled_at(ys, k, stop, level)
        end = stop if j is None else min(stop, k + int(np.ceil(POST_FACTOR * (j - k))) + 1)
        if groups and not ends[-1][1]:   # the previous step had not settled: one window
            groups[-1].append(k)
            ends[-1] = (end, j is not None)
        else:
            groups.append([k])
            ends.append((end, j is not None))
    out = []
    floor = 0
    for g, (end, settled) in zip(groups, ends, strict=True):
        pre = max(MIN_PRE, int(PRE_FRACTION * (end - g[0])))
        start = max(floor, g[0] - pre)
        out.append(StepWindow(start, end, tuple(g), settled))
        floor = end
    return out
