"""Randomised arena sequences for training (domain randomisation), rendered in a background process.

Each sequence draws a camera (height 0.5–2.5 m, tilt, yaw), 1–15 robots of all three types, motion
mode, floor texture, light and sensor effects, then renders a few frames spread over ~10 s. Arena
seeds come from the training range only (require_training_seed). Frames of one sequence share
robot identities, which the embedding's identity loss needs.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import queue
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from fleetsight.arena.seeds import EVALUATION_SEED_START, require_training_seed
from fleetsight.robots.registry import NUM_KEYPOINTS

from .settings import SCENE_MIXES

if TYPE_CHECKING:
    from fleetsight.arena.truth import RobotTruth


@dataclass(frozen=True)
class RenderedFrame:
    """One frame: image (H, W, 3) uint8 BGR and per in-view robot: boxes (M, 4) xyxy px, class ids
    (M,), robot ids (M,), keypoints (M, K, 2) px (NaN-free; 0 where outside), visibility (M, K) int8
    (2/1/0)."""

    image_bgr: np.ndarray
    boxes_xyxy: np.ndarray
    class_ids: np.ndarray
    robot_ids: np.ndarray
    keypoints_px: np.ndarray
    visibility: np.ndarray


@dataclass(frozen=True)
class RenderedSequence:
    arena_seed: int
    frames: list[RenderedFrame]


def boxes_xyxy(robots: Sequence[RobotTruth], dtype: type[np.floating[Any]]) -> np.ndarray:
    """(M, 4) x1, y1, x2, y2 px of robots in view (their bbox_xywh is set)."""
    boxes = np.zeros((len(robots), 4), dtype)
    for row, robot in enumerate(robots):
        if robot.bbox_xywh is None:
            raise ValueError(f"robot {robot.robot_id} is not in view: it has no box")
        x, y, w, h = robot.bbox_xywh
        boxes[row] = (x, y, x + w, y + h)
    return boxes


def _camera_height_m(rng: np.random.Generator, mix: str) -> float:
    if mix not in SCENE_MIXES:
        raise ValueError(f"unknown scene mix {mix!r}; known: {list(SCENE_MIXES)}")
    if mix == "close" and rng.random() < 0.5:
        return float(rng.uniform(0.4, 0.9))
    return float(rng.uniform(0.5, 2.5))


def random_arena_config(
    rng: np.random.Generator, arena_seed: int, class_names: list[str], mix: str = "default"
) -> dict[str, Any]:
    """An arena config dict with every randomisable aspect drawn from `rng` (camera heights by
    `mix`, SCENE_MIXES)."""
    robots = int(rng.integers(1, 16))
    low_light = rng.uniform(0.15, 0.5)
    return {
        "seed": require_training_seed(arena_seed),
        "motion": {
            "mode": str(rng.choice(["random", "mixed", "formation"], p=[0.5, 0.3, 0.2])),
            "robots": robots,
            "min_separation_m": float(rng.uniform(0.3, 0.5)),
        },
        "camera": {
            "height_m": _camera_height_m(rng, mix),
            "tilt_deg": float(rng.uniform(0.0, 35.0)),
            "yaw_deg": float(rng.uniform(0.0, 360.0)),
            "distortion": bool(rng.random() < 0.8),
        },
        "render": {
            "floor_style": "random",
            "lighting": {
                "elevation_deg": (25.0, 90.0),
                "ambient": (low_light, low_light + 0.3),
                "diffuse": (0.3, 0.8),
                "gain": (0.6, 1.4),
                "flicker_amplitude": (0.0, 0.2),
            },
            "effects": {
                "noise_sigma": (0.5, 7.0),
                "exposure_ms": (2.0, 25.0),
                "shadow_strength": (0.2, 0.7),
                "jpeg_quality": int(rng.integers(40, 95)) if rng.random() < 0.3 else None,
            },
        },
        "robot_types": [str(n) for n in rng.choice(class_names, size=robots)],
    }


def render_sequence(config: dict[str, Any], frame_indices: list[int]) -> RenderedSequence:
    from fleetsight.arena.scene import Arena  # the arena is only needed inside the renderer process

    arena = Arena.from_config(config)
    frames = []
    for index in frame_indices:
        image, _, truth = arena.render(index)
        robots = truth.in_view()
        boxes = boxes_xyxy(robots, np.float32)
        keypoints = np.array(
            [np.nan_to_num(r.keypoints_px, nan=0.0) for r in robots], dtype=np.float32
        )
        frames.append(
            RenderedFrame(
                image,
                boxes,
                np.array([r.class_id for r in robots], dtype=np.int64),
                np.array([r.robot_id for r in robots], dtype=np.int64),
                keypoints.reshape(len(robots), NUM_KEYPOINTS, 2),
                np.array([r.visibility for r in robots], dtype=np.int8).reshape(
                    len(robots), NUM_KEYPOINTS
                ),
            )
        )
    return RenderedSequence(int(config["seed"]), frames)


def _render_forever(
    seed: int,
    first_sequence: int,
    frames_per_sequence: int,
    class_names: list[str],
    output: mp.Queue[RenderedSequence],
    parent_pid: int,
    mix: str = "default",
) -> None:
    os.nice(9)  # frames are reused from a pool: the training step should win the CPU
    rng = np.random.default_rng([seed, first_sequence])
    counter = first_sequence
    while os.getppid() == parent_pid:  # a killed trainer must not leave its renderer running
        arena_seed = (seed * 7919 + counter) % EVALUATION_SEED_START
        config = random_arena_config(rng, arena_seed, class_names, mix)
        indices = sorted(int(i) for i in rng.choice(300, size=frames_per_sequence, replace=False))
        sequence = render_sequence(config, indices)
        while os.getppid() == parent_pid:
            try:
                output.put(sequence, timeout=5.0)
                break
            except queue.Full:
                continue
        counter += 1


class BackgroundRenderer:
    """A child process rendering sequences into a bounded queue, so rendering overlaps training."""

    def __init__(
        self,
        seed: int,
        first_sequence: int,
        frames_per_sequence: int,
        class_names: list[str],
        queue_size: int = 6,
        mix: str = "default",
    ) -> None:
        context = mp.get_context("spawn")
        self._queue: mp.Queue[RenderedSequence] = context.Queue(maxsize=queue_size)
        self._process = context.Process(
            target=_render_forever,
            args=(
                seed,
                first_sequence,
                frames_per_sequence,
                class_names,
                self._queue,
                os.getpid(),
                mix,
            ),
            daemon=True,
            name="detector-train-renderer",
        )
        self._process.start()

    def get(self, block: bool) -> RenderedSequence | None:
        try:
            return self._queue.get(block=block, timeout=120.0 if block else None)
        except queue.Empty:
            if not self._process.is_alive():
                raise RuntimeError(
                    f"the renderer process died (exit code {self._process.exitcode}); "
                    "see its traceback above"
                ) from None
            if block:
                raise RuntimeError("the renderer process produced nothing for 120 s") from None
            return None

    def close(self) -> None:
        self._process.terminate()
        self._process.join(timeout=5.0)
