"""fleetsight_gateway_send_latency_seconds: from the gateway taking a sample off Zenoh to the end
of its write to one WebSocket client; and how `fleetsight bench gateway` reads a quantile off it."""

import time

import pytest
from fastapi.testclient import TestClient
from prometheus_client.parser import text_string_to_metric_families

from fleetsight.bench.gateway import _bucket_quantile, _minus, _plus
from fleetsight.common.errors import FleetSightError
from fleetsight.gateway.app import create_app
from fleetsight.gateway.state import LiveState
from fleetsight.gateway.streams import StreamHub
from fleetsight.proto.messages import TrackSet
from fleetsight.settings import FleetSightSettings

_NAME = "fleetsight_gateway_send_latency_seconds"


def _send_latency(client: TestClient) -> dict[str, float]:
    """The tracks stream's histogram samples: {"count", "sum", "<le>": cumulative count}."""
    text = client.get("/metrics").text
    family = next(f for f in text_string_to_metric_families(text) if f.name == _NAME)
    found: dict[str, float] = {}
    for sample in family.samples:
        if sample.labels.get("stream") != "tracks":
            continue
        if sample.name.endswith("_bucket"):
            found[sample.labels["le"]] = sample.value
        else:
            found[sample.name.rsplit("_", 1)[1]] = sample.value
    return found


def test_each_send_is_observed_from_the_zenoh_receipt():
    hub = StreamHub()
    app = create_app(FleetSightSettings(), state=LiveState(), hub=hub)
    client = TestClient(app)
    with client, client.websocket_connect("/v1/stream/tracks") as socket:
        deadline = time.monotonic() + 5
        while hub.client_count != 1:
            assert time.monotonic() < deadline
            time.sleep(0.01)
        assert _send_latency(client).get("count", 0) == 0
        message = TrackSet(
            camera_id="cam0", seq=1, capture_ns=time.time_ns(), tracker="t", frame_id="world"
        )
        # Taken off Zenoh 30 ms before the hub got it (the bridge's decode, the loop's queue).
        received_ns = time.time_ns() - 30_000_000
        client.portal.call(hub.publish, "tracks", message, received_ns)
        assert socket.receive_json()["data"]["seq"] == 1
        while (observed := _send_latency(client)).get("count", 0) < 1:  # observed after the write
            assert time.monotonic() < deadline
            time.sleep(0.01)
    assert observed["count"] == 1
    assert 0.030 <= observed["sum"] < 5.0
    assert observed["0.0005"] == 0 and observed["0.02"] == 0 and observed["+Inf"] == 1


def test_the_bench_reads_a_quantile_inside_its_bucket():
    # 100 observations: 50 in (0, 1 ms], 49 in (1, 2 ms], 1 in (2, 10 ms].
    buckets = [(0.001, 50.0), (0.002, 99.0), (0.01, 100.0), (float("inf"), 100.0)]
    assert _bucket_quantile(buckets, 0.5) == pytest.approx(1.0)
    assert _bucket_quantile(buckets, 0.99) == pytest.approx(2.0)
    assert _bucket_quantile(buckets, 0.995) == pytest.approx(6.0)
    # Phase differences: what was observed between two scrapes.
    earlier = [(0.001, 10.0), (0.002, 10.0), (0.01, 10.0), (float("inf"), 12.0)]
    assert _minus(_plus(buckets, earlier), earlier) == buckets
    # Past the last finite bound: that bound (a lower limit, as histogram_quantile gives).
    assert _bucket_quantile([(0.01, 0.0), (float("inf"), 5.0)], 0.99) == pytest.approx(10.0)
    with pytest.raises(FleetSightError, match="no sends"):
        _bucket_quantile([(0.01, 0.0), (float("inf"), 0.0)], 0.99)
