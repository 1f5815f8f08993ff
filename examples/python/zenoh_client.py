"""A third-party client of a running trocar workspace, with the PyPI package
`eclipse-zenoh` only: it watches a robot's JointState and commands the
camera with CameraCommand, in the wire format of docs/wire-format.md.

    pip install eclipse-zenoh
    W=workspaces/lwa3-camera-3nodes.toml
    trocar secure init $W --out creds
    trocar run $W --bus zenoh --secure creds --node robot --listen quic/127.0.0.1:7447 &
    trocar run $W --bus zenoh --secure creds --node controller \
        --listen quic/127.0.0.1:7448 --connect quic/127.0.0.1:7447 &
    python3 examples/python/zenoh_client.py --secure creds \
        --connect quic/127.0.0.1:7447 --connect quic/127.0.0.1:7448

It stands in for the `console` node (with that node's credential; it
declares the node's liveliness token, so the others stop waiting),
publishes the §3.3 step for a few seconds, each message in its envelope
(sender, sequence number, time), and prints what the arm did, as JSON.
"""

import argparse
import json
import math
import struct
import sys
import time

import zenoh

HEADER = struct.Struct("<2sBBI")  # magic, type, version, payload length
JOINT_STATE, CAMERA_COMMAND = 1, 4


def encode_camera_command(time_ns, u_alpha, u_beta, u_gamma, u_z, buttons=0):
    payload = struct.pack("<QddddI", time_ns, u_alpha, u_beta, u_gamma, u_z, buttons)
    return HEADER.pack(b"TR", CAMERA_COMMAND, 1, len(payload)) + payload


def envelope(node, instance, epoch_ns, seq, sent_ns):
    """The attachment every trocar publication carries (docs/wire-format.md):
    version 1, epoch, sequence number, send time (u64 LE each), node and
    instance (u16 length + UTF-8 each)."""
    n, i = node.encode(), instance.encode()
    return (struct.pack("<BQQQ", 1, epoch_ns, seq, sent_ns)
            + struct.pack("<H", len(n)) + n + struct.pack("<H", len(i)) + i)


def decode_joint_state(b):
    magic, t, v, n = HEADER.unpack_from(b, 0)
    if magic != b"TR" or t != JOINT_STATE or v != 1 or n != len(b) - HEADER.size:
        raise ValueError("not a JointState v1")
    time_ns, joints = struct.unpack_from("<QI", b, 8)
    q = struct.unpack_from(f"<{joints}d", b, 20)
    qd = struct.unpack_from(f"<{joints}d", b, 20 + 8 * joints)
    return time_ns, list(q), list(qd)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--connect", action="append", required=True)
    ap.add_argument("--workspace", default="lwa3-camera-3nodes")
    ap.add_argument("--driver", default="camera_arm_driver")
    ap.add_argument("--input", default="surgeon", help="the input instance this client replaces")
    ap.add_argument("--node", default="console", help="the node this client stands in for")
    ap.add_argument("--seconds", type=float, default=3.0)
    ap.add_argument("--u", type=float, nargs=4, default=[0.0872, 0.61, 0.0, 0.05])
    ap.add_argument("--garbage", action="store_true",
                    help="also publish malformed messages (they must be dropped and counted)")
    ap.add_argument("--secure", metavar="DIR",
                    help="credentials of trocar secure init: connect with mutual TLS as --node")
    a = ap.parse_args()

    conf = zenoh.Config()
    if a.secure:
        d = a.secure
        conf.insert_json5("transport/link/tls", json.dumps({
            "root_ca_certificate": f"{d}/ca.pem",
            "connect_certificate": f"{d}/{a.node}.pem",
            "connect_private_key": f"{d}/{a.node}.key",
            "listen_certificate": f"{d}/{a.node}.pem",
            "listen_private_key": f"{d}/{a.node}.key",
            "enable_mtls": True,
            "verify_name_on_connect": False,
        }))
        conf.insert_json5("listen/endpoints", "[]")
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("connect/endpoints", json.dumps(a.connect))
    conf.insert_json5("scouting/multicast/enabled", "false")
    session = zenoh.open(conf)
    ws = a.workspace
    states = []
    sub = session.declare_subscriber(
        f"trocar/{ws}/{a.driver}/joint_state",
        lambda s: states.append(decode_joint_state(s.payload.to_bytes())),
    )
    tokens = [
        session.liveliness().declare_token(f"trocar/{ws}/_nodes/{a.node}"),
        session.liveliness().declare_token(f"trocar/{ws}/{a.input}/_alive"),
    ]
    pub = session.declare_publisher(f"trocar/{ws}/{a.input}/camera_command")
    # Wait for the robot to report.
    deadline = time.time() + 30
    while not states and time.time() < deadline:
        time.sleep(0.01)
    if not states:
        print("no JointState within 30 s", file=sys.stderr)
        return 1
    first = states[0]
    garbage_sent = 0
    epoch = time.time_ns()
    seq = 0

    def put(b):
        nonlocal seq
        seq += 1
        pub.put(b, attachment=envelope(a.node, a.input, epoch, seq, time.time_ns()))

    t0 = time.time()
    while time.time() - t0 < a.seconds:
        now_ns = int((time.time() - t0) * 1e9)
        put(encode_camera_command(now_ns, *a.u))
        if a.garbage:
            good = encode_camera_command(now_ns, *a.u)
            bad = [
                HEADER.pack(b"TR", JOINT_STATE, 1, 44) + good[8:],          # wrong type
                HEADER.pack(b"TR", CAMERA_COMMAND, 9, 44) + good[8:],       # unknown version
                good[:-3],                                                 # truncated
                encode_camera_command(now_ns, math.nan, 0.0, 0.0, 0.0),    # NaN
                b"\x00" * 5,                                               # not a message
            ]
            for b in bad:
                put(b)
            garbage_sent += len(bad)
        time.sleep(0.02)
    time.sleep(0.3)
    last = states[-1]
    print(json.dumps({
        "states": len(states),
        "first": first[1],
        "last": last[1],
        "garbage_sent": garbage_sent,
    }))
    del tokens
    sub.undeclare()
    session.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
