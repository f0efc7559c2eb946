"""`fleetsight bench e2e`: the real service chain, as separate processes over Zenoh, timed.

Each configuration starts `fleetsight up` (router, camera, detector, pose, tracker, gateway: the
default models, DeepSORT), waits until every robot is tracked, lets it settle (warm-up), then
measures for `seconds` from the messages' own stage stamps and a WebSocket client's receipt
times (fleetsight.bench.harness, .metrics). The camera plays a pre-rendered arena recording
(fleetsight.bench.recordings) so the renderer is not charged to perception; a live `sim` camera
is measured beside it.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from fleetsight.common.errors import ConfigError

from .harness import BenchSystem
from .metrics import (
    cpu_ms_per_frame,
    dropped_by_service,
    in_window,
    latency_summary,
    process_figures,
    stage_figures,
)
from .recordings import Recording, camera_entry, ensure_recording, sim_camera_entry

TRACKER = "deepsort"
"""The default tracker (what every configuration runs)."""


@dataclass(frozen=True)
class E2EConfig:
    name: str
    frame: str
    robots: int
    camera: Literal["recording", "sim"] = "recording"
    fps: float = 30.0
    keyframe_every: int = 1
    cameras: int = 1

    def recording(self) -> Recording:
        return Recording(self.frame, self.robots, fps=self.fps, keyframe_every=self.keyframe_every)


CONFIGS: tuple[E2EConfig, ...] = (
    E2EConfig("vga-5", "640x480", 5),
    E2EConfig("vga-20", "640x480", 20),
    E2EConfig("hd-5", "1920x1080", 5),
    E2EConfig("hd-20", "1920x1080", 20),
    E2EConfig("vga-5-keyframes-3fps", "640x480", 5, keyframe_every=10),
    E2EConfig("vga-5-sim", "640x480", 5, camera="sim"),
)
"""The issue's configurations; keyframes: every 10th frame of the 30 fps simulation (3 fps)."""


def select(only: Sequence[str] | None) -> list[E2EConfig]:
    if not only:
        return list(CONFIGS)
    known = {config.name: config for config in CONFIGS}
    unknown = [name for name in only if name not in known]
    if unknown:
        raise ConfigError(
            f"unknown configuration {', '.join(unknown)}; choose from {', '.join(known)}"
        )
    return [known[name] for name in only]


def camera_entries(config: E2EConfig, say: Callable[[str], None]) -> list[dict[str, Any]]:
    ids = [f"cam{index}" for index in range(config.cameras)]
    if config.camera == "sim":
        return [sim_camera_entry(config.frame, config.robots, config.fps, i) for i in ids]
    folder = ensure_recording(config.recording(), say=say)
    return [camera_entry(config.recording(), folder, i) for i in ids]


def run_config(
    config: E2EConfig,
    seconds: float,
    warmup_s: float,
    say: Callable[[str], None] = print,
    overrides: dict[str, Any] | None = None,
    profile: str | None = None,
) -> dict[str, Any]:
    """One configuration's figures (the JSON's `configs` entry). ``overrides``: config sections
    over the configuration's (the tests run the simple stages on a synthetic camera);
    ``profile``: the config's `profile` (fleetsight.profiles; None: the defaults)."""
    overrides = overrides or {}
    sections: dict[str, Any] = {"tracker": {"algorithm": {"type": TRACKER}}}
    if profile is not None:
        sections["profile"] = profile
    if "cameras" not in overrides:
        sections["cameras"] = camera_entries(config, say)
    sections.update(overrides)
    with BenchSystem(sections) as system:
        system.watch()
        say(f"{config.name}: starting the system, waiting for its first tracks…")
        first_track_s = system.wait_for_tracks(config.cameras)
        # A frame still queued from the detector's start is not what it sustains.
        time.sleep(warmup_s)
        start, load_before = time.monotonic(), os.getloadavg()[0]
        time.sleep(seconds)
        end, load_after = time.monotonic(), os.getloadavg()[0]
        window = in_window(system.observed, start, end)
        tracked = len(system.tracks())
    ages = [age for _, age in window.ages_ms]
    stages = stage_figures(window, end - start, config.cameras)
    processes = process_figures(window)
    return {
        "name": config.name,
        "frame": config.frame,
        "robots": config.robots,
        "cameras": config.cameras,
        # What played the frames: the configuration's, or the overriding camera's source type.
        "camera": overrides["cameras"][0]["source"]["type"]
        if "cameras" in overrides
        else config.camera,
        "camera_fps": config.fps / config.keyframe_every,
        "tracker": TRACKER,
        "profile": profile or "default",
        "fps": stages["tracker"]["fps"] if "tracker" in stages else 0.0,
        "latency_ms": latency_summary(ages),
        "stages": stages,
        "cpu_percent": {name: p["cpu_percent"] for name, p in processes.items()},
        "rss_mb": {name: p["peak_rss_mb"] for name, p in processes.items()},
        "cpu_ms_per_frame": cpu_ms_per_frame(window),
        "dropped": dropped_by_service(window),
        "tracks_at_end": tracked,
        "seconds": round(end - start, 2),
        "first_track_s": round(first_track_s, 1),
        # The machine's 1-minute load average at the window's start and end: how contended it was.
        "load_average": [round(load_before, 1), round(load_after, 1)],
        "cpu_cores": os.cpu_count(),
        "latency_samples_ms": [round(age, 2) for age in ages],
    }


def markdown_table(results: Sequence[dict[str, Any]]) -> str:
    stage_names = ("camera", "detector", "pose", "tracker")
    header = (
        "| config | frame | robots | camera | fps | p50 ms | p95 ms | p99 ms | "
        + " | ".join(f"{s} fps / p99 ms" for s in stage_names)
        + " | CPU % (det/pose/trk) | CPU ms/frame (cam/det/pose/trk/gw) | peak RSS MiB (det) |"
    )
    rule = "|" + "---|" * (header.count("|") - 1)
    rows = [header, rule]
    for r in results:
        stages = r["stages"]
        cells = [
            f"{_fmt(stages.get(s, {}).get('fps'))} / {_fmt(stages.get(s, {}).get('p99_ms'))}"
            for s in stage_names
        ]
        cpu = "/".join(_fmt(r["cpu_percent"].get(s), 0) for s in ("detector", "pose", "tracker"))
        per_frame = r.get("cpu_ms_per_frame", {})
        cpu_ms = "/".join(
            _fmt(per_frame.get(s))
            for s in ("camera-cam0", "detector", "pose", "tracker", "gateway")
        )
        latency = r["latency_ms"]
        rows.append(
            f"| {_named(r)} | {r['frame']} | {r['robots']} | {r['camera']} | {_fmt(r['fps'])} | "
            f"{_fmt(latency['p50'])} | {_fmt(latency['p95'])} | {_fmt(latency['p99'])} | "
            + " | ".join(cells)
            + f" | {cpu} | {cpu_ms} | {_fmt(r['rss_mb'].get('detector'), 0)} |"
        )
    return "\n".join(rows)


def _named(result: dict[str, Any]) -> str:
    """The configuration's name, with the profile where one was chosen."""
    profile = result.get("profile", "default")
    return result["name"] if profile == "default" else f"{result['name']} ({profile})"


def _fmt(value: Any, digits: int = 1) -> str:
    return "–" if value is None else f"{value:.{digits}f}"


def plot_histogram(results: Sequence[dict[str, Any]], path: Path) -> Path:
    """Capture → WebSocket latency per configuration, one histogram each, shared axis."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(figsize=(8, 4.5))
    everything = [age for result in results for age in result["latency_samples_ms"]]
    # One set of bins for every configuration, so their shapes compare.
    low, high = (min(everything), max(everything)) if everything else (0.0, 1.0)
    bins = [low + (high - low) * i / 60 for i in range(61)]
    for result in results:
        samples = result["latency_samples_ms"]
        if samples:
            axes.hist(samples, bins=bins, histtype="step", linewidth=1.5, label=_named(result))
    axes.set_xlabel("capture → WebSocket receipt (ms)")
    axes.set_ylabel("TrackSets")
    axes.set_title("fleetsight bench e2e: end-to-end latency")
    axes.legend()
    figure.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return path


def bench_e2e(
    only: Sequence[str] | None = None,
    seconds: float = 15.0,
    warmup_s: float = 5.0,
    json_path: Path | None = None,
    plot_path: Path | None = None,
    overrides: dict[str, Any] | None = None,
    profiles: Sequence[str | None] = (None,),
) -> dict[str, Any]:
    """Every selected configuration under every profile in ``profiles`` (None: the defaults)."""
    results = []
    for config in select(only):
        for profile in profiles:
            results.append(
                run_config(config, seconds, warmup_s, overrides=overrides, profile=profile)
            )
            print(markdown_table(results[-1:]).splitlines()[-1], flush=True)
    print()
    print(markdown_table(results))
    document = {"configs": results, "host_note": HOST_NOTE}
    if plot_path is None and json_path is not None:
        plot_path = json_path.with_suffix(".png")
    if plot_path is not None:
        print(f"latency histogram: {plot_histogram(results, plot_path)}")
    if json_path is not None:
        json_path.parent.mkdir(parents=True, exist_ok=True)
        json_path.write_text(json.dumps(document, indent=1) + "\n")
        print(f"wrote {json_path}")
    return document


HOST_NOTE = (
    "measured with every service, the bench's own watchers and whatever else runs on this "
    "machine sharing its cores; the figures are this machine's, not a service's alone"
)
