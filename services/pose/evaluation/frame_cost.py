"""`fleetsight bench pose`'s frame-cost rows (issue 16 item 4): PnP-FT's CPU per frame against the
number of robots in it, the frame solved together (`PnPFT.estimate_frame`, what the pose service
runs) and one detection at a time (`PnPFT.estimate`, what it ran before), in the same process.

Scenes: the system benches' (`bench e2e`'s recordings): robots roaming inside the view, camera
1.5 m up for up to 6 robots and 2.5 m up for more; true keypoints + 1 px noise with detector-like
failures planted (benchmark.DETECTOR_LIKE), training seeds. "track_like" priors stand in for the
tracker's last pose (the pose service's usual path): the robot's pose moved by 1 cm on the floor.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from fleetsight.arena.scene import Arena
from fleetsight.arena.seeds import require_training_seed
from fleetsight.common.calibration import CameraCalibration
from fleetsight.common.calibration_file import calibration_from_dict
from fleetsight.pose.pnp_ft import PnPFT
from fleetsight.proto.messages import Detection

from .sources import Corruption, TrueKeypointSource

DEFAULT_ROBOTS = (1, 5, 20)
_PRIOR_OFFSET_M = 0.01


@dataclass(frozen=True)
class Frame:
    """One camera frame's detections, the camera, and a track-like prior per detection."""

    detections: list[Detection]
    calibration: CameraCalibration
    priors: list[np.ndarray]


def scene(seed: int, robots: int) -> dict[str, Any]:
    """The system benches' arena scene for `robots` robots (fleetsight.bench.recordings)."""
    return {
        "seed": seed,
        "camera": {"height_m": 1.5 if robots <= 6 else 2.5},
        "motion": {"mode": "random", "robots": robots, "outside_margin_m": 0.0},
    }


def frames_with(
    robots: int, seeds: tuple[int, ...], frames: int, stride: int, corruption: Corruption
) -> list[Frame]:
    """Frames 0, stride, ... < frames of each training seed's scene."""
    rng = np.random.default_rng(0)
    result = []
    for seed in (require_training_seed(s) for s in seeds):
        source = TrueKeypointSource(1.0, corruption, seed=seed)
        arena = Arena.from_config(scene(seed, robots))
        calibration = calibration_from_dict(arena.camera.to_dict())
        for frame_index in range(0, frames, stride):
            sourced = source.detections(None, arena.truth(frame_index))
            detected = [s for s in sourced if s.detection is not None]
            priors = []
            for robot in detected:
                prior = np.array(robot.truth.T_world_robot, dtype=np.float64)
                prior[:2, 3] += rng.normal(0.0, _PRIOR_OFFSET_M, 2)
                priors.append(prior)
            result.append(
                Frame([s.detection for s in detected if s.detection], calibration, priors)
            )
    return result


def _cpu_ms_per_frame(frames: list[Frame], solve: Callable[[PnPFT, Frame], object]) -> float:
    estimator = PnPFT(seed=0)
    start = time.process_time()
    for frame in frames:
        solve(estimator, frame)
    return (time.process_time() - start) * 1000 / max(len(frames), 1)


def _together(prior: bool) -> Callable[[PnPFT, Frame], object]:
    return lambda estimator, frame: estimator.estimate_frame(
        frame.detections, frame.calibration, frame.priors if prior else None
    )


def _one_by_one(prior: bool) -> Callable[[PnPFT, Frame], object]:
    return lambda estimator, frame: [
        estimator.estimate(d, frame.calibration, p if prior else None, None, i)
        for i, (d, p) in enumerate(zip(frame.detections, frame.priors, strict=True))
    ]


def frame_cost_rows(
    seeds: tuple[int, ...],
    robot_counts: tuple[int, ...],
    frames: int,
    stride: int,
    corruption: Corruption,
    repeats: int = 3,
) -> list[dict[str, Any]]:
    """Per robot count and prior: CPU ms per frame and per robot, together and one by one (the
    median of `repeats` alternating runs of each after one warm-up run of each, so both see the
    same machine load)."""
    rows = []
    for robots in robot_counts:
        scenes = frames_with(robots, seeds, frames, stride, corruption)
        detections = sum(len(f.detections) for f in scenes)
        per_frame = detections / max(len(scenes), 1)
        for prior in (False, True):
            together, alone = [], []
            _cpu_ms_per_frame(scenes, _together(prior))  # warm-up: first calls, caches
            _cpu_ms_per_frame(scenes, _one_by_one(prior))
            for _ in range(repeats):
                together.append(_cpu_ms_per_frame(scenes, _together(prior)))
                alone.append(_cpu_ms_per_frame(scenes, _one_by_one(prior)))
            ms, ms_alone = float(np.median(together)), float(np.median(alone))
            rows.append(
                {
                    "solver": "sqpnp",
                    "ransac": False,
                    "keypoints": "frame_cost",
                    "prior": "track_like" if prior else "none",
                    "robots": robots,
                    "frames": len(scenes),
                    "detections_per_frame": per_frame,
                    "ms_per_frame": ms,
                    "ms_per_robot": ms / max(per_frame, 1e-9),
                    "ms_per_frame_one_by_one": ms_alone,
                    "ms_per_robot_one_by_one": ms_alone / max(per_frame, 1e-9),
                }
            )
    return rows
