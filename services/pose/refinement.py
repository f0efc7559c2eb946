"""Joint refinement of T_world_robot with optional priors: the floor, and aligned depth.

Residuals, each divided by its standard deviation so they add up in one least-squares problem:
  * reprojection of every kept keypoint (pixels / keypoint_sigma_px);
  * ground plane (optional): the robot frame's z, roll and pitch in the world are ~0;
  * depth (optional): the camera-frame z of each visible keypoint against the aligned depth image
    sampled at its pixel, RealSense-like noise sigma = a + b z^2; samples with no depth (0, holes)
    or farther than a gate from the PnP prediction (background seen past an edge) are dropped.
Parameters are the world-frame perturbation of covariance.py. scipy's least_squares (Levenberg-
Marquardt, numerical Jacobian) does the work; its cost is part of `estimate`'s (docs/pose.md,
"Evaluation and benchmarks").
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from fleetsight.common.geometry import invert

from .covariance import perturbed
from .settings import DepthSettings, GroundPlaneSettings
from .solvers.base import CameraPose, PnPProblem, reprojection_residuals


@dataclass(frozen=True)
class DepthSamples:
    """object_points (M, 3) robot frame metres, measured camera-frame z (M,) metres."""

    object_points: np.ndarray
    depth_m: np.ndarray


def sample_depth(
    depth_image: np.ndarray,
    pixels: np.ndarray,
    object_points: np.ndarray,
    predicted_depth_m: np.ndarray,
    settings: DepthSettings,
) -> DepthSamples | None:
    """Depth at (M, 2) keypoint pixels of an (H, W) metres image, gated against (M,) predictions."""
    height, width = depth_image.shape[:2]
    columns = np.rint(pixels[:, 0]).astype(int)
    rows = np.rint(pixels[:, 1]).astype(int)
    inside = (columns >= 0) & (columns < width) & (rows >= 0) & (rows < height)
    measured = np.zeros(len(pixels))
    measured[inside] = depth_image[rows[inside], columns[inside]]
    usable = (
        inside
        & np.isfinite(measured)
        & (measured > 0)
        & (np.abs(measured - predicted_depth_m) < settings.gate_m)
    )
    if usable.sum() < settings.minimum_samples:
        return None
    return DepthSamples(object_points[usable], measured[usable])


class PoseRefiner:
    """Least-squares polish of T_world_robot under the priors that are switched on."""

    def __init__(
        self, keypoint_sigma_px: float, ground: GroundPlaneSettings, depth: DepthSettings
    ) -> None:
        self.keypoint_sigma_px = keypoint_sigma_px
        self.ground = ground
        self.depth = depth

    def ground_information(self) -> np.ndarray | None:
        """(6, 6) information the ground prior adds on (tz, rx, ry) (small angles: a near-level
        robot)."""
        if not self.ground.enabled:
            return None
        tilt = np.deg2rad(self.ground.tilt_sigma_deg)
        return np.diag([0.0, 0.0, self.ground.height_sigma_m**-2, tilt**-2, tilt**-2, 0.0])

    def with_priors(
        self,
        pose: CameraPose,
        problem: PnPProblem,
        world_from_camera: np.ndarray,
        depth_image: np.ndarray | None,
    ) -> np.ndarray:
        """(4, 4) T_world_robot of the camera-frame `pose`, refined under the ground-plane and
        depth priors when they apply; depth_image: (H, W) metres aligned with the colour image."""
        world_from_robot: np.ndarray = world_from_camera @ pose.matrix
        depth = None
        if depth_image is not None and self.depth.enabled:
            predicted = problem.object_points @ pose.rotation[2] + pose.translation[2]
            depth = sample_depth(
                np.asarray(depth_image),
                problem.image_points,
                problem.object_points,
                predicted,
                self.depth,
            )
        if depth is None and not self.ground.enabled:
            return world_from_robot
        return self.refine(world_from_robot, world_from_camera, problem, depth)

    def refine(
        self,
        world_from_robot: np.ndarray,
        world_from_camera: np.ndarray,
        problem: PnPProblem,
        depth: DepthSamples | None,
    ) -> np.ndarray:
        """(4, 4) refined T_world_robot."""
        camera_from_world = invert(world_from_camera)

        def residuals(delta: np.ndarray) -> np.ndarray:
            candidate = perturbed(world_from_robot, delta)
            camera_pose = CameraPose.from_matrix(camera_from_world @ candidate)
            parts = [
                reprojection_residuals(camera_pose, problem).reshape(-1) / self.keypoint_sigma_px
            ]
            if self.ground.enabled:
                parts.append(self._ground_residuals(candidate))
            if depth is not None:
                parts.append(self._depth_residuals(camera_pose, depth))
            return np.concatenate(parts)

        solution = least_squares(
            residuals, np.zeros(6), method="lm", x_scale=[0.01] * 3 + [0.02] * 3
        )
        return perturbed(world_from_robot, solution.x)

    def _ground_residuals(self, world_from_robot: np.ndarray) -> np.ndarray:
        up = world_from_robot[:3, 2]  # robot z axis in the world; level robot: (0, 0, 1)
        tilt_sigma = np.deg2rad(self.ground.tilt_sigma_deg)
        return np.array(
            [
                world_from_robot[2, 3] / self.ground.height_sigma_m,
                up[0] / tilt_sigma,
                up[1] / tilt_sigma,
            ]
        )

    def _depth_residuals(self, camera_pose: CameraPose, depth: DepthSamples) -> np.ndarray:
        predicted = depth.object_points @ camera_pose.rotation[2] + camera_pose.translation[2]
        sigma = self.depth.sigma_constant_m + self.depth.sigma_quadratic_per_m * depth.depth_m**2
        residuals: np.ndarray = (predicted - depth.depth_m) / sigma
        return residuals
