"""`fleetsight bench e2e` against real processes, briefly, on the simple stages: the JSON layout
the issue names and the latency histogram (the figures themselves are the bench's business)."""

import json

import pytest
from support import SIMPLE_PIPELINE

from fleetsight.bench.e2e import bench_e2e

pytestmark = pytest.mark.timeout(120)


def test_bench_e2e_writes_the_figures_and_the_histogram(tmp_path):
    path = tmp_path / "e2e.json"
    bench_e2e(["vga-5"], seconds=2.0, warmup_s=0.5, json_path=path, overrides=dict(SIMPLE_PIPELINE))
    document = json.loads(path.read_text())
    (config,) = document["configs"]
    assert {"name", "frame", "robots", "camera", "tracker", "fps", "latency_ms", "stages"} <= set(
        config
    )
    assert (config["name"], config["frame"], config["robots"]) == ("vga-5", "640x480", 5)
    assert config["camera"] == "synthetic" and config["tracker"] == "deepsort"
    assert config["fps"] > 0
    latency = config["latency_ms"]
    assert 0 < latency["p50"] <= latency["p95"] <= latency["p99"]
    assert {"camera", "detector", "pose", "tracker", "gateway"} == set(config["stages"])
    assert config["stages"]["detector"]["fps"] > 0 and config["stages"]["detector"]["p99_ms"] > 0
    assert {"router", "camera-cam0", "detector", "pose", "tracker", "gateway"} <= set(
        config["rss_mb"]
    )
    assert all(mb > 10 for mb in config["rss_mb"].values())
    assert path.with_suffix(".png").stat().st_size > 1000
