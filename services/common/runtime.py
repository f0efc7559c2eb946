"""What every service process shares: publishers, latest-only inputs, status and liveliness.

A service gives the runtime its input selectors and a handler; the runtime owns the threads:

* Zenoh callbacks copy each sample into a LatestChannel and return at once;
* one worker thread takes the newest pending sample per camera and calls the handler;
* a status thread publishes ServiceStatus about once a second;
* a liveliness token announces the instance for as long as the session lives.

A handler rejects bad input by raising MessageRejected (counted under its reason); any other
exception is counted as an error and logged at a limited rate. Neither stops the loop. A sample
over its key's byte limit (IngressSettings.max_bytes) is refused in the callback, before it is
copied, as ``too_large``.
"""

from __future__ import annotations

import logging
import os
import socket
import threading
import time
from collections import Counter, OrderedDict
from collections.abc import Callable
from typing import Literal

import zenoh

from fleetsight.proto import keys
from fleetsight.proto.messages import Envelope, ServiceStatus

from .channel import ChannelClosed, LatestChannel
from .clock import serve_clock
from .codec import encode_message, zenoh_encoding_of
from .errors import MessageRejected, TooLarge
from .ingress import check_size
from .ratelimit import RateLimitedLog
from .settings import IngressSettings

ServiceState = Literal["starting", "running", "degraded", "stopping"]


class InboundSample:
    """A sample taken out of Zenoh's callback, safe to keep after the callback returns.

    ``payload`` may arrive as Zenoh's own ZBytes (which owns its data): it is copied into
    ``bytes`` on first use, in the worker. A stage slower than its input replaces most samples
    before it reads them (LatestChannel), and a 1920x1080 bgr8 frame is 6.2 MB: copying each one
    in the callback cost the detector ~0.8 ms a frame it then dropped."""

    __slots__ = ("_payload", "attachment", "encoding", "key", "received_ns")

    def __init__(
        self,
        key: str,
        payload: bytes | zenoh.ZBytes,
        encoding: str,
        attachment: bytes | None,
        received_ns: int,
    ) -> None:
        self.key = key
        self._payload = payload
        self.encoding = encoding
        self.attachment = attachment
        self.received_ns = received_ns

    @property
    def payload(self) -> bytes:
        if not isinstance(self._payload, bytes):
            self._payload = self._payload.to_bytes()
        return self._payload

    def __repr__(self) -> str:
        return f"InboundSample(key={self.key!r}, encoding={self.encoding!r})"


Handler = Callable[[InboundSample], None]


class StatusCounters:
    """Thread-safe counters behind ServiceStatus."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.processed = 0
        self.errors = 0
        self.rejected_by_reason: Counter[str] = Counter()
        self.last_stage_ms: float | None = None
        self.last_age_ms: float | None = None
        self._processed_at_last_report = 0
        self._last_report_monotonic = time.monotonic()

    def record_processed(self, stage_ms: float, age_ms: float | None = None) -> None:
        with self._lock:
            self.processed += 1
            self.last_stage_ms = stage_ms
            if age_ms is not None:
                self.last_age_ms = age_ms

    def record_rejected(self, reason: str, count: int = 1) -> None:
        with self._lock:
            self.rejected_by_reason[reason] += count

    def record_error(self) -> None:
        with self._lock:
            self.errors += 1

    def take_fps(self) -> float:
        """Processed per second since the previous call."""
        with self._lock:
            now = time.monotonic()
            elapsed = max(now - self._last_report_monotonic, 1e-9)
            fps = (self.processed - self._processed_at_last_report) / elapsed
            self._processed_at_last_report = self.processed
            self._last_report_monotonic = now
            return fps


class ServiceRuntime:
    """The Zenoh side of one service instance. Open with ``start()``, end with ``close()``."""

    def __init__(
        self,
        session: zenoh.Session,
        service: str,
        instance: str,
        *,
        camera_scope: str = "*",
        status_period_s: float = 1.0,
        max_pending_keys: int = 64,
        ingress: IngressSettings | None = None,
        logger: logging.Logger | None = None,
        stall_after_s: float = 10.0,
    ) -> None:
        self.session = session
        self.service = service
        self.instance = instance
        self.camera_scope = camera_scope
        self.status_period_s = status_period_s
        self.log = logger or logging.getLogger(f"fleetsight.{service}")
        self.ingress = ingress if ingress is not None else IngressSettings()
        self.counters = StatusCounters()
        self.state: ServiceState = "starting"
        self.detail = ""
        self._channel: LatestChannel[InboundSample] = LatestChannel(max_pending_keys)
        # Most recently used last; bounded, since every camera id seen adds an output key.
        self._publishers: OrderedDict[str, zenoh.Publisher] = OrderedDict()
        self._max_publishers = self.ingress.max_cameras + 4
        self._publishers_lock = threading.Lock()
        self._subscribers: list[zenoh.Subscriber[None]] = []
        self._token: zenoh.LivelinessToken | None = None
        self._clock: zenoh.Queryable[None] | None = None
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._status_seq = 0
        # A handler that has held one input longer than this is hung (a deadlock, a blocked
        # call): the status thread still runs, so the status says so (stalled) for /v1/health.
        self.stall_after_s = stall_after_s
        self._handling_since: float | None = None
        self._started_ns = time.time_ns()
        self._rate_limited = RateLimitedLog(self.log)

    # -- life cycle ------------------------------------------------------------------------

    def start(self) -> None:
        """Declare the liveliness token and start publishing status."""
        self._token = self.session.liveliness().declare_token(
            keys.alive_key(self.service, self.instance)
        )
        # Answers clock pings, so a querier on another host can measure this host's offset.
        self._clock = serve_clock(self.session, self.service, self.instance)
        self._spawn("status", self._status_loop)
        self.state = "running"

    def close(self) -> None:
        """Stop the threads, publish a last 'stopping' status, undeclare everything."""
        self.state = "stopping"
        self._stop.set()
        self._channel.close()
        for thread in self._threads:
            if thread is not threading.current_thread():
                thread.join(timeout=5)
        self._publish_status()
        # zenoh's stubs leave undeclare() unannotated, hence the ignores.
        for subscriber in self._subscribers:
            subscriber.undeclare()  # type: ignore[no-untyped-call]
        if self._token is not None:
            self._token.undeclare()  # type: ignore[no-untyped-call]
        if self._clock is not None:
            self._clock.undeclare()  # type: ignore[no-untyped-call]
        with self._publishers_lock:
            for publisher in self._publishers.values():
                publisher.undeclare()  # type: ignore[no-untyped-call]
            self._publishers.clear()

    @property
    def stopping(self) -> bool:
        return self._stop.is_set()

    def wait(self, seconds: float) -> bool:
        """Sleep up to ``seconds``; True if the runtime is stopping."""
        return self._stop.wait(seconds)

    def wait_until_stopped(self) -> None:
        while not self._stop.wait(1.0):
            pass

    # -- inputs ----------------------------------------------------------------------------

    def subscribe(self, selector: str) -> None:
        """Feed samples matching ``selector`` into the latest-only channel."""

        def on_sample(sample: zenoh.Sample) -> None:
            # Runs on a Zenoh thread: copy out and return; no parsing, no Zenoh calls.
            attachment = sample.attachment
            key = str(sample.key_expr)
            try:
                check_size(
                    self.ingress.max_bytes,
                    key,
                    len(sample.payload),
                    0 if attachment is None else len(attachment),
                )
            except TooLarge as refusal:  # refused before the copy: it never reaches the worker
                self.counters.record_rejected(refusal.reason)
                self._rate_limited.warning("rejected:too_large", "rejected %s: %s", key, refusal)
                return
            self._channel.put(
                key,
                InboundSample(
                    key=key,
                    payload=sample.payload,  # copied when the worker reads it
                    encoding=str(sample.encoding),
                    attachment=attachment.to_bytes() if attachment is not None else None,
                    received_ns=time.time_ns(),
                ),
            )

        self._subscribers.append(self.session.declare_subscriber(selector, on_sample))

    def subscribe_topic(self, topic: keys.Topic, cameras: str) -> None:
        """Feed ``topic`` of one camera (or ``*``: every camera) into the channel."""
        self.subscribe(keys.all_cameras(topic) if cameras == "*" else keys.data_key(cameras, topic))

    def consume(self, topic: keys.Topic, cameras: str, handler: Handler) -> None:
        """Subscribe to ``topic`` of one camera (or ``*``) and handle it until close()."""
        self.subscribe_topic(topic, cameras)
        self.run_worker(handler)

    def run_worker(self, handler: Handler) -> None:
        """Take the newest pending sample per key and handle it, until close()."""
        while not self._stop.is_set():
            try:
                got = self._channel.get(timeout=0.2)
            except ChannelClosed:
                return
            if got is not None:
                self.handle_safely(handler, got[1])

    def handle_safely(self, handler: Handler, sample: InboundSample) -> None:
        """Call the handler; count rejections and errors instead of letting them escape."""
        self._handling_since = time.monotonic()
        try:
            handler(sample)
        except MessageRejected as rejection:
            self.counters.record_rejected(rejection.reason)
            self._rate_limited.warning(
                f"rejected:{rejection.reason}", "rejected %s: %s", sample.key, rejection
            )
        except Exception as error:  # noqa: BLE001 - the loop must survive any bad input
            self.counters.record_error()
            self._rate_limited.exception(
                f"error:{type(error).__name__}", "error handling %s: %r", sample.key, error
            )
        finally:
            self._handling_since = None

    @property
    def dropped(self) -> int:
        return self._channel.dropped

    # -- outputs ---------------------------------------------------------------------------

    def publisher(self, key: str) -> zenoh.Publisher:
        """A cached publisher for ``key``; congestion drops samples (newest wins), never blocks."""
        with self._publishers_lock:
            publisher = self._publishers.get(key)
            if publisher is None:
                publisher = self.session.declare_publisher(
                    key, congestion_control=zenoh.CongestionControl.DROP, express=True
                )
                self._publishers[key] = publisher
                if len(self._publishers) > self._max_publishers:
                    _, oldest = self._publishers.popitem(last=False)
                    oldest.undeclare()  # type: ignore[no-untyped-call]
            else:
                self._publishers.move_to_end(key)
            return publisher

    def publish_message(self, key: str, message: Envelope) -> None:
        self.publisher(key).put(encode_message(message), encoding=zenoh_encoding_of(type(message)))

    def publish_bytes(self, key: str, payload: bytes, encoding: str, attachment: bytes) -> None:
        self.publisher(key).put(payload, encoding=encoding, attachment=attachment)

    def record_output(self, message: Envelope, stage_start_ns: int) -> int:
        """Count one processed input; returns the stage's end stamp (wall clock, ns)."""
        end_ns = time.time_ns()
        self.counters.record_processed(
            stage_ms=(end_ns - stage_start_ns) / 1e6, age_ms=(end_ns - message.capture_ns) / 1e6
        )
        return end_ns

    # -- status ----------------------------------------------------------------------------

    def status(self) -> ServiceStatus:
        counters = self.counters
        self._status_seq += 1
        now = time.time_ns()
        state, detail = self.state, self.detail
        since = self._handling_since
        if since is not None and state == "running":
            busy_s = time.monotonic() - since
            if busy_s > self.stall_after_s:
                state, detail = "degraded", f"stalled: one input in hand for {busy_s:.0f} s"
        return ServiceStatus(
            camera_id=self.camera_scope,
            seq=self._status_seq,
            capture_ns=now,
            service=self.service,
            instance=self.instance,
            pid=os.getpid(),
            host=socket.gethostname(),
            started_ns=self._started_ns,
            state=state,
            fps=counters.take_fps(),
            processed=counters.processed,
            dropped=self._channel.dropped,
            rejected=sum(counters.rejected_by_reason.values()),
            rejected_by_reason=dict(counters.rejected_by_reason),
            errors=counters.errors,
            last_stage_ms=counters.last_stage_ms,
            last_age_ms=counters.last_age_ms,
            detail=detail,
        )

    def _publish_status(self) -> None:
        try:
            self.publish_message(keys.status_key(self.service, self.instance), self.status())
        except zenoh.ZError as error:
            self._rate_limited.warning("status", "cannot publish status: %s", error)
        except ValueError as error:  # a field past the wire caps (e.g. a detail too long)
            self._rate_limited.warning("status", "status does not validate: %s", error)

    def _status_loop(self) -> None:
        while not self._stop.wait(self.status_period_s):
            self._publish_status()

    def _spawn(self, name: str, target: Callable[[], None]) -> None:
        thread = threading.Thread(target=target, name=f"{self.service}-{name}", daemon=True)
        thread.start()
        self._threads.append(thread)


def default_instance_name() -> str:
    """host-pid: unique on a network of hosts, readable in logs."""
    return f"{socket.gethostname()}-{os.getpid()}".replace(".", "-")
