"""The simulated arena as a camera: rendered frames, aligned depth, and the ground truth.

The truth goes out on fleetsight/<camera>/groundtruth for benchmarks and the dashboard; the
perception services never subscribe to it (a test checks).
"""

from __future__ import annotations

import time

import numpy as np

from fleetsight.arena.scene import Arena
from fleetsight.arena.truth import FrameTruth
from fleetsight.common.geometry import quaternion_from_rotation
from fleetsight.proto.messages import GroundTruthSet, RobotTruth, Transform

from .base import CapturedFrame, FrameSource
from .settings import SimSourceSettings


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


def ground_truth_message(truth: FrameTruth, camera_id: str, capture_ns: int) -> GroundTruthSet:
    """The wire form of a frame's truth; seq is the frame index."""
    robots = []
    for robot in truth.robots:
        pixels = np.nan_to_num(robot.keypoints_px, nan=-1.0)
        keypoints = [
            [float(x), float(y), float(v)]
            for (x, y), v in zip(pixels, robot.visibility, strict=True)
        ]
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
