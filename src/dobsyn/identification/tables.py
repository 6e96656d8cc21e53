"""Tables as plants record them: CSV and TSV exports, spreadsheets, Parquet and DataFrames.

Historian and analyzer exports are read as they are saved. The standard library's csv module
splits text and pandas reads spreadsheets, Parquet and timestamps; what is decided here is
only what those readers are told:

- the delimiter (comma, semicolon, tab, bar or white space) and the decimal mark (a comma in
  European exports), unless given;
- comment lines (``#``), a preamble above the header and a units row under it are skipped;
  the header is the row just above the data, the units row the one between (a header cell
  ``TI101.PV [degC]`` carries its unit itself);
- text in Windows-1252 when it is not UTF-8 (Excel's "CSV" on a European Windows);
- ``.xlsx`` through openpyxl (the sheet selectable) and ``.parquet`` through pyarrow, both
  optional extras (``pip install dobsyn[data]``).

A :class:`Table` keeps the cells as read and the file row of each, so that a cell that is not
a number is named by file, row and column.
"""

from __future__ import annotations

import csv
import re
import types
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..errors import InputError

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["Table", "read_table_file", "table_from_frame", "pick_column", "number_values",
           "split_unit", "optional_module", "EXCEL_SUFFIXES", "PARQUET_SUFFIXES",
           "DOTTED_DATE", "SLASHED_DATE", "header_name"]

EXCEL_SUFFIXES = (".xlsx", ".xlsm")
PARQUET_SUFFIXES = (".parquet", ".pq")
#: Delimiters tried, in this order on a tie.
DELIMITERS = ("\t", ";", ",", "|")
#: Lines from the end of a text file that decide the delimiter.
SNIFF_LINES = 200

_NUMBER = re.compile(r"^[+-]?(\d+([.,]\d*)?|[.,]\d+)([eE][+-]?\d+)?$")
_DOT_NUMBER = re.compile(r"^[+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?$")
_COMMA_DECIMAL = re.compile(r"^[+-]?\d*,\d+([eE][+-]?\d+)?$")
_TIMESTAMP = re.compile(r"^\d{4}-\d{2}-\d{2}([T ]\d{1,2}:\d{2}(:\d{2}([.,]\d+)?)?)?"
                        r"\s*(Z|[+-]\d{2}:?\d{2})?$")
#: Day-first dates of European exports: ``03.11.2026 14:05:00``.
DOTTED_DATE = re.compile(r"^\d{1,2}\.\d{1,2}\.\d{4}( \d{1,2}:\d{2}(:\d{2}([.,]\d+)?)?)?$")
#: Slashed dates, month first in US exports, day first in British ones: ``11/03/2026 2:05:00
#: PM``; the two numbers before the year are the fields the order is decided from.
SLASHED_DATE = re.compile(r"^(\d{1,2})/(\d{1,2})/\d{4}( \d{1,2}:\d{2}(:\d{2}([.,]\d+)?)?"
                          r"( ?[AaPp][Mm])?)?$")
_UNIT = re.compile(r"^(.*?)\s*[\[(]([^\[\]()]*)[\])]\s*$")
_MISSING = {"", "nan", "NaN", "NA", "N/A", "n/a", "null", "NULL", "None", "-", "#N/A"}


@dataclass(frozen=True, eq=False)
class Table:
    """The columns of one table, as read.

    Attributes
    ----------
    source : str
        The file (or ``DataFrame``): named in every message about the table.
    columns : tuple of str
        The header's names, stripped (``column K`` where the header gives none).
    cells : Mapping
        Per column name, its values: a numpy array of strings for text files, or the typed
        column of a spreadsheet, Parquet file or DataFrame.
    rows : numpy.ndarray
        The file row (1-based) of each value, for messages.
    units : Mapping
        Per column name, its unit from a units row or a bracketed header (``degC`` of
        ``TI101.PV [degC]``); absent when none is given.
    decimal : str
        The decimal mark of text cells.
    notes : tuple of str
        What the reader detected or skipped.

    Examples
    --------
    A European export, semicolons and decimal commas, with a units row:

    >>> import pathlib, tempfile
    >>> from dobsyn.identification.tables import read_table_file
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "bump.csv"
    >>> _ = p.write_text("Zeit;Ventil;Temperatur\\ns;%;degC\\n0;1,5;20,25\\n1;2,5;20,5\\n")
    >>> t = read_table_file(p)
    >>> t.columns, t.units["Temperatur"], t.decimal, t.rows.tolist()
    (('Zeit', 'Ventil', 'Temperatur'), 'degC', ',', [3, 4])
    """

    source: str
    columns: tuple[str, ...]
    cells: Mapping[str, np.ndarray]
    rows: np.ndarray
    units: Mapping[str, str] = field(default_factory=dict)
    decimal: str = "."
    notes: tuple[str, ...] = ()

    def __len__(self) -> int:
        """Rows of data."""
        return int(self.rows.size)


def header_name(cell: str) -> str:
    """A header cell as one line: a spreadsheet's wrapped header (``'Temp\\n[degC]'``) is
    named ``'Temp [degC]'``, as ``--columns`` names it.

    Parameters
    ----------
    cell : str
        The cell's text.

    Returns
    -------
    str
        Its words joined by single spaces.

    Examples
    --------
    >>> header_name(" TI101.PV\\n[degC] ")
    'TI101.PV [degC]'
    """
    return " ".join(cell.split())


def split_unit(name: str) -> tuple[str, str | None]:
    """A header's name and its bracketed unit: ``'TI101.PV [degC]'`` -> ``('TI101.PV', 'degC')``.

    Parameters
    ----------
    name : str
        A header cell.

    Returns
    -------
    tuple
        The name without the unit, and the unit (None when the header gives none).

    Examples
    --------
    >>> split_unit("Frequency (Hz)"), split_unit("y")
    (('Frequency', 'Hz'), ('y', None))
    """
    m = _UNIT.match(name.strip())
    if m and m.group(1):
        return m.group(1).strip(), m.group(2).strip()
    return name.strip(), None


def _is_value(cell: str) -> bool:
    """A number (either decimal mark) or an ISO timestamp."""
    c = cell.strip()
    return bool(_NUMBER.match(c) or _TIMESTAMP.match(c) or DOTTED_DATE.match(c)
                or SLASHED_DATE.match(c))


def _is_data(row: Sequence[str]) -> bool:
    """A data row: its first cell and at least half of its nonempty cells are values (a gap
    leaves cells empty or marked missing)."""
    cells = [c.strip() for c in row if c.strip() not in _MISSING]
    if not cells or not row or not _is_value(row[0]):
        return False
    return sum(_is_value(c) for c in cells) * 2 >= len(cells)


def _decode(path: Path) -> tuple[str, tuple[str, ...]]:
    try:
        raw = path.read_bytes()
    except OSError as e:
        raise InputError(str(path), f"cannot read: {e.strerror}") from None
    if b"\x00" in raw[:4096]:
        raise InputError(str(path), "is not a text table (a binary file: .xlsx and .parquet "
                         "are read by their suffix)")
    try:
        return raw.decode("utf-8-sig"), ()
    except UnicodeDecodeError:
        return raw.decode("cp1252", errors="replace"), ("read as Windows-1252 (not UTF-8)",)


def _split(lines: Sequence[str], delimiter: str) -> list[list[str]]:
    if delimiter == " ":
        return [ln.split() for ln in lines]
    rows = list(csv.reader(lines, delimiter=delimiter, skipinitialspace=True))
    for r in rows:   # a trailing delimiter leaves an empty last cell
        while r and not r[-1].strip():
            r.pop()
    return rows


def _delimiter(lines: Sequence[str]) -> str:
    """The candidate whose split of the last lines is most often a full data row of at least
    two cells (a comma inside ``1,5`` splits a semicolon file into non-numbers)."""
    tail = lines[-SNIFF_LINES:]
    best, score = " ", -1.0
    for d in DELIMITERS + (" ",):
        rows = _split(tail, d)
        counts = [len(r) for r in rows]
        width = max(set(counts), key=counts.count)
        if width < 2:
            continue
        good = sum(len(r) == width and _is_data(r) and all(_is_value(c) or c.strip() in
                                                            _MISSING for c in r) for r in rows)
        if good > score:
            best, score = d, good
    return best


def _decimal(rows: Sequence[Sequence[str]], delimiter: str) -> str:
    if delimiter == ",":
        return "."
    cells = [c.strip() for r in rows for c in r]
    return "," if any(_COMMA_DECIMAL.match(c) for c in cells) else "."


def _grid(rows: list[list[str]], source: str, row_numbers: list[int], notes: list[str]
          ) -> Table:
    """Header, units row and data from rows of cells (text or spreadsheet), as the module
    docstring describes."""
    data = [_is_data(r) for r in rows]
    start, best = 0, (0, 0)
    for i, ok in enumerate(data + [False]):
        if not ok:
            if i - start > best[1] - best[0]:
                best = (start, i)
            start = i + 1
    first, end = best
    if end == first:
        raise InputError(source, "holds no rows of numbers")
    width = max(len(r) for r in rows[first:end])
    head, units = None, None
    if first >= 1 and len(rows[first - 1]) >= 2:
        head = rows[first - 1]
        if first >= 2 and len(rows[first - 2]) == len(head) and len(head) >= 2:
            head, units = rows[first - 2], head
    skipped = first - (0 if head is None else 1) - (0 if units is None else 1)
    if skipped:
        notes.append(f"{skipped} line(s) above the header skipped")
    if end < len(rows):
        notes.append(f"{len(rows) - end} line(s) after the data skipped")
    names = [f"column {k + 1}" for k in range(width)]
    for k, c in enumerate((head or [])[:width]):
        if c.strip():
            names[k] = header_name(c)
    if len(set(names)) < len(names):
        dup = next(n for n in names if names.count(n) > 1)
        raise InputError(source, f"the header names column '{dup}' twice")
    unit_of: dict[str, str] = {}
    for k, n in enumerate(names):
        cell = units[k].strip().strip("[]()") if units is not None and k < len(units) else ""
        unit = cell or split_unit(n)[1]
        if unit:
            unit_of[n] = unit
    body = [r + [""] * (width - len(r)) for r in rows[first:end]]
    cells = {n: np.array([r[k] for r in body], dtype=object) for k, n in enumerate(names)}
    return Table(source, tuple(names), cells, np.array(row_numbers[first:end]), unit_of,
                 ".", tuple(notes))


def _text_table(path: Path, delimiter: str | None, decimal: str | None) -> Table:
    text, notes = _decode(path)
    numbered = [(i + 1, ln) for i, ln in enumerate(text.splitlines())
                if ln.strip() and not ln.lstrip().startswith("#")]
    if not numbered:
        raise InputError(str(path), "is empty")
    lines = [ln for _, ln in numbered]
    d = delimiter if delimiter is not None else _delimiter(lines)
    rows = _split(lines, d)
    table = _grid(rows, str(path), [i for i, _ in numbered], list(notes))
    mark = decimal if decimal is not None else _decimal(
        [[str(v) for v in col] for col in table.cells.values()], d)
    said = {"\t": "tab", ";": "semicolon", ",": "comma", "|": "bar", " ": "white space"}[d] \
        if d in (*DELIMITERS, " ") else repr(d)
    plain = d == "," and mark == "."
    return Table(table.source, table.columns, table.cells, table.rows, table.units, mark,
                 table.notes + (() if plain else (f"{said}-separated, decimal mark '{mark}'",)))


def optional_module(module: str, what: str, source: str, extra: str = "data"
                    ) -> types.ModuleType:
    """Import an optional reader's library, or say in one line how to install it.

    Parameters
    ----------
    module : str
        The library (``openpyxl``, ``pyarrow``, ``asyncua``).
    what : str
        What it reads, for the message.
    source : str
        The file or address named in the message.
    extra : str
        dobsyn's extra that installs it.

    Returns
    -------
    module
        The imported library.

    Raises
    ------
    InputError
        The library is not installed.
    """
    try:
        return __import__(module)
    except ImportError:
        raise InputError(source, f"reading {what} needs {module} (pip install "
                         f"'dobsyn[{extra}]')") from None


def _excel_table(path: Path, sheet: str | int | None) -> Table:
    optional_module("openpyxl", "a spreadsheet", str(path))
    import pandas as pd
    try:
        book = pd.ExcelFile(path, engine="openpyxl")
    except (OSError, ValueError, KeyError) as e:
        raise InputError(str(path), f"cannot read the spreadsheet: {e}") from None
    names = book.sheet_names
    if sheet is None:
        chosen = names[0]
    elif isinstance(sheet, int) or str(sheet).isdigit():
        k = int(sheet)
        if not 1 <= k <= len(names):
            raise InputError("--sheet", f"{path} has {len(names)} sheet(s) ({', '.join(names)})"
                             f"; got {sheet}")
        chosen = names[k - 1]
    elif sheet in names:
        chosen = str(sheet)
    else:
        raise InputError("--sheet", f"{path} has no sheet '{sheet}' (sheets: "
                         f"{', '.join(names)})")
    frame = pd.read_excel(book, sheet_name=chosen, header=None, dtype=object)
    rows = [[_cell_text(v) for v in r] for r in frame.itertuples(index=False)]
    for r in rows:
        while r and not r[-1]:
            r.pop()
    keep = [(i + 1, r) for i, r in enumerate(rows) if r]
    source = f"{path} [{chosen}]" if len(names) > 1 else str(path)
    return _grid([r for _, r in keep], source, [i for i, _ in keep],
                 [f"sheet '{chosen}'"])


def _cell_text(v: object) -> str:
    """A spreadsheet cell as text: numbers exactly (repr), dates in ISO 8601."""
    if v is None or (isinstance(v, float) and np.isnan(v)):
        return ""
    if hasattr(v, "isoformat"):
        return v.isoformat(sep=" ") if hasattr(v, "hour") else v.isoformat()
    if isinstance(v, bool):
        return str(int(v))
    return repr(v) if isinstance(v, float) else str(v).strip()


def _parquet_table(path: Path) -> Table:
    optional_module("pyarrow", "Parquet", str(path))
    import pandas as pd
    try:
        frame = pd.read_parquet(path, engine="pyarrow")
    except (OSError, ValueError) as e:
        raise InputError(str(path), f"cannot read the Parquet file: {e}") from None
    return table_from_frame(frame, str(path))


def read_table_file(path: str | Path, *, sheet: str | int | None = None,
                    delimiter: str | None = None, decimal: str | None = None) -> Table:
    """Read a table from a CSV/TSV text file, an ``.xlsx`` spreadsheet or a Parquet file.

    Parameters
    ----------
    path : str or pathlib.Path
        The file; ``.xlsx``/``.xlsm`` and ``.parquet``/``.pq`` by their suffix, any other as
        delimited text.
    sheet : str or int, optional
        The spreadsheet's sheet, by name or position (1 is the first, the default).
    delimiter : str, optional
        The text's delimiter (detected when not given).
    decimal : {".", ","}, optional
        The text's decimal mark (detected when not given).

    Returns
    -------
    Table
        The columns as read, with their units and file rows.

    Raises
    ------
    InputError
        A missing or unreadable file, no rows of numbers, a header naming one column twice,
        an unknown sheet (the file named).
    """
    path = Path(path)
    if decimal is not None and decimal not in (".", ","):
        raise InputError("--decimal", f"must be '.' or ',', got {decimal!r}")
    if delimiter is not None and (len(delimiter) != 1 or delimiter in "\"\n"):
        raise InputError("--delimiter", f"must be one character, got {delimiter!r}")
    if not path.is_file():
        raise InputError(str(path), "cannot read: No such file")
    suffix = path.suffix.lower()
    if suffix in EXCEL_SUFFIXES:
        return _excel_table(path, sheet)
    if suffix in PARQUET_SUFFIXES:
        return _parquet_table(path)
    return _text_table(path, delimiter, decimal)


def table_from_frame(frame: pd.DataFrame, name: str = "DataFrame") -> Table:
    """A :class:`Table` of a pandas DataFrame: its columns typed as they are; a
    DatetimeIndex (or any named index) becomes the first column; ``frame.attrs`` may name
    the ``source`` and give ``notes`` (:func:`~.opcua.read_history` does).

    Parameters
    ----------
    frame : pandas.DataFrame
        The data.
    name : str
        Named in messages.

    Returns
    -------
    Table
        Rows numbered from 1.
    """
    import pandas as pd
    if not isinstance(frame, pd.DataFrame):
        raise InputError(name, f"must be a pandas DataFrame, got {type(frame).__name__}")
    if isinstance(frame.index, pd.DatetimeIndex) or frame.index.name is not None:
        frame = frame.reset_index()
    cols = [header_name(str(c)) for c in frame.columns]
    if len(set(cols)) < len(cols):
        raise InputError(name, "names a column twice")
    units = {c: u for c in cols for _, u in [split_unit(c)] if u}
    cells = {c: frame[k].to_numpy() for c, k in zip(cols, frame.columns, strict=True)}
    return Table(str(frame.attrs.get("source", name)), tuple(cols), cells,
                 np.arange(1, len(frame) + 1), units, notes=tuple(frame.attrs.get("notes", ())))


def pick_column(table: Table, key: str | int, role: str) -> str:
    """The column a user named: by its header (exactly, then ignoring case and a bracketed
    unit) or by position (1 is the first).

    Parameters
    ----------
    table : Table
        The table.
    key : str or int
        A header name or a 1-based position.
    role : str
        What the column is for (``time``, ``input``...), for the message.

    Returns
    -------
    str
        The column's name in ``table.columns``.

    Raises
    ------
    InputError
        No such column: the message lists the columns that are there.
    """
    cols = table.columns
    k = str(key).strip()
    if k in cols:
        return k
    folded = [c for c in cols if c.casefold() == k.casefold()
              or split_unit(c)[0].casefold() == split_unit(k)[0].casefold()]
    if len(folded) == 1:
        return folded[0]
    if k.isdigit() and 1 <= int(k) <= len(cols):
        return cols[int(k) - 1]
    raise InputError(table.source, f"has no {role} column '{k}' (columns: "
                     f"{', '.join(cols)}; --columns names them, or gives their positions)")


def number_values(table: Table, col: str) -> np.ndarray:
    """Column ``col`` as floats; empty and missing-marked cells (``NaN``, ``NA``, ``-``) are NaN.

    Parameters
    ----------
    table : Table
        The table.
    col : str
        A name in ``table.columns``.

    Returns
    -------
    numpy.ndarray
        One float per row.

    Raises
    ------
    InputError
        A cell that is neither a number nor missing (file, column and row named).
    """
    v = table.cells[col]
    kind = getattr(v, "dtype", np.dtype(object)).kind
    if kind in "iufb":
        return np.asarray(v, dtype=float)
    if kind == "M":
        raise InputError(f"{table.source}, column {col}", "holds timestamps, not numbers")
    out = np.empty(len(v))
    for i, c in enumerate(v):
        if c is None or (isinstance(c, float) and np.isnan(c)):
            out[i] = np.nan
            continue
        if isinstance(c, (int, float, np.number)):
            out[i] = float(c)
            continue
        s = str(c).strip()
        if s in _MISSING:
            out[i] = np.nan
            continue
        if table.decimal == ",":
            s = s.replace(",", ".")
        if not (_DOT_NUMBER.match(s) or s.lower() in ("inf", "-inf", "+inf")):
            raise InputError(f"{table.source}, column {col}",
                             f"row {table.rows[i]}: '{c}' is not a number")
        out[i] = float(s)
    return out
