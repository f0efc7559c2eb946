"""/metrics: the system's figures in Prometheus' text format (prometheus-client), every name
prefixed ``fleetsight_``.

Two sources. What the gateway sees pass (stage latencies from each message's stage stamps, message
age at receipt, WebSocket clients, sends, drops and refusals) is counted as it happens in
instruments owned by one ``GatewayMetrics`` (its own CollectorRegistry: no process-global
registry, so two apps in one process never share counts). The per-send ones (sent, dropped, send
age and latency) are plain numbers the event loop alone updates (``LoopCounter``,
``LoopHistogram``), read by a collector at scrape time: prometheus-client's instruments take a
lock per update, several per send, and the fan-out to 100 clients is the gateway's hot path.
What every service reports in its ServiceStatus (fps, processed, dropped, rejected by reason,
errors) is read from the LiveState at scrape time by a custom collector: the services' own
counters, never re-derived.
"""

from __future__ import annotations

import time
from bisect import bisect_left
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING

from prometheus_client import CollectorRegistry, Counter, Gauge, Histogram, generate_latest
from prometheus_client.core import (
    CounterMetricFamily,
    GaugeMetricFamily,
    HistogramMetricFamily,
    Metric,
)
from prometheus_client.registry import Collector

from fleetsight.proto.messages import PoseSet, TrackSet

if TYPE_CHECKING:
    from .state import LiveState

CONTENT_TYPE = "text/plain; version=0.0.4; charset=utf-8"
_LATENCY_BUCKETS_S = (0.001, 0.0025, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0, 2.5, 5.0)
# 0.5 ms steps up to 10 ms (the target is a p99 <= 10 ms added by the gateway), coarser
# above: fine enough for `fleetsight bench gateway` to read a p99 from the buckets.
SEND_LATENCY_BUCKETS_S = (
    *(round(i * 0.0005, 4) for i in range(1, 21)),
    0.0125, 0.015, 0.02, 0.03, 0.05, 0.075, 0.1, 0.2, 0.5, 1.0, 2.5,
)  # fmt: skip


class LoopCounter:
    """A counter only the event loop adds to (no lock); read from any thread at scrape time."""

    __slots__ = ("value",)

    def __init__(self) -> None:
        self.value = 0

    def inc(self, amount: int = 1) -> None:
        self.value += amount


class LoopHistogram:
    """A histogram only the event loop observes into (no lock): a count per bucket and the sum."""

    __slots__ = ("bounds", "counts", "sum")

    def __init__(self, bounds: tuple[float, ...]) -> None:
        self.bounds = bounds
        self.counts = [0] * (len(bounds) + 1)  # the last: above every bound (+Inf)
        self.sum = 0.0

    def observe(self, value: float) -> None:
        # bucket i counts bounds[i-1] < value <= bounds[i], as Prometheus' "le" means.
        self.counts[bisect_left(self.bounds, value)] += 1
        self.sum += value

    def cumulative(self) -> tuple[list[tuple[str, float]], float]:
        """(le, count <= le) pairs ending with +Inf, and the sum: one consistent copy."""
        counts, total = list(self.counts), self.sum  # list() of ints: atomic under the GIL
        buckets: list[tuple[str, float]] = []
        running = 0.0
        for bound, count in zip((*self.bounds, float("inf")), counts, strict=True):
            running += count
            buckets.append(("+Inf" if bound == float("inf") else repr(float(bound)), running))
        return buckets, total


@dataclass(frozen=True)
class StreamInstruments:
    """One stream's (tracks or poses) per-send instruments."""

    sent: LoopCounter
    dropped: LoopCounter
    send_age: LoopHistogram
    send_latency: LoopHistogram


class GatewayMetrics:
    def __init__(self) -> None:
        self.registry = CollectorRegistry(auto_describe=True)
        r = self.registry
        self.stage_latency = Histogram(
            "fleetsight_stage_latency_seconds",
            "Duration of each pipeline stage (its stamp in the message: end - start)",
            ["stage", "topic"],
            buckets=_LATENCY_BUCKETS_S,
            registry=r,
        )
        self.stage_messages = Counter(
            "fleetsight_stage_messages",
            "Messages that went through each stage, as seen at the gateway (rate() = stage fps)",
            ["stage", "topic"],
            registry=r,
        )
        self.message_age = Histogram(
            "fleetsight_message_age_seconds",
            "Age of a message when the gateway received it (receipt - capture)",
            ["topic"],
            buckets=_LATENCY_BUCKETS_S,
            registry=r,
        )
        self.ws_clients = Gauge(
            "fleetsight_ws_clients", "WebSocket clients connected now", ["stream"], registry=r
        )
        self.ws_refused = Counter(
            "fleetsight_ws_refused",
            "WebSocket connections refused, by reason",
            ["reason"],
            registry=r,
        )
        self._streams: dict[str, StreamInstruments] = {}
        r.register(_StreamCollector(self._streams))
        self.http_rejected = Counter(
            "fleetsight_http_rejected",
            "HTTP requests answered with a 4xx, by status code",
            ["code"],
            registry=r,
        )

    def stream(self, kind: str) -> StreamInstruments:
        """The stream's instruments (made on first use; only the event loop calls this)."""
        found = self._streams.get(kind)
        if found is None:
            found = self._streams[kind] = StreamInstruments(
                sent=LoopCounter(),
                dropped=LoopCounter(),
                send_age=LoopHistogram(_LATENCY_BUCKETS_S),
                send_latency=LoopHistogram(SEND_LATENCY_BUCKETS_S),
            )
        return found

    def observe(self, topic: str, message: TrackSet | PoseSet, now_ns: int) -> None:
        """Called for every message the bridge takes in."""
        for stage in message.stages:
            self.stage_messages.labels(stage.name, topic).inc()
            self.stage_latency.labels(stage.name, topic).observe(
                (stage.end_ns - stage.start_ns) / 1e9
            )
        self.message_age.labels(topic).observe(max(0, now_ns - message.capture_ns) / 1e9)

    def watch(self, state: LiveState, stale_after_s: float) -> None:
        """Read the services' statuses and the cameras' data age from ``state`` at every scrape."""
        self.registry.register(_StatusCollector(state, stale_after_s))

    def render(self) -> bytes:
        return generate_latest(self.registry)


class _StreamCollector(Collector):
    """The WebSocket streams' per-send instruments, under the names prometheus-client would give
    them."""

    def __init__(self, streams: dict[str, StreamInstruments]) -> None:
        self._streams = streams

    def collect(self) -> Iterator[Metric]:
        sent = CounterMetricFamily(
            "fleetsight_ws_messages_sent", "WebSocket messages sent", labels=["stream"]
        )
        dropped = CounterMetricFamily(
            "fleetsight_ws_messages_dropped",
            "WebSocket messages replaced by a newer one before a slow client took them",
            labels=["stream"],
        )
        send_age = HistogramMetricFamily(
            "fleetsight_ws_send_age_seconds",
            "Age of a message when the gateway handed it to a WebSocket client (send - capture)",
            labels=["stream"],
        )
        send_latency = HistogramMetricFamily(
            "fleetsight_gateway_send_latency_seconds",
            "Time from the gateway taking a sample from Zenoh to the end of its write to one "
            "WebSocket client (decode, fan-out, the client's queue and rate limit, the write)",
            labels=["stream"],
        )
        for kind, instruments in sorted(list(self._streams.items())):
            sent.add_metric([kind], instruments.sent.value)
            dropped.add_metric([kind], instruments.dropped.value)
            for family, histogram in (
                (send_age, instruments.send_age),
                (send_latency, instruments.send_latency),
            ):
                buckets, total = histogram.cumulative()
                family.add_metric([kind], buckets, total)
        yield from (sent, dropped, send_age, send_latency)


class _StatusCollector(Collector):
    def __init__(
        self, state: LiveState, stale_after_s: float, clock: Callable[[], int] = time.time_ns
    ) -> None:
        self._state = state
        self._stale_after_s = stale_after_s
        self._clock = clock

    def collect(self) -> Iterator[Metric]:
        labels = ["service", "instance", "camera"]
        fps = GaugeMetricFamily(
            "fleetsight_service_fps",
            "Messages per second a service processed over its last status period",
            labels=labels,
        )
        up = GaugeMetricFamily(
            "fleetsight_service_alive",
            "1 while the instance's liveliness token is present",
            labels=labels,
        )
        processed = CounterMetricFamily(
            "fleetsight_service_processed", "Inputs processed", labels=labels
        )
        dropped = CounterMetricFamily(
            "fleetsight_service_dropped", "Inputs replaced by a newer one before use", labels=labels
        )
        errors = CounterMetricFamily(
            "fleetsight_service_errors",
            "Inputs whose processing raised unexpectedly",
            labels=labels,
        )
        rejected = CounterMetricFamily(
            "fleetsight_service_rejected",
            "Inputs refused as invalid, by reason",
            labels=[*labels, "reason"],
        )
        stage = GaugeMetricFamily(
            "fleetsight_service_last_stage_seconds",
            "Duration of the service's last stage",
            labels=labels,
        )
        for row in self._state.health():
            status = row.status
            camera = status.camera_id if status is not None else "*"
            values = [row.service, row.instance, camera]
            up.add_metric(values, 1.0 if row.alive else 0.0)
            if status is None:
                continue
            fps.add_metric(values, status.fps)
            processed.add_metric(values, status.processed)
            dropped.add_metric(values, status.dropped)
            errors.add_metric(values, status.errors)
            for reason, count in sorted(status.rejected_by_reason.items()):
                rejected.add_metric([*values, reason], count)
            if status.last_stage_ms is not None:
                stage.add_metric(values, status.last_stage_ms / 1e3)
        yield from (fps, up, processed, dropped, errors, rejected, stage)
        yield from self._cameras()

    def _cameras(self) -> Iterator[Metric]:
        age = GaugeMetricFamily(
            "fleetsight_camera_data_age_seconds",
            "Age of the newest tracks or poses of each camera (now - capture)",
            labels=["camera"],
        )
        stale = GaugeMetricFamily(
            "fleetsight_camera_stale",
            "1 when the camera has been silent past stale_camera_s",
            labels=["camera"],
        )
        now_ns = self._clock()
        for camera_id, capture_ns in sorted(self._state.latest_capture_ns().items()):
            seconds = max(0, now_ns - capture_ns) / 1e9
            age.add_metric([camera_id], seconds)
            stale.add_metric([camera_id], 1.0 if seconds > self._stale_after_s else 0.0)
        history = GaugeMetricFamily(
            "fleetsight_history_samples", "Track samples held for history and /v1/poses/at"
        )
        history.add_metric([], len(self._state.history))
        yield from (age, stale, history)
