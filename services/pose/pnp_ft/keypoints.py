"""Step 1 of PnP-FT: K2D, the detector's keypoints of one detection, checked, and their response S.

A detection whose calibration is missing, whose class the registry does not know or whose
keypoints are malformed gets no pose (NoPose with the reason); a keypoint outside the image is
kept but gets S = 0, so it neither enters the solve nor vouches for its neighbours.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from fleetsight.common.calibration import CameraCalibration
from fleetsight.common.pinhole import camera_matrix
from fleetsight.proto.messages import Detection
from fleetsight.robots.registry import RobotRegistry, RobotType

from ..errors import NoPose
from ..solvers import PnPProblem


@dataclass(frozen=True)
class DetectedKeypoints:
    """One detection's keypoints, every one of its robot type's K.

    problem: the K 2D-3D correspondences (detected pixels, model keypoints in the robot frame, m).
    response: (K,) S(k), the detector's confidence in [0, 1], 0 outside the image.
    """

    robot: RobotType
    problem: PnPProblem
    response: np.ndarray


def require_calibration(calibration: CameraCalibration | None) -> CameraCalibration:
    if calibration is None:
        raise NoPose(
            "no_calibration", "no calibration for this camera (missing or unreadable file)"
        )
    return calibration


def read_keypoints(
    detection: Detection,
    calibration: CameraCalibration,
    registry: RobotRegistry,
    model_points: Callable[[RobotType], np.ndarray] | None = None,
    intrinsics: tuple[np.ndarray, np.ndarray] | None = None,
) -> DetectedKeypoints:
    """The detection's keypoints as a PnP problem over its robot type's model, with S.

    model_points: the robot type's (K, 3) model keypoints, m (default: built anew each call);
    intrinsics: the calibration's (3, 3) K and (5,) distortion, if the caller keeps them."""
    robot = _robot_type(registry, detection)
    keypoints = _keypoint_rows(detection, robot)
    matrix, distortion = (
        intrinsics
        if intrinsics is not None
        else (camera_matrix(calibration), np.asarray(calibration.distortion, dtype=np.float64))
    )
    problem = PnPProblem(
        robot.keypoints_xyz() if model_points is None else model_points(robot),
        keypoints[:, :2],
        matrix,
        distortion,
    )
    return DetectedKeypoints(robot, problem, _detector_response(keypoints, calibration))


def _robot_type(registry: RobotRegistry, detection: Detection) -> RobotType:
    try:
        return registry.by_class_id(detection.class_id)
    except KeyError:
        raise NoPose(
            "unknown_class", f"class id {detection.class_id} is not in the robot registry"
        ) from None


def _keypoint_rows(detection: Detection, robot: RobotType) -> np.ndarray:
    """(K, 3) x_px, y_px, confidence, refused when non-finite or of the wrong count."""
    try:
        keypoints = np.asarray(detection.keypoints, dtype=np.float64).reshape(-1, 3)
    except (TypeError, ValueError):
        raise NoPose("invalid_keypoints", "keypoints are not rows of [x, y, confidence]") from None
    expected = len(robot.keypoints)
    if len(keypoints) != expected:
        raise NoPose(
            "keypoint_count",
            f"{robot.name} has {expected} keypoints, detection has {len(keypoints)}",
        )
    if not (np.all(np.isfinite(keypoints)) and np.all(np.isfinite(detection.box_xyxy))):
        raise NoPose("non_finite", "keypoints or box contain NaN or infinite values")
    return keypoints


def _detector_response(keypoints: np.ndarray, calibration: CameraCalibration) -> np.ndarray:
    """(K,) S(k): the detector's confidence clipped to [0, 1], zero for pixels outside the image."""
    x, y = keypoints[:, 0], keypoints[:, 1]
    inside = (
        (x >= -0.5) & (x < calibration.width - 0.5) & (y >= -0.5) & (y < calibration.height - 0.5)
    )
    return np.where(inside, np.clip(keypoints[:, 2], 0.0, 1.0), 0.0)
