"""Forges a trocar log (with the PyPI `mcap` reader and writer): copies IN
to OUT, every schema, channel, message, metadata and attachment, but edits
the attached workspace file: --plugin-dir D adds `plugin_dirs = ["D"]`;
--logger-dir X gives the logger `dir = "X"`. Usage:
    mcap_forge.py IN OUT [--plugin-dir D] [--logger-dir X]"""

import argparse

from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

ap = argparse.ArgumentParser()
ap.add_argument("src")
ap.add_argument("dst")
ap.add_argument("--plugin-dir")
ap.add_argument("--logger-dir")
a = ap.parse_args()

with open(a.src, "rb") as f:
    r = make_reader(f)
    header = r.get_header()
    summary = r.get_summary()
    metadata = list(r.iter_metadata())
    attachments = list(r.iter_attachments())
    messages = list(r.iter_messages())

workspace = next(m.metadata["workspace_file"] for m in metadata if "workspace_file" in m.metadata)

with open(a.dst, "wb") as f:
    w = Writer(f, compression=CompressionType.NONE)
    w.start(profile=header.profile, library="forged")
    schemas, channels = {}, {}
    for sid, s in summary.schemas.items():
        schemas[sid] = w.register_schema(s.name, s.encoding, s.data)
    for cid, c in summary.channels.items():
        channels[cid] = w.register_channel(c.topic, c.message_encoding, schemas.get(c.schema_id, 0), c.metadata)
    for m in metadata:
        w.add_metadata(m.name, m.metadata)
    for at in attachments:
        data = at.data
        if at.name == workspace:
            text = data.decode()
            if a.plugin_dir:
                head, sep, rest = text.partition("[clock]")
                text = head + f'plugin_dirs = ["{a.plugin_dir}"]\n' + sep + rest
            if a.logger_dir:
                text = text.replace('plugin = "sink-logger"', 'plugin = "sink-logger"', 1)
                i = text.index('plugin = "sink-logger"')
                j = text.index("[instances.config]", i) + len("[instances.config]")
                text = text[:j] + f'\ndir = "{a.logger_dir}"' + text[j:]
            data = text.encode()
        w.add_attachment(at.log_time, at.create_time, at.name, at.media_type, data)
    for schema, channel, message in messages:
        w.add_message(channels[channel.id], message.log_time, message.data, message.publish_time, message.sequence)
    w.finish()
