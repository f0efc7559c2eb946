"""The per-send instruments (plain numbers the event loop updates) render as prometheus-client's
own counter and histogram would for the same observations."""

from prometheus_client import CollectorRegistry, Counter, Histogram, generate_latest
from prometheus_client.parser import text_string_to_metric_families

from fleetsight.gateway.metrics import SEND_LATENCY_BUCKETS_S, GatewayMetrics

# On a bound, between bounds, below the first, above the last.
VALUES = [0.0005, 0.0007, 0.0, 0.004, 0.01, 0.0101, 3.0, 0.0125, 1e-9]


def _samples(text: str, family_name: str) -> dict[tuple, float]:
    for family in text_string_to_metric_families(text):
        if family.name == family_name:
            return {
                (s.name, tuple(sorted(s.labels.items()))): s.value
                for s in family.samples
                if not s.name.endswith("_created")
            }
    raise AssertionError(f"{family_name} missing")


def test_the_loop_instruments_render_as_prometheus_clients_own():
    metrics = GatewayMetrics()
    instruments = metrics.stream("tracks")
    reference = CollectorRegistry()
    histogram = Histogram(
        "fleetsight_gateway_send_latency_seconds",
        "x",
        ["stream"],
        buckets=SEND_LATENCY_BUCKETS_S,
        registry=reference,
    ).labels("tracks")
    counter = Counter("fleetsight_ws_messages_sent", "x", ["stream"], registry=reference)
    for value in VALUES:
        instruments.send_latency.observe(value)
        histogram.observe(value)
        instruments.sent.inc()
        counter.labels("tracks").inc()
    ours, theirs = metrics.render().decode(), generate_latest(reference).decode()
    for name in ("fleetsight_gateway_send_latency_seconds", "fleetsight_ws_messages_sent"):
        assert _samples(ours, name) == _samples(theirs, name), name
    assert _samples(ours, "fleetsight_ws_messages_sent")[
        ("fleetsight_ws_messages_sent_total", (("stream", "tracks"),))
    ] == len(VALUES)
