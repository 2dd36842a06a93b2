#!/usr/bin/env python3
"""Reads every topic of a netinspect recording back with the official `mcap`
package (pip install mcap) and prints one JSON object: message count, schema
name and encoding per topic. Exit 1 if the file cannot be read or a message
does not decode as JSON (or, for foxglove.RawImage, has the wrong size).

    python3 tools/python/read_mcap.py runs/<run>/recording.mcap
"""
import base64
import json
import sys

from mcap.reader import make_reader


def main() -> int:
    path = sys.argv[1]
    topics = {}
    with open(path, "rb") as f:
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages():
            t = topics.setdefault(channel.topic, {"count": 0, "schema": schema.name if schema else None,
                                                  "schema_encoding": schema.encoding if schema else None,
                                                  "message_encoding": channel.message_encoding})
            obj = json.loads(message.data)
            if schema is not None and schema.name == "foxglove.RawImage":
                data = base64.b64decode(obj["data"])
                if len(data) != obj["height"] * obj["step"]:
                    print(f"{channel.topic}: image data {len(data)} != {obj['height']}x{obj['step']}")
                    return 1
            t["count"] += 1
    print(json.dumps({"file": path, "topics": topics}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
