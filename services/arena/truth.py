"""Per-frame ground truth: poses, projected keypoints with visibility, 2D boxes.

Visibility is decided by exact segment tests against the same convex parts the renderer draws:
a keypoint is occluded when the segment from the camera centre to it passes through any part
(of any robot, its own included) before reaching it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from fleetsight.arena.camera import Camera
from fleetsight.arena.models import RobotModel

VISIBLE, OCCLUDED, OUTSIDE = 2, 1, 0  # COCO's v flags
_SURFACE_GAP_M = 0.002  # the segment stops this short of the keypoint, which lies on a surface
_PART_SHRINK_M = 0.0005  # grazing rays along a face that touches the keypoint do not occlude


@dataclass(frozen=True)
class SceneRobot:
    """A robot placed in the world: T_world_robot (4, 4); velocity (3,) vx, vy m/s and yaw rate
    rad/s."""

    robot_id: int
    model: RobotModel
    T_world_robot: np.ndarray
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))


@dataclass(frozen=True)
class RobotTruth:
    robot_id: int
    class_id: int
    class_name: str
    T_world_robot: np.ndarray  # (4, 4), metres
    T_camera_robot: np.ndarray  # (4, 4), metres, OpenCV camera frame
    keypoints_px: np.ndarray  # (22, 2) pixels; NaN behind the camera
    keypoints_depth: np.ndarray  # (22,) metres along the optical axis
    visibility: np.ndarray  # (22,) int8: 2 visible, 1 occluded but in the image, 0 outside
    bbox_xywh: np.ndarray | None  # (4,) pixels, mesh box clipped to the image; None if not in view

    @property
    def in_view(self) -> bool:
        return self.bbox_xywh is not None

    def to_dict(self) -> dict[str, Any]:
        return {
            "robot_id": self.robot_id,
            "class_id": self.class_id,
            "class_name": self.class_name,
            "T_world_robot": self.T_world_robot.tolist(),
            "T_camera_robot": self.T_camera_robot.tolist(),
            "keypoints_px": np.nan_to_num(self.keypoints_px, nan=-1.0).tolist(),
            "visibility": self.visibility.tolist(),
            "bbox_xywh": None if self.bbox_xywh is None else self.bbox_xywh.tolist(),
        }


@dataclass(frozen=True)
class FrameTruth:
    frame_index: int
    time_s: float
    camera: Camera
    robots: tuple[RobotTruth, ...]

    def in_view(self) -> tuple[RobotTruth, ...]:
        return tuple(r for r in self.robots if r.in_view)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: what the sim camera publishes on fleetsight/<camera>/groundtruth."""
        return {
            "frame_index": self.frame_index,
            "time_s": self.time_s,
            "camera": self.camera.to_dict(),
            "robots": [r.to_dict() for r in self.robots],
        }


def _world_planes(robots: Sequence[SceneRobot]) -> tuple[np.ndarray, np.ndarray]:
    """Every robot's part planes in the world, padded: normals (R, P, F, 3), offsets (R, P, F)."""
    most_parts = max(r.model.part_normals.shape[0] for r in robots)
    most_faces = max(r.model.part_normals.shape[1] for r in robots)
    normals = np.zeros((len(robots), most_parts, most_faces, 3))
    offsets = np.full((len(robots), most_parts, most_faces), -1.0)  # padding parts: never inside
    for k, robot in enumerate(robots):
        rotation, translation = robot.T_world_robot[:3, :3], robot.T_world_robot[:3, 3]
        parts, faces = robot.model.part_normals.shape[:2]
        rotated = robot.model.part_normals @ rotation.T
        normals[k, :parts, :faces] = rotated
        offsets[k, :parts, :faces] = robot.model.part_offsets + rotated @ translation
        # Pad faces inside real parts with a copy of face 0 (no extra constraint).
        normals[k, :parts, faces:] = rotated[:, :1]
        offsets[k, :parts, faces:] = offsets[k, :parts, :1]
    return normals, offsets


def segments_blocked(
    eye: np.ndarray, points: np.ndarray, robots: Sequence[SceneRobot]
) -> np.ndarray:
    """(K,) bool: does the segment eye -> points[k] (stopping 2 mm short) pass through any part?"""
    if len(points) == 0 or len(robots) == 0:
        return np.zeros(len(points), dtype=bool)
    direction = points - eye  # (K, 3)
    length = np.linalg.norm(direction, axis=1)
    t_end = 1.0 - _SURFACE_GAP_M / np.maximum(length, 1e-9)
    centres = np.array(
        [r.T_world_robot[:3, :3] @ r.model.bounding_centre + r.T_world_robot[:3, 3] for r in robots]
    )
    radii = np.array([r.model.bounding_radius for r in robots])
    # Broad phase: only robots whose bounding sphere the segment comes near.
    along = np.clip(
        np.einsum("kj,rkj->rk", direction, centres[:, None, :] - eye)
        / np.maximum(length**2, 1e-12),
        0.0,
        1.0,
    )
    nearest = eye + along[..., None] * direction[None]
    near = np.linalg.norm(nearest - centres[:, None, :], axis=2) < radii[:, None]  # (R, K)
    robot_index, point_index = np.nonzero(near)
    blocked = np.zeros(len(points), dtype=bool)
    if len(robot_index) == 0:
        return blocked
    normals, offsets = _world_planes(robots)
    n, d = normals[robot_index], offsets[robot_index] - _PART_SHRINK_M  # (Q, P, F, 3), (Q, P, F)
    q, parts, faces = d.shape
    rate = np.matmul(n.reshape(q, parts * faces, 3), direction[point_index][:, :, None]).reshape(
        q, parts, faces
    )
    slack = d - (n.reshape(-1, 3) @ eye).reshape(q, parts, faces)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = slack / rate
    t_enter = np.where(rate < 0, ratio, -np.inf).max(axis=2).clip(0.0, None)
    t_exit = np.minimum(np.where(rate > 0, ratio, np.inf).min(axis=2), t_end[point_index][:, None])
    never = ((rate == 0) & (slack < 0)).any(axis=2)
    hit = ((t_enter < t_exit) & ~never).any(axis=1)
    np.logical_or.at(blocked, point_index, hit)
    return blocked


def _bbox(pixels: np.ndarray, depth: np.ndarray, camera: Camera) -> np.ndarray | None:
    """Box (x, y, w, h) of projected mesh vertices (V, 2), clipped to the image; None if under a
    pixel."""
    pixels = pixels[depth > 0]
    if len(pixels) == 0:
        return None
    low = np.clip(pixels.min(axis=0), 0.0, [camera.width, camera.height])
    high = np.clip(pixels.max(axis=0), 0.0, [camera.width, camera.height])
    if np.any(high - low < 1.0):
        return None
    return np.array([low[0], low[1], high[0] - low[0], high[1] - low[1]])


def compute_truth(
    camera: Camera, robots: Sequence[SceneRobot], frame_index: int = 0, time_s: float = 0.0
) -> FrameTruth:
    """Ground truth for robots placed in front of `camera`."""
    if not robots:
        return FrameTruth(frame_index, float(time_s), camera, ())
    keypoints = [
        r.model.keypoints @ r.T_world_robot[:3, :3].T + r.T_world_robot[:3, 3] for r in robots
    ]
    vertices = [
        r.model.vertices @ r.T_world_robot[:3, :3].T + r.T_world_robot[:3, 3] for r in robots
    ]
    all_keypoints = np.concatenate(keypoints)
    pixels, depth = camera.project(np.concatenate([all_keypoints] + vertices))
    inside = camera.in_image(pixels[: len(all_keypoints)]) & (depth[: len(all_keypoints)] > 0)
    blocked = np.zeros(
        len(all_keypoints), dtype=bool
    )  # only keypoints in the image need the ray test
    blocked[inside] = segments_blocked(camera.centre_world, all_keypoints[inside], robots)
    flags = np.where(inside, np.where(blocked, OCCLUDED, VISIBLE), OUTSIDE).astype(np.int8)
    sizes = [len(k) for k in keypoints] + [len(v) for v in vertices]
    bounds = np.cumsum([0] + sizes)
    truths = []
    for k, robot in enumerate(robots):
        rows = slice(bounds[k], bounds[k + 1])
        mesh_rows = slice(bounds[len(robots) + k], bounds[len(robots) + k + 1])
        truths.append(
            RobotTruth(
                robot.robot_id,
                robot.model.class_id,
                robot.model.name,
                robot.T_world_robot.copy(),
                camera.T_camera_world @ robot.T_world_robot,
                pixels[rows].copy(),
                depth[rows].copy(),
                flags[rows].copy(),
                _bbox(pixels[mesh_rows], depth[mesh_rows], camera),
            )
        )
    return FrameTruth(frame_index, float(time_s), camera, tuple(truths))
