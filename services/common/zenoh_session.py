"""The one helper that turns ZenohSettings into a Zenoh session.

A process opens one session for its whole life (the architecture's rule); tests may open several.
"""

from __future__ import annotations

import json

import zenoh

from .errors import TransportError
from .settings import ZenohSettings


def zenoh_config(settings: ZenohSettings) -> zenoh.Config:
    """A zenoh.Config with explicit endpoints and multicast scouting as configured (off by
    default)."""
    config = zenoh.Config()
    entries: dict[str, object] = {
        "mode": settings.mode,
        "connect/endpoints": settings.connect,
        "listen/endpoints": settings.listen,
        "scouting/multicast/enabled": settings.multicast_scouting,
    }
    entries.update(settings.extra_config)
    for path, value in entries.items():
        try:
            config.insert_json5(path, json.dumps(value))
        except zenoh.ZError as error:
            raise TransportError(f"invalid Zenoh config entry {path}={value!r}: {error}") from error
    return config


def open_session(settings: ZenohSettings) -> zenoh.Session:
    """Open the session; TransportError says which endpoints could not be reached."""
    try:
        return zenoh.open(zenoh_config(settings))
    except zenoh.ZError as error:
        where = settings.connect if settings.mode == "client" else settings.listen
        raise TransportError(
            f"cannot open a Zenoh {settings.mode} session (endpoints {where}): {error}"
        ) from error
