"""Subscribe to FleetSight tracks with nothing but eclipse-zenoh and the JSON Schema.

    python subscribe_tracks.py --connect tcp/127.0.0.1:7447 [--camera cam0] [--count N]
                               [--schema proto/schema/TrackSet.json]

Prints one line per TrackSet: camera, frame number, age, and each track's id and position.
With --schema (and the jsonschema package) every message is validated first. This file imports
nothing from FleetSight on purpose: it is what a client in any language does.
"""

from __future__ import annotations

import argparse
import json
import queue
import sys
import time
from collections.abc import Callable
from typing import Any

import zenoh

Validator = Callable[[dict[str, Any]], None]


def main() -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--connect", default="tcp/127.0.0.1:7447", help="Zenoh router endpoint")
    parser.add_argument("--camera", default="*", help="camera id, or * for all")
    parser.add_argument("--count", type=int, default=0, help="stop after N messages (0: never)")
    parser.add_argument("--schema", help="path to TrackSet.json to validate against")
    parser.add_argument("--timeout", type=float, default=30.0, help="seconds to wait for each")
    arguments = parser.parse_args()

    validate = _validator(arguments.schema)
    config = zenoh.Config()
    config.insert_json5("mode", '"client"')
    config.insert_json5("connect/endpoints", json.dumps([arguments.connect]))
    config.insert_json5("scouting/multicast/enabled", "false")

    inbox: queue.Queue[bytes] = queue.Queue(maxsize=100)
    with zenoh.open(config) as session:
        session.declare_subscriber(
            f"fleetsight/{arguments.camera}/tracks",
            lambda sample: (
                inbox.put_nowait(sample.payload.to_bytes()) if not inbox.full() else None
            ),
        )
        received = 0
        while arguments.count == 0 or received < arguments.count:
            try:
                message = json.loads(inbox.get(timeout=arguments.timeout))
            except queue.Empty:
                print(f"no tracks within {arguments.timeout} s", file=sys.stderr)
                return 1
            validate(message)
            received += 1
            _print(message)
    print(f"{received} valid TrackSet messages")
    return 0


def _validator(schema_path: str | None) -> Validator:
    if schema_path is None:
        return lambda message: None
    import jsonschema

    with open(schema_path, encoding="utf-8") as file:
        schema = json.load(file)

    def validate(message: dict[str, Any]) -> None:
        jsonschema.validate(message, schema)

    return validate


def _print(message: dict[str, Any]) -> None:
    age_ms = (time.time_ns() - message["capture_ns"]) / 1e6
    tracks = ", ".join(_position(t) for t in message["tracks"] if t["pose"] is not None)
    print(f"{message['camera_id']} frame {message['seq']} age {age_ms:.1f} ms: {tracks}")


def _position(track: dict[str, Any]) -> str:
    x, y = track["pose"]["translation_m"][:2]
    return f"#{track['track_id']} ({x:+.3f}, {y:+.3f}) m"


if __name__ == "__main__":
    sys.exit(main())
