"""A bounded, latest-only mailbox between Zenoh callbacks and a service's worker loop.

Zenoh calls subscriber callbacks on its own threads; they must return at once. A callback puts the
sample here and leaves. Each key (one camera's stream) holds at most one pending item: a newer
item replaces the older one, which is counted as dropped. A slow stage therefore always works on
the newest frame of each camera and never builds a backlog. Keys are served in the order their
pending item arrived, so one busy camera cannot starve another.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from typing import Generic, TypeVar

T = TypeVar("T")


class ChannelClosed(Exception):
    """get() on a channel that was closed and has nothing left."""


class LatestChannel(Generic[T]):
    """At most one pending item per key, at most ``max_keys`` keys."""

    def __init__(self, max_keys: int = 64) -> None:
        if max_keys < 1:
            raise ValueError("max_keys must be at least 1")
        self._max_keys = max_keys
        self._pending: OrderedDict[str, T] = OrderedDict()
        self._condition = threading.Condition()
        self._closed = False
        self.dropped = 0
        self.received = 0

    def put(self, key: str, item: T) -> bool:
        """Store ``item`` as the newest for ``key``; True if an older item was dropped."""
        with self._condition:
            if self._closed:
                return False
            self.received += 1
            dropped = key in self._pending
            if dropped:
                # A replaced item keeps its key's place in line: the camera waited already.
                self._pending[key] = item
            else:
                if len(self._pending) >= self._max_keys:
                    self._pending.popitem(last=False)
                    dropped = True
                self._pending[key] = item
            if dropped:
                self.dropped += 1
            self._condition.notify()
            return dropped

    def get(self, timeout: float | None = None) -> tuple[str, T] | None:
        """The oldest pending (key, item); None after ``timeout`` seconds without one.

        Raises ChannelClosed once the channel is closed and empty.
        """
        with self._condition:
            if not self._pending and not self._closed:
                self._condition.wait(timeout)
            if self._pending:
                return self._pending.popitem(last=False)
            if self._closed:
                raise ChannelClosed
            return None

    def close(self) -> None:
        with self._condition:
            self._closed = True
            self._condition.notify_all()

    def __len__(self) -> int:
        with self._condition:
            return len(self._pending)
