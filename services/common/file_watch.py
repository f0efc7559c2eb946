"""When a file is worth re-reading: at most every `poll_interval_s` (monotonic clock), and then
only if its mtime or size changed since the last reading. The calibration and robot registry
watchers of the pose service share it; what a missing or bad file means stays theirs."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path


class FileChangeWatch:
    def __init__(
        self,
        path: str | Path,
        poll_interval_s: float = 1.0,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.path = Path(path)
        self.poll_interval_s = poll_interval_s
        self._clock = clock
        self._next_check = float("-inf")
        self.signature: tuple[int, int] | None = None
        """(mtime ns, size) of the last reading; None before one or after `forget`."""

    def due(self) -> bool:
        """Whether the poll interval has passed since the last check (and start the next)."""
        now = self._clock()
        if now < self._next_check:
            return False
        self._next_check = now + self.poll_interval_s
        return True

    def changed(self) -> bool:
        """Whether the file differs from the last reading (taking it as read); OSError when it
        cannot be stat'ed."""
        status = self.path.stat()
        signature = (status.st_mtime_ns, status.st_size)
        if signature == self.signature:
            return False
        self.signature = signature
        return True

    def forget(self) -> None:
        """The next `changed` is True whatever the file: its reading was given up."""
        self.signature = None
