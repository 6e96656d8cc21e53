"""A step test as a plant recorded it: the time base and what historians do to data.

From a :class:`~.tables.Table` (or a DataFrame, or python-control's ``TimeResponseData``)
and the three columns a user names, :func:`read_record` makes the experiments dobsyn
identifies, and says in each experiment's ``notes`` what it did:

- **time** as elapsed numbers, ISO 8601 timestamps (with or without a time zone; offsets
  converted to UTC), European day-first stamps (``03.11.2026 14:05:00``), or spreadsheet
  serial days (a ``date`` or ``stamp`` column of numbers
  between 20000 and 80000, days since 1899-12-30); timestamps become elapsed time in
  ``time_unit`` (s by default);
- **repeated timestamps** keep their last row (a historian stores a step as two values at one
  instant); **time going back** by an hour in local timestamps without a zone is a
  daylight-saving change, and the rows after it are moved on by the hour; any other step back
  is refused with its row;
- **gaps**: up to ``MAX_FILL`` missing samples in a row are filled (the output linearly, the
  input as the record's hold says), and counted; a longer run of missing values, or a jump in
  time of more than ``SPLIT_GAP`` typical sampling intervals, splits the record into separate
  experiments (a piece in which the input never moves is dropped, and said);
- **irregular or compressed sampling** (a value stored only when it moves by more than a
  deadband): the exact response takes any grid, so nothing is resampled; the fit holds the
  input between stored points as ``hold`` says and compares the output at the stored points.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import InputError
from ..units import TIME_UNITS
from .data import Experiment, experiment
from .steps import find_steps
from .tables import (
    DOTTED_DATE,
    SLASHED_DATE,
    Table,
    number_values,
    pick_column,
    read_table_file,
    split_unit,
    table_from_frame,
)

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["read_record", "read_csv", "read_trace", "Trace", "TIME_UNITS", "MAX_FILL",
           "SPLIT_GAP", "record_time"]

#: Missing samples in a row that are filled; more split the record.
MAX_FILL = 5
#: A jump in time of more than this many median sampling intervals splits the record.
SPLIT_GAP = 10.0
#: Serial spreadsheet days (1954 to 2119) in a column whose name says date or stamp.
SERIAL_DAYS = (20000.0, 80000.0)
_DATE_NAME = re.compile(r"date|stamp|datum|zeit", re.IGNORECASE)
_ZONE = re.compile(r"(Z|[+-]\d{2}:?\d{2})\s*$")


def _date_order(cells: list[str]) -> tuple[bool, str]:
    """Whether slashed dates are day first, and the note saying how it was decided: a first
    field above 12 is a day, a second field above 12 a day; with neither (every day of the
    record at most 12) the US order, month first, is taken and said."""
    fields = [SLASHED_DATE.match(c) for c in cells]
    first = [int(m.group(1)) for m in fields if m]
    second = [int(m.group(2)) for m in fields if m]
    if max(first, default=0) > 12:
        return True, "dates read day/month/year (a first field above 12)"
    if max(second, default=0) > 12:
        return False, "dates read month/day/year (a second field above 12)"
    return False, ("dates read month/day/year, the US order: no field above 12 tells (give "
                   "ISO 8601 timestamps if the record is day first)")


def _timestamps(table: Table, col: str, notes: list[str]) -> pd.DatetimeIndex | None:
    """The column as pandas timestamps (UTC when zoned) or None when it holds numbers; how
    a date order was decided is added to ``notes``."""
    import pandas as pd
    v = table.cells[col]
    kind = getattr(v, "dtype", np.dtype(object)).kind
    fld = f"{table.source}, column {col}"
    if kind == "M" or isinstance(getattr(v, "dtype", None), pd.DatetimeTZDtype):
        return pd.DatetimeIndex(v)
    if kind in "iufb":
        return None
    cells = [("" if c is None else str(c).strip()) for c in v]
    present = [i for i, c in enumerate(cells) if c and c.lower() not in ("nan", "nat")]
    if not present or re.match(r"^[+-]?[\d.,]+([eE][+-]?\d+)?$", cells[present[0]]):
        return None
    zoned = [bool(_ZONE.search(cells[i])) and "-" in cells[i][:10] for i in present]
    if any(zoned) and not all(zoned):
        k = present[zoned.index(not zoned[0])]
        raise InputError(fld, f"row {table.rows[k]}: '{cells[k]}' mixes time zones with row "
                         f"{table.rows[present[0]]} ('{cells[present[0]]}'): give every "
                         "timestamp with its offset, or none")
    how: dict = {"format": "ISO8601"}
    if DOTTED_DATE.match(cells[present[0]]):
        how = {"format": "mixed", "dayfirst": True}
    elif SLASHED_DATE.match(cells[present[0]]):
        dayfirst, note = _date_order([cells[i] for i in present])
        how = {"format": "mixed", "dayfirst": dayfirst}
        notes.append(note)
    try:
        out = pd.to_datetime(pd.Series(cells).replace("", None), utc=all(zoned), **how)
    except (ValueError, TypeError):
        for i in present:
            try:
                pd.to_datetime(cells[i], **how)
            except (ValueError, TypeError):
                raise InputError(fld, f"row {table.rows[i]}: '{cells[i]}' is not a time "
                                 "(elapsed time, an ISO 8601 timestamp, day.month.year or "
                                 "month/day/year hh:mm:ss)") from None
        raise
    return pd.DatetimeIndex(out)


def record_time(table: Table, col: str, time_unit: str | None) -> tuple[np.ndarray, dict]:
    """The time column as elapsed time in ``time_unit``, and what it was.

    Parameters
    ----------
    table : Table
        The table.
    col : str
        Its time column.
    time_unit : {"s", "min", "h"}, optional
        The unit of the elapsed time; timestamps are converted to it (s when not given),
        elapsed numbers are taken to be in it.

    Returns
    -------
    t : numpy.ndarray
        Elapsed time (NaN where the cell is empty).
    info : dict
        ``kind`` (``elapsed``, ``timestamps`` or ``serial days``), ``zoned`` (bool),
        ``origin`` (the first timestamp in ISO 8601, or None), ``time_unit`` and ``notes``
        (how a date order was read).

    Raises
    ------
    InputError
        A cell that is neither a number nor a timestamp, a mix of zoned and unzoned
        timestamps, an unknown unit (file, column and row named).
    """
    import pandas as pd
    if time_unit is not None and time_unit not in TIME_UNITS:
        raise InputError("--time-unit", f"must be one of {', '.join(TIME_UNITS)}, got "
                         f"{time_unit!r}")
    notes: list[str] = []
    stamps = _timestamps(table, col, notes)
    info = {"kind": "elapsed", "zoned": False, "origin": None, "time_unit": time_unit,
            "notes": notes}
    if stamps is None:
        t = number_values(table, col)
        ok = t[np.isfinite(t)]
        if (_DATE_NAME.search(col) and ok.size
                and SERIAL_DAYS[0] <= ok.min() and ok.max() <= SERIAL_DAYS[1]):
            # a spreadsheet keeps milliseconds; a day's float has no more digits to give
            stamps = pd.to_datetime(t, unit="D", origin="1899-12-30").round("ms")
            info["kind"] = "serial days"
        else:
            return t, info
    else:
        info["kind"] = "timestamps"
    info["zoned"] = stamps.tz is not None
    valid = ~stamps.isna()
    first = stamps[valid][0] if valid.any() else None
    info["origin"] = None if first is None else first.isoformat()
    unit = time_unit or "s"
    info["time_unit"] = unit
    secs = np.asarray((stamps - first).total_seconds(), dtype=float) if first is not None \
        else np.full(len(stamps), np.nan)
    return secs / TIME_UNITS[unit], info


def _order_in_time(t: np.ndarray, info: dict, rows: np.ndarray, fld: str,
                   notes: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """Repeated instants keep their last row; a local clock set back by the hour (DST) is
    moved on; any other step back is refused.  Returns the time and the rows kept."""
    hour = 3600.0 / TIME_UNITS.get(info["time_unit"] or "s", 1.0)
    t = t.copy()
    step = float(np.median(np.diff(t))) if t.size > 2 else 0.0
    back = np.flatnonzero(np.diff(t) < 0)
    for k in back:
        jump = t[k] - t[k + 1]
        local = info["kind"] != "elapsed" and not info["zoned"]
        if local and abs(jump + step - hour) <= max(2 * step, 1e-9 * hour):
            t[k + 1:] += hour
            notes.append(f"the clock goes back an hour at row {rows[k + 1]} (a "
                         "daylight-saving change): later rows moved on by the hour")
        elif np.diff(t)[k] < 0:
            raise InputError(fld, f"time goes back at row {rows[k + 1]} ({t[k]:g} then "
                             f"{t[k + 1]:g})")
    keep = np.append(np.diff(t) != 0, True)
    if not keep.all():
        notes.append(f"{int(np.sum(~keep))} repeated timestamp(s): the last row of each kept")
    return t[keep], keep


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """``[start, end)`` of each run of True."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(int), [0]])))
    return list(zip(edges[0::2], edges[1::2], strict=True))


def _fill(t: np.ndarray, x: np.ndarray, lo: int, hi: int, held: bool) -> None:
    """Fill ``x[lo:hi]`` from its neighbors: held (the last value) or linear."""
    if held:
        x[lo:hi] = x[lo - 1]
    else:
        x[lo:hi] = np.interp(t[lo:hi], [t[lo - 1], t[hi]], [x[lo - 1], x[hi]])


def _pieces(t: np.ndarray, u: np.ndarray, y: np.ndarray, rows: np.ndarray, hold: str,
            notes: list[str]) -> list[slice]:
    """Fill short gaps in place; the pieces between long gaps and time jumps."""
    missing = np.isnan(u) | np.isnan(y)   # an infinite value is not missing: it is refused
    filled = 0
    cut = np.zeros(t.size, bool)   # True: the sample is not used
    for lo, hi in _runs(missing):
        if lo > 0 and hi < t.size and hi - lo <= MAX_FILL:
            for x, held in ((u, hold == "zoh"), (y, False)):
                bad = np.isnan(x[lo:hi])
                if bad.any():
                    _fill(t, x, lo, hi, held)
            filled += hi - lo
        else:
            cut[lo:hi] = True
    if filled:
        notes.append(f"{filled} missing sample(s) in short gaps filled (the output "
                     f"linearly, the input {'held' if hold == 'zoh' else 'linearly'})")
    dt = np.diff(t)
    typical = float(np.median(dt)) if dt.size else 0.0
    jumps = np.flatnonzero(dt > SPLIT_GAP * typical) + 1
    bounds, start = [], 0
    for lo, hi in _runs(cut):
        bounds.append((start, lo))
        start = hi
    bounds.append((start, t.size))
    out = []
    for a, b in bounds:
        edges = [a] + [j for j in jumps if a < j < b] + [b]
        out += [slice(p, q) for p, q in zip(edges[:-1], edges[1:], strict=True) if q > p]
    long_gaps = len([1 for lo, hi in _runs(cut) if 0 < lo and hi < t.size]) + sum(
        1 for j in jumps if not cut[j - 1] and not cut[j])
    if long_gaps:
        notes.append(f"{long_gaps} long gap(s) (over {MAX_FILL} missing samples or "
                     f"{SPLIT_GAP:g} sampling intervals) split the record")
    if dt.size and np.ptp(dt) > 0.2 * typical:
        notes.append(f"irregular sampling (intervals {dt.min():.4g} to {dt.max():.4g}): "
                     "nothing resampled; the input held between stored points as the hold "
                     "says, the output compared at the stored points")
    return out


def _window(t: np.ndarray, info: dict, start: str | float | None, end: str | float | None,
            source: str) -> np.ndarray:
    """Rows inside ``[start, end]``, each given as elapsed time or a timestamp."""
    import pandas as pd
    keep = np.ones(t.size, bool)
    for name, bound, side in (("--start", start, 1), ("--end", end, -1)):
        if bound is None:
            continue
        try:
            at = float(bound)
        except (TypeError, ValueError):
            if info["origin"] is None:
                raise InputError(name, f"{bound!r} is a timestamp, but {source} has elapsed "
                                 "time: give a number") from None
            try:
                stamp = pd.Timestamp(str(bound))
                origin = pd.Timestamp(info["origin"])
                if (stamp.tz is None) != (origin.tz is None):
                    stamp = stamp.tz_localize(origin.tz) if stamp.tz is None \
                        else stamp.tz_convert(None)
                at = (stamp - origin).total_seconds() / TIME_UNITS[info["time_unit"]]
            except (TypeError, ValueError):
                raise InputError(name, f"{bound!r} is neither a number nor a timestamp") \
                    from None
        keep &= (t - at) * side >= 0
    if not keep.any():
        raise InputError("--start/--end", f"the window holds no sample of {source}")
    return keep


def _frame_of(source: Any, sheet: str | int | None, delimiter: str | None,
              decimal: str | None) -> Table:
    """A table from a file, a DataFrame or a python-control TimeResponseData."""
    if hasattr(source, "time") and hasattr(source, "outputs") and hasattr(source, "inputs"):
        import pandas as pd
        u, y = np.asarray(source.inputs, float), np.asarray(source.outputs, float)
        if u.ndim != 1 or y.ndim != 1:
            raise InputError("TimeResponseData", "must be one input and one output (SISO)")
        names = [str((getattr(source, "input_labels", None) or ["u"])[0]),
                 str((getattr(source, "output_labels", None) or ["y"])[0])]
        if names[0] == names[1]:
            names = ["u", "y"]
        frame = pd.DataFrame({"t": np.asarray(source.time, float), names[0]: u, names[1]: y})
        return table_from_frame(frame, "TimeResponseData")
    if hasattr(source, "columns") and hasattr(source, "index"):
        return table_from_frame(source)
    return read_table_file(source, sheet=sheet, delimiter=delimiter, decimal=decimal)


@dataclass(frozen=True, eq=False)
class Trace:
    """A record as arrays: time ordered, windowed, short gaps filled, the long ones NaN.

    Attributes
    ----------
    source : str
        The file or table, named in messages.
    t, u, y : numpy.ndarray
        Time (in ``time_unit``, or the data's own unit), input and output.
    rows : numpy.ndarray
        The file row of each sample.
    signals : tuple of str
        The time, input and output columns' names as the header gives them.
    units : tuple
        Their units (None where none is given).
    time_unit : str or None
        The unit of ``t`` when the data says it.
    origin : str or None
        The first timestamp (ISO 8601) when the time came from timestamps.
    pieces : tuple of slice
        The samples between long gaps.
    notes : tuple of str
        What was done to the data.
    """

    source: str
    t: np.ndarray
    u: np.ndarray
    y: np.ndarray
    rows: np.ndarray
    signals: tuple[str, ...]
    units: tuple[str | None, ...]
    time_unit: str | None
    origin: str | None
    pieces: tuple[slice, ...]
    notes: tuple[str, ...]


def read_trace(source: Any, columns: Sequence[str | int] | None = None, *, hold: str = "zoh",
               sheet: str | int | None = None, delimiter: str | None = None,
               decimal: str | None = None, start: str | float | None = None,
               end: str | float | None = None,
               time_unit: str | None = None) -> Trace:
    """The record of :func:`read_record` before it is cut into experiments.

    Parameters
    ----------
    source, columns, hold, sheet, delimiter, decimal, start, end, time_unit
        As :func:`read_record`.

    Returns
    -------
    Trace
        The arrays, their pieces between long gaps and what was done to them.

    Raises
    ------
    InputError
        As :func:`read_record`, but for the checks of each experiment.
    """
    table = _frame_of(source, sheet, delimiter, decimal)
    notes = list(table.notes)
    if columns is None:
        bare = [split_unit(c)[0] for c in table.columns]
        have = all(c in bare for c in ("t", "u", "y"))
        columns = ("t", "u", "y") if have else table.columns[:3]
        if not have:
            notes.append(f"columns {', '.join(columns)} taken as time, input and output (the "
                         "first three; --columns names others)")
    if len(columns) != 3:
        raise InputError("--columns", f"must name three columns (time, input, output), got "
                         f"{len(columns)}")
    names = [pick_column(table, c, role)
             for c, role in zip(columns, ("time", "input", "output"), strict=True)]
    if len(set(names)) < 3:
        raise InputError("--columns", f"name three different columns, got {', '.join(names)}")
    said_unit = table.units.get(names[0])
    if time_unit is None and said_unit in TIME_UNITS:   # a header "t [min]"
        time_unit = said_unit
    t, info = record_time(table, names[0], time_unit)
    notes += info["notes"]
    u, y = (number_values(table, c) for c in names[1:])
    rows = table.rows
    has_t = np.isfinite(t)
    if not has_t.any():
        raise InputError(f"{table.source}, column {names[0]}", "no row has a time")
    if not has_t.all():
        notes.append(f"{int(np.sum(~has_t))} row(s) without a time skipped")
        t, u, y, rows = t[has_t], u[has_t], y[has_t], rows[has_t]
    t, keep = _order_in_time(t, info, rows, f"{table.source}, column {names[0]}", notes)
    u, y, rows = u[keep], y[keep], rows[keep]
    inside = _window(t, info, start, end, table.source)
    t, u, y, rows = t[inside], u[inside], y[inside], rows[inside]
    pieces = _pieces(t, u, y, rows, hold, notes)
    units = tuple(table.units.get(c) for c in names)
    if info["time_unit"] and not units[0]:
        units = (info["time_unit"],) + units[1:]
    if info["origin"]:
        notes.append(f"time in {info['time_unit']} from {info['kind']} starting "
                     f"{info['origin']}")
    return Trace(table.source, t, u, y, rows, tuple(split_unit(c)[0] for c in names), units,
                 info["time_unit"], info["origin"], tuple(pieces), tuple(notes))


def read_record(source: Any, columns: Sequence[str | int] | None = None, *, hold: str = "zoh",
                sheet: str | int | None = None, delimiter: str | None = None,
                decimal: str | None = None, start: str | float | None = None,
               end: str | float | None = None,
                time_unit: str | None = None, steps: Any = None) -> list[Experiment]:
    """The step tests of one file or table, as the module docstring describes.

    Parameters
    ----------
    source : str, pathlib.Path, pandas.DataFrame or control.TimeResponseData
        A CSV/TSV text, ``.xlsx`` or ``.parquet`` file; a DataFrame with a time column or a
        DatetimeIndex; or a SISO time response.
    columns : sequence of three str or int, optional
        The time, input and output columns, by name or 1-based position. Default: ``t, u,
        y`` when the table has them, else its first three columns.
    hold : {"zoh", "foh"}
        How the input went between samples.
    sheet, delimiter, decimal
        As :func:`~.tables.read_table_file`.
    start, end : float or str, optional
        The window kept: elapsed time, or timestamps when the record has them.
    time_unit : {"s", "min", "h"}, optional
        The unit of the elapsed time (timestamps are converted to it, s by default).
    steps : "auto" or sequence of (start, end), optional
        ``auto``: one experiment per bump test found in the record
        (:func:`~.steps.find_steps`); or the windows of the experiments, each bound as
        ``start``/``end`` take them.

    Returns
    -------
    list of Experiment
        One per piece between long gaps (usually one), or per bump test, each checked as
        :func:`~.data.experiment` checks, its ``notes`` saying what was done to the data.

    Raises
    ------
    InputError
        A column that is not there (the message lists those that are), a cell that is not
        a number or a time, time going back, no piece in which the input moves (file, row
        and column named).

    Examples
    --------
    A historian export: ISO timestamps, tag names with units, one sample missing:

    >>> import numpy as np, pathlib, tempfile, dobsyn
    >>> t = np.arange(300)
    >>> y = 20 + 2 * (1 - np.exp(-np.maximum(t - 50, 0) / 30.0))
    >>> y += np.random.default_rng(0).normal(0.0, 0.01, t.size)
    >>> rows = [f"2026-11-03 14:{k // 60:02d}:{k % 60:02d},{40 + 5 * (k >= 50)},{v:.4f}"
    ...         for k, v in zip(t, y)]
    >>> rows[120] = rows[120].rsplit(",", 1)[0] + ","
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "bump.csv"
    >>> _ = p.write_text("Timestamp,FIC101.OUT [%],TI101.PV [degC]\\n" + "\\n".join(rows))
    >>> e, = dobsyn.read_record(p, ["Timestamp", "FIC101.OUT", "TI101.PV"])
    >>> float(e.t[-1]), e.time_unit, e.signals, e.units
    (299.0, 's', ('Timestamp', 'FIC101.OUT', 'TI101.PV'), ('s', '%', 'degC'))
    >>> e.notes[0]
    '1 missing sample(s) in short gaps filled (the output linearly, the input held)'
    """
    tr = read_trace(source, columns, hold=hold, sheet=sheet, delimiter=delimiter,
                    decimal=decimal, start=start, end=end, time_unit=time_unit)
    notes = list(tr.notes)
    return _experiments(tr, _step_windows(tr, steps, notes), hold, notes)


def _step_windows(tr: Trace, steps: Any, notes: list[str]) -> list[tuple[slice, str]]:
    """The experiments' samples and the tag of each: the pieces between long gaps, the bump
    tests found in them (``steps="auto"``), or the windows given, cut at the gaps."""
    t, pieces = tr.t, tr.pieces
    if steps is None:
        return [(p, "" if len(pieces) == 1 else "piece") for p in pieces]
    out: list[slice] = []
    if isinstance(steps, str):
        if steps != "auto":
            raise InputError("--steps", f"must be auto or START/END windows, got {steps!r}")
        for p in pieces:
            out += [slice(p.start + w.start, p.start + w.end)
                    for w in find_steps(t[p], tr.u[p], tr.y[p])]
        if not out:
            raise InputError(tr.source, "--steps auto: the input never steps in the record")
        notes.append(f"--steps auto: {len(out)} bump test(s) found, "
                     + ", ".join(f"{t[w.start]:.6g} to {t[w.stop - 1]:.6g}" for w in out))
    else:
        info = {"origin": tr.origin, "time_unit": tr.time_unit or "s"}
        for a, b in steps:
            idx = np.flatnonzero(_window(t, info, a, b, tr.source))
            out += [slice(max(p.start, idx[0]), min(p.stop, idx[-1] + 1)) for p in pieces
                    if max(p.start, idx[0]) < min(p.stop, idx[-1] + 1)]
    return [(w, f"step {k + 1}") for k, w in enumerate(out)]


def _experiments(tr: Trace, windows: Sequence[tuple[slice, str]], hold: str,
                 notes: list[str]) -> list[Experiment]:
    out, dropped, first_error = [], [], None
    for p, tag in windows:
        span = f"rows {tr.rows[p][0]}-{tr.rows[p][-1]}"
        name = tr.source if not tag else \
            f"{tr.source} [{tag + ', ' if tag.startswith('step') else ''}{span}]"
        try:
            e = experiment(tr.t[p], tr.u[p], tr.y[p], name=name, hold=hold,
                           columns=tr.signals)
        except InputError as err:
            dropped.append(f"{span} ({err.problem})")
            first_error = first_error or err
            continue
        out.append(e)
    if not out:
        if len(windows) > 1:
            raise InputError(tr.source, f"splits into {len(windows)} pieces and none can "
                             "be identified (a gap across the step?): " + "; ".join(dropped))
        raise first_error or InputError(tr.source, "holds no samples")
    if dropped:
        notes.append("pieces dropped: " + "; ".join(dropped))
    return [dataclasses.replace(e, notes=tuple(notes), signals=tr.signals, units=tr.units,
                                time_unit=tr.time_unit) for e in out]


def read_csv(path: str | Path, columns: Sequence[str | int] = ("t", "u", "y"),
             hold: str = "zoh", **options: Any) -> Experiment:
    """Read one step test from a file (:func:`read_record` when a record may split).

    Parameters
    ----------
    path : str or pathlib.Path
        The file: CSV/TSV text, ``.xlsx`` or ``.parquet``.
    columns : sequence of three str or int
        The time, input and output columns, by name or 1-based position.
    hold : {"zoh", "foh"}
        How the input went between samples.
    **options
        ``sheet``, ``delimiter``, ``decimal``, ``start``, ``end``, ``time_unit`` as
        :func:`read_record` takes them.

    Returns
    -------
    Experiment
        Checked as :func:`~.data.experiment` checks.

    Raises
    ------
    InputError
        As :func:`read_record`, and a record that long gaps split into several experiments.

    Examples
    --------
    The shipped Wood-Berry step test (columns ``t``, ``u``, ``y``; time in minutes):

    >>> import dobsyn
    >>> from dobsyn.examples import data_path
    >>> e = dobsyn.read_csv(data_path("wood_berry_step"))
    >>> e.t.size, e.hold, float(e.t[-1])
    (600, 'zoh', 119.8)
    """
    found = read_record(path, columns, hold=hold, **options)
    if len(found) > 1:
        raise InputError(str(path), f"long gaps split it into {len(found)} experiments: read "
                         "it with read_record")
    return found[0]
