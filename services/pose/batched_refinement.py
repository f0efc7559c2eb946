"""The prior refinement (refinement.py) for every robot of a frame at once.

`PoseRefiner.refine` runs Levenberg-Marquardt for one robot: a handful of iterations, each a
dozen numpy calls on arrays of 22 rows, so numpy's per-call cost, not arithmetic, bounds it
(docs/pose.md, "Cost per robot"). Here the same iterations run for B robots in one set of array
calls: keypoints padded to the frame's largest count (padded rows masked out of every sum), one
damping factor and one stop test per robot, and a robot that has stopped leaves the active set
while the others go on. Each robot takes the steps it would take alone; the poses agree with
`PoseRefiner.refine` to round-off (tests/unit/pose/test_batched_frame.py).

Depth samples are per-robot lists of varying length: a refinement with depth stays on
`PoseRefiner.refine` (the caller's choice; the pose service passes no depth).
"""

from __future__ import annotations

import numpy as np

from fleetsight.common.geometry import invert

from .jacobian import StackedProblems, UndistortedProblem, residuals_and_jacobian_many
from .refinement import _MAX_ITERATIONS, _STEP_TOLERANCE, PoseRefiner


def rotation_exp(vectors: np.ndarray) -> np.ndarray:
    """(B, 3, 3) rotations exp([v]x) of (B, 3) rotation vectors, radians (Rodrigues' formula,
    cv2.Rodrigues's, for many at once)."""
    angle = np.sqrt((vectors * vectors).sum(axis=1))
    small = angle < 1e-12
    safe = np.where(small, 1.0, angle)
    sine = np.where(small, 1.0, np.sin(safe) / safe)  # sin(t)/t -> 1
    versine = np.where(small, 0.5, (1.0 - np.cos(safe)) / (safe * safe))  # (1-cos t)/t^2 -> 1/2
    x, y, z = vectors[:, 0], vectors[:, 1], vectors[:, 2]
    zero = np.zeros_like(x)
    cross = np.stack([zero, -z, y, z, zero, -x, -y, x, zero], axis=1).reshape(-1, 3, 3)
    return np.eye(3) + sine[:, None, None] * cross + versine[:, None, None] * (cross @ cross)


def perturbed_many(world_from_robot: np.ndarray, delta: np.ndarray) -> np.ndarray:
    """(B, 4, 4) the poses moved by (B, 6) world-frame (tx, ty, tz, rx, ry, rz): covariance.py's
    `perturbed` for many."""
    moved = world_from_robot.copy()
    moved[:, :3, :3] = rotation_exp(delta[:, 3:]) @ world_from_robot[:, :3, :3]
    moved[:, :3, 3] = world_from_robot[:, :3, 3] + delta[:, :3]
    return moved


class BatchedRefiner:
    """`PoseRefiner.refine` (no depth) for a frame's robots at once, under the same settings."""

    def __init__(self, refiner: PoseRefiner) -> None:
        self.refiner = refiner

    def refine(
        self,
        world_from_robot: np.ndarray,
        world_from_camera: np.ndarray,
        problems: list[UndistortedProblem],
    ) -> np.ndarray:
        """(B, 4, 4) refined T_world_robot of (B, 4, 4) starting poses, one camera."""
        if len(problems) == 0:
            return np.empty((0, 4, 4))
        stacked = StackedProblems.of(problems)
        camera_from_world = invert(world_from_camera)
        refined = np.array(world_from_robot, dtype=np.float64)
        # The state of the robots still iterating (index: their rows in `refined`).
        index = np.arange(len(problems))
        current = refined.copy()
        cost, information, gradient = self._systems(current, camera_from_world, stacked)
        damping = np.full(len(problems), 1e-3)
        for _ in range(_MAX_ITERATIONS):
            scale = np.maximum(np.diagonal(information, axis1=1, axis2=2), 1e-9)
            damped = information + (damping[:, None] * scale)[..., None] * _EYE
            step = -np.linalg.solve(damped, gradient[..., None])[..., 0]
            candidate = perturbed_many(current, step)
            candidate_cost, candidate_information, candidate_gradient = self._systems(
                candidate, camera_from_world, stacked
            )
            better = candidate_cost < cost
            # converged: the cost fell by under 1e-10 of itself, or the step was negligible;
            # given up: a rejected step raised the damping past 1e8
            with np.errstate(invalid="ignore"):  # inf - inf where both are behind the camera
                fell = cost - candidate_cost < 1e-10 * np.maximum(cost, 1.0)
            done = np.where(
                better, fell | (np.abs(step).max(axis=1) < _STEP_TOLERANCE), damping * 10 > 1e8
            )
            current = np.where(better[:, None, None], candidate, current)
            cost = np.where(better, candidate_cost, cost)
            information = np.where(better[:, None, None], candidate_information, information)
            gradient = np.where(better[:, None], candidate_gradient, gradient)
            damping = np.where(better, np.maximum(damping / 10, 1e-7), damping * 10)
            if done.any():
                refined[index[done]] = current[done]
                going = ~done
                if not going.any():
                    return refined
                index, current, cost = index[going], current[going], cost[going]
                information, gradient, damping = information[going], gradient[going], damping[going]
                stacked = stacked.take(going)
        refined[index] = current
        return refined

    def _systems(
        self, world_from_robot: np.ndarray, camera_from_world: np.ndarray, stacked: StackedProblems
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """((B,) robust costs, (B, 6, 6) curvatures, (B, 6) gradients): PoseRefiner._system for
        each robot (cost inf, curvature I and gradient 0 for one with a keypoint behind the
        camera), padded rows contributing nothing."""
        residuals_px, jacobian, depths = residuals_and_jacobian_many(
            world_from_robot,
            camera_from_world,
            stacked.object_points,
            stacked.normalised,
            stacked.focal,
        )
        count = len(depths)
        row_scale = stacked.mask[..., None] / self.refiner.keypoint_sigma_px  # (B, K, 1)
        rows = residuals_px * row_scale  # (B, K, 2) sigmas, 0 on padding
        jacobian = jacobian * row_scale[..., None]  # (B, K, 2, 6)
        squares = (rows * rows).sum(axis=2)
        distances = np.sqrt(squares)
        robust = self.refiner.robust_scale_px
        limit = np.inf if not robust else robust / self.refiner.keypoint_sigma_px
        inside = distances <= limit
        flat = jacobian.reshape(count, -1, 6)  # (B, 2K, 6)
        if inside.all():
            cost = 0.5 * squares.sum(axis=1)
            transposed = flat.transpose(0, 2, 1)
            information = transposed @ flat
            gradient = (transposed @ rows.reshape(count, -1, 1))[..., 0]
        else:
            # Huber: weight limit / d outside, and no curvature along an outside residual's
            # direction: its curvature is weight x (its perpendicular row)^2 alone.
            outside_distance = np.where(inside, 1.0, distances)
            weights = np.where(inside, 1.0, limit / outside_distance)
            cost = np.where(inside, 0.5 * squares, limit * (distances - 0.5 * limit)).sum(axis=1)
            unit = rows / outside_distance[..., None]
            across = (jacobian[:, :, 1] * unit[..., :1] - jacobian[:, :, 0] * unit[..., 1:]) * (
                np.sqrt(weights)[..., None]
            )
            curved = np.where(
                inside[..., None, None], jacobian, np.stack([across, 0 * across], axis=2)
            ).reshape(count, -1, 6)
            information = curved.transpose(0, 2, 1) @ curved
            gradient = (
                flat.transpose(0, 2, 1) @ (rows * weights[..., None]).reshape(count, -1, 1)
            )[..., 0]
        if self.refiner.ground.enabled:
            part_rows, part_jacobian = self._ground_parts(world_from_robot)
            cost += 0.5 * (part_rows * part_rows).sum(axis=1)
            transposed = part_jacobian.transpose(0, 2, 1)
            information += transposed @ part_jacobian
            gradient += (transposed @ part_rows[..., None])[..., 0]
        behind = ((depths <= 0) & stacked.mask).any(axis=1)
        if behind.any():
            cost[behind] = np.inf
            information[behind] = np.eye(6)
            gradient[behind] = 0.0
        return cost, information, gradient

    def _ground_parts(self, world_from_robot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """((B, 3) residuals, (B, 3, 6) Jacobians) of the ground prior: PoseRefiner's
        `_ground_residuals` and `_ground_jacobian` for many."""
        ground = self.refiner.ground
        height = 1.0 / ground.height_sigma_m
        tilt = 1.0 / np.deg2rad(ground.tilt_sigma_deg)
        up = world_from_robot[:, :3, 2] * tilt
        rows = np.empty((len(up), 3))
        rows[:, 0] = world_from_robot[:, 2, 3] * height
        rows[:, 1:] = up[:, :2]
        jacobian = np.zeros((len(up), 3, 6))
        jacobian[:, 0, 2] = height
        jacobian[:, 1, 4] = up[:, 2]
        jacobian[:, 1, 5] = -up[:, 1]
        jacobian[:, 2, 3] = -up[:, 2]
        jacobian[:, 2, 5] = up[:, 0]
        return rows, jacobian


_EYE = np.eye(6)
