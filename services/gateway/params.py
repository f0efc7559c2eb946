"""Query parameters shared by the REST and WebSocket routes, parsed with errors that say why."""

from __future__ import annotations

import re
from typing import TypeVar

from fleetsight.proto.messages import CAMERA_ID_PATTERN, Pose, Track

from .conventions import FRAMES, QUATERNION_ORDERS, UNITS, Convention
from .errors import BadParameter

_CAMERA = re.compile(CAMERA_ID_PATTERN)
MAX_IDS = 1000
# The patterns the OpenAPI document declares for these parameters: what parses is exactly what the
# schema admits (schemathesis checks both ways). ASCII digits only: str.isdigit() admits '²'.
IDS_PATTERN = r"^( *[0-9]{1,19} *(, *[0-9]{1,19} *)*)?$"
CLASS_PATTERN = r"^([0-9]{1,9}|[A-Za-z0-9_.-]{1,64})?$"
CAMERA_PATTERN_OR_EMPTY = f"^({CAMERA_ID_PATTERN[1:-1]})?$"
_DIGITS = re.compile(r"[0-9]{1,19}")


def parse_camera(value: str | None) -> str | None:
    if value is None or value == "":
        return None
    if not _CAMERA.match(value):
        raise BadParameter("camera", f"{value!r} is not a camera id (pattern {CAMERA_ID_PATTERN})")
    return value


def parse_ids(value: str | None, name: str = "id") -> frozenset[int] | None:
    """'3' or '3,7,12' -> {3, 7, 12}."""
    if value is None or value == "":
        return None
    parts = [p.strip(" ") for p in value.split(",")]
    if len(parts) > MAX_IDS:
        raise BadParameter(name, f"at most {MAX_IDS} ids")
    ids = set()
    for part in parts:
        if not _DIGITS.fullmatch(part):
            raise BadParameter(name, f"{part!r} is not a non-negative integer track id")
        ids.add(int(part))
    return frozenset(ids)


ITEM_FIELDS = {
    # The keys a track or a pose has on the wire; the rotation's key follows the quaternion order.
    "tracks": frozenset(Track.model_fields),
    "poses": frozenset(Pose.model_fields),
}


def parse_fields(value: str | None, kind: str) -> frozenset[str] | None:
    """'track_id,pose' -> the keys of each track (or pose) a stream client wants; None: all."""
    if value is None or value == "":
        return None
    known = ITEM_FIELDS[kind]
    wanted = {part.strip() for part in value.split(",")}
    unknown = sorted(wanted - known)
    if unknown:
        raise BadParameter(
            "fields",
            f"{unknown[0]!r} is not a field of a {kind[:-1]}; fields: {', '.join(sorted(known))}",
        )
    return frozenset(wanted)


def parse_class(value: str | None) -> int | str | None:
    """A class id (digits) or a class name."""
    if value is None or value == "":
        return None
    if re.fullmatch(r"[0-9]{1,9}", value):
        return int(value)
    if not re.fullmatch(r"[A-Za-z0-9_.-]{1,64}", value):
        raise BadParameter("class", f"{value!r} is neither a class id nor a class name")
    return value


def parse_rate(value: str | None, maximum_hz: float) -> float:
    """max_rate_hz: a positive number up to the gateway's limit; the limit when absent."""
    if value is None or value == "":
        return maximum_hz
    try:
        rate = float(value)
    except ValueError:
        raise BadParameter("max_rate_hz", f"{value!r} is not a number") from None
    if not 0 < rate <= maximum_hz:
        raise BadParameter("max_rate_hz", f"must be in (0, {maximum_hz:g}], got {value}")
    return rate


def class_matches(class_id: int, class_name: str, class_filter: int | str | None) -> bool:
    """An id filter matches the class id, a name filter the class name, None anything."""
    if isinstance(class_filter, int):
        return class_id == class_filter
    if isinstance(class_filter, str):
        return class_name == class_filter
    return True


def track_matches(track: Track, class_filter: int | str | None, ids: frozenset[int] | None) -> bool:
    if ids is not None and track.track_id not in ids:
        return False
    return class_matches(track.class_id, track.class_name, class_filter)


def parse_convention(frame: str | None, quaternion: str | None, units: str | None) -> Convention:
    """The client's coordinate convention; FleetSight's own (Convention's defaults) for absent
    values."""
    native = Convention()
    return Convention(
        frame=_choice("frame", frame, FRAMES, native.frame),
        quaternion=_choice("quaternion", quaternion, QUATERNION_ORDERS, native.quaternion),
        units=_choice("units", units, UNITS, native.units),
    )


def describe_choices(options: tuple[str, ...], default: str) -> str:
    """'enu (default), ned or unity': a parameter's values for the API docs."""
    named = [f"{option} (default)" if option == default else option for option in options]
    return named[0] if len(named) == 1 else f"{', '.join(named[:-1])} or {named[-1]}"


_Option = TypeVar("_Option", bound=str)


def _choice(
    name: str, value: str | None, options: tuple[_Option, ...], default: _Option
) -> _Option:
    if value is None or value == "":
        return default
    for option in options:
        if value == option:
            return option
    raise BadParameter(name, f"{value!r} is not one of {', '.join(options)}")
