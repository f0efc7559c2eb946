"""Figures from a window of a BenchSystem's observations: rates, latency quantiles, stage costs.

Stage costs come from the messages' own stamps (`stages`: each stage's start_ns and end_ns on the
wall clock): a stage's *cost* is end - start (its processing of one frame), its *wait* the time
from the previous stage's end to its start (transport and queueing). The end-to-end latency is
what a WebSocket client sees: receipt time - capture_ns.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from .harness import Observations, StageRecord

OUTPUT_TOPIC = {"detector": "detections", "pose": "poses", "tracker": "tracks"}
"""The key each stage publishes its output on."""


def quantile(values: Sequence[float], q: float) -> float | None:
    """The q-quantile (0..1) by linear interpolation; None for no values."""
    if not values:
        return None
    ordered = sorted(values)
    position = q * (len(ordered) - 1)
    low, high = math.floor(position), math.ceil(position)
    return ordered[low] + (ordered[high] - ordered[low]) * (position - low)


def _rounded(value: float | None, digits: int = 1) -> float | None:
    return None if value is None else round(value, digits)


def latency_summary(ages_ms: Sequence[float]) -> dict[str, float | None]:
    return {
        "p50": _rounded(quantile(ages_ms, 0.50)),
        "p95": _rounded(quantile(ages_ms, 0.95)),
        "p99": _rounded(quantile(ages_ms, 0.99)),
        "max": _rounded(max(ages_ms) if ages_ms else None),
    }


def in_window(observed: Observations, start_s: float, end_s: float) -> Observations:
    """A copy holding only what was received in [start_s, end_s) (monotonic seconds)."""
    with observed.lock:
        return Observations(
            messages=[m for m in observed.messages if start_s <= m.received_s < end_s],
            ages_ms=[a for a in observed.ages_ms if start_s <= a[0] < end_s],
            statuses=[s for s in observed.statuses if start_s <= s[0] < end_s],
            processes=[p for p in observed.processes if start_s <= p[0] < end_s],
        )


def stage_figures(window: Observations, seconds: float, cameras: int) -> dict[str, Any]:
    """Per stage: output rate per camera (fps), cost p50/p99 and wait p99 (ms)."""
    tracks = [m for m in window.messages if m.topic == "tracks"]
    costs: dict[str, list[float]] = {}
    waits: dict[str, list[float]] = {}
    for record in tracks:
        previous_end: int | None = None
        for name, start_ns, end_ns in record.stages:
            costs.setdefault(name, []).append((end_ns - start_ns) / 1e6)
            if previous_end is not None:
                waits.setdefault(name, []).append((start_ns - previous_end) / 1e6)
            previous_end = end_ns
    figures: dict[str, Any] = {}
    for name in costs:
        figures[name] = {
            "fps": _rounded(_stage_fps(window, name, seconds, cameras)),
            "p50_ms": _rounded(quantile(costs[name], 0.5), 2),
            "p99_ms": _rounded(quantile(costs[name], 0.99), 2),
            "wait_p99_ms": _rounded(quantile(waits.get(name, []), 0.99), 2),
        }
    figures["gateway"] = {
        "fps": _rounded(len(window.ages_ms) / seconds / max(cameras, 1)),
        "p50_ms": None,
        "p99_ms": None,
        "wait_p99_ms": None,
    }
    return figures


def _stage_fps(window: Observations, name: str, seconds: float, cameras: int) -> float | None:
    if name in OUTPUT_TOPIC:
        return distinct_frames(window.messages, OUTPUT_TOPIC[name]) / seconds / max(cameras, 1)
    # The camera's output (frames) is not watched (its pixels would cost the bench more than
    # the services it measures); its own status reports its rate.
    rates = [s["fps"] for _, s in window.statuses if s.get("service") == name and "fps" in s]
    return sum(rates) / len(rates) * _instances(window, name) / max(cameras, 1) if rates else None


def _instances(window: Observations, service: str) -> int:
    return len({s.get("instance") for _, s in window.statuses if s.get("service") == service})


def distinct_frames(messages: Sequence[StageRecord], topic: str) -> int:
    return len({(m.camera_id, m.seq) for m in messages if m.topic == topic})


def process_figures(window: Observations) -> dict[str, dict[str, float | None]]:
    """Per service process: CPU % of one core over the window (None: it restarted inside it),
    peak and last RSS (MiB)."""
    if len(window.processes) < 2:
        return {}
    first, last = window.processes[0], window.processes[-1]
    elapsed = max(last[0] - first[0], 1e-9)
    figures: dict[str, dict[str, float | None]] = {}
    for name, reading in last[1].items():
        before = first[1].get(name)
        same = before is not None and before.pid == reading.pid
        cpu = (reading.cpu_s - before.cpu_s) / elapsed * 100 if same and before else None
        figures[name] = {
            "cpu_percent": round(cpu, 1) if cpu is not None else None,
            "peak_rss_mb": round(reading.peak_rss_mb, 1),
            "rss_mb": round(reading.rss_mb, 1),
        }
    return figures


def cpu_ms_per_frame(window: Observations) -> dict[str, float | None]:
    """Per service process: CPU milliseconds (user + system, /proc) per input it handled over
    the window. The inputs handled are the growth of its status' ``processed`` counter, matched
    to the process by pid. CPU time per frame moves far less with the machine's load than a
    stage's wall time, so it is the figure to compare between runs on a shared machine. None
    where the process restarted, reported no status or handled nothing."""
    if len(window.processes) < 2:
        return {}
    first, last = window.processes[0][1], window.processes[-1][1]
    processed: dict[int, list[int]] = {}
    for _, status in window.statuses:
        if "pid" in status and "processed" in status:
            processed.setdefault(int(status["pid"]), []).append(int(status["processed"]))
    figures: dict[str, float | None] = {}
    for name, reading in last.items():
        before = first.get(name)
        counts = processed.get(reading.pid, [])
        handled = counts[-1] - counts[0] if len(counts) >= 2 else 0
        if before is None or before.pid != reading.pid or handled <= 0:
            figures[name] = None
            continue
        # The statuses and the /proc readings span (almost) the same window: scale the CPU
        # to the statuses' span by the count of inputs, not by time.
        figures[name] = round((reading.cpu_s - before.cpu_s) * 1000.0 / handled, 2)
    return figures


def dropped_by_service(window: Observations) -> dict[str, int]:
    """Inputs each service replaced by a newer one before use, over the window (its status)."""
    first: dict[str, int] = {}
    last: dict[str, int] = {}
    for _, status in window.statuses:
        name = str(status.get("instance", status.get("service")))
        first.setdefault(name, int(status.get("dropped", 0)))
        last[name] = int(status.get("dropped", 0))
    return {name: max(last[name] - first[name], 0) for name in last}
