"""A local OPC UA server (asyncua) with two historized tags holding one bump test, for the
OPC UA history test: ``python opcua_server.py PORT CSV``.

The record is read from CSV (time in s from 2026-11-03 14:05 UTC, u, y), written there by the
test. The input is stored on change only (as a historian compresses a held controller
output), the output at every sample, straight into the server's history storage with their
own timestamps. The server prints ``ready`` and serves until it is killed.
"""

import asyncio
import sys
from datetime import datetime, timedelta, timezone

import numpy as np
from asyncua import Server, ua

START = datetime(2026, 11, 3, 14, 5, tzinfo=timezone.utc)


async def serve(port: int, csv: str) -> None:
    t, u, y = np.loadtxt(csv, delimiter=",", skiprows=1, unpack=True)
    server = Server()
    await server.init()
    server.set_endpoint(f"opc.tcp://127.0.0.1:{port}/dobsyn/")
    idx = await server.register_namespace("urn:dobsyn:test")
    plant = await server.nodes.objects.add_object(idx, "Plant")
    nodes = {}
    for tag in ("FIC101.OUT", "TI101.PV"):
        nodes[tag] = await plant.add_variable(ua.NodeId(tag, idx), tag, 0.0)
    storage = server.iserver.history_manager.storage
    for node in nodes.values():
        await storage.new_historized_node(node.nodeid, None)
    changed = np.concatenate([[True], np.diff(u) != 0])
    for tag, values, keep in (("FIC101.OUT", u, changed), ("TI101.PV", y, np.ones_like(changed))):
        for tk, v in zip(t[keep], values[keep], strict=True):
            stamp = START + timedelta(seconds=float(tk))
            await storage.save_node_value(nodes[tag].nodeid, ua.DataValue(
                ua.Variant(float(v), ua.VariantType.Double), SourceTimestamp=stamp,
                ServerTimestamp=stamp))
    async with server:
        print("ready", flush=True)
        await asyncio.Event().wait()


if __name__ == "__main__":
    asyncio.run(serve(int(sys.argv[1]), sys.argv[2]))
