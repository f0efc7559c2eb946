"""What every solver shares: the problem (2D-3D correspondences and intrinsics), a camera-frame
pose, and the reprojection error we compute ourselves rather than trusting a solver's report."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Protocol

import cv2
import numpy as np

from fleetsight.common.geometry import transform


@dataclass(frozen=True)
class PnPProblem:
    """Correspondences for one robot.

    object_points: (N, 3) keypoints in the robot frame, metres.
    image_points: (N, 2) their detected pixels (distorted, as the camera delivers them).
    camera_matrix: (3, 3) K, pixels. distortion: (5,) OpenCV k1, k2, p1, p2, k3.
    """

    object_points: np.ndarray
    image_points: np.ndarray
    camera_matrix: np.ndarray
    distortion: np.ndarray

    def __len__(self) -> int:
        return int(len(self.object_points))

    def subset(self, mask: np.ndarray) -> PnPProblem:
        """The same problem restricted to the correspondences where (N,) `mask` (bool or
        indices) holds."""
        return PnPProblem(
            self.object_points[mask], self.image_points[mask], self.camera_matrix, self.distortion
        )

    def normalized_image_points(self) -> np.ndarray:
        """(N, 2) undistorted normalised coordinates (x/z, y/z) of the image points (computed once
        per problem: the refinement, the covariance and the floor hypotheses all need them)."""
        return self._normalized

    @cached_property
    def _normalized(self) -> np.ndarray:
        criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 30, 1e-12)
        return cv2.undistortPoints(
            np.ascontiguousarray(self.image_points, dtype=np.float64).reshape(-1, 1, 2),
            self.camera_matrix,
            self.distortion,
            R=None,
            P=None,
            criteria=criteria,
        ).reshape(-1, 2)


@dataclass(frozen=True)
class CameraPose:
    """T_camera_robot: rotation (3, 3) and translation (3,) metres, OpenCV camera frame."""

    rotation: np.ndarray
    translation: np.ndarray

    @classmethod
    def from_rvec(cls, rvec: np.ndarray, tvec: np.ndarray) -> CameraPose:
        rvec = np.asarray(rvec, dtype=np.float64).reshape(3)
        rotation, _ = cv2.Rodrigues(rvec)
        pose = cls(rotation, np.asarray(tvec, dtype=np.float64).reshape(3))
        pose.__dict__["rvec"] = rvec  # what `rvec` would compute back, up to round-off
        return pose

    @classmethod
    def from_matrix(cls, matrix: np.ndarray) -> CameraPose:
        return cls(
            np.asarray(matrix[:3, :3], dtype=np.float64),
            np.asarray(matrix[:3, 3], dtype=np.float64),
        )

    @cached_property
    def rvec(self) -> np.ndarray:
        """(3,) Rodrigues vector, radians."""
        return cv2.Rodrigues(self.rotation)[0].reshape(3)

    @property
    def matrix(self) -> np.ndarray:
        """(4, 4) T_camera_robot."""
        return transform(self.rotation, self.translation)

    def is_finite(self) -> bool:
        return bool(np.isfinite(self.rotation).all() and np.isfinite(self.translation).all())


class Solver(Protocol):
    """A PnP method: candidates for T_camera_robot, best first; raises SolverFailed when it has
    none."""

    name: str
    minimum_points: int

    def solve(self, problem: PnPProblem, prior: CameraPose | None = None) -> list[CameraPose]: ...


def project(pose: CameraPose, problem: PnPProblem) -> np.ndarray:
    """(N, 2) pixels of the problem's object points at `pose`, distortion included."""
    pixels, _ = cv2.projectPoints(
        np.ascontiguousarray(problem.object_points, dtype=np.float64).reshape(-1, 1, 3),
        pose.rvec,
        pose.translation,
        problem.camera_matrix,
        problem.distortion,
    )
    return pixels.reshape(-1, 2)


def project_many(
    rotations: np.ndarray, translations: np.ndarray, problem: PnPProblem
) -> tuple[np.ndarray, np.ndarray]:
    """((H, N, 2) pixels of the problem's object points at H poses, distortion included, (H, N)
    camera-frame depths in metres): OpenCV's 5-coefficient model (k1, k2, p1, p2, k3), as
    cv2.projectPoints computes it, for many poses in one go. rotations: (H, 3, 3) R_camera_robot;
    translations: (H, 3) metres."""
    points = problem.object_points @ rotations.transpose(0, 2, 1) + translations[:, None, :]
    return _pixels(points, problem.camera_matrix, problem.distortion), points[..., 2]


def _pixels(points: np.ndarray, camera_matrix: np.ndarray, distortion: np.ndarray) -> np.ndarray:
    """(..., 2) pixels of (..., 3) camera-frame points through OpenCV's 5-coefficient lens model
    (k1, k2, p1, p2, k3), as cv2.projectPoints computes it."""
    depth = points[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        x, y = points[..., 0] / depth, points[..., 1] / depth
    k1, k2, p1, p2, k3 = np.resize(np.append(distortion, np.zeros(5))[:5], 5)
    r2 = x * x + y * y
    radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xy = 2 * x * y
    distorted_x = x * radial + p1 * xy + p2 * (r2 + 2 * x * x)
    distorted_y = y * radial + p1 * (r2 + 2 * y * y) + p2 * xy
    k = camera_matrix
    return np.stack(
        [k[0, 0] * distorted_x + k[0, 1] * distorted_y + k[0, 2], k[1, 1] * distorted_y + k[1, 2]],
        axis=-1,
    )


def padded_rows(arrays: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """((B, K, D) stack, (B, K) bool mask) of B (N_b, D) arrays padded to the longest, K rows.
    A padded row repeats the array's first row (a real point: in front of the camera, so a
    depth test over the stack holds) and is False in the mask, which every sum must apply."""
    count = max(len(rows) for rows in arrays)
    stacked = np.empty((len(arrays), count, arrays[0].shape[1]))
    mask = np.zeros((len(arrays), count), dtype=bool)
    for index, rows in enumerate(arrays):
        stacked[index, : len(rows)] = rows
        stacked[index, len(rows) :] = rows[0]
        mask[index, : len(rows)] = True
    return stacked, mask


def reprojection_rmse_many(
    camera_from_robot: np.ndarray,
    object_points: np.ndarray,
    image_points: np.ndarray,
    mask: np.ndarray,
    camera_matrix: np.ndarray,
    distortion: np.ndarray,
) -> np.ndarray:
    """(B,) `reprojection_rmse` of B robots seen by one camera: (B, 4, 4) T_camera_robot,
    (B, K, 3) object points (m) and (B, K, 2) detected pixels padded to K rows, (B, K) bool
    mask (False: padding). inf for a pose that is not finite or puts a point behind the
    camera. The lens model is cv2.projectPoints's in numpy (equal to it to ~1e-9 px)."""
    rotations, translations = camera_from_robot[:, :3, :3], camera_from_robot[:, :3, 3]
    points = object_points @ rotations.transpose(0, 2, 1) + translations[:, None, :]
    squares = ((_pixels(points, camera_matrix, distortion) - image_points) ** 2).sum(axis=2)
    with np.errstate(invalid="ignore"):
        rmse = np.sqrt(np.where(mask, squares, 0.0).sum(axis=1) / mask.sum(axis=1))
    finite = np.isfinite(camera_from_robot[:, :3, :]).all(axis=(1, 2))
    behind = ((points[..., 2] <= 0) & mask).any(axis=1)
    return np.where(finite & ~behind, rmse, np.inf)


def reprojection_residuals(pose: CameraPose, problem: PnPProblem) -> np.ndarray:
    """(N, 2) projected minus detected pixels."""
    residuals: np.ndarray = project(pose, problem) - problem.image_points
    return residuals


def reprojection_rmse(pose: CameraPose, problem: PnPProblem) -> float:
    """Root mean square of the per-point pixel distances; inf for a pose with points behind the
    camera."""
    if not pose.is_finite():
        return float("inf")
    depth = problem.object_points @ pose.rotation[2] + pose.translation[2]
    if np.any(depth <= 0):
        return float("inf")
    residuals = reprojection_residuals(pose, problem)
    return float(np.sqrt(np.mean(np.sum(residuals * residuals, axis=1))))


def is_planar(points: np.ndarray, relative_tolerance: float = 1e-3) -> bool:
    """Do (N, 3) points lie on one plane (smallest spread under tolerance x the largest)?"""
    centred = points - points.mean(axis=0)
    spread = np.linalg.svd(centred, compute_uv=False)
    return bool(spread[-1] <= relative_tolerance * max(spread[0], 1e-12))
