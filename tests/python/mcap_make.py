"""Writes small MCAP files that trocar must refuse (written with the PyPI
`mcap` writer): usage mcap_make.py FILE (foreign|future)."""
import sys

from mcap.writer import Writer

path, kind = sys.argv[1], sys.argv[2]
with open(path, "wb") as f:
    w = Writer(f)
    if kind == "foreign":
        w.start(profile="ros2", library="test")
    else:
        w.start(profile="trocar", library="test")
        w.add_metadata("trocar.run", {"workspace": "x", "trocar_version": "9.0.0"})
    w.finish()
