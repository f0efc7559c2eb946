"""Reload the robot registry file when it changes (the gateway's PUT /v1/robots/{name} writes it),
so PnP-FT solves with an edited robot type without a restart.

`RegistryWatcher.current()` stats the file at most every `poll_interval_s` (monotonic clock) and
re-reads it when its mtime or size changed. A missing file means the packaged registry; a file that
does not validate keeps the last good registry and its reason in `error` (a half-written or wrong
file must not take every robot's pose away).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

from pydantic import ValidationError
from yaml import YAMLError

from fleetsight.common.file_watch import FileChangeWatch
from fleetsight.robots.registry import RobotRegistry, load_registry


class RegistryWatcher:
    def __init__(
        self,
        path: str | Path,
        poll_interval_s: float = 1.0,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.path = Path(path)
        self.error: str | None = None
        self.reloads = 0
        self._file = FileChangeWatch(self.path, poll_interval_s, clock)
        self._registry = load_registry()

    def current(self) -> RobotRegistry:
        if self._file.due():
            self._check()
        return self._registry

    def _check(self) -> None:
        try:
            changed = self._file.changed()
        except OSError:
            if self._file.signature is not None:  # the file went away: back to the packaged one
                self._registry, self.error = load_registry(), None
                self._file.forget()
            return
        if not changed:
            return
        try:
            self._registry = load_registry(self.path)
            self.error = None
            self.reloads += 1
        except (OSError, YAMLError, ValidationError, TypeError) as error:
            self.error = f"robot registry {self.path} not taken up: {error}"
