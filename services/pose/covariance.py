"""A pose's 6x6 covariance from the reprojection Jacobian and residuals.

Parameters are a small perturbation of T_world_robot in the world frame, in the order the wire
contract gives (tx, ty, tz [m], rx, ry, rz [rad]): translation added, rotation applied on the left
(R' = exp([r]x) R). Covariance = (J^T J / s^2 + I_prior)^-1, with s^2 the residuals' variance per
coordinate (sum r^2 / (2N - 6)) but never below `noise_floor_px`^2: a handful of keypoints fitted
exactly would otherwise claim an impossibly certain pose. J is jacobian.py's analytic one in
undistorted pixels (`reprojection_jacobian`, central differences through the lens model, is kept
to check it against).
"""

from __future__ import annotations

import cv2
import numpy as np

from fleetsight.common.geometry import invert

from .jacobian import (
    StackedProblems,
    UndistortedProblem,
    residuals_and_jacobian,
    residuals_and_jacobian_many,
)
from .solvers.base import CameraPose, PnPProblem, reprojection_residuals

_STEP = 1e-6  # metres / radians: central differences, well above float64 round-off for pixels ~1e2


def perturbed(world_from_robot: np.ndarray, delta: np.ndarray) -> np.ndarray:
    """(4, 4) T_world_robot moved by (6,) delta = (tx, ty, tz, rx, ry, rz) in the world frame."""
    moved = world_from_robot.copy()
    moved[:3, :3] = (
        cv2.Rodrigues(np.asarray(delta[3:], dtype=np.float64).reshape(3, 1))[0]
        @ world_from_robot[:3, :3]
    )
    moved[:3, 3] = world_from_robot[:3, 3] + delta[:3]
    return moved


def reprojection_jacobian(
    world_from_robot: np.ndarray, world_from_camera: np.ndarray, problem: PnPProblem
) -> np.ndarray:
    """(2N, 6) d(residual px) / d(world perturbation), central differences."""
    camera_from_world = invert(world_from_camera)
    columns = []
    for axis in range(6):
        delta = np.zeros(6)
        delta[axis] = _STEP
        plus = CameraPose.from_matrix(camera_from_world @ perturbed(world_from_robot, delta))
        minus = CameraPose.from_matrix(camera_from_world @ perturbed(world_from_robot, -delta))
        difference = reprojection_residuals(plus, problem) - reprojection_residuals(minus, problem)
        columns.append(difference.reshape(-1) / (2 * _STEP))
    return np.column_stack(columns)


def residual_variance(residuals_px: np.ndarray, noise_floor_px: float) -> float:
    """Per-coordinate pixel variance s^2 from (N, 2) residuals with 6 pose parameters fitted."""
    values = np.asarray(residuals_px, dtype=np.float64).reshape(-1)
    degrees_of_freedom = len(values) - 6
    estimate = float(values @ values / degrees_of_freedom) if degrees_of_freedom > 0 else 0.0
    return max(estimate, noise_floor_px**2)


def pose_covariance(
    jacobian_px: np.ndarray,
    residuals_px: np.ndarray,
    noise_floor_px: float,
    prior_information: np.ndarray | None = None,
) -> np.ndarray:
    """(6, 6) covariance of (tx, ty, tz, rx, ry, rz) from a (2N, 6) Jacobian and (N, 2) residuals.

    prior_information: optional (6, 6) information (inverse covariance) of priors that were used
    in the fit (ground plane), added to the data's.
    """
    information = jacobian_px.T @ jacobian_px / residual_variance(residuals_px, noise_floor_px)
    if prior_information is not None:
        information = information + prior_information
    covariance = np.linalg.pinv(information, rcond=1e-12, hermitian=True)
    return (covariance + covariance.T) / 2


def world_pose_covariance(
    world_from_robot: np.ndarray,
    world_from_camera: np.ndarray,
    problem: PnPProblem,
    noise_floor_px: float,
    prior_information: np.ndarray | None = None,
) -> np.ndarray:
    """(6, 6) world-frame covariance of T_world_robot fitted to `problem`: the analytic Jacobian
    and residuals in undistorted pixels (jacobian.py; `reprojection_jacobian` is the distorted
    central-difference one, within the lens's few per cent of it)."""
    residuals, jacobian, _ = residuals_and_jacobian(
        world_from_robot, invert(world_from_camera), UndistortedProblem.of(problem)
    )
    return pose_covariance(jacobian, residuals, noise_floor_px, prior_information)


def world_pose_covariances(
    world_from_robot: np.ndarray,
    world_from_camera: np.ndarray,
    problems: list[UndistortedProblem],
    noise_floor_px: float,
    prior_information: np.ndarray | None = None,
) -> np.ndarray:
    """(B, 6, 6) `world_pose_covariance` of B robots seen by one camera, in one pass:
    (B, 4, 4) world_from_robot, each fitted to its problem (padded rows masked out)."""
    if len(problems) == 0:
        return np.empty((0, 6, 6))
    stacked = StackedProblems.of(problems)
    residuals, jacobian, _ = residuals_and_jacobian_many(
        world_from_robot,
        invert(world_from_camera),
        stacked.object_points,
        stacked.normalised,
        stacked.focal,
    )
    mask = stacked.mask
    residuals = residuals * mask[..., None]
    flat = (jacobian * mask[..., None, None]).reshape(len(problems), -1, 6)  # (B, 2K, 6)
    squares = (residuals * residuals).sum(axis=(1, 2))
    freedom = 2 * mask.sum(axis=1) - 6
    with np.errstate(divide="ignore", invalid="ignore"):
        variance = np.where(freedom > 0, squares / np.maximum(freedom, 1), 0.0)
    variance = np.maximum(variance, noise_floor_px**2)
    information = flat.transpose(0, 2, 1) @ flat / variance[:, None, None]
    if prior_information is not None:
        information = information + prior_information
    covariance = np.linalg.pinv(information, rcond=1e-12, hermitian=True)
    return (covariance + covariance.transpose(0, 2, 1)) / 2
