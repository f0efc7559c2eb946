"""`fleetsight bench soak`: one e2e configuration run for a long time, watched for leaks and drift.

Every interval (30 s, or a tenth of a short run) it records each service's resident set, the
capture → WebSocket latency (p50, p99), the end-to-end rate and the frames the detector dropped.
After the warm-up (default 10 % of the run) it reports:

* ``rss_growth_percent``: each process's RSS at the end against the end of the warm-up (the
  target: ≤ 5 %);
* ``latency_trend_ms_per_min``: the slope of a least-squares line through the intervals' p50
  latency (a queue that grows shows as a positive slope: a backlog);
* ``fps_trend_per_min``: the same for the rate.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from .e2e import TRACKER, camera_entries, select
from .harness import BenchSystem, Observations
from .metrics import distinct_frames, in_window, quantile


def _interval(window: Observations, start: float, seconds: float, origin: float) -> dict:
    ages = [age for _, age in window.ages_ms]
    rss = window.processes[-1][1] if window.processes else {}
    return {
        "t_min": round((start + seconds - origin) / 60.0, 3),
        "fps": round(distinct_frames(window.messages, "tracks") / seconds, 2),
        "latency_p50_ms": _round(quantile(ages, 0.5)),
        "latency_p99_ms": _round(quantile(ages, 0.99)),
        "rss_mb": {name: round(reading.rss_mb, 1) for name, reading in rss.items()},
        "load_average": round(os.getloadavg()[0], 1),
    }


def _round(value: float | None) -> float | None:
    return None if value is None else round(value, 1)


def slope_per_min(points: Sequence[tuple[float, float | None]]) -> float | None:
    """Least-squares slope of (minutes, value) pairs, per minute; None with under 2 points."""
    usable = [(t, v) for t, v in points if v is not None]
    if len(usable) < 2:
        return None
    mean_t = sum(t for t, _ in usable) / len(usable)
    mean_v = sum(v for _, v in usable) / len(usable)
    spread = sum((t - mean_t) ** 2 for t, _ in usable)
    if spread == 0:
        return None
    return round(sum((t - mean_t) * (v - mean_v) for t, v in usable) / spread, 3)


def summarise(intervals: Sequence[dict[str, Any]], warmup_min: float) -> dict[str, Any]:
    after = [i for i in intervals if i["t_min"] > warmup_min]
    if len(after) < 2:
        return {"rss_growth_percent": {}, "latency_trend_ms_per_min": None}
    first, last = after[0]["rss_mb"], after[-1]["rss_mb"]
    growth = {
        name: round((last[name] - first[name]) / first[name] * 100, 2)
        for name in last
        if first.get(name)
    }
    return {
        "rss_growth_percent": growth,
        "worst_rss_growth_percent": max(growth.values()) if growth else None,
        "latency_trend_ms_per_min": slope_per_min(
            [(i["t_min"], i["latency_p50_ms"]) for i in after]
        ),
        "latency_p99_trend_ms_per_min": slope_per_min(
            [(i["t_min"], i["latency_p99_ms"]) for i in after]
        ),
        "fps_trend_per_min": slope_per_min([(i["t_min"], i["fps"]) for i in after]),
        "latency_p50_ms_first_last": [after[0]["latency_p50_ms"], after[-1]["latency_p50_ms"]],
    }


def plot(intervals: Sequence[dict[str, Any]], warmup_min: float, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    times = [i["t_min"] for i in intervals]
    figure, (memory, latency) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    names = sorted({name for i in intervals for name in i["rss_mb"]})
    for name in names:
        memory.plot(times, [i["rss_mb"].get(name) for i in intervals], label=name)
    memory.set(ylabel="RSS (MiB)", title="fleetsight bench soak")
    memory.legend(fontsize="small", ncol=3)
    latency.plot(times, [i["latency_p50_ms"] for i in intervals], label="p50")
    latency.plot(times, [i["latency_p99_ms"] for i in intervals], label="p99")
    latency.set(xlabel="minutes", ylabel="capture → WebSocket (ms)")
    latency.legend()
    for axes in (memory, latency):
        axes.axvline(warmup_min, color="grey", linestyle=":")
    figure.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return path


def bench_soak(
    minutes: float = 30.0,
    warmup_minutes: float | None = None,
    config_name: str = "vga-5",
    json_path: Path | None = None,
    plot_path: Path | None = None,
    profile: str | None = None,
) -> dict[str, Any]:
    config = select([config_name])[0]
    warmup_min = 0.1 * minutes if warmup_minutes is None else warmup_minutes
    interval_s = min(30.0, max(5.0, minutes * 6.0))  # 30 s; a tenth of a short run
    sections = {
        "cameras": camera_entries(config, print),
        "tracker": {"algorithm": {"type": TRACKER}},
        **({"profile": profile} if profile else {}),
    }
    intervals = []
    with BenchSystem(sections) as system:
        system.watch(process_period_s=min(5.0, interval_s / 2))
        system.wait_for_tracks(1)
        origin = time.monotonic()
        while (now := time.monotonic()) - origin < minutes * 60.0:
            time.sleep(interval_s)
            start = now
            window = in_window(system.observed, start, start + interval_s)
            intervals.append(_interval(window, start, interval_s, origin))
            print(json.dumps(intervals[-1]), flush=True)
            system.observed.forget_before(start)  # a 30-minute run keeps only what it needs
    summary = summarise(intervals, warmup_min)
    document = {
        "config": config.name,
        "profile": profile or "default",
        "minutes": minutes,
        "warmup_minutes": warmup_min,
        "interval_s": interval_s,
        "summary": summary,
        "intervals": intervals,
    }
    print(json.dumps(summary, indent=1))
    if plot_path is None and json_path is not None:
        plot_path = json_path.with_suffix(".png")
    if plot_path is not None:
        print(f"soak plot: {plot(intervals, warmup_min, plot_path)}")
    if json_path is not None:
        json_path.parent.mkdir(parents=True, exist_ok=True)
        json_path.write_text(json.dumps(document, indent=1) + "\n")
        print(f"wrote {json_path}")
    return document
