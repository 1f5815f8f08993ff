"""Reads a trocar log (run.mcap) with the PyPI package `mcap` only: every
message as (topic, time in s, value), from a log closed normally or from a
run that was killed (SIGKILL, power cut), whose file ends mid-chunk: then
it reads every message written before the damage and says where it stopped.

    pip install mcap
    python3 examples/python/read_log.py runs/<run>/run.mcap [TOPIC]

Prints how many messages each topic has, and the last value of TOPIC.
"""

import json
import sys

from mcap.records import Channel, Message
from mcap.stream_reader import StreamReader


def messages(path):
    """Yields (topic, time_s, value) in file order; stops at a damaged tail."""
    topics = {}
    with open(path, "rb") as f:
        try:
            for r in StreamReader(f, skip_magic=False, emit_chunks=False).records:
                if isinstance(r, Channel):
                    topics[r.id] = r.topic
                elif isinstance(r, Message):
                    yield topics[r.channel_id], r.log_time * 1e-9, json.loads(r.data)
        except Exception as e:  # a killed run's file ends mid-record
            print(f"{path}: read up to the damaged end ({type(e).__name__}): "
                  "the run was killed; everything before it is here", file=sys.stderr)


def main():
    path = sys.argv[1]
    want = sys.argv[2] if len(sys.argv) > 2 else None
    counts, last = {}, None
    for topic, t, value in messages(path):
        counts[topic] = counts.get(topic, 0) + 1
        if topic == want:
            last = (t, value)
    print(json.dumps({"messages": sum(counts.values()), "topics": counts, "last": last}))


if __name__ == "__main__":
    main()
