"""Logging at a limited rate, so a flood of bad input cannot flood the log."""

from __future__ import annotations

import logging
import threading
import time


class RateLimitedLog:
    """Logs the first message of each kind per period, then how many were held back."""

    def __init__(self, logger: logging.Logger, period_s: float = 5.0) -> None:
        self._logger = logger
        self._period_s = period_s
        self._lock = threading.Lock()
        self._last_logged: dict[str, float] = {}
        self._suppressed: dict[str, int] = {}

    def warning(self, kind: str, message: str, *args: object) -> None:
        self._log(logging.WARNING, kind, message, args, exc_info=False)

    def exception(self, kind: str, message: str, *args: object) -> None:
        self._log(logging.ERROR, kind, message, args, exc_info=True)

    def _log(
        self, level: int, kind: str, message: str, args: tuple[object, ...], *, exc_info: bool
    ) -> None:
        now = time.monotonic()
        with self._lock:
            last = self._last_logged.get(kind)
            if last is not None and now - last < self._period_s:
                self._suppressed[kind] = self._suppressed.get(kind, 0) + 1
                return
            held_back = self._suppressed.pop(kind, 0)
            self._last_logged[kind] = now
        if held_back:
            message += f" ({held_back} similar held back in the last {self._period_s:.0f} s)"
        self._logger.log(level, message, *args, exc_info=exc_info)
