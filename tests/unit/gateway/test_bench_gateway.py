"""`fleetsight bench gateway`, small: it runs the real gateway process and writes the issue's keys,
and the gateway's send histogram counts every message the live clients received."""

import json

import pytest

from fleetsight.bench.gateway import bench_gateway

pytestmark = pytest.mark.timeout(120)

ISSUE_KEYS = {
    "clients",
    "stalled",
    "rate_hz",
    "live_delivered_fraction",
    "added_latency_p99_ms",
    "live_p99_ms_without_stalled",
    "live_p99_ms_with_stalled",
    "rss_mb_start",
    "rss_mb_end",
}


def test_a_small_run_writes_every_figure(tmp_path):
    path = tmp_path / "gateway.json"
    result = bench_gateway(
        clients=3,
        stalled=1,
        rate_hz=20,
        robots=2,
        seconds=1.0,
        json_path=path,
        stalled_settle_s=0.5,
    )
    written = json.loads(path.read_text())
    assert written == result and ISSUE_KEYS <= set(written)
    assert {"client_receipt_p99_ms", "added_latency_p50_ms"} <= set(written)
    assert (written["clients"], written["stalled"], written["rate_hz"]) == (3, 1, 20)
    assert 0.5 < written["live_delivered_fraction"] <= 1.0
    received = written["live_delivered_fraction"] * written["messages_published"] * 3
    assert written["gateway_sends_observed"] >= round(received)
    assert 0 < written["added_latency_p50_ms"] <= written["added_latency_p99_ms"]
