"""Builders shared by the DeepSORT scenario tests (a module, not conftest.py, so the tests import
it by a name no other test folder uses)."""

from __future__ import annotations

import numpy as np

from fleetsight.common.geometry import quaternion_from_yaw
from fleetsight.proto.messages import Pose, Transform
from fleetsight.tracker.deepsort.observation import Observation
from fleetsight.tracker.deepsort.tracker import DeepSortTracker


def box(cx: float, cy: float, width: float = 40.0, height: float = 100.0, **fields) -> Observation:
    """An image box centred at (cx, cy) pixels."""
    return Observation.from_box_xyxy(
        [cx - width / 2, cy - height / 2, cx + width / 2, cy + height / 2], **fields
    )


def robot(
    x: float, y: float, yaw: float = 0.0, class_id: int = 0, embedding=None, score: float = 0.9
) -> Observation:
    """A robot's pose on the floor at (x, y) metres heading yaw radians, seen 2 m away."""
    world = Transform(translation_m=[x, y, 0.0], rotation_xyzw=quaternion_from_yaw(yaw))
    camera = Transform(translation_m=[x, y, 2.0], rotation_xyzw=[0.0, 0.0, 0.0, 1.0])
    pose = Pose(
        detection_index=0,
        class_id=class_id,
        class_name=f"type{class_id}",
        score=score,
        camera=camera,
        world=world,
    )
    return Observation.from_pose(pose, embedding=embedding)


def run(
    tracker: DeepSortTracker, frames: list[list[Observation]], fps: float = 30.0, start: int = 0
):
    """Step through frames; returns each frame's StepResult."""
    return [tracker.step(start + i, (start + i) / fps, frame) for i, frame in enumerate(frames)]


def ids_near(result, point: np.ndarray, key: str = "box") -> int | None:
    """ID of the track updated this frame closest to point (image centre or floor x, y)."""
    best, best_distance = None, np.inf
    for track in result.tracks:
        if track.time_since_update != 0:
            continue
        if key == "box":
            x1, y1, x2, y2 = track.box_xyxy
            centre = np.array([(x1 + x2) / 2, (y1 + y2) / 2])
        else:
            centre = np.array(track.pose.translation_m[:2])
        distance = np.linalg.norm(centre - point)
        if distance < best_distance:
            best, best_distance = track.track_id, distance
    return best
