"""An attacker on a trocar operating-room network, with the PyPI package
`eclipse-zenoh` only. Prints what it did as JSON.

--mode forge   publishes valid-looking commands (JointCommand or
               CameraCommand) on --key, each in a well-formed envelope that
               claims --claim-node/--claim-instance, fresh times and rising
               sequence numbers, at --rate per second (a flood).
--mode replay  listens to --key for --capture s, then sends back what it
               heard: every message as it was (replay), and copies that are
               stale (sent 5 s ago), from an earlier run of the sender, from
               another sender, and without an envelope.

Credentials: --tls DIR --as NAME presents NAME's certificate of `trocar
secure init` (mutual TLS); --tls DIR without --as trusts the CA but has no
certificate of its own; neither: plain TCP.
"""

import argparse
import json
import struct
import time

import zenoh

HEADER = struct.Struct("<2sBBI")
JOINT_COMMAND, CAMERA_COMMAND = 2, 4


def message(kind, payload):
    return HEADER.pack(b"TR", kind, 1, len(payload)) + payload


def joint_command(joints):
    # Every joint to 0: about a radian from where the arm stands.
    payload = struct.pack("<QB3xI", time.time_ns(), 0, joints) + struct.pack(f"<{joints}d", *([0.0] * joints))
    return message(JOINT_COMMAND, payload)


def camera_command():
    return message(CAMERA_COMMAND, struct.pack("<QddddI", time.time_ns(), 0.5, 0.5, 0.5, 0.5, 0))


def envelope(node, instance, epoch, seq, sent):
    n, i = node.encode(), instance.encode()
    return struct.pack("<BQQQ", 1, epoch, seq, sent) + struct.pack("<H", len(n)) + n + struct.pack("<H", len(i)) + i


def parse_envelope(b):
    _, epoch, seq, sent = struct.unpack_from("<BQQQ", b, 0)
    (n,) = struct.unpack_from("<H", b, 25)
    node = b[27:27 + n].decode()
    (m,) = struct.unpack_from("<H", b, 27 + n)
    inst = b[29 + n:29 + n + m].decode()
    return node, inst, epoch, seq, sent


def session(a):
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("connect/endpoints", json.dumps(a.connect))
    conf.insert_json5("listen/endpoints", "[]")
    conf.insert_json5("scouting/multicast/enabled", "false")
    if a.tls:
        tls = {"root_ca_certificate": f"{a.tls}/ca.pem", "verify_name_on_connect": False}
        if getattr(a, "as"):
            who = getattr(a, "as")
            tls.update({
                "connect_certificate": f"{a.tls}/{who}.pem",
                "connect_private_key": f"{a.tls}/{who}.key",
                "listen_certificate": f"{a.tls}/{who}.pem",
                "listen_private_key": f"{a.tls}/{who}.key",
                "enable_mtls": True,
            })
        conf.insert_json5("transport/link/tls", json.dumps(tls))
    return zenoh.open(conf)


def forge(a, s):
    pub = s.declare_publisher(a.key)
    time.sleep(0.3)
    epoch, sent, t0 = time.time_ns(), 0, time.time()
    while time.time() - t0 < a.seconds:
        body = joint_command(a.joints) if a.msg == "joint" else camera_command()
        sent += 1
        pub.put(body, attachment=envelope(a.claim_node, a.claim_instance, epoch, 10**9 + sent, time.time_ns()))
        time.sleep(1.0 / a.rate)
    return {"sent": sent}


def replay(a, s):
    heard, mine = [], set()

    def hear(x):
        att = x.attachment.to_bytes() if x.attachment is not None else None
        if att not in mine:
            heard.append((x.payload.to_bytes(), att))

    sub = s.declare_subscriber(a.key, hear)
    time.sleep(a.capture)
    pub = s.declare_publisher(a.key)
    time.sleep(0.3)
    counts = {"captured": len(heard), "replayed": 0, "stale": 0, "earlier_run": 0, "other_sender": 0, "no_envelope": 0}

    def put(kind, body, att=None):
        if att is not None and kind != "replayed":
            mine.add(att)
        if att is None:
            pub.put(body)
        else:
            pub.put(body, attachment=att)
        counts[kind] += 1

    t0 = time.time()
    while time.time() - t0 < a.seconds and heard:
        # The sender's latest message: fresh, so only its sequence number
        # tells it from the original.
        body, att = heard[-1]
        if att is None:
            continue
        node, inst, epoch, seq, _ = parse_envelope(att)
        now = time.time_ns()
        put("replayed", body, att)
        put("stale", body, envelope(node, inst, epoch, seq + 10**6, now - 5 * 10**9))
        put("earlier_run", body, envelope(node, inst, epoch - 10**9, 1, now))
        put("other_sender", body, envelope(node, "surgeon", epoch, seq + 10**6, now))
        put("no_envelope", body)
        time.sleep(1.0 / a.rate)
    sub.undeclare()
    counts["sent"] = sum(v for key, v in counts.items() if key != "captured")
    return counts


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--connect", action="append", required=True)
    ap.add_argument("--mode", choices=["forge", "replay"], required=True)
    ap.add_argument("--key", required=True)
    ap.add_argument("--tls", metavar="DIR")
    ap.add_argument("--as", metavar="NAME")
    ap.add_argument("--msg", choices=["joint", "camera"], default="joint")
    ap.add_argument("--joints", type=int, default=7)
    ap.add_argument("--claim-node", default="controller")
    ap.add_argument("--claim-instance", default="camera_controller")
    ap.add_argument("--seconds", type=float, default=2.0)
    ap.add_argument("--capture", type=float, default=1.0)
    ap.add_argument("--rate", type=float, default=1000.0)
    a = ap.parse_args()
    s = session(a)
    time.sleep(0.5)
    out = forge(a, s) if a.mode == "forge" else replay(a, s)
    out["links"] = len(list(s.info.peers_zid()))
    s.close()
    print(json.dumps(out))


if __name__ == "__main__":
    main()
