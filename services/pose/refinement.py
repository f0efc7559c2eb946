"""Joint refinement of T_world_robot with optional priors: the floor, and aligned depth.

Residuals, each divided by its standard deviation so they add up in one least-squares problem:
  * reprojection of every kept keypoint (pixels / keypoint_sigma_px);
  * ground plane (optional): the robot frame's z, roll and pitch in the world are ~0;
  * depth (optional): the camera-frame z of each visible keypoint against the aligned depth image
    sampled at its pixel, RealSense-like noise sigma = a + b z^2; samples with no depth (0, holes)
    or farther than a gate from the PnP prediction (background seen past an edge) are dropped.
Parameters are the world-frame perturbation of covariance.py. Levenberg-Marquardt on the analytic
Jacobian of jacobian.py (undistorted pixels) does the work in a few 6x6 solves; with
`robust_scale_px` set the keypoint residuals are Huber-weighted (iteratively reweighted least
squares), so one keypoint the detector put on the wrong part cannot out-vote the ground prior and
tilt the robot (docs/pose.md, "Flipped and turned solves").
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fleetsight.common.geometry import invert

from .covariance import perturbed
from .jacobian import UndistortedProblem, camera_points, residuals_and_jacobian, skew
from .settings import DepthSettings, GroundPlaneSettings
from .solvers.base import CameraPose, PnPProblem

_MAX_ITERATIONS = 30
_STEP_TOLERANCE = 1e-9  # metres / radians: far below any pose error that matters


def huber(distances: np.ndarray, scale: float | None) -> tuple[float, np.ndarray]:
    """(cost, (N,) IRLS weights) of (N,) residual norms in sigmas: 0.5 d^2 inside `scale`,
    scale (d - scale / 2) outside; None: plain least squares (weights 1)."""
    if scale is None:
        return 0.5 * float(distances @ distances), np.ones(len(distances))
    inside = distances <= scale
    cost = np.where(inside, 0.5 * distances**2, scale * (distances - 0.5 * scale))
    weights = np.where(inside, 1.0, scale / np.maximum(distances, 1e-12))
    return float(cost.sum()), weights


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
        self,
        keypoint_sigma_px: float,
        ground: GroundPlaneSettings,
        depth: DepthSettings,
        robust_scale_px: float | None = None,
    ) -> None:
        self.keypoint_sigma_px = keypoint_sigma_px
        self.robust_scale_px = robust_scale_px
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
        problem: PnPProblem | UndistortedProblem,
        depth: DepthSamples | None,
    ) -> np.ndarray:
        """(4, 4) refined T_world_robot: Levenberg-Marquardt on the analytic Jacobian
        (jacobian.py), keypoint residuals under a Huber loss (iteratively reweighted) when
        `robust_scale_px` is set."""
        undistorted = (
            problem if isinstance(problem, UndistortedProblem) else UndistortedProblem.of(problem)
        )
        camera_from_world = invert(world_from_camera)
        current = world_from_robot
        cost, system = self._system(current, camera_from_world, undistorted, depth)
        damping = 1e-3
        for _ in range(_MAX_ITERATIONS):
            information, gradient = system
            scale = np.diag(information).copy()
            step = -np.linalg.solve(
                information + damping * np.diag(np.maximum(scale, 1e-9)), gradient
            )
            candidate = perturbed(current, step)
            candidate_cost, candidate_system = self._system(
                candidate, camera_from_world, undistorted, depth
            )
            if candidate_cost < cost:
                converged = cost - candidate_cost < 1e-10 * max(cost, 1.0)
                current, cost, system = candidate, candidate_cost, candidate_system
                damping = max(damping / 10, 1e-7)
                if converged or np.max(np.abs(step)) < _STEP_TOLERANCE:
                    break
            else:
                damping *= 10
                if damping > 1e8:
                    break
        return current

    def _system(
        self,
        world_from_robot: np.ndarray,
        camera_from_world: np.ndarray,
        problem: UndistortedProblem,
        depth: DepthSamples | None,
    ) -> tuple[float, tuple[np.ndarray, np.ndarray]]:
        """(robust cost, (6, 6) curvature, (6,) gradient) of the stacked, sigma-divided residuals.

        A keypoint beyond the Huber scale costs linearly in its distance d: its curvature is
        (scale / d) across its residual and none along it. Giving it that (instead of IRLS's
        scale / d in both directions) makes the steps Newton steps of the same cost, which
        converge in a few iterations where IRLS crawls (same minimum, same gradient)."""
        residuals_px, jacobian, depths = residuals_and_jacobian(
            world_from_robot, camera_from_world, problem
        )
        if np.any(depths <= 0):
            return float("inf"), (np.eye(6), np.zeros(6))
        sigma = self.keypoint_sigma_px
        rows = residuals_px / sigma  # (N, 2)
        distances = np.sqrt((rows * rows).sum(axis=1))
        cost, weights = huber(
            distances, self.robust_scale_px / sigma if self.robust_scale_px else None
        )
        jacobian = jacobian / sigma  # (2N, 6)
        weighted = jacobian * np.repeat(weights, 2)[:, None]
        information = weighted.T @ jacobian
        gradient = weighted.T @ rows.reshape(-1)
        outside = weights < 1.0
        if outside.any():  # no curvature along an outside residual's direction
            pairs = jacobian.reshape(-1, 2, 6)[outside]
            unit = rows[outside] / distances[outside, None]
            along = pairs[:, 0] * unit[:, :1] + pairs[:, 1] * unit[:, 1:]  # (M, 6)
            information -= (along * weights[outside, None]).T @ along
        for part_rows, part_jacobian in self._prior_parts(
            world_from_robot, camera_from_world, depth
        ):
            cost += 0.5 * float(part_rows @ part_rows)
            information += part_jacobian.T @ part_jacobian
            gradient += part_jacobian.T @ part_rows
        return cost, (information, gradient)

    def _prior_parts(
        self,
        world_from_robot: np.ndarray,
        camera_from_world: np.ndarray,
        depth: DepthSamples | None,
    ) -> list[tuple[np.ndarray, np.ndarray]]:
        """The ground and depth priors' sigma-divided residuals and Jacobians."""
        parts = []
        if self.ground.enabled:
            parts.append(
                (self._ground_residuals(world_from_robot), self._ground_jacobian(world_from_robot))
            )
        if depth is not None:
            parts.append(self._depth_part(world_from_robot, camera_from_world, depth))
        return parts

    def _ground_jacobian(self, world_from_robot: np.ndarray) -> np.ndarray:
        """(3, 6): z moves with tz; the up axis u with the rotation as du = -[u]x dr, of which
        the rows for u's x and y are kept."""
        ux, uy, uz = (float(c) for c in world_from_robot[:3, 2])
        height = 1.0 / self.ground.height_sigma_m
        tilt = 1.0 / np.deg2rad(self.ground.tilt_sigma_deg)
        return np.array(
            [
                [0.0, 0.0, height, 0.0, 0.0, 0.0],
                [0.0, 0.0, 0.0, 0.0, uz * tilt, -uy * tilt],
                [0.0, 0.0, 0.0, -uz * tilt, 0.0, ux * tilt],
            ]
        )

    def _depth_part(
        self, world_from_robot: np.ndarray, camera_from_world: np.ndarray, depth: DepthSamples
    ) -> tuple[np.ndarray, np.ndarray]:
        points, rotated = camera_points(world_from_robot, camera_from_world, depth.object_points)
        sigma = self.depth.sigma_constant_m + self.depth.sigma_quadratic_per_m * depth.depth_m**2
        row = camera_from_world[2, :3]
        jacobian = np.concatenate(
            [np.tile(row, (len(points), 1)), -np.einsum("j,njk->nk", row, skew(rotated))], axis=1
        )
        return (points[:, 2] - depth.depth_m) / sigma, jacobian / sigma[:, None]

    def _ground_residuals(self, world_from_robot: np.ndarray) -> np.ndarray:
        """(3,) the robot's height and its up axis's world x and y, in sigmas (level: zeros)."""
        tilt = 1.0 / np.deg2rad(self.ground.tilt_sigma_deg)
        return np.array(
            [
                float(world_from_robot[2, 3]) / self.ground.height_sigma_m,
                float(world_from_robot[0, 2]) * tilt,
                float(world_from_robot[1, 2]) * tilt,
            ]
        )
