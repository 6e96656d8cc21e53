"""History read from an OPC UA server, for a user who has one (read-only).

:func:`read_history` connects with asyncua, reads each node's raw history (the HistoryRead
service, ``ReadRawModifiedDetails``) between two instants, and returns one table a step test
is read from (:func:`~.recording.read_record`). dobsyn only reads: it browses no address
space and calls no write, method or subscription service.

A historian stores each tag when it changes, so the input's and the output's timestamps
differ. The table's rows are the union of both: between its own stored points the input is
held (a controller output changes in steps) and the output interpolated linearly (as a
historian interpolates an analog value). Values whose status is not Good are left out and
counted.
"""

from __future__ import annotations

import asyncio
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

from ..errors import InputError
from .tables import optional_module

if TYPE_CHECKING:
    import datetime

    import pandas as pd

__all__ = ["read_history", "parse_nodes", "is_server", "TIMEOUT"]

#: Seconds to wait for the server.
TIMEOUT = 10.0


def is_server(source: object) -> bool:
    """True for an ``opc.tcp://`` address.

    Parameters
    ----------
    source : object
        A command-line source or a path.

    Returns
    -------
    bool
        Whether it names an OPC UA server.
    """
    return isinstance(source, str) and source.startswith("opc.tcp://")


def parse_nodes(items: Sequence[str] | None) -> dict[str, str]:
    """``--node u=ns=2;s=FIC101.OUT --node y=ns=2;s=TI101.PV`` as ``{"u": ..., "y": ...}``.

    Parameters
    ----------
    items : sequence of str
        ``ROLE=NODEID`` each, the role ``u`` (input) or ``y`` (output).

    Returns
    -------
    dict
        The node id of each role.

    Raises
    ------
    InputError
        A role other than u or y, one missing or given twice, an empty node id.

    Examples
    --------
    >>> parse_nodes(["u=ns=2;s=FIC101.OUT", "y=ns=2;s=TI101.PV"])
    {'u': 'ns=2;s=FIC101.OUT', 'y': 'ns=2;s=TI101.PV'}
    """
    out: dict[str, str] = {}
    for item in items or ():
        role, _, node = str(item).partition("=")
        if role not in ("u", "y") or not node:
            raise InputError("--node", f"must be u=NODEID or y=NODEID, got {item!r}")
        if role in out:
            raise InputError("--node", f"{role} is given twice")
        out[role] = node
    missing = [r for r in ("u", "y") if r not in out]
    if missing:
        raise InputError("--node", f"give the {' and '.join(missing)} node (--node "
                         f"{missing[0]}=ns=2;s=TAG)")
    return out


def _instant(value: object, name: str) -> datetime.datetime | None:
    """A bound as an aware UTC datetime (a naive one is taken as UTC, the OPC UA clock)."""
    import pandas as pd
    if value is None:
        return None
    try:
        stamp = pd.Timestamp(str(value))
    except (TypeError, ValueError):
        raise InputError(name, f"{value!r} is not a timestamp") from None
    stamp = stamp.tz_localize("UTC") if stamp.tz is None else stamp.tz_convert("UTC")
    return stamp.to_pydatetime()


async def _history(url: str, nodes: Mapping[str, str], start: datetime.datetime | None,
                   end: datetime.datetime | None, timeout: float) -> pd.DataFrame:
    from asyncua import Client, ua
    from asyncua.ua.uaerrors import UaStatusCodeError

    series, bad = {}, 0
    try:
        async with Client(url=url, timeout=timeout) as client:
            for role, nid in nodes.items():
                try:
                    node = client.get_node(nid)
                    name = (await node.read_display_name()).Text or role
                    values = await node.read_raw_history(start, end)
                except UaStatusCodeError as e:
                    raise InputError(f"--node {role}", f"{nid}: {type(e).__name__} (is it "
                                     "there, and historized?)") from None
                except ValueError as e:
                    raise InputError(f"--node {role}", f"{nid}: {e}") from None
                good = [v for v in values if v.StatusCode is None or v.StatusCode.is_good()]
                bad += len(values) - len(good)
                numbers = [(v.SourceTimestamp or v.ServerTimestamp, v.Value.Value)
                           for v in good if v.Value is not None]
                series[role] = (name, [(ts, float(x)) for ts, x in numbers
                                       if isinstance(x, (int, float))])
    except (OSError, asyncio.TimeoutError, ua.UaError) as e:
        raise InputError(url, f"cannot read the server's history: {type(e).__name__} "
                         f"{e}".strip()) from None
    return series, bad


def read_history(url: str, nodes: Mapping[str, str], start: object = None, end: object = None,
                 timeout: float = TIMEOUT) -> pd.DataFrame:
    """The raw history of an input and an output node as one table.

    Parameters
    ----------
    url : str
        ``opc.tcp://HOST:PORT``.
    nodes : mapping
        ``{"u": NODEID, "y": NODEID}`` (:func:`parse_nodes`).
    start, end : str or datetime, optional
        The instants read between (a naive one is UTC); the whole history when not given.
    timeout : float
        Seconds to wait for the server.

    Returns
    -------
    pandas.DataFrame
        Indexed by UTC time (``Timestamp``); the columns named by the nodes' display names,
        input first. ``attrs["source"]`` is the address, ``attrs["notes"]`` says how the two
        histories were merged.

    Raises
    ------
    InputError
        No server at the address, a node that is not there or not historized, a history
        with fewer than two Good values (the address or node named).
    """
    import pandas as pd
    optional_module("asyncua", "OPC UA history", url, extra="opcua")
    series, bad = asyncio.run(_history(url, nodes, _instant(start, "--start"),
                                       _instant(end, "--end"), timeout))
    cols: dict[str, tuple] = {}
    for role in ("u", "y"):
        name, points = series[role]
        if len(points) < 2:
            raise InputError(f"--node {role}", f"{nodes[role]}: {len(points)} Good value(s) "
                             "in the window; a step test needs a history")
        s = pd.Series([v for _, v in points], index=pd.DatetimeIndex([t for t, _ in points]))
        s = s[~s.index.duplicated(keep="last")].sort_index()
        cols[role] = (name if name not in [c for c, _ in cols.values()] else role, s)
    index = cols["u"][1].index.union(cols["y"][1].index)
    u = cols["u"][1].reindex(index).ffill()
    y = cols["y"][1].reindex(index).interpolate(method="time", limit_area="inside")
    frame = pd.DataFrame({cols["u"][0]: u, cols["y"][0]: y},
                         index=index.tz_convert("UTC") if index.tz else index.tz_localize("UTC"))
    frame.index.name = "Timestamp"
    frame = frame.dropna()
    frame.attrs["source"] = url
    frame.attrs["notes"] = (
        f"OPC UA history of {nodes['u']} and {nodes['y']} from {url}: "
        f"{len(cols['u'][1])} and {len(cols['y'][1])} stored values on {len(frame)} instants, "
        "the input held and the output linear between their own stored points"
        + (f"; {bad} value(s) not Good left out" if bad else ""),)
    return frame
