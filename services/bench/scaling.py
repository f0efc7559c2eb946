"""`fleetsight bench scaling`: each stage's per-frame cost against robots and against cameras.

Runs `fleetsight bench e2e`'s harness on 640×480 recordings: robots 1, 5, 10, 20 (and 50, which
the arena refuses: `motion.robots` is at most 20, so the row says so and is skipped) with one
camera, then 2 and 4 cameras of 5 robots each (every camera plays the same recording under its
own id). A stage's cost is the median of its end − start stamps per frame; with several cameras
the single detector, pose and tracker processes serve them all, so their throughput per camera
falls while the per-frame cost stays.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from .e2e import E2EConfig, run_config

ROBOTS = (1, 5, 10, 20, 50)
CAMERAS = (1, 2, 4)
MAX_ARENA_ROBOTS = 20
"""fleetsight.arena.settings.MotionConfig.robots' bound: more do not fit the arena's floor."""
STAGES = ("camera", "detector", "pose", "tracker")
CPU_PROCESSES = ("detector", "pose", "tracker")
_COLOURS = {stage: f"C{index}" for index, stage in enumerate(STAGES)}
"""One colour per stage in both rows of the plot."""


def scaling_configs(
    robots: Sequence[int] = ROBOTS, cameras: Sequence[int] = CAMERAS
) -> tuple[list[E2EConfig], list[int]]:
    """The configurations to run, and the robot counts the arena cannot place."""
    runnable = [r for r in robots if r <= MAX_ARENA_ROBOTS]
    skipped = [r for r in robots if r > MAX_ARENA_ROBOTS]
    configs = [E2EConfig(f"robots-{r}", "640x480", r) for r in runnable]
    configs += [E2EConfig(f"cameras-{c}", "640x480", 5, cameras=c) for c in cameras if c > 1]
    return configs, skipped


def _row(result: dict[str, Any]) -> dict[str, Any]:
    stages = result["stages"]
    return {
        "name": result["name"],
        "robots": result["robots"],
        "cameras": result["cameras"],
        "per_frame_ms": {s: stages.get(s, {}).get("p50_ms") for s in STAGES},
        "per_frame_p99_ms": {s: stages.get(s, {}).get("p99_ms") for s in STAGES},
        "fps_per_camera": result["fps"],
        "latency_ms": result["latency_ms"],
        "cpu_percent": result["cpu_percent"],
        "cpu_ms_per_frame": result["cpu_ms_per_frame"],
        "load_average": result["load_average"],
    }


def markdown_table(rows: Sequence[dict[str, Any]]) -> str:
    lines = [
        "| config | robots | cameras | "
        + " | ".join(f"{s} ms/frame" for s in STAGES)
        + " | CPU ms/frame (det/pose/trk) | fps per camera | p99 latency ms |",
        "|" + "---|" * (6 + len(STAGES)),
    ]
    for row in rows:
        costs = " | ".join(_fmt(row["per_frame_ms"][s]) for s in STAGES)
        cpu = row.get("cpu_ms_per_frame", {})
        cpu_cells = "/".join(_fmt(cpu.get(s)) for s in CPU_PROCESSES)
        lines.append(
            f"| {row['name']} | {row['robots']} | {row['cameras']} | {costs} | {cpu_cells} | "
            f"{_fmt(row['fps_per_camera'])} | {_fmt(row['latency_ms']['p99'])} |"
        )
    return "\n".join(lines)


def _fmt(value: float | None) -> str:
    return "–" if value is None else f"{value:.1f}"


def plot(rows: Sequence[dict[str, Any]], path: Path) -> Path:
    """Top: each stage's median cost per frame from its stamps (wall time); bottom: each
    process's CPU milliseconds per frame, which the machine's load moves far less."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    by_robots = [r for r in rows if r["cameras"] == 1]
    by_cameras = [r for r in rows if r["robots"] == 5]
    figure, axes = plt.subplots(2, 2, figsize=(10, 7), sharex="col")
    for column, (subset, axis_key) in enumerate(((by_robots, "robots"), (by_cameras, "cameras"))):
        for stage in STAGES:
            axes[0][column].plot(
                [r[axis_key] for r in subset],
                [r["per_frame_ms"][stage] or 0 for r in subset],
                marker="o",
                label=stage,
                color=_COLOURS[stage],
            )
        for process in CPU_PROCESSES:
            axes[1][column].plot(
                [r[axis_key] for r in subset],
                [r.get("cpu_ms_per_frame", {}).get(process) or 0 for r in subset],
                marker="o",
                label=process,
                color=_COLOURS[process],
            )
    axes[0][0].set(ylabel="median ms per frame (stamps)", title="robots (1 camera)")
    axes[0][1].set(title="cameras (5 robots each)")
    axes[1][0].set(xlabel="robots in view", ylabel="CPU ms per frame (/proc)")
    axes[1][1].set(xlabel="cameras")
    axes[0][0].legend()
    axes[1][0].legend()
    figure.suptitle("fleetsight bench scaling (per-frame cost of each stage)")
    figure.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return path


def bench_scaling(
    seconds: float = 8.0,
    warmup_s: float = 4.0,
    robots: Sequence[int] = ROBOTS,
    cameras: Sequence[int] = CAMERAS,
    json_path: Path | None = None,
    plot_path: Path | None = None,
    profile: str | None = None,
) -> dict[str, Any]:
    configs, skipped = scaling_configs(robots, cameras)
    if skipped:
        print(
            f"robots {', '.join(map(str, skipped))}: the arena places at most "
            f"{MAX_ARENA_ROBOTS} robots (motion.robots); not run"
        )
    rows = []
    for config in configs:
        rows.append(_row(run_config(config, seconds, warmup_s, profile=profile)))
        print(markdown_table(rows[-1:]).splitlines()[-1], flush=True)
    print()
    print(markdown_table(rows))
    document = {
        "profile": profile or "default",
        "rows": rows,
        "skipped_robots": skipped,
        "skipped_reason": f"the arena places at most {MAX_ARENA_ROBOTS} robots",
    }
    if plot_path is None and json_path is not None:
        plot_path = json_path.with_suffix(".png")
    if plot_path is not None:
        print(f"scaling plot: {plot(rows, plot_path)}")
    if json_path is not None:
        json_path.parent.mkdir(parents=True, exist_ok=True)
        json_path.write_text(json.dumps(document, indent=1) + "\n")
        print(f"wrote {json_path}")
    return document
