"""A subscribed OPC UA client for `cutmap-bench live --opcua` (Python asyncua): subscribes
to every output of the model at a 50 ms publishing interval and, for each change of
`Detection.Scan`, the delay from the value's source timestamp (set when the live process
published it) to its arrival here. Runs until its standard input closes; prints JSON.

usage: opcua_subscribe.py URL
"""

import asyncio
import json
import sys
import time

from asyncua import Client, ua

URL = sys.argv[1]
NS_URI = "urn:cutmap:live"


async def main():
    for _ in range(100):
        try:
            c = Client(URL, timeout=10)
            await c.connect()
            break
        except Exception:
            await asyncio.sleep(0.2)
    else:
        raise SystemExit(f"cannot connect to {URL}")
    ns = await c.get_namespace_index(NS_URI)
    cutmap = await c.nodes.objects.get_child([f"{ns}:Cutmap"])
    nodes = []
    for folder in await cutmap.get_children():
        name = (await folder.read_browse_name()).Name
        if name in ("Detection", "Sections", "Plan", "Released", "Guidance", "Faults", "Boom"):
            nodes += await folder.get_children()
    scan_id = ua.NodeId("Cutmap.Detection.Scan", ns)
    out = {"nodes": len(nodes), "notifications": 0, "scan_delays_ms": []}

    class H:
        def datachange_notification(self, node, val, data):
            out["notifications"] += 1
            if node.nodeid == scan_id:
                ts = data.monitored_item.Value.SourceTimestamp
                if ts is not None:
                    out["scan_delays_ms"].append((time.time() - ts.timestamp()) * 1e3)

    sub = await c.create_subscription(50, H())
    await sub.subscribe_data_change(nodes)
    await asyncio.to_thread(sys.stdin.read)
    await c.disconnect()
    print(json.dumps(out))


asyncio.run(main())
