"""The simulated arena as a camera: rendered frames, aligned depth, and the ground truth.

The truth goes out on fleetsight/<camera>/groundtruth for benchmarks and the dashboard; the
perception services never subscribe to it (a test checks).
"""

from __future__ import annotations

import time
from typing import Any, Literal

import numpy as np
from pydantic import Field, model_validator

from fleetsight.arena.camera import Camera
from fleetsight.arena.scene import Arena
from fleetsight.arena.settings import ArenaConfig
from fleetsight.arena.truth import FrameTruth
from fleetsight.common.calibration import CameraCalibration
from fleetsight.common.geometry import quaternion_from_rotation
from fleetsight.common.settings import StrictModel
from fleetsight.proto.messages import GroundTruthSet, RobotTruth, Transform

from .base import CapturedFrame, FrameSource


def demo_arena() -> ArenaConfig:
    """The demo's lab: 5 look-alike robots in a double-column formation whose leader drives a
    figure-eight, seen from 2 m (high enough that the formation stays in view), at 15 fps so the
    detector's CPU is not spent rendering frames it would skip."""
    return ArenaConfig(
        fps=15.0,
        camera={"height_m": 2.0},
        motion={
            "mode": "formation",
            "robots": 5,
            "formation": {"leader_path": "figure_eight", "path_scale": 0.5},
        },
    )


class SimSourceSettings(StrictModel):
    type: Literal["sim"] = "sim"
    arena: ArenaConfig = Field(
        default_factory=demo_arena, description="robots, camera, motion, rendering"
    )
    frames: int | None = Field(
        None, ge=1, description="stop (or loop) after this many; None: forever"
    )
    loop: bool = Field(False, description="with `frames`: start the sequence again")

    @property
    def fps(self) -> float:
        return self.arena.fps

    @model_validator(mode="before")
    @classmethod
    def _arena_over_the_demo(cls, data: Any) -> Any:
        """`arena: {seed: 3}` changes the demo scene's seed and keeps the rest of it."""
        if isinstance(data, dict) and isinstance(data.get("arena"), dict):
            data = {**data, "arena": _deep_merge(demo_arena().model_dump(), data["arena"])}
        return data


def _deep_merge(base: dict, override: dict) -> dict:
    merged = dict(base)
    for key, value in override.items():
        merged[key] = (
            _deep_merge(base[key], value)
            if isinstance(value, dict) and isinstance(base.get(key), dict)
            else value
        )
    return merged


class SimSource(FrameSource):
    def __init__(self, settings: SimSourceSettings, camera_id: str) -> None:
        self.settings = settings
        self.camera_id = camera_id
        self.arena = Arena(settings.arena)
        self._frame_index = 0

    def open(self) -> None:
        """Nothing to open: frames are rendered."""

    @property
    def fps(self) -> float:
        return self.settings.fps

    def read(self) -> CapturedFrame | None:
        frames = self.settings.frames
        if frames is not None and self._frame_index >= frames:
            if not self.settings.loop:
                return None
            self._frame_index = 0
        image, depth, truth = self.arena.render(self._frame_index)
        capture_ns = time.time_ns()
        self._frame_index += 1
        return CapturedFrame(
            image=image,
            capture_ns=capture_ns,
            depth_m=depth,
            truth=ground_truth_message(truth, self.camera_id, capture_ns),
        )


def calibration_of(camera: Camera) -> CameraCalibration:
    """The arena camera's exact calibration, as a lab's calibration file would give it."""
    K = camera.K
    return CameraCalibration(
        width=camera.width,
        height=camera.height,
        fx=float(K[0, 0]),
        fy=float(K[1, 1]),
        cx=float(K[0, 2]),
        cy=float(K[1, 2]),
        distortion=[float(d) for d in camera.dist],
        position_m=[float(v) for v in camera.T_world_camera[:3, 3]],
        rotation_xyzw=quaternion_from_rotation(camera.T_world_camera[:3, :3]),
    )


def ground_truth_message(truth: FrameTruth, camera_id: str, capture_ns: int) -> GroundTruthSet:
    """The wire form of a frame's truth; seq is the frame index."""
    robots = []
    for robot in truth.robots:
        pixels = np.nan_to_num(robot.keypoints_px, nan=-1.0)
        keypoints = [[float(x), float(y), float(v)] for (x, y), v in zip(pixels, robot.visibility)]
        box = None
        if robot.bbox_xywh is not None:
            x, y, w, h = (float(v) for v in robot.bbox_xywh)
            box = [x, y, x + w, y + h]
        robots.append(
            RobotTruth(
                robot_id=robot.robot_id,
                class_id=robot.class_id,
                class_name=robot.class_name,
                world=_transform(robot.T_world_robot),
                camera=_transform(robot.T_camera_robot),
                keypoints=keypoints,
                box_xyxy=box,
            )
        )
    return GroundTruthSet(
        camera_id=camera_id, seq=truth.frame_index, capture_ns=capture_ns, robots=robots
    )


def _transform(matrix: np.ndarray) -> Transform:
    return Transform(
        translation_m=[float(v) for v in matrix[:3, 3]],
        rotation_xyzw=quaternion_from_rotation(matrix[:3, :3]),
    )
