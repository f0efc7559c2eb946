"""The system benches' arithmetic: quantiles, stage costs from stamps, CPU from /proc readings,
soak trends, and the configurations they choose."""

import pytest

from fleetsight.bench.e2e import CONFIGS, markdown_table, select
from fleetsight.bench.faults import FAULTS
from fleetsight.bench.faults import select as select_faults
from fleetsight.bench.harness import Observations, StageRecord
from fleetsight.bench.metrics import (
    cpu_ms_per_frame,
    dropped_by_service,
    latency_summary,
    process_figures,
    quantile,
    stage_figures,
)
from fleetsight.bench.processes import ProcessSample
from fleetsight.bench.scaling import markdown_table as scaling_table
from fleetsight.bench.scaling import scaling_configs
from fleetsight.bench.soak import slope_per_min, summarise
from fleetsight.common.errors import ConfigError

MS = 1_000_000


def _tracks(seq: int, received: float, detector_ms: float) -> StageRecord:
    """A TrackSet whose frame took 1 ms at the camera, `detector_ms` at the detector after a
    2 ms wait, 3 ms at the pose stage and 1 ms at the tracker."""
    t = 1_000 * MS + seq * 100 * MS
    camera = ("camera", t, t + MS)
    detector = ("detector", t + 3 * MS, t + 3 * MS + int(detector_ms * MS))
    end = detector[2]
    pose = ("pose", end, end + 3 * MS)
    tracker = ("tracker", pose[2], pose[2] + MS)
    return StageRecord(received, "tracks", "cam0", seq, t, (camera, detector, pose, tracker))


def test_quantiles_interpolate_and_an_empty_list_has_none():
    assert quantile([1, 2, 3, 4, 5], 0.5) == 3
    assert quantile([0, 10], 0.95) == pytest.approx(9.5)
    assert quantile([], 0.5) is None
    assert latency_summary([]) == {"p50": None, "p95": None, "p99": None, "max": None}


def test_stage_costs_and_waits_come_from_the_stamps():
    records = [_tracks(seq, 0.1 * seq, detector_ms=10 + seq) for seq in range(10)]
    window = Observations(messages=records, ages_ms=[(0.1 * s, 50.0) for s in range(10)])
    stages = stage_figures(window, seconds=1.0, cameras=1)
    assert stages["detector"]["p50_ms"] == pytest.approx(14.5)
    assert stages["detector"]["wait_p99_ms"] == pytest.approx(2.0)
    assert stages["pose"]["p99_ms"] == pytest.approx(3.0)
    assert stages["tracker"]["fps"] == 10.0  # 10 distinct frames in 1 s
    assert stages["gateway"]["fps"] == 10.0
    assert stages["camera"]["fps"] is None  # no camera status in the window


def test_fps_is_per_camera_and_repeated_frames_count_once():
    records = [_tracks(seq, 0.0, 5) for seq in range(4)] * 2  # each frame twice
    two_cameras = [r for r in records] + [
        StageRecord(0.0, "tracks", "cam1", r.seq, r.capture_ns, r.stages) for r in records
    ]
    assert stage_figures(Observations(messages=two_cameras), 1.0, 2)["tracker"]["fps"] == 4.0


def test_cpu_is_the_share_of_one_core_and_a_restarted_process_has_none():
    first = {
        "detector": ProcessSample("detector", 10, 1.0, 400, 410),
        "pose": ProcessSample("pose", 11, 2.0, 200, 200),
    }
    last = {
        "detector": ProcessSample("detector", 10, 3.0, 420, 450),
        "pose": ProcessSample("pose", 99, 0.5, 150, 150),
    }
    figures = process_figures(Observations(processes=[(0.0, first), (4.0, last)]))
    assert figures["detector"] == {"cpu_percent": 50.0, "peak_rss_mb": 450, "rss_mb": 420}
    assert figures["pose"]["cpu_percent"] is None
    assert process_figures(Observations(processes=[(0.0, first)])) == {}


def test_dropped_counts_are_the_growth_over_the_window():
    statuses = [
        (0.0, {"service": "detector", "instance": "detector", "dropped": 7}),
        (1.0, {"service": "detector", "instance": "detector", "dropped": 19}),
    ]
    assert dropped_by_service(Observations(statuses=statuses)) == {"detector": 12}


def test_soak_growth_is_measured_after_the_warmup_and_the_trend_is_a_slope():
    intervals = [
        {
            "t_min": t,
            "fps": 30.0,
            "latency_p50_ms": 50 + 2 * t,
            "latency_p99_ms": 90.0,
            "rss_mb": {"detector": 100.0 if t < 1 else 100 + (t - 1) * 5},
        }
        for t in (0.5, 1.0, 2.0, 3.0)
    ]
    summary = summarise(intervals, warmup_min=0.5)
    assert summary["rss_growth_percent"] == {"detector": 10.0}
    assert summary["latency_trend_ms_per_min"] == pytest.approx(2.0)
    assert summary["latency_p99_trend_ms_per_min"] == 0.0
    assert slope_per_min([(1.0, 3.0)]) is None


def test_unknown_names_are_refused_with_the_choices():
    with pytest.raises(ConfigError, match="unknown configuration nope; choose from vga-5"):
        select(["nope"])
    with pytest.raises(ConfigError, match="unknown fault kill-all"):
        select_faults(["kill-all"])
    assert [c.name for c in select(None)] == [c.name for c in CONFIGS]
    assert "kill-router" in FAULTS and "stop-detector" in FAULTS


def test_scaling_skips_what_the_arena_cannot_place():
    configs, skipped = scaling_configs((1, 5, 50), (1, 4))
    assert skipped == [50]
    assert [(c.robots, c.cameras) for c in configs] == [(1, 1), (5, 1), (5, 4)]


def test_the_table_has_one_row_per_configuration():
    result = {
        "name": "vga-5",
        "frame": "640x480",
        "robots": 5,
        "camera": "recording",
        "fps": 12.5,
        "latency_ms": {"p50": 80.0, "p95": 95.0, "p99": 99.0},
        "stages": {"detector": {"fps": 12.5, "p99_ms": 60.0}},
        "cpu_percent": {"detector": 90.0},
        "rss_mb": {"detector": 400.0},
    }
    table = markdown_table([result])
    assert table.splitlines()[2].startswith("| vga-5 | 640x480 | 5 | recording | 12.5 | 80.0 |")
    assert "12.5 / 60.0" in table and "– / –" in table


def test_cpu_per_frame_divides_by_the_inputs_each_process_handled():
    first = {
        "detector": ProcessSample("detector", 10, 1.0, 400, 400),
        "pose": ProcessSample("pose", 11, 2.0, 200, 200),
        "router": ProcessSample("router", 12, 5.0, 100, 100),
    }
    last = {
        "detector": ProcessSample("detector", 10, 3.0, 400, 400),  # 2 s of CPU
        "pose": ProcessSample("pose", 99, 0.5, 150, 150),  # restarted: no figure
        "router": ProcessSample("router", 12, 6.0, 100, 100),  # no status: no figure
    }
    statuses = [
        (0.0, {"service": "detector", "pid": 10, "processed": 100}),
        (0.5, {"service": "pose", "pid": 99, "processed": 3}),
        (1.0, {"service": "detector", "pid": 10, "processed": 150}),
        (2.0, {"service": "detector", "pid": 10, "processed": 200}),  # 100 frames handled
    ]
    window = Observations(processes=[(0.0, first), (2.0, last)], statuses=statuses)
    assert cpu_ms_per_frame(window) == {"detector": 20.0, "pose": None, "router": None}
    assert cpu_ms_per_frame(Observations(processes=[(0.0, first)])) == {}


def test_a_profile_names_its_row_and_the_scaling_table_has_the_cpu_per_frame():
    result = {
        "name": "vga-5",
        "profile": "fast",
        "frame": "640x480",
        "robots": 5,
        "camera": "recording",
        "fps": 12.5,
        "latency_ms": {"p50": 80.0, "p95": 95.0, "p99": 99.0},
        "stages": {},
        "cpu_percent": {},
        "rss_mb": {},
        "cpu_ms_per_frame": {"camera-cam0": 2.5, "detector": 30.0, "pose": None},
    }
    row = markdown_table([result]).splitlines()[2]
    assert row.startswith("| vga-5 (fast) | 640x480 |")
    assert "| 2.5/30.0/–/–/– |" in row
    scaling_row = {
        "name": "robots-5",
        "robots": 5,
        "cameras": 1,
        "per_frame_ms": dict.fromkeys(("camera", "detector", "pose", "tracker"), 1.0),
        "cpu_ms_per_frame": {"detector": 30.0, "pose": 12.0, "tracker": 2.0},
        "fps_per_camera": 10.0,
        "latency_ms": {"p99": 120.0},
    }
    line = scaling_table([scaling_row]).splitlines()[2]
    assert line == "| robots-5 | 5 | 1 | 1.0 | 1.0 | 1.0 | 1.0 | 30.0/12.0/2.0 | 10.0 | 120.0 |"
