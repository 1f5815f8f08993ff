"""Reads a trocar MCAP with the official `mcap` reader (PyPI) and prints
what it holds as JSON.

usage: mcap_check.py FILE valid    -> the summary: channels, schemas, attachments, metadata
       mcap_check.py FILE log      -> every message on /log, each checked against
                                      its channel's JSON Schema (PyPI jsonschema)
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


def log(path):
    import jsonschema

    out = []
    with open(path, "rb") as f:
        r = make_reader(f)
        for schema, channel, message in r.iter_messages(topics=["/log"]):
            data = json.loads(message.data)
            jsonschema.validate(data, json.loads(schema.data))
            out.append({
                "schema": schema.name,
                "encoding": channel.message_encoding,
                "log_time": message.log_time,
                "publish_time": message.publish_time,
                "data": data,
            })
    print(json.dumps(out))


if __name__ == "__main__":
    {"valid": valid, "log": log}[sys.argv[2]](sys.argv[1])
