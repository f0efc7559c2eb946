"""The simple pose solver: robots on the floor, seen by a calibrated camera.

This is the foundation's stand-in for PnP-FT. A robot's top plate lies at a known height, so the
ray through the plate's centre (where its image diagonals cross) meets that plane at the robot's
position, and the plate's front and rear edges, found on the same plane, give its heading. Roll
and pitch are zero by assumption (flag `ground_plane_prior`). The model's keypoints are then
projected back at the solved pose and compared with the detected ones: that reprojection RMSE is
checked here, never taken on trust.
"""

from __future__ import annotations

import math

import numpy as np

from fleetsight.common.calibration import CameraCalibration
from fleetsight.common.geometry import (
    invert,
    planar_pose,
    quaternion_from_rotation,
    simple_robot_keypoints,
)
from fleetsight.common.pinhole import world_from_camera
from fleetsight.common.projection import pixels_to_plane, project
from fleetsight.common.simple_robot import SimpleRobotModel
from fleetsight.proto.messages import Detection, Pose, PoseFailure, Transform

from .settings import PlanarSolverSettings


class PlanarSolver:
    def __init__(
        self,
        settings: PlanarSolverSettings,
        calibration: CameraCalibration,
        robot: SimpleRobotModel,
    ) -> None:
        self.settings = settings
        self.calibration = calibration
        self.robot = robot
        self._camera_from_world = invert(world_from_camera(calibration))
        self._model_keypoints = simple_robot_keypoints(robot)

    def solve(self, index: int, detection: Detection) -> Pose | PoseFailure:
        keypoints = np.asarray(detection.keypoints, dtype=float).reshape(-1, 3)
        if len(keypoints) != len(self._model_keypoints):
            return PoseFailure(
                detection_index=index,
                reason=f"expected {len(self._model_keypoints)} keypoints, got {len(keypoints)}",
            )
        if np.any(keypoints[:, 2] < self.settings.keypoint_confidence_threshold):
            return PoseFailure(detection_index=index, reason="few_keypoints")
        world_from_robot = self._planar_pose(keypoints[:, :2])
        if world_from_robot is None:
            return PoseFailure(detection_index=index, reason="ray misses the floor plane")
        residual = self._reprojection_rmse(world_from_robot, keypoints[:, :2])
        if residual > self.settings.max_residual_px:
            return PoseFailure(
                detection_index=index, reason=f"reprojection error {residual:.1f} px"
            )
        flags = ["ground_plane_prior"]
        if residual > self.settings.high_residual_px:
            flags.append("high_residual")
        return Pose(
            detection_index=index,
            class_id=detection.class_id,
            class_name=detection.class_name,
            score=detection.score,
            camera=_as_transform(self._camera_from_world @ world_from_robot),
            world=_as_transform(world_from_robot),
            reprojection_error_px=residual,
            keypoints_used=len(keypoints),
            flags=flags,
        )

    def _planar_pose(self, pixels: np.ndarray) -> np.ndarray | None:
        """(4, 4) T_world_robot from (5, 2) keypoint pixels, or None.

        Position: the plate's centre. Heading: from the rear edge's middle to the front edge's
        middle (a 0.3 m lever); the marker only chose which edge is the front.
        """
        centre_pixel = _diagonal_crossing(pixels[1:5])
        plate = pixels_to_plane(
            self.calibration, np.vstack([centre_pixel, pixels[1:5]]), self.robot.height_m
        )
        if np.isnan(plate).any():
            return None
        centre, front_left, front_right, rear_right, rear_left = plate
        heading = (front_left + front_right - rear_right - rear_left) / 2
        yaw = math.atan2(heading[1], heading[0])
        return planar_pose(float(centre[0]), float(centre[1]), yaw)

    def _reprojection_rmse(self, world_from_robot: np.ndarray, pixels: np.ndarray) -> float:
        model = np.column_stack([self._model_keypoints, np.ones(len(self._model_keypoints))])
        projected = project(self.calibration, (model @ world_from_robot.T)[:, :3])
        return float(np.sqrt(np.mean(np.sum((projected - pixels) ** 2, axis=1))))


class PlanarSolvers:
    """One PlanarSolver per camera, rebuilt when its calibration changes (a reloaded calibration
    file is a new object)."""

    def __init__(self, settings: PlanarSolverSettings, robot: SimpleRobotModel) -> None:
        self.settings = settings
        self.robot = robot
        self._by_camera: dict[str, PlanarSolver] = {}

    def solve(
        self, index: int, detection: Detection, camera_id: str, calibration: CameraCalibration
    ) -> Pose | PoseFailure:
        solver = self._by_camera.get(camera_id)
        if solver is None or solver.calibration is not calibration:
            solver = PlanarSolver(self.settings, calibration, self.robot)
            self._by_camera[camera_id] = solver
        return solver.solve(index, detection)


def _diagonal_crossing(corners: np.ndarray) -> np.ndarray:
    """(2,) image point where the diagonals of a quadrilateral's (4, 2) corners cross.

    Perspective maps the plate's centre to this point exactly; the corners' mean it does not.
    """
    a, b, c, d = np.column_stack([corners, np.ones(4)])
    crossing = np.cross(np.cross(a, c), np.cross(b, d))
    centre: np.ndarray = (
        corners.mean(axis=0) if abs(crossing[2]) < 1e-12 else crossing[:2] / crossing[2]
    )
    return centre


def _as_transform(matrix: np.ndarray) -> Transform:
    return Transform(
        translation_m=[float(v) for v in matrix[:3, 3]],
        rotation_xyzw=quaternion_from_rotation(matrix[:3, :3]),
    )
