"""`fleetsight bench demo`: how fast the demo gets from start to tracks, and what it sustains.

Starts `fleetsight demo` as a real process tree, polls the gateway until /v1/tracks is non-empty
(time to first track), then watches the tracks' frame numbers and ages for a while (sustained
frame rate at the gateway, end-to-end latency), and stops it.
"""

from __future__ import annotations

import json
import signal
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import httpx

from fleetsight.common.errors import FleetSightError


def bench_demo(
    seconds: float = 10.0, json_path: Path | None = None, url: str = "http://127.0.0.1:8000"
) -> dict[str, Any]:
    started = time.monotonic()
    process = subprocess.Popen(
        [sys.executable, "-m", "fleetsight.cli", "demo"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.STDOUT,
    )
    try:
        first_track_s = _wait_for_tracks(process, url, started)
        print(
            f"first track at the gateway {first_track_s:.1f} s after start; sampling {seconds:g} s…"
        )
        fps, ages_ms = _sample(url, seconds)
    finally:
        process.send_signal(signal.SIGINT)
        process.wait(timeout=30)
    age = {
        "median": round(statistics.median(ages_ms), 2),
        "p90": round(statistics.quantiles(ages_ms, n=10)[-1], 2),
    }
    result = {
        "time_to_first_track_s": round(first_track_s, 2),
        "gateway_fps": round(fps, 2),
        "track_age_on_receipt_ms": age,
        "seconds_sampled": seconds,
    }
    print(
        f"sustained {fps:.1f} fps at the gateway; age on receipt (capture to WebSocket client) "
        f"median {age['median']:.1f} ms, p90 {age['p90']:.1f} ms"
    )
    if json_path is not None:
        json_path.write_text(json.dumps(result, indent=2) + "\n")
    return result


def _wait_for_tracks(
    process: subprocess.Popen[bytes], url: str, started: float, timeout_s: float = 120
) -> float:
    while time.monotonic() - started < timeout_s:
        if process.poll() is not None:
            raise FleetSightError(
                f"fleetsight demo exited with {process.returncode} before any track"
            )
        try:
            if httpx.get(f"{url}/v1/tracks", timeout=1).json()["count"] > 0:
                return time.monotonic() - started
        except (httpx.HTTPError, ValueError, KeyError):
            pass
        time.sleep(0.05)
    raise FleetSightError(f"no track at {url}/v1/tracks within {timeout_s:g} s")


def _sample(url: str, seconds: float) -> tuple[float, list[float]]:
    """TrackSets per second over the WebSocket stream, and each one's age on receipt (ms)."""
    from websockets.sync.client import connect

    ages_ms: list[float] = []
    received = 0
    deadline = time.monotonic() + seconds
    with connect(url.replace("http", "ws", 1) + "/v1/stream/tracks", open_timeout=10) as socket:
        first_at = None
        while time.monotonic() < deadline:
            message = json.loads(socket.recv(timeout=5))
            ages_ms.append((time.time_ns() - message["data"]["capture_ns"]) / 1e6)
            received += 1
            first_at = first_at or time.monotonic()
        elapsed = time.monotonic() - (first_at or deadline)
    return (received - 1) / max(elapsed, 1e-9), ages_ms
