"""Points through a calibration and back, with OpenCV's distortion model.

World frame: Z up, floor z = 0, metres; pixels follow OpenCV (top-left pixel centre at (0, 0)).
"""

from __future__ import annotations

import cv2
import numpy as np

from .calibration import CameraCalibration
from .pinhole import camera_matrix, world_from_camera


def project(calibration: CameraCalibration, points_world: np.ndarray) -> np.ndarray:
    """(N, 2) pixels of (N, 3) world points (metres), distortion included."""
    pose = world_from_camera(calibration)
    rotation = pose[:3, :3].T
    translation = -rotation @ pose[:3, 3]
    pixels, _ = cv2.projectPoints(
        np.asarray(points_world, dtype=np.float64).reshape(-1, 1, 3),
        cv2.Rodrigues(rotation)[0],
        translation,
        camera_matrix(calibration),
        np.asarray(calibration.distortion, dtype=np.float64),
    )
    return np.asarray(pixels).reshape(-1, 2)


def pixels_to_plane(
    calibration: CameraCalibration, pixels: np.ndarray, plane_z_m: float
) -> np.ndarray:
    """(N, 3) world points where the rays through (N, 2) pixels meet the plane z = plane_z_m.

    Rays parallel to the plane or meeting it behind the camera give NaN rows.
    """
    undistorted = cv2.undistortPoints(
        np.asarray(pixels, dtype=np.float64).reshape(-1, 1, 2),
        camera_matrix(calibration),
        np.asarray(calibration.distortion, dtype=np.float64),
    ).reshape(-1, 2)
    rays_camera = np.column_stack([undistorted, np.ones(len(undistorted))])
    pose = world_from_camera(calibration)
    rays_world = rays_camera @ pose[:3, :3].T
    origin = pose[:3, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        distance = (plane_z_m - origin[2]) / rays_world[:, 2]
    distance[~(distance > 0)] = np.nan
    return np.asarray(origin + rays_world * distance[:, None])
