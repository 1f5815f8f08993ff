"""Reads a trocar MCAP with the official `mcap` reader (PyPI) and prints
what it holds as JSON.

usage: mcap_check.py FILE valid    -> the summary: channels, schemas, attachments, metadata
"""
import json
import sys

from mcap.reader import make_reader


def valid(path):
    with open(path, "rb") as f:
        r = make_reader(f)
        s = r.get_summary()
        if s is None:
            raise SystemExit("no summary: the file was not closed")
        counts = {c.topic: s.statistics.channel_message_counts.get(c.id, 0) for c in s.channels.values()}
        out = {
            "channels": counts,
            "encodings": sorted({c.message_encoding for c in s.channels.values()}),
            "schemas": sorted(sc.name for sc in s.schemas.values()),
            "schema_encodings": sorted({sc.encoding for sc in s.schemas.values()}),
            "attachments": [a.name for a in r.iter_attachments()],
            "metadata": {m.name: m.metadata for m in r.iter_metadata()},
        }
        last = {}
        for _schema, channel, message in r.iter_messages():
            last[channel.topic] = json.loads(message.data)
        out["last"] = last
    print(json.dumps(out))


if __name__ == "__main__":
    {"valid": valid}[sys.argv[2]](sys.argv[1])
