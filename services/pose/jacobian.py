"""Reprojection residuals of T_world_robot and their analytic Jacobian, in undistorted pixels.

The keypoints are undistorted once per detection (`UndistortedProblem.of`); afterwards a pose's
residuals are f_x (x/z - u), f_y (y/z - v) in the normalised image plane: pixels of an ideal
camera with the same focal lengths, which differ from the distorted image's pixels by the lens's
local magnification (under 3 % across a D435i-like image). What that buys: the Jacobian with
respect to the world-frame perturbation of covariance.py is closed-form, so a refinement step
costs a few small numpy products instead of 13 OpenCV projections (central differences).

Perturbation (tx, ty, tz, rx, ry, rz): t' = t + dt, R' = exp([dr]x) R (applied on the left, in the
world frame), so a robot point p moves by dX_world = dt - [R p]x dr.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .solvers.base import PnPProblem, padded_rows


@dataclass(frozen=True)
class UndistortedProblem:
    """object_points (N, 3) robot frame, m; normalised (N, 2) undistorted x/z, y/z of the detected
    pixels; focal (2,) f_x, f_y in pixels (the residuals' scale)."""

    object_points: np.ndarray
    normalised: np.ndarray
    focal: np.ndarray

    @classmethod
    def of(cls, problem: PnPProblem) -> UndistortedProblem:
        focal = np.array([problem.camera_matrix[0, 0], problem.camera_matrix[1, 1]])
        return cls(problem.object_points, problem.normalized_image_points(), focal)

    def __len__(self) -> int:
        return len(self.object_points)


@dataclass(frozen=True)
class StackedProblems:
    """B robots' undistorted problems padded to K rows: object_points (B, K, 3) m, normalised
    (B, K, 2), mask (B, K) bool (False: padding), focal (2,) pixels (one camera)."""

    object_points: np.ndarray
    normalised: np.ndarray
    mask: np.ndarray
    focal: np.ndarray

    @classmethod
    def of(cls, problems: list[UndistortedProblem]) -> StackedProblems:
        """Padding repeats a robot's first keypoint (solvers.base.padded_rows) with its mask off."""
        objects, mask = padded_rows([p.object_points for p in problems])
        normalised, _ = padded_rows([p.normalised for p in problems])
        return cls(objects, normalised, mask, problems[0].focal)

    def take(self, index: np.ndarray) -> StackedProblems:
        return StackedProblems(
            self.object_points[index], self.normalised[index], self.mask[index], self.focal
        )


def skew(vectors: np.ndarray) -> np.ndarray:
    """(N, 3, 3) cross-product matrices [v]x of (N, 3) vectors."""
    x, y, z = vectors[:, 0], vectors[:, 1], vectors[:, 2]
    zero = np.zeros_like(x)
    return np.stack(
        [
            np.stack([zero, -z, y], axis=1),
            np.stack([z, zero, -x], axis=1),
            np.stack([-y, x, zero], axis=1),
        ],
        axis=1,
    )


def camera_points(
    world_from_robot: np.ndarray, camera_from_world: np.ndarray, object_points: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """((N, 3) the robot points in the camera frame, (N, 3) R p: the points rotated into the world
    frame about the robot origin, which the rotation Jacobian needs)."""
    rotated = object_points @ world_from_robot[:3, :3].T
    world = rotated + world_from_robot[:3, 3]
    return world @ camera_from_world[:3, :3].T + camera_from_world[:3, 3], rotated


# d(x/z, y/z)/dX_camera = [[1, 0, -x/z], [0, 1, -y/z]] / z: its constant part, and the axis that
# x/z and y/z multiply.
_PROJECTION = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
_DEPTH_AXIS = np.array([0.0, 0.0, 1.0])
# a x b = a[NEXT] b[PREVIOUS] - a[PREVIOUS] b[NEXT], componentwise along the last axis.
_NEXT, _PREVIOUS = [1, 2, 0], [2, 0, 1]


def residuals_and_jacobian(
    world_from_robot: np.ndarray, camera_from_world: np.ndarray, problem: UndistortedProblem
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(N, 2) residuals (projected minus detected, undistorted pixels), (2N, 6) their Jacobian with
    respect to the world perturbation, (N,) camera-frame depths (m; <= 0: behind the camera).

    Written in the camera frame, where a world perturbation (dt, dr) moves a point at offset s
    from the robot's origin by M dt + (M dr) x s (M: the camera's rotation from the world): a row
    a of d(pixel)/dX_camera gives a M for dt and (s x a) M for dr, all points at once."""
    rotation = camera_from_world[:3, :3]
    offsets = problem.object_points @ (rotation @ world_from_robot[:3, :3]).T  # s, (N, 3) m
    points = offsets + (rotation @ world_from_robot[:3, 3] + camera_from_world[:3, 3])
    depth = points[:, 2]
    inverse = 1.0 / np.where(np.abs(depth) > 1e-9, depth, 1e-9)
    uv = points[:, :2] * inverse[:, None]
    residuals = (uv - problem.normalised) * problem.focal
    scale = problem.focal * inverse[:, None]  # (N, 2) f / z, pixels per metre
    rows = scale[:, :, None] * (_PROJECTION - uv[:, :, None] * _DEPTH_AXIS)  # (N, 2, 3)
    ahead = offsets[:, None, :]
    turns = ahead[..., _NEXT] * rows[..., _PREVIOUS] - ahead[..., _PREVIOUS] * rows[..., _NEXT]
    jacobian = np.concatenate([rows, turns], axis=2).reshape(-1, 3) @ rotation
    return residuals, jacobian.reshape(-1, 6), depth


def residuals_and_jacobian_many(
    world_from_robot: np.ndarray,
    camera_from_world: np.ndarray,
    object_points: np.ndarray,
    normalised: np.ndarray,
    focal: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """`residuals_and_jacobian` for B robots seen by one camera at once: (B, K, 2) residuals,
    (B, K, 2, 6) Jacobians, (B, K) depths (m). world_from_robot: (B, 4, 4); object_points:
    (B, K, 3) robot frame, m; normalised: (B, K, 2); focal: (2,) pixels. Robots with fewer
    keypoints are padded by the caller (the rows are masked there)."""
    rotation = camera_from_world[:3, :3]
    turned = rotation @ world_from_robot[:, :3, :3]  # (B, 3, 3) R_camera_robot
    offsets = object_points @ turned.transpose(0, 2, 1)  # s, (B, K, 3) m
    origin = world_from_robot[:, :3, 3] @ rotation.T + camera_from_world[:3, 3]  # (B, 3)
    points = offsets + origin[:, None, :]
    depth = points[..., 2]
    inverse = 1.0 / np.where(np.abs(depth) > 1e-9, depth, 1e-9)
    uv = points[..., :2] * inverse[..., None]
    residuals = (uv - normalised) * focal
    # residuals_and_jacobian's rows a (f/z (e_i - uv_i e_z)) and turns s x a, written out per
    # entry: a dozen (B, K) products cost less than its broadcasts and index shuffles here.
    across, down = focal[0] * inverse, focal[1] * inverse  # (B, K) f / z, pixels per metre
    u, v = uv[..., 0], uv[..., 1]
    sx, sy, sz = offsets[..., 0], offsets[..., 1], offsets[..., 2]
    cu, dv = across * u, down * v
    jacobian = np.empty((*depth.shape, 2, 6))  # camera axes: (d/dt, d/dr) per pixel coordinate
    jacobian[..., 0, 0] = across
    jacobian[..., 0, 1] = 0.0
    jacobian[..., 0, 2] = -cu
    jacobian[..., 0, 3] = -cu * sy
    jacobian[..., 0, 4] = across * sz + cu * sx
    jacobian[..., 0, 5] = -across * sy
    jacobian[..., 1, 0] = 0.0
    jacobian[..., 1, 1] = down
    jacobian[..., 1, 2] = -dv
    jacobian[..., 1, 3] = -(dv * sy + down * sz)
    jacobian[..., 1, 4] = dv * sx
    jacobian[..., 1, 5] = down * sx
    # One (B K 2 2, 3) x (3, 3) product takes both blocks to world axes.
    jacobian = jacobian.reshape(-1, 3) @ rotation
    return residuals, jacobian.reshape(*depth.shape, 2, 6), depth
