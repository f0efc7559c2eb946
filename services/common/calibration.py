"""A camera's calibration as configured: pinhole intrinsics, distortion, pose in the world.

The camera service renders or captures with it and the pose service solves with it; neither
learns anything from the other at run time. World frame: Z up, floor z = 0, metres. Camera frame:
OpenCV's (x right, y down, z forward).
"""

from __future__ import annotations

import cv2
import numpy as np
from pydantic import Field, field_validator

from .geometry import rotation_from_quaternion, transform
from .settings import StrictModel

LOOKING_STRAIGHT_DOWN = [1.0, 0.0, 0.0, 0.0]
"""Camera rotation in the world for a camera looking down: camera x = world x, y = -y, z = -z."""


class CameraCalibration(StrictModel):
    """Defaults: a RealSense D435i-like colour stream at 640x480, 2 m above the floor."""

    width: int = Field(640, gt=0)
    height: int = Field(480, gt=0)
    fx: float = Field(615.0, gt=0)
    fy: float = Field(615.0, gt=0)
    cx: float = 320.0
    cy: float = 240.0
    distortion: list[float] = Field(
        default_factory=lambda: [0.0] * 5, description="OpenCV order k1, k2, p1, p2, k3"
    )
    position_m: list[float] = Field(
        default_factory=lambda: [0.0, 0.0, 2.0], min_length=3, max_length=3,
        description="camera centre in the world frame",
    )
    rotation_xyzw: list[float] = Field(
        default_factory=lambda: list(LOOKING_STRAIGHT_DOWN), min_length=4, max_length=4,
        description="camera orientation in the world frame",
    )

    @field_validator("distortion")
    @classmethod
    def _five_coefficients(cls, values: list[float]) -> list[float]:
        if len(values) != 5:
            raise ValueError("distortion needs 5 coefficients: k1, k2, p1, p2, k3")
        return values

    @property
    def camera_matrix(self) -> np.ndarray:
        """(3, 3) intrinsic matrix K, pixels."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def world_from_camera(self) -> np.ndarray:
        """(4, 4) T_world_camera."""
        return transform(rotation_from_quaternion(self.rotation_xyzw), self.position_m)

    def project(self, points_world: np.ndarray) -> np.ndarray:
        """(N, 2) pixels of (N, 3) world points (metres), distortion included."""
        world_from_camera = self.world_from_camera
        rotation = world_from_camera[:3, :3].T
        translation = -rotation @ world_from_camera[:3, 3]
        pixels, _ = cv2.projectPoints(
            np.asarray(points_world, dtype=np.float64).reshape(-1, 1, 3),
            cv2.Rodrigues(rotation)[0], translation, self.camera_matrix,
            np.asarray(self.distortion, dtype=np.float64),
        )
        return pixels.reshape(-1, 2)

    def pixels_to_plane(self, pixels: np.ndarray, plane_z_m: float) -> np.ndarray:
        """(N, 3) world points where the rays through (N, 2) pixels meet the plane z = plane_z_m.

        Rays parallel to the plane or meeting it behind the camera give NaN rows.
        """
        undistorted = cv2.undistortPoints(
            np.asarray(pixels, dtype=np.float64).reshape(-1, 1, 2),
            self.camera_matrix, np.asarray(self.distortion, dtype=np.float64),
        ).reshape(-1, 2)
        rays_camera = np.column_stack([undistorted, np.ones(len(undistorted))])
        world_from_camera = self.world_from_camera
        rays_world = rays_camera @ world_from_camera[:3, :3].T
        origin = world_from_camera[:3, 3]
        with np.errstate(divide="ignore", invalid="ignore"):
            distance = (plane_z_m - origin[2]) / rays_world[:, 2]
        distance[~(distance > 0)] = np.nan
        return origin + rays_world * distance[:, None]
