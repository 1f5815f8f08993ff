"""A Foxglove WebSocket client (protocol foxglove.websocket.v1, under its
SDK name foxglove.sdk.v1, which is the same protocol; over the
PyPI `websockets` package) of `trocar run --foxglove`.

usage: foxglove_live.py URL SECONDS

Connects, reads the server's info and advertised channels, subscribes to
every channel, counts the messages received per topic for SECONDS, keeps
the first of each (parsed as JSON), and tries what a hostile client would:
advertise a channel of its own and publish an e-stop and a supervisor
command on it. Prints a JSON summary.
"""
import asyncio
import json
import struct
import sys
import time

import websockets


async def main(url, seconds):
    out = {"advertised": {}, "received": {}, "first": {}, "status": [], "server": None}
    async with websockets.connect(url, subprotocols=["foxglove.sdk.v1", "foxglove.websocket.v1"], max_size=None) as ws:
        out["subprotocol"] = ws.subprotocol
        channels = {}
        sub_of = {}
        next_sub = 1
        deadline = time.monotonic() + seconds
        attacked = False
        while time.monotonic() < deadline:
            try:
                msg = await asyncio.wait_for(ws.recv(), timeout=0.2)
            except asyncio.TimeoutError:
                msg = None
            if isinstance(msg, str):
                m = json.loads(msg)
                op = m.get("op")
                if op == "serverInfo":
                    out["server"] = {"name": m.get("name"), "capabilities": m.get("capabilities")}
                elif op == "advertise":
                    subs = []
                    for c in m["channels"]:
                        channels[c["id"]] = c
                        out["advertised"][c["topic"]] = {"schemaName": c["schemaName"], "encoding": c["encoding"]}
                        sub_of[next_sub] = c["topic"]
                        subs.append({"id": next_sub, "channelId": c["id"]})
                        next_sub += 1
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                elif op == "status":
                    out["status"].append(m.get("message", ""))
            elif isinstance(msg, bytes) and msg and msg[0] == 0x01:
                sub, _ts = struct.unpack_from("<IQ", msg, 1)
                topic = sub_of.get(sub, "?")
                out["received"][topic] = out["received"].get(topic, 0) + 1
                if topic not in out["first"]:
                    payload = msg[13:]
                    try:
                        out["first"][topic] = json.loads(payload)
                    except ValueError:
                        out["first"][topic] = {"undecodable": len(payload)}
            if not attacked and out["advertised"]:
                attacked = True
                # A client channel on the supervisors' keys, then an e-stop
                # and an engage on it (op 0x01 client message data).
                for cid, topic in [(901, "trocar/lwa3-camera-live/supervisor/estop"),
                                   (902, "trocar/lwa3-camera-live/supervisor/command")]:
                    await ws.send(json.dumps({"op": "advertise", "channels": [
                        {"id": cid, "topic": topic, "encoding": "json", "schemaName": "trocar.SafetyCommand"}]}))
                    body = json.dumps({"time_ns": 0, "action": "estop", "robot": "", "source": "attacker"}).encode()
                    await ws.send(struct.pack("<BI", 0x01, cid) + body)
        # Trim the images for printing.
        for t, v in out["first"].items():
            if isinstance(v, dict) and isinstance(v.get("data"), str):
                v["data"] = len(v["data"])
    print(json.dumps(out))


if __name__ == "__main__":
    asyncio.run(main(sys.argv[1], float(sys.argv[2])))
