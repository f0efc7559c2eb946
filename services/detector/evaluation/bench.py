"""`fleetsight bench detector`: milliseconds per camera frame, pre- and post-processing included.

A run times `Detector.detect([frame])` (letterbox, forward, decode, Soft-NMS, inverse mapping, and
the keypoint refiner on every detected robot where it runs) on one arena frame per camera size
(640×480 and 1920×1080, evaluation seed 10000, 5 robots), after warm-up, and reports the median and
90th percentile over the timed calls (at most --iterations, stopping early once --seconds of timed
calls have passed, so a slow model on a loaded host does not hold the bench for minutes).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from fleetsight.arena.scene import Arena
from fleetsight.arena.seeds import require_evaluation_seed
from fleetsight.arena.settings import PRESET_BY_FRAME

from ..backends.detector import Detector

BENCH_SEED = 10000
MIN_ITERATIONS = 10  # fewer makes the p90 meaningless


@dataclass(frozen=True)
class BenchRun:
    model: str
    backend: str
    model_format: str
    frame: str
    input: str
    threads: int
    median_ms: float
    p90_ms: float
    iterations: int
    refiner: bool = False
    detections: int = 0

    def to_dict(self) -> dict[str, object]:
        return {
            "model": self.model,
            "backend": self.backend,
            "format": self.model_format,
            "frame": self.frame,
            "input": self.input,
            "threads": self.threads,
            "median_ms": self.median_ms,
            "p90_ms": self.p90_ms,
            "iterations": self.iterations,
            "refiner": self.refiner,
            "detections": self.detections,
        }


@dataclass(frozen=True)
class BenchTiming:
    """Per run: at most `iterations` timed calls after `warmup` untimed ones, stopping early (after
    at least MIN_ITERATIONS) once `budget_s` seconds of timed calls have passed."""

    iterations: int
    warmup: int
    budget_s: float = float("inf")


def bench_frames(seed: int = BENCH_SEED) -> dict[str, np.ndarray]:
    """One rendered BGR frame per camera size name ("640x480", "1920x1080")."""
    frames = {}
    for name, preset in PRESET_BY_FRAME.items():
        arena = Arena.from_config(
            {"seed": require_evaluation_seed(seed), "camera": {"preset": preset}}
        )
        frames[name] = arena.render(0)[0]
    return frames


def time_detector(
    detector: Detector,
    frame_bgr: np.ndarray,
    iterations: int,
    warmup: int,
    budget_s: float = float("inf"),
    clock: Callable[[], float] = time.perf_counter,
) -> np.ndarray:
    """Wall-clock milliseconds of detect([frame]) after `warmup` untimed calls: `iterations` calls,
    or fewer (at least MIN_ITERATIONS) once `budget_s` seconds of timed calls have passed."""
    if iterations < 1:
        raise ValueError(f"iterations must be >= 1, got {iterations}")
    for _ in range(warmup):
        detector.detect([frame_bgr])
    timings: list[float] = []
    spent = 0.0
    while len(timings) < iterations and (
        spent < budget_s or len(timings) < min(MIN_ITERATIONS, iterations)
    ):
        start = clock()
        detector.detect([frame_bgr])
        elapsed = clock() - start
        timings.append(elapsed * 1000.0)
        spent += elapsed
    return np.array(timings)


def bench_run(
    model: str,
    detector: Detector,
    frame_name: str,
    frame_bgr: np.ndarray,
    threads: int,
    timing: BenchTiming,
) -> BenchRun:
    """One row of the bench: `detector` timed on one frame (`threads` is reported, not set)."""
    timings = time_detector(detector, frame_bgr, timing.iterations, timing.warmup, timing.budget_s)
    height, width = detector.backend.input_size
    # Ultralytics files run on ONNX Runtime too.
    runtime = "torch" if detector.backend.name == "torch" else "onnx"
    model_format = "ultralytics" if detector.backend.name == "ultralytics_onnx" else "fleetsight"
    detections = len(detector.detect([frame_bgr])[0])  # how many robots the refiner's time covers
    return BenchRun(
        model,
        runtime,
        model_format,
        frame_name,
        f"{width}x{height}",
        threads,
        float(np.median(timings)),
        float(np.percentile(timings, 90)),
        len(timings),
        detector.refiner is not None,
        detections,
    )


def markdown_table(runs: list[BenchRun]) -> str:
    lines = [
        "| model | backend | format | frame | input (W×H) | threads | refiner (robots) | median ms "
        "| p90 ms |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    lines += [
        f"| {r.model} | {r.backend} | {r.model_format} | {r.frame} | {r.input} | {r.threads} | "
        f"{'yes' if r.refiner else 'no'} ({r.detections}) | {r.median_ms:.1f} | {r.p90_ms:.1f} |"
        for r in runs
    ]
    return "\n".join(lines)
