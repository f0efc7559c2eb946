"""Reload a camera's calibration file when it changes, so the service needs no restart.

`CalibrationWatcher.current()` stats the file at most every `poll_interval_s` (monotonic clock) and
re-reads it when its mtime or size changed. A missing or unreadable file gives None and keeps the
reason in `error`: poses stop (with that reason) rather than continue under a stale calibration.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

from fleetsight.common.calibration import CameraCalibration
from fleetsight.common.calibration_file import read_calibration
from fleetsight.common.errors import ConfigError
from fleetsight.common.file_watch import FileChangeWatch


class CalibrationWatcher:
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
        self._calibration: CameraCalibration | None = None

    def current(self) -> CameraCalibration | None:
        if self._file.due():
            self._check()
        return self._calibration

    def _check(self) -> None:
        try:
            changed = self._file.changed()
        except OSError as error:
            self._forget(f"calibration file {self.path} is missing: {error.strerror}")
            return
        if not changed:
            return
        try:
            self._calibration = read_calibration(self.path)
            self.error = None
            self.reloads += 1
        except ConfigError as error:
            self._forget(str(error))

    def _forget(self, reason: str) -> None:
        self._calibration, self.error = None, reason
        self._file.forget()


class CalibrationDirectory:
    """Per-camera files `<directory>/<camera_id>.json`, each behind its own watcher."""

    def __init__(self, directory: str | Path, poll_interval_s: float = 1.0) -> None:
        self.directory = Path(directory)
        self.poll_interval_s = poll_interval_s
        self._watchers: dict[str, CalibrationWatcher] = {}

    def watcher(self, camera_id: str) -> CalibrationWatcher:
        if camera_id not in self._watchers:
            self._watchers[camera_id] = CalibrationWatcher(
                self.directory / f"{camera_id}.json", self.poll_interval_s
            )
        return self._watchers[camera_id]

    def current(self, camera_id: str) -> CameraCalibration | None:
        return self.watcher(camera_id).current()

    def forget(self, camera_id: str) -> None:
        """Drop the camera's watcher (an idle camera evicted by the pose service)."""
        self._watchers.pop(camera_id, None)
