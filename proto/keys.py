"""Zenoh key expressions: the only place they are spelled.

Data keys are ``fleetsight/<camera>/<topic>``. Liveliness and status live under verbatim chunks
(``@alive``, ``@status``), which Zenoh's ``*`` and ``**`` never match: a client subscribing to
``fleetsight/**`` gets data, not housekeeping.
"""

from __future__ import annotations

import re
from typing import Literal

from .messages import CAMERA_ID_PATTERN

PREFIX = "fleetsight"
Topic = Literal["frame", "groundtruth", "detections", "poses", "tracks"]
TOPICS: tuple[Topic, ...] = ("frame", "groundtruth", "detections", "poses", "tracks")

_CAMERA_ID = re.compile(CAMERA_ID_PATTERN)
_DATA_KEY = re.compile(rf"^{PREFIX}/([^/]+)/({'|'.join(TOPICS)})$")


def data_key(camera_id: str, topic: Topic) -> str:
    """Key of one camera's stream, e.g. ``fleetsight/cam0/tracks``."""
    if not _CAMERA_ID.match(camera_id):
        raise ValueError(f"invalid camera id {camera_id!r}: must match {CAMERA_ID_PATTERN}")
    if topic not in TOPICS:
        raise ValueError(f"unknown topic {topic!r}; topics are {', '.join(TOPICS)}")
    return f"{PREFIX}/{camera_id}/{topic}"


def all_cameras(topic: Topic) -> str:
    """Selector matching one topic of every camera, e.g. ``fleetsight/*/tracks``."""
    if topic not in TOPICS:
        raise ValueError(f"unknown topic {topic!r}; topics are {', '.join(TOPICS)}")
    return f"{PREFIX}/*/{topic}"


def parse_data_key(key: str) -> tuple[str, Topic]:
    """(camera_id, topic) of a data key; ValueError if it is not one."""
    match = _DATA_KEY.match(key)
    if match is None or not _CAMERA_ID.match(match.group(1)):
        raise ValueError(f"not a FleetSight data key: {key!r}")
    return match.group(1), match.group(2)  # type: ignore[return-value]


def alive_key(service: str, instance: str) -> str:
    return f"{PREFIX}/@alive/{_chunk(service)}/{_chunk(instance)}"


def status_key(service: str, instance: str) -> str:
    return f"{PREFIX}/@status/{_chunk(service)}/{_chunk(instance)}"


def clock_key(service: str, instance: str) -> str:
    """The queryable that answers with the instance's wall clock (fleetsight.common.clock)."""
    return f"{PREFIX}/@clock/{_chunk(service)}/{_chunk(instance)}"


ALL_ALIVE = f"{PREFIX}/@alive/*/*"
ALL_CLOCKS = f"{PREFIX}/@clock/*/*"
ALL_STATUS = f"{PREFIX}/@status/*/*"


def parse_service_key(key: str) -> tuple[str, str]:
    """(service, instance) of an ``@alive`` or ``@status`` key."""
    parts = key.split("/")
    if len(parts) != 4 or parts[0] != PREFIX or parts[1] not in ("@alive", "@status", "@clock"):
        raise ValueError(f"not a FleetSight service key: {key!r}")
    return parts[2], parts[3]


def _chunk(name: str) -> str:
    if not name or any(c in name for c in "/*$?#") or name.startswith("@"):
        raise ValueError(f"{name!r} cannot be a key chunk (no '/', wildcards or leading '@')")
    return name
