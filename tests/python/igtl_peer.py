#!/usr/bin/env python3
"""pyigtl (PyPI) as the other end of trocar's OpenIGTLink tests.

    igtl_peer.py server PORT      listen; send a TRANSFORM, a POSITION, a
                                  STRING and an IMAGE every 50 ms for 10 s
                                  (header version 2 with metadata on the
                                  transform), until a client has had them
    igtl_peer.py client PORT N    connect to trocar's server, wait for N
                                  devices, print what arrived as JSON lines
    igtl_peer.py listen PORT S    listen for S seconds; print every message
                                  received (a client such as sink-igtl) as a
                                  JSON line (an IMAGE with its shape,
                                  ijk-to-world matrix and pixels in base64)
    igtl_peer.py pivot PORT FILE  listen; send FILE's poses (CSV: x_mm,y_mm,
                                  z_mm,qw,qx,qy,qz) as TRANSFORMs of device
                                  "Stylus", one every 5 ms, twice over
"""
import base64
import json
import sys
import time

import numpy as np
import pyigtl


def transform():
    m = np.eye(4, dtype=np.float32)
    c, s = np.cos(0.3), np.sin(0.3)
    m[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    m[:3, 3] = [12.5, -40.25, 300.0]
    return m


def server(port):
    srv = pyigtl.OpenIGTLinkServer(port=port, local_server=True)
    image = np.arange(4 * 6 * 1, dtype=np.uint8).reshape((1, 6, 4))  # k, j, i
    deadline = time.time() + 10
    while time.time() < deadline:
        if srv.is_connected():
            t = pyigtl.TransformMessage(transform(), device_name="StylusToTracker", timestamp=1700000000.25)
            t.header_version = 2
            t.metadata = {"Status": "OK", "Unit": "mm"}
            srv.send_message(t, wait=True)
            srv.send_message(pyigtl.PositionMessage([1.5, 2.5, 3.5], [0.0, 0.0, 0.6, 0.8], device_name="Needle"), wait=True)
            srv.send_message(pyigtl.StringMessage("hello trocar", device_name="Text"), wait=True)
            srv.send_message(pyigtl.ImageMessage(image, device_name="Image"), wait=True)
        time.sleep(0.05)
    srv.stop()


def client(port, n):
    cl = pyigtl.OpenIGTLinkClient(host="127.0.0.1", port=port)
    seen = {}
    deadline = time.time() + 10
    while time.time() < deadline and len(seen) < n:
        for m in cl.get_latest_messages():
            name = m.device_name
            if name in seen:
                continue
            d = {"device": m.device_name, "type": m._message_type, "timestamp": m.timestamp}
            if isinstance(m, pyigtl.TransformMessage):
                d["matrix"] = np.asarray(m.matrix, dtype=float).tolist()
            elif isinstance(m, pyigtl.StringMessage):
                d["string"] = m.string
            elif isinstance(m, pyigtl.ImageMessage):
                d["shape"] = list(np.asarray(m.image).shape)
                d["sum"] = int(np.asarray(m.image, dtype=np.int64).sum())
            d["metadata"] = dict(m.metadata) if m.metadata else {}
            seen[name] = d
            print(json.dumps(d), flush=True)
        time.sleep(0.02)
    cl.stop()
    sys.exit(0 if len(seen) >= n else 1)


def listen(port, seconds):
    srv = pyigtl.OpenIGTLinkServer(port=port, local_server=True)
    deadline = time.time() + seconds
    while time.time() < deadline:
        for m in srv.get_latest_messages():
            d = {"device": m.device_name, "type": m._message_type, "timestamp": m.timestamp}
            if isinstance(m, pyigtl.TransformMessage):
                d["matrix"] = np.asarray(m.matrix, dtype=float).tolist()
            elif isinstance(m, pyigtl.ImageMessage):
                d["shape"] = list(np.asarray(m.image).shape)
                d["ijk_to_world"] = np.asarray(m.ijk_to_world_matrix, dtype=float).tolist()
                d["pixels"] = base64.b64encode(np.ascontiguousarray(m.image).tobytes()).decode()
            print(json.dumps(d), flush=True)
        time.sleep(0.005)
    srv.stop()


def pivot(port, path):
    with open(path) as f:
        names = [c.strip() for c in f.readline().split(",")]
    cols = [names.index(c) for c in ("x_mm", "y_mm", "z_mm", "qw", "qx", "qy", "qz")]
    rows = np.loadtxt(path, delimiter=",", skiprows=1)[:, cols]
    srv = pyigtl.OpenIGTLinkServer(port=port, local_server=True)
    deadline = time.time() + 15
    while not srv.is_connected() and time.time() < deadline:
        time.sleep(0.02)
    for _ in range(2):
        for x, y, z, qw, qx, qy, qz in rows:
            w, i, j, k = qw, qx, qy, qz
            r = np.array([
                [1 - 2 * (j * j + k * k), 2 * (i * j - k * w), 2 * (i * k + j * w)],
                [2 * (i * j + k * w), 1 - 2 * (i * i + k * k), 2 * (j * k - i * w)],
                [2 * (i * k - j * w), 2 * (j * k + i * w), 1 - 2 * (i * i + j * j)],
            ])
            m = np.eye(4)
            m[:3, :3] = r
            m[:3, 3] = [x, y, z]
            srv.send_message(pyigtl.TransformMessage(m, device_name="Stylus"), wait=True)
            time.sleep(0.005)
    time.sleep(0.5)
    srv.stop()


if __name__ == "__main__":
    role = sys.argv[1]
    if role == "server":
        server(int(sys.argv[2]))
    elif role == "client":
        client(int(sys.argv[2]), int(sys.argv[3]))
    elif role == "listen":
        listen(int(sys.argv[2]), float(sys.argv[3]))
    elif role == "pivot":
        pivot(int(sys.argv[2]), sys.argv[3])
