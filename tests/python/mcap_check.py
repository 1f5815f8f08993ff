"""Reads a trocar MCAP with the official `mcap` reader (PyPI) and prints
what it holds as JSON.

usage: mcap_check.py FILE valid    -> the summary: channels, schemas, attachments, metadata
       mcap_check.py FILE log      -> every message on /log, each checked against
                                      its channel's JSON Schema (PyPI jsonschema)
       mcap_check.py FILE endoscope -> the last foxglove.RawImage: its green blobs
                                      (centroid, pixels), its calibration and the
                                      /tf of the same time
       mcap_check.py FILE foxglove -> every foxglove.* message checked against
                                      Foxglove's published schema (the files in
                                      core/scene/foxglove-schemas, not the
                                      channel's copy); what the scene holds
       mcap_check.py FILE epoch    -> the clock metadata, the log times' range, and
                                      how many foxglove.* stamps differ from their
                                      record's log time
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


def foxglove(path):
    import os

    import jsonschema

    here = os.path.dirname(os.path.abspath(__file__))
    schema_dir = os.path.join(here, "..", "..", "core", "scene", "foxglove-schemas")
    validators = {}
    checked = {}
    entities = {}
    joint_names = {}
    tf_pairs = {}
    rcm_errors = {}
    with open(path, "rb") as f:
        r = make_reader(f)
        for schema, channel, message in r.iter_messages():
            if not schema.name.startswith("foxglove."):
                continue
            if schema.name not in validators:
                with open(os.path.join(schema_dir, schema.name + ".json")) as sf:
                    published = json.load(sf)
                cls = jsonschema.validators.validator_for(published)
                cls.check_schema(published)
                validators[schema.name] = cls(published)
            data = json.loads(message.data)
            errors = sorted(validators[schema.name].iter_errors(data), key=str)
            if errors:
                raise SystemExit(
                    f"{channel.topic} ({schema.name}) at {message.log_time}: {errors[0].message}"
                )
            checked[schema.name] = checked.get(schema.name, 0) + 1
            if schema.name == "foxglove.FrameTransforms":
                for t in data["transforms"]:
                    tf_pairs[t["child_frame_id"]] = t["parent_frame_id"]
            elif schema.name == "foxglove.SceneUpdate":
                for e in data["entities"]:
                    entities[e["id"]] = {
                        "frame_id": e["frame_id"],
                        "cylinders": len(e["cylinders"]),
                        "spheres": len(e["spheres"]),
                        "lines": len(e["lines"]),
                        "cubes": len(e["cubes"]),
                        "models": [m["media_type"] for m in e["models"]],
                        "model_bytes": [len(m["data"]) for m in e["models"]],
                        "metadata": {m["key"]: m["value"] for m in e["metadata"]},
                        "first": entities.get(e["id"], {}).get("first", message.log_time),
                        "count": entities.get(e["id"], {}).get("count", 0) + 1,
                    }
                    if "rcm_error_m" in entities[e["id"]]["metadata"]:
                        rcm_errors.setdefault(e["id"], []).append(
                            float(entities[e["id"]]["metadata"]["rcm_error_m"]))
            elif schema.name == "foxglove.JointStates":
                joint_names[channel.topic] = [j["name"] for j in data["joints"]]
    print(json.dumps({
        "checked": checked,
        "entities": entities,
        "joint_names": joint_names,
        "tf_parents": tf_pairs,
        "rcm_error_max": {k: max(v) for k, v in rcm_errors.items()},
    }))


def endoscope(path):
    import base64

    images, calibrations, tfs = [], {}, {}
    with open(path, "rb") as f:
        r = make_reader(f)
        for schema, channel, message in r.iter_messages():
            if schema.name == "foxglove.RawImage":
                images.append((message.log_time, json.loads(message.data)))
            elif schema.name == "foxglove.CameraCalibration":
                calibrations[message.log_time] = json.loads(message.data)
            elif schema.name == "foxglove.FrameTransforms":
                tfs.setdefault(message.log_time, []).extend(json.loads(message.data)["transforms"])
    t, img = images[-1]
    w, h = img["width"], img["height"]
    px = base64.b64decode(img["data"])
    assert img["encoding"] == "rgb8" and len(px) == w * h * 3 and img["step"] == 3 * w
    # Green pixels (a target; its burnt-out highlight is left out), then
    # their 4-connected blobs.
    green = bytearray(w * h)
    for i in range(w * h):
        r_, g, b = px[3 * i], px[3 * i + 1], px[3 * i + 2]
        if g > r_ + 20 and g > b + 20:
            green[i] = 1
    blobs = []
    seen = bytearray(w * h)
    for start in range(w * h):
        if not green[start] or seen[start]:
            continue
        stack, n, su, sv = [start], 0, 0.0, 0.0
        seen[start] = 1
        while stack:
            i = stack.pop()
            u, v = i % w, i // w
            n += 1
            su += u + 0.5
            sv += v + 0.5
            for j in (i - 1 if u > 0 else -1, i + 1 if u < w - 1 else -1, i - w, i + w):
                if 0 <= j < w * h and green[j] and not seen[j]:
                    seen[j] = 1
                    stack.append(j)
        if n >= 20:
            blobs.append({"u": su / n, "v": sv / n, "pixels": n})
    print(json.dumps({
        "images": len(images),
        "times": [x[0] for x in images],
        "frame_id": img["frame_id"],
        "width": w, "height": h,
        "blobs": blobs,
        "calibration": calibrations.get(t),
        "tf": tfs.get(t),
    }))


def epoch(path):
    """Foxglove places a message by its stamp (the 3D panel looks frames up
    by it): every stamp must be its record's log time."""
    with open(path, "rb") as f:
        r = make_reader(f)
        clock = {m.name: m.metadata for m in r.iter_metadata()}.get("trocar.clock")
        lo, hi, n, stamped, off = None, None, 0, 0, []
        for schema, channel, message in r.iter_messages():
            t = message.log_time
            lo = t if lo is None else min(lo, t)
            hi = t if hi is None else max(hi, t)
            n += 1
            if not schema.name.startswith("foxglove."):
                continue
            data = json.loads(message.data)
            stamps = []
            if "timestamp" in data:
                stamps.append(data["timestamp"])
            for key in ("transforms", "entities"):
                stamps += [x["timestamp"] for x in data.get(key, []) if "timestamp" in x]
            for s in stamps:
                stamped += 1
                ns = s["sec"] * 1_000_000_000 + s["nsec"]
                if ns != t:
                    off.append({"topic": channel.topic, "stamp": ns, "log_time": t})
    print(json.dumps({"clock": clock, "first": lo, "last": hi, "messages": n,
                      "stamps": stamped, "off": off[:5], "off_count": len(off)}))


if __name__ == "__main__":
    {"valid": valid, "log": log, "foxglove": foxglove, "endoscope": endoscope, "epoch": epoch}[sys.argv[2]](sys.argv[1])
