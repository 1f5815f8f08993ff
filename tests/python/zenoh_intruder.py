"""Publishes joint commands on a controller's key, as a peer that should
not be allowed to: `--config` is its Zenoh JSON5 file (TLS certificate),
`--connect` the robot node. Prints how many it sent, as JSON."""

import argparse
import json
import struct
import time

import zenoh

ap = argparse.ArgumentParser()
ap.add_argument("--config", required=True)
ap.add_argument("--connect", action="append", required=True)
ap.add_argument("--key", required=True)
ap.add_argument("--seconds", type=float, default=2.0)
ap.add_argument("--joints", type=int, default=7)
a = ap.parse_args()

conf = zenoh.Config.from_file(a.config)
conf.insert_json5("mode", '"peer"')
conf.insert_json5("connect/endpoints", json.dumps(a.connect))
conf.insert_json5("scouting/multicast/enabled", "false")
session = zenoh.open(conf)
pub = session.declare_publisher(a.key)
time.sleep(0.3)
sent = 0
t0 = time.time()
while time.time() - t0 < a.seconds:
    # Every joint to 0: a jump of about a radian from where the arm stands.
    payload = struct.pack("<QB3xI", int((time.time() - t0) * 1e9), 0, a.joints) + struct.pack(f"<{a.joints}d", *([0.0] * a.joints))
    pub.put(struct.pack("<2sBBI", b"TR", 2, 1, len(payload)) + payload)
    sent += 1
    time.sleep(0.01)
session.close()
print(json.dumps({"sent": sent}))
