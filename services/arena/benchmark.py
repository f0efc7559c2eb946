"""Renderer throughput on one core: `benchmark_renderer()` -> [{"frame", "robots", "fps", ...}].

`fleetsight bench sim` writes {"runs": benchmark_renderer(...)}. OpenCV is held to one thread
while measuring, and robots roam inside the view (none wasted off-image); the camera is 1.5 m up
for up to 6 robots and 2.5 m up for more, so they fit on the floor it sees.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import cv2

from fleetsight.arena.scene import Arena
from fleetsight.arena.settings import PRESET_BY_FRAME, ArenaConfig


def _bench_config(frame: str, robots: int, seed: int) -> ArenaConfig:
    return ArenaConfig.model_validate(
        {
            "seed": seed,
            "camera": {"preset": PRESET_BY_FRAME[frame], "height_m": 1.5 if robots <= 6 else 2.5},
            "motion": {"mode": "random", "robots": robots, "outside_margin_m": 0.0},
        }
    )


def _measure(arena: Arena, seconds: float) -> dict[str, float]:
    arena.render(0)  # builds the floor and noise tables: setup, not throughput
    start, frames, render_s = time.perf_counter(), 0, 0.0
    while time.perf_counter() - start < seconds or frames < 5:
        frames += 1
        robots = arena.scene_robots(frames)
        tick = time.perf_counter()
        arena.renderer.render(robots, frames, arena.time_s(frames))
        render_s += time.perf_counter() - tick
        arena.truth(frames)
    total = time.perf_counter() - start
    return {"fps": frames / total, "render_only_fps": frames / render_s, "frames": frames}


def benchmark_renderer(
    frames: Sequence[str] = ("640x480", "1920x1080"),
    robots: Sequence[int] = (5, 20),
    seconds: float = 3.0,
    seed: int = 0,
) -> list[dict[str, Any]]:
    """fps of motion + image + ground truth per (frame size, robot count), one OpenCV thread.

    "fps" counts everything Arena.render does; "render_only_fps" the image alone.
    """
    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        runs = []
        for frame in frames:
            for count in robots:
                result = _measure(Arena(_bench_config(frame, count, seed)), seconds)
                runs.append(
                    {
                        "frame": frame,
                        "robots": count,
                        "fps": round(result["fps"], 1),
                        "render_only_fps": round(result["render_only_fps"], 1),
                        "frames": result["frames"],
                    }
                )
        return runs
    finally:
        cv2.setNumThreads(threads)


def main() -> None:
    import json

    print(json.dumps({"runs": benchmark_renderer()}, indent=1))


if __name__ == "__main__":
    main()
