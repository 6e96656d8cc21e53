"""The benchmarks' tables in the docs: written between ``<!-- NAME:begin -->`` and
``<!-- NAME:end -->`` by the script that measured them, never typed by hand."""

from __future__ import annotations

from pathlib import Path


def write_between(path: Path, name: str, text: str) -> None:
    """Replace what lies between ``path``'s ``name`` markers by ``text``.

    Parameters
    ----------
    path : pathlib.Path
        A Markdown file.
    name : str
        The markers' name (``<!-- name:begin -->``, ``<!-- name:end -->``).
    text : str
        The new contents.
    """
    doc = path.read_text(encoding="utf-8")
    begin, end = f"<!-- {name}:begin -->", f"<!-- {name}:end -->"
    if doc.count(begin) != 1 or doc.count(end) != 1:
        raise SystemExit(f"{path}: needs one {begin} and one {end}")
    head, rest = doc.split(begin)
    path.write_text(head + begin + "\n" + text + "\n" + end + rest.split(end, 1)[1],
                    encoding="utf-8")
