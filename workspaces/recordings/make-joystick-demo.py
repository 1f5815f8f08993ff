#!/usr/bin/env python3
"""Writes joystick-demo.js: a Linux joystick event stream (struct js_event,
8 bytes little-endian: u32 time_ms, i16 value, u8 type, u8 number), the
same bytes `cat /dev/input/js0 > file` captures. A real capture works the
same way in lwa3-camera-joystick.toml.

Story (times from the first event): INIT events; 0.5 s press the engage
button (0); 0.5–1.0 s push axis 0 (u_beta) to full; hold to 2.0 s; back to
centre; 2.5 s full axis 4 (u_z) for 1 s; centre; one record of an unknown
type (a malformed record: skipped); 4.0 s axis 3 (u_gamma) to full; the
stream ends at 4.5 s mid-motion (the unplug) with 3 bytes of a truncated
record."""
import struct
from pathlib import Path

def ev(t, value, ty, number):
    return struct.pack("<IhBB", 1000 + t, value, ty, number)

AXIS, BUTTON, INIT = 2, 1, 0x80
out = b""
for a in range(6):
    out += ev(0, 0, AXIS | INIT, a)
for b in range(4):
    out += ev(0, 0, BUTTON | INIT, b)
out += ev(500, 1, BUTTON, 0)
for k in range(1, 26):
    out += ev(500 + 20 * k, min(32767, 1311 * k), AXIS, 0)
out += ev(2000, 0, AXIS, 0)
out += ev(2500, 32767, AXIS, 4)
out += ev(3500, 0, AXIS, 4)
out += struct.pack("<IhBB", 1000 + 3600, 7, 0x05, 0)
out += ev(4000, 32767, AXIS, 3)
out += ev(4500, 32767, AXIS, 3)
out += b"\x01\x02\x03"
Path(__file__).with_name("joystick-demo.js").write_bytes(out)
print(f"{len(out)} bytes")
