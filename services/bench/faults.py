"""`fleetsight bench faults`: how long the system takes to recover from each fault.

One `fleetsight up` of the demo (its live `sim` camera: 5 robots in formation at 15 fps, the
default models, DeepSORT with a state file) takes the faults in turn, each after the system is
back to `ok` with tracks flowing. The live camera and not a recording: a recording's loop moves
every robot at once, and DeepSORT rightly gives them new IDs, which would hide whether a fault
cost any.

* ``kill-<service>``: SIGKILL of the camera, detector, pose, tracker or gateway process. Measured:
  until a new process reports on Zenoh (``restarted_s``), until a TrackSet of a frame captured
  after the kill reaches a WebSocket client (``tracks_resumed_s``), until /v1/health is `ok`
  (``healthy_s``); whether the confirmed track IDs are the ones before (``ids_kept``).
* ``kill-router``: the same, plus when /v1/health first said `degraded` (``degraded_s``) and
  whether every other service kept its process (reconnected by itself: ``reconnected``).
* ``stop-detector``, ``stall-camera``: SIGSTOP (a process alive but doing nothing, as a hung one
  is), SIGCONT once health names it (``noticed_s``, at most 15 s) or after 3 s for the camera;
  resumption timed from SIGCONT.
"""

from __future__ import annotations

import json
import os
import signal
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from fleetsight.common.errors import ConfigError

from .harness import BenchSystem

KILLED = ("camera", "detector", "pose", "tracker", "gateway", "router")
FAULTS = (*(f"kill-{s}" for s in KILLED), "stop-detector", "stall-camera")
_STALL_S = 3.0
_NOTICE_TIMEOUT_S = 15.0
_RECOVERY_TIMEOUT_S = 90.0


def health_pids(system: BenchSystem) -> dict[str, int]:
    rows = system.get("/v1/health")["services"]
    return {r["service"]: r["status"]["pid"] for r in rows if r["alive"] and r["status"]}


def confirmed_ids(system: BenchSystem) -> set[int]:
    return {t["track_id"] for t in system.tracks() if t["state"] == "confirmed"}


def _since(start: float) -> float:
    return round(time.monotonic() - start, 2)


def _first_track_after(system: BenchSystem, capture_after_ns: int, timeout_s: float) -> float:
    """Monotonic time of the first TrackSet on the WebSocket captured after `capture_after_ns`."""

    def seen() -> float | None:
        with system.observed.lock:
            ages = list(system.observed.ages_ms)
        now_ns, now = time.time_ns(), time.monotonic()
        for received, age_ms in reversed(ages):
            capture_ns = now_ns - (now - received) * 1e9 - age_ms * 1e6
            if capture_ns > capture_after_ns:
                return received
        return None

    return float(system.wait_for(seen, timeout_s, "tracks of a frame after the fault"))


def _healthy(system: BenchSystem, timeout_s: float = _RECOVERY_TIMEOUT_S) -> None:
    system.wait_for(lambda: system.get("/v1/health")["status"] == "ok", timeout_s, "health ok")


def _ids_return(system: BenchSystem, before: set[int], timeout_s: float = 10.0) -> bool:
    """Whether the confirmed track IDs are the ones before the fault within `timeout_s` (a
    track restored or re-found needs a few frames to be confirmed again)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if confirmed_ids(system) == before:
            return True
        time.sleep(0.2)
    return False


def _kill(system: BenchSystem, service: str) -> dict[str, Any]:
    before_pids = system.wait_for(
        lambda: p if service in (p := health_pids(system)) else None, 30, f"{service}'s status"
    )
    before_ids = confirmed_ids(system)
    started, killed_ns = time.monotonic(), time.time_ns()
    os.kill(before_pids[service], signal.SIGKILL)
    result: dict[str, Any] = {"fault": f"kill-{service}"}
    if service == "router":
        system.wait_for(
            lambda: system.get("/v1/health")["status"] == "degraded", 30, "health degraded"
        )
        result["degraded_s"] = _since(started)
    system.wait_for(
        lambda: health_pids(system).get(service, before_pids[service]) != before_pids[service],
        _RECOVERY_TIMEOUT_S,
        f"a new {service} process",
    )
    result["restarted_s"] = _since(started)
    resumed = _first_track_after(system, killed_ns, _RECOVERY_TIMEOUT_S)
    result["tracks_resumed_s"] = round(resumed - started, 2)
    _healthy(system)
    result["healthy_s"] = _since(started)
    result["ids_kept"] = _ids_return(system, before_ids)
    if service == "router":
        after = health_pids(system)
        result["reconnected"] = all(
            after.get(name) == pid for name, pid in before_pids.items() if name != "router"
        )
    return result


def _stop(system: BenchSystem, service: str, fault: str, hold_s: float | None) -> dict[str, Any]:
    pid = system.wait_for(lambda: health_pids(system).get(service), 30, f"{service}'s status")
    before_ids = confirmed_ids(system)
    started = time.monotonic()
    os.kill(pid, signal.SIGSTOP)
    result: dict[str, Any] = {"fault": fault}
    try:
        health = system.wait_for(
            lambda: (h := system.get("/v1/health"))["status"] == "degraded" and h,
            _NOTICE_TIMEOUT_S,
            f"health to notice the stopped {service}",
        )
        result["noticed_s"] = _since(started)
        result["reasons"] = health["reasons"]
        if hold_s is not None:
            time.sleep(max(0.0, hold_s - (time.monotonic() - started)))
    finally:
        os.kill(pid, signal.SIGCONT)
    resumed_at, resumed_ns = time.monotonic(), time.time_ns()
    result["stopped_for_s"] = round(resumed_at - started, 2)
    result["tracks_resumed_s"] = round(
        _first_track_after(system, resumed_ns, _RECOVERY_TIMEOUT_S) - resumed_at, 2
    )
    _healthy(system)
    result["healthy_s"] = round(time.monotonic() - resumed_at, 2)
    result["restarted"] = health_pids(system).get(service) != pid
    result["ids_kept"] = _ids_return(system, before_ids)
    return result


def run_fault(system: BenchSystem, fault: str) -> dict[str, Any]:
    if fault.startswith("kill-"):
        return _kill(system, fault.removeprefix("kill-"))
    if fault == "stop-detector":
        return _stop(system, "detector", fault, None)
    return _stop(system, "camera", fault, _STALL_S)


def select(only: Sequence[str] | None) -> list[str]:
    unknown = [name for name in only or () if name not in FAULTS]
    if unknown:
        raise ConfigError(f"unknown fault {', '.join(unknown)}; choose from {', '.join(FAULTS)}")
    return list(only or FAULTS)


def bench_faults(
    only: Sequence[str] | None = None,
    json_path: Path | None = None,
    say: Callable[[str], None] = print,
) -> dict[str, Any]:
    faults = select(only)
    results = []
    with tempfile.TemporaryDirectory(prefix="fleetsight-faults-") as scratch:
        sections = {
            "cameras": [{"id": "cam0", "source": {"type": "sim"}}],
            "tracker": {"state_file": f"{scratch}/tracker.json", "state_save_period_s": 1.0},
        }
        with BenchSystem(sections) as system:
            system.watch()
            system.wait_for(lambda: len(confirmed_ids(system)) >= 5, 180, "five confirmed tracks")
            _healthy(system)
            for fault in faults:
                say(f"{fault}…")
                results.append(run_fault(system, fault))
                say("  " + json.dumps(results[-1]))
    print(markdown_table(results))
    document = {"faults": results}
    if json_path is not None:
        json_path.parent.mkdir(parents=True, exist_ok=True)
        json_path.write_text(json.dumps(document, indent=1) + "\n")
        print(f"wrote {json_path}")
    return document


def markdown_table(results: Sequence[dict[str, Any]]) -> str:
    keys = ("noticed_s", "degraded_s", "restarted_s", "tracks_resumed_s", "healthy_s")
    lines = [
        "| fault | " + " | ".join(keys) + " | IDs kept | others reconnected |",
        "|" + "---|" * (len(keys) + 3),
    ]
    for r in results:
        cells = " | ".join("–" if r.get(k) is None else f"{r[k]:.1f}" for k in keys)
        kept = {True: "yes", False: "no", None: "–"}[r.get("ids_kept")]
        reconnected = {True: "yes", False: "no", None: "–"}[r.get("reconnected")]
        lines.append(f"| {r['fault']} | {cells} | {kept} | {reconnected} |")
    return "\n".join(lines)
