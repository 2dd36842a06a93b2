#!/usr/bin/env python3
"""Checks that a netinspect recording opens in Foxglove without conversion.

For every channel whose schema name starts with `foxglove.`:
  - message encoding must be "json" and schema encoding "jsonschema";
  - the schema embedded in the MCAP must match the official Foxglove JSON
    schema (types, properties, required fields, numeric bounds, contentEncoding);
  - every message must validate against the official schema (the draft named by
    its $schema, Draft 2020-12 when it names none), base64 fields must decode,
    and foxglove.RawImage data must be step*height bytes with step >= width*bpp.
Every other channel must be JSON and its messages must validate against the
schema embedded in the recording.

Prints one JSON summary; exit 1 on any failure (each failure names the topic,
the message index within its channel and the failing field).

    python3 tools/python/check_foxglove.py runs/<run>/recording.mcap [SCHEMA_DIR]

SCHEMA_DIR defaults to tools/python/foxglove_schemas (see its README.md).
"""
import base64
import binascii
import json
import os
import sys

import jsonschema
from mcap.reader import make_reader

# Bytes per pixel of the foxglove.RawImage encodings (nv12 is not used here).
RAW_BPP = {"mono8": 1, "8UC1": 1, "mono16": 2, "16UC1": 2, "rgb8": 3, "bgr8": 3, "8UC3": 3,
           "rgba8": 4, "bgra8": 4, "32FC1": 4, "yuv422": 2, "uyvy": 2, "yuv422_yuy2": 2,
           "yuyv": 2, "bayer_rggb8": 1, "bayer_bggr8": 1, "bayer_gbrg8": 1, "bayer_grbg8": 1}
COMPARED = ("type", "minimum", "maximum", "contentEncoding", "enum", "const")
MAX_LISTED = 5  # failures listed per topic


def load_official(directory):
    out = {}
    for name in sorted(os.listdir(directory)):
        if name.endswith(".json"):
            with open(os.path.join(directory, name)) as f:
                s = json.load(f)
            out[s["title"]] = s
    return out


def schema_diff(official, embedded, path="$"):
    """Differences in structure (ignores title, description, $comment)."""
    diffs = []
    for k in COMPARED:
        if official.get(k) != embedded.get(k):
            diffs.append(f"{path}: {k} official={official.get(k)!r} embedded={embedded.get(k)!r}")
    if sorted(official.get("required", [])) != sorted(embedded.get("required", [])):
        diffs.append(f"{path}: required official={official.get('required')} "
                     f"embedded={embedded.get('required')}")
    op, ep = official.get("properties", {}), embedded.get("properties", {})
    for k in sorted(set(op) | set(ep)):
        if k not in ep:
            diffs.append(f"{path}.{k}: missing in embedded schema")
        elif k not in op:
            diffs.append(f"{path}.{k}: not in official schema")
        else:
            diffs += schema_diff(op[k], ep[k], f"{path}.{k}")
    if "items" in official or "items" in embedded:
        diffs += schema_diff(official.get("items", {}), embedded.get("items", {}), f"{path}[]")
    return diffs


def validator(schema):
    cls = jsonschema.validators.validator_for(schema, default=jsonschema.Draft202012Validator)
    cls.check_schema(schema)
    return cls(schema, format_checker=cls.FORMAT_CHECKER)


def field(path):
    return "$" + "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in path)


def extra_checks(name, schema, obj):
    """Base64 fields decode; RawImage geometry. Yields (field, message)."""
    decoded = {}
    for k, p in schema.get("properties", {}).items():
        if p.get("contentEncoding") == "base64" and isinstance(obj.get(k), str):
            try:
                decoded[k] = base64.b64decode(obj[k], validate=True)
            except binascii.Error as e:
                yield f"$.{k}", f"not valid base64: {e}"
    if name == "foxglove.RawImage" and "data" in decoded:
        bpp = RAW_BPP.get(obj.get("encoding"))
        if bpp is None:
            yield "$.encoding", f"unsupported encoding {obj.get('encoding')!r}"
            return
        w, h, step = obj.get("width", 0), obj.get("height", 0), obj.get("step", 0)
        if step < w * bpp:
            yield "$.step", f"step {step} < width {w} * {bpp}"
        if len(decoded["data"]) != step * h:
            yield "$.data", f"{len(decoded['data'])} bytes != step {step} * height {h}"


def main():
    path = sys.argv[1]
    here = os.path.dirname(os.path.abspath(__file__))
    sdir = sys.argv[2] if len(sys.argv) > 2 else os.path.join(here, "foxglove_schemas")
    official = load_official(sdir)
    channels, failures = {}, []

    def fail(topic, index, fld, msg):
        c = channels[topic]
        c["failures"] += 1
        if c["failures"] <= MAX_LISTED:
            where = "channel" if index is None else f"message {index}"
            failures.append(f"{topic} {where} {fld}: {msg}")

    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        state = {}
        for cid, ch in sorted(summary.channels.items()):
            sc = summary.schemas.get(ch.schema_id)
            name = sc.name if sc else None
            c = channels[ch.topic] = {"schema": name, "message_encoding": ch.message_encoding,
                                      "schema_encoding": sc.encoding if sc else None,
                                      "validated_against": None, "messages": 0, "failures": 0}
            if ch.message_encoding != "json":
                fail(ch.topic, None, "channel.message_encoding", f"{ch.message_encoding!r} != 'json'")
            if sc is None or sc.encoding != "jsonschema":
                fail(ch.topic, None, "schema.encoding", f"{c['schema_encoding']!r} != 'jsonschema'")
                continue
            embedded = json.loads(sc.data)
            schema = embedded
            if name.startswith("foxglove."):
                if name not in official:
                    fail(ch.topic, None, "schema.name", f"no official schema {name!r} in {sdir}")
                    continue
                schema = official[name]
                c["schema_diffs"] = schema_diff(schema, embedded)
                for d in c["schema_diffs"]:
                    fail(ch.topic, None, "embedded schema", d)
            c["validated_against"] = "official" if schema is not embedded else "embedded"
            c["draft"] = jsonschema.validators.validator_for(
                schema, default=jsonschema.Draft202012Validator).__name__
            state[cid] = (name, schema, validator(schema))

        for _, ch, message in reader.iter_messages():
            c = channels[ch.topic]
            index = c["messages"]
            c["messages"] += 1
            if ch.id not in state:
                continue
            name, schema, v = state[ch.id]
            try:
                obj = json.loads(message.data)
            except ValueError as e:
                fail(ch.topic, index, "$", f"not JSON: {e}")
                continue
            for e in sorted(v.iter_errors(obj), key=lambda e: list(e.absolute_path)):
                fail(ch.topic, index, field(e.absolute_path), e.message[:200])
            for fld, msg in extra_checks(name, schema, obj):
                fail(ch.topic, index, fld, msg)

    ok = not any(c["failures"] for c in channels.values())
    print(json.dumps({"file": path, "schema_dir": sdir, "ok": ok,
                      "foxglove_schemas_used": sorted({c["schema"] for c in channels.values()
                                                       if (c["schema"] or "").startswith("foxglove.")}),
                      "channels": channels, "failures": failures}, indent=1))
    for line in failures:
        print(line, file=sys.stderr)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
