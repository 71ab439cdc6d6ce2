#!/usr/bin/env python3
"""Independent check of a sayzen recording with the `mcap` package from PyPI.

Reads every message, requires a jsonschema schema on every channel, and validates the
first message of every channel against its schema (Foxglove's for `foxglove.*`).
Prints one JSON line with the counts; exits 1 on any failure.
"""
import json
import sys

import jsonschema
from mcap.reader import make_reader


def main(path: str) -> int:
    counts: dict = {}
    checked = set()
    with open(path, "rb") as f:
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if schema is None or schema.encoding != "jsonschema" or not schema.data:
                print(f"channel {channel.topic} has no jsonschema schema", file=sys.stderr)
                return 1
            if channel.topic not in checked:
                checked.add(channel.topic)
                jsonschema.validate(json.loads(message.data), json.loads(schema.data))
    print(json.dumps({"channels": len(counts), "messages": sum(counts.values()), "validated": len(checked)}))
    return 0 if counts else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
