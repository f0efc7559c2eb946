"""Small rigid-body helpers shared by the camera model and the pose and tracker stages.

Conventions: 4x4 homogeneous transforms ``T_parent_child`` map child coordinates to parent ones;
quaternions are (x, y, z, w); angles are radians.
"""

from __future__ import annotations

import math

import numpy as np

from .simple_robot import SimpleRobotModel


def quaternion_from_yaw(yaw: float) -> list[float]:
    """(x, y, z, w) of a rotation by ``yaw`` radians about +Z."""
    return [0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)]


def yaw_from_quaternion(q: list[float] | np.ndarray) -> float:
    """Heading about +Z of an (x, y, z, w) quaternion (its ZYX yaw), radians."""
    x, y, z, w = q
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def rotation_from_quaternion(q: list[float] | np.ndarray) -> np.ndarray:
    """(3, 3) rotation matrix of a unit (x, y, z, w) quaternion."""
    x, y, z, w = np.asarray(q, dtype=float) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def quaternion_from_rotation(rotation: np.ndarray) -> list[float]:
    """Unit (x, y, z, w) quaternion of a (3, 3) rotation matrix, with w >= 0."""
    m = np.asarray(rotation, dtype=float)
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    if trace > 0:
        s = 2.0 * math.sqrt(trace + 1.0)
        q = [(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, s / 4]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = [s / 4, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s]
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = [(m[0, 1] + m[1, 0]) / s, s / 4, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s]
    else:
        s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = [(m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, s / 4, (m[1, 0] - m[0, 1]) / s]
    q_array = np.asarray(q) / np.linalg.norm(q)
    if q_array[3] < 0:
        q_array = -q_array
    return [float(c) for c in q_array]


def transform(rotation: np.ndarray, translation: np.ndarray | list[float]) -> np.ndarray:
    """(4, 4) homogeneous transform from a (3, 3) rotation and a (3,) translation."""
    matrix = np.eye(4)
    matrix[:3, :3] = rotation
    matrix[:3, 3] = translation
    return matrix


def invert(matrix: np.ndarray) -> np.ndarray:
    """Inverse of a (4, 4) rigid transform, without a general matrix inverse."""
    rotation = matrix[:3, :3]
    return transform(rotation.T, -rotation.T @ matrix[:3, 3])


def planar_pose(x: float, y: float, yaw: float) -> np.ndarray:
    """(4, 4) pose of a body on the floor (z = 0) at (x, y) metres heading ``yaw`` radians."""
    c, s = math.cos(yaw), math.sin(yaw)
    return transform(np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]), [x, y, 0.0])


def wrap_angle(angle: float) -> float:
    """The same angle in [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def simple_robot_keypoints(robot: SimpleRobotModel) -> np.ndarray:
    """(5, 3) keypoints in the robot frame, metres, in SIMPLE_KEYPOINT_NAMES order."""
    half_length, half_width, top = robot.length_m / 2, robot.width_m / 2, robot.height_m
    return np.array(
        [
            [robot.marker_offset_m, 0.0, top],
            [half_length, half_width, top],
            [half_length, -half_width, top],
            [-half_length, -half_width, top],
            [-half_length, half_width, top],
        ]
    )
