"""The camera's pose in the world from a board lying on the floor.

World frame: Z up, floor z = 0. The board frame is OpenCV's (x along the columns, y down the
rows, z into the board, i.e. into the floor), so world = board rotated 180 degrees about x
(x same, y and z flipped), shifted by the board origin's world position and turned by its yaw.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from fleetsight.common.calibration import CameraCalibration
from fleetsight.common.geometry import invert, quaternion_from_rotation, transform
from fleetsight.common.pinhole import camera_matrix

from ..errors import CalibrationError
from .boards import BoardSpec
from .intrinsics import detect_board, markers_seen, not_found

WORLD_FROM_BOARD_AXES = np.diag([1.0, -1.0, -1.0])


def world_from_board(
    origin_xy_m: tuple[float, float] = (0.0, 0.0), yaw_deg: float = 0.0
) -> np.ndarray:
    """(4, 4) T_world_board for a board whose top-left corner lies at origin_xy_m, its x axis at
    yaw_deg."""
    c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    yaw = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return transform(yaw @ WORLD_FROM_BOARD_AXES, [origin_xy_m[0], origin_xy_m[1], 0.0])


def calibrate_world(
    image: np.ndarray,
    board: BoardSpec,
    intrinsics: CameraCalibration,
    board_pose: np.ndarray | None = None,
    max_rms_px: float = 2.0,
    name: str = "the image",
) -> CameraCalibration:
    """`intrinsics` with T_world_camera solved from one image of the floor board (`name` is what
    errors call the image)."""
    if (image.shape[1], image.shape[0]) != (intrinsics.width, intrinsics.height):
        raise CalibrationError(
            f"{name} is {image.shape[1]}x{image.shape[0]} but the intrinsics are "
            f"{intrinsics.width}x{intrinsics.height}: take it with the camera at the size it "
            "was calibrated at"
        )
    view = detect_board(image, board)
    if view is None:
        raise CalibrationError(not_found(board, name, markers_seen(image, board)))
    distortion = np.asarray(intrinsics.distortion, np.float64)
    ok, rvec, tvec = cv2.solvePnP(
        view.object_points,
        view.image_points,
        camera_matrix(intrinsics),
        distortion,
        flags=cv2.SOLVEPNP_SQPNP,
    )
    if not ok:
        raise CalibrationError("PnP on the board failed")
    rvec, tvec = cv2.solvePnPRefineLM(
        view.object_points, view.image_points, camera_matrix(intrinsics), distortion, rvec, tvec
    )
    projected, _ = cv2.projectPoints(
        view.object_points, rvec, tvec, camera_matrix(intrinsics), distortion
    )
    rms = float(
        np.sqrt(np.mean(np.sum((projected.reshape(-1, 2) - view.image_points) ** 2, axis=1)))
    )
    if rms > max_rms_px:
        raise CalibrationError(
            f"board pose RMS {rms:.2f} px exceeds {max_rms_px} px in {name}: is the board flat, "
            "and are the intrinsics this camera's?"
        )
    camera_from_board = transform(cv2.Rodrigues(rvec)[0], tvec.ravel())
    world_from_camera = (world_from_board() if board_pose is None else board_pose) @ invert(
        camera_from_board
    )
    return intrinsics.model_copy(
        update={
            "position_m": [float(v) for v in world_from_camera[:3, 3]],
            "rotation_xyzw": quaternion_from_rotation(world_from_camera[:3, :3]),
        }
    )
