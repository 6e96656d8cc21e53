"""The documents of an output folder besides design.json (:mod:`dobsyn.designfile` owns that
one): comparison.json, simulation.json, identification.json and dob.json, each written and
read here, by the CLI and the fleet runner alike.

Every document carries ``format`` (what it is), ``format_version`` (its layout, raised when a
key changes meaning) and ``dobsyn_version`` (what wrote it).  A reader refuses another
document's format and a newer layout with one line naming the file; a document written
before the format keys existed reads as layout 0.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from . import __version__
from .errors import InputError
from .files import jsonable, write_text_atomic

__all__ = ["DOCUMENTS", "FORMAT_VERSION", "stamped", "document_text", "write_document",
           "read_document"]

#: file name -> its ``format`` key
DOCUMENTS = {"comparison.json": "dobsyn-comparison", "simulation.json": "dobsyn-simulation",
             "identification.json": "dobsyn-identification", "dob.json": "dobsyn-discrete-dob"}
FORMAT_VERSION = 1   #: the layout of every document above; a reader takes this one or older


def _format(name: str) -> str:
    if name not in DOCUMENTS:
        raise ValueError(f"{name} is not a document of dobsyn.outputs ({sorted(DOCUMENTS)})")
    return DOCUMENTS[name]


def stamped(name: str, doc: Mapping[str, Any]) -> dict:
    """``doc`` with the format keys of the document ``name`` first.

    Parameters
    ----------
    name : str
        A key of :data:`DOCUMENTS` (``"comparison.json"``).
    doc : Mapping
        The document's content (its own ``format`` keys, if any, are replaced).

    Returns
    -------
    dict
        ``{"format", "format_version", "dobsyn_version", **doc}``, non-finite floats as None.

    Examples
    --------
    >>> from dobsyn.outputs import stamped
    >>> d = stamped("comparison.json", {"methods": []})
    >>> d["format"], d["format_version"], d["methods"]
    ('dobsyn-comparison', 1, [])
    """
    head = {"format": _format(name), "format_version": FORMAT_VERSION,
            "dobsyn_version": __version__}
    return jsonable({**head, **{k: v for k, v in doc.items() if k not in head}})


def document_text(name: str, doc: Mapping[str, Any]) -> str:
    """The text of the document ``name`` (:func:`stamped`, indented JSON), for a writer
    that makes every text before it writes the first file.

    Parameters
    ----------
    name : str
        A key of :data:`DOCUMENTS`.
    doc : Mapping
        The document's content.

    Returns
    -------
    str
        Strict JSON, ending in a newline.
    """
    return json.dumps(stamped(name, doc), indent=2, allow_nan=False) + "\n"


def write_document(folder: str | Path, name: str, doc: Mapping[str, Any]) -> dict:
    """Write the document ``name`` into ``folder``, whole or not at all.

    Parameters
    ----------
    folder : str or pathlib.Path
        The output folder (created).
    name : str
        A key of :data:`DOCUMENTS`.
    doc : Mapping
        The document's content.

    Returns
    -------
    dict
        The document as written (:func:`stamped`).
    """
    text = document_text(name, doc)
    write_text_atomic(Path(folder) / name, text)
    return json.loads(text)


def read_document(path: str | Path, name: str | None = None) -> dict:
    """Read a document written by :func:`write_document` and check that it is one.

    Parameters
    ----------
    path : str or pathlib.Path
        The file, or its folder (then ``name`` is required).
    name : str, optional
        A key of :data:`DOCUMENTS`; default the file's own name.

    Returns
    -------
    dict
        The document.

    Raises
    ------
    InputError
        Naming the file when it is unreadable, not JSON, not an object, another document's
        format or a newer layout than this dobsyn reads.
    """
    p = Path(path)
    if p.is_dir():
        if name is None:
            raise ValueError("read_document of a folder needs the document's name")
        p = p / name
    want = _format(name or p.name)
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(p.name, f"cannot read {p}: {getattr(e, 'strerror', None) or e}") \
            from None
    except json.JSONDecodeError as e:
        raise InputError(p.name, f"{p} is not JSON: {e}") from None
    if not isinstance(doc, dict):
        raise InputError(p.name, f"{p} must hold a JSON object")
    fmt, version = doc.get("format", want), doc.get("format_version", 0)
    if fmt != want:
        raise InputError(p.name, f"{p} is a {fmt!r} document, not {want!r}")
    if not isinstance(version, int) or isinstance(version, bool) or version > FORMAT_VERSION:
        raise InputError(p.name, f"{p} has format_version {version!r}; this dobsyn "
                         f"{__version__} reads {FORMAT_VERSION} and older")
    return doc
