"""Clock offsets between hosts, measured over Zenoh with an NTP-style ping.

Capture stamps (FrameHeader.capture_ns, Stage stamps) are each host's wall clock: stamps from two
hosts compare only when their clocks agree. Every service answers a query on
``fleetsight/@clock/<service>/<instance>`` with its ``time.time_ns()``; a querier stamps t0 before
asking and t2 when the reply arrives, and the remote stamp t1 gives

    offset = t1 - (t0 + t2) / 2        (remote minus local, error at most rtt / 2)

The reply with the smallest round trip of a few pings is the best estimate. This measures; it
does not correct: chrony or PTP keep the clocks together (README, 'Several hosts').
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import zenoh

from fleetsight.proto import keys

Clock = Callable[[], int]
"""Wall clock in integer nanoseconds since the epoch (time.time_ns)."""


def serve_clock(
    session: zenoh.Session, service: str, instance: str, clock: Clock = time.time_ns
) -> zenoh.Queryable[None]:
    """Declare the queryable that answers with this process's clock; undeclare it (or close the
    session) to stop."""

    key = keys.clock_key(service, instance)

    def on_query(query: zenoh.Query) -> None:
        # Replied on our own key (the query's may be a wildcard): it names who answered.
        query.reply(key, str(clock()).encode())

    return session.declare_queryable(key, on_query)


@dataclass(frozen=True)
class ClockOffset:
    service: str
    instance: str
    offset_ms: float
    """Its clock minus ours, milliseconds (positive: its clock is ahead)."""
    rtt_ms: float
    """Round trip of the best ping: the offset is known to within half of it."""


def measure_offsets(
    session: zenoh.Session,
    selector: str = keys.ALL_CLOCKS,
    *,
    pings: int = 5,
    timeout_s: float = 2.0,
    clock: Clock = time.time_ns,
) -> list[ClockOffset]:
    """Each answering instance's offset from this session's clock, sorted by service and
    instance; instances that never answer are absent."""
    best: dict[tuple[str, str], ClockOffset] = {}
    for _ in range(pings):
        t0 = clock()
        for reply in session.get(selector, timeout=timeout_s):
            t2 = clock()
            if reply.ok is None:
                continue
            try:
                service, instance = keys.parse_service_key(str(reply.ok.key_expr))
                t1 = int(reply.ok.payload.to_bytes())
            except ValueError:
                continue  # not a clock reply of ours: ignored
            # Replies arrive one by one; each one's own t2 bounds its round trip.
            offset = ClockOffset(service, instance, (t1 - (t0 + t2) / 2) / 1e6, (t2 - t0) / 1e6)
            known = best.get((service, instance))
            if known is None or offset.rtt_ms < known.rtt_ms:
                best[(service, instance)] = offset
    return [best[k] for k in sorted(best)]


class ClockWatch:
    """Measures every instance's offset every ``period_s`` on a thread of its own; ``latest``
    is the last measurement (and when it was taken), for /v1/health."""

    def __init__(self, session: zenoh.Session, period_s: float = 10.0, pings: int = 3) -> None:
        self._session, self._period_s, self._pings = session, period_s, pings
        self._latest: tuple[int, list[ClockOffset]] | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="clock-watch", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=5)

    @property
    def latest(self) -> tuple[int, list[ClockOffset]] | None:
        """(wall clock of the measurement in ns, the offsets); None before the first one."""
        return self._latest

    def _loop(self) -> None:
        wait_s = 1.0  # soon after start (while services come up), then every period_s
        while not self._stop.wait(wait_s):
            try:
                offsets = measure_offsets(self._session, pings=self._pings, timeout_s=1.0)
            except zenoh.ZError:  # the session closing under us: the watch ends with it
                return
            self._latest = (time.time_ns(), offsets)
            wait_s = min(2 * wait_s, self._period_s)
