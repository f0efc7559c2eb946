"""The arena's camera: a Pinhole (fleetsight.common.pinhole) that projects and casts rays.

World frame: right-handed, Z up, floor z = 0, metres. Camera frame: OpenCV (x right, y down,
z forward). `T_world_camera` maps camera-frame points into the world (its translation is the
camera centre). Pixel coordinates follow OpenCV: the centre of the top-left pixel is (0, 0).

The calibration dict ({"camera_id", "width", "height", "K", "dist", "T_world_camera"}) is the
format the pose service reads.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from fleetsight.arena.settings import CAMERA_PRESETS, CameraPresetName
from fleetsight.common.geometry import invert
from fleetsight.common.pinhole import Mount, Pinhole


def distort_normalized(xy: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """Apply OpenCV's (k1, k2, p1, p2, k3) model to normalized coordinates (N, 2) -> (N, 2)."""
    k1, k2, p1, p2, k3 = dist
    x, y = xy[:, 0], xy[:, 1]
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
    yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
    return np.stack([xd, yd], axis=1)


@dataclass(frozen=True)
class Camera(Pinhole):
    """Intrinsics K (3, 3), distortion (5,) in OpenCV order, pose T_world_camera (4, 4)."""

    T_camera_world: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(self, "T_camera_world", invert(self.T_world_camera))

    @classmethod
    def from_preset(
        cls,
        preset: CameraPresetName = "d435i_640x480",
        *,
        camera_id: str = "cam0",
        height: float = 1.5,
        tilt_deg: float = 0.0,
        yaw_deg: float = 0.0,
        x: float = 0.0,
        y: float = 0.0,
        distortion: bool = True,
    ) -> Camera:
        """A preset camera at (x, y, height) metres, tilted and turned (see pinhole.mount_pose)."""
        mount = Mount(height, tilt_deg, yaw_deg, x, y, distortion)
        return cls.mounted(camera_id, CAMERA_PRESETS[preset], mount)

    @property
    def centre_world(self) -> np.ndarray:
        """Camera centre in the world frame, (3,) metres."""
        return self.T_world_camera[:3, 3].copy()

    def world_to_camera(self, points_world: np.ndarray) -> np.ndarray:
        """World points (N, 3) metres -> camera-frame points (N, 3) metres."""
        points = np.asarray(points_world, dtype=np.float64).reshape(-1, 3)
        camera_points: np.ndarray = (
            points @ self.T_camera_world[:3, :3].T + self.T_camera_world[:3, 3]
        )
        return camera_points

    def project_camera_points(self, points_camera: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Camera-frame points (N, 3) -> (pixels (N, 2), depth z (N,) metres).

        Points with depth <= 0 get NaN pixels (they are behind the camera).
        """
        points = np.asarray(points_camera, dtype=np.float64).reshape(-1, 3)
        depth = points[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            normalized = points[:, :2] / depth[:, None]
        distorted = distort_normalized(normalized, self.dist)
        pixels = distorted * self.K[[0, 1], [0, 1]] + self.K[[0, 1], [2, 2]]
        pixels[:, 0] += self.K[0, 1] * distorted[:, 1]
        pixels[depth <= 0] = np.nan
        return pixels, depth

    def project(self, points_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World points (N, 3) metres -> (pixels (N, 2), depth (N,) metres along the optical
        axis)."""
        return self.project_camera_points(self.world_to_camera(points_world))

    def in_image(self, pixels: np.ndarray) -> np.ndarray:
        """(N,) bool: pixel inside the image rectangle [-0.5, W-0.5) x [-0.5, H-0.5)."""
        u, v = pixels[:, 0], pixels[:, 1]
        with np.errstate(invalid="ignore"):
            return (u >= -0.5) & (u < self.width - 0.5) & (v >= -0.5) & (v < self.height - 0.5)

    def pixel_rays(self) -> np.ndarray:
        """Undistorted normalized ray (x/z, y/z) of every pixel centre, (H, W, 2) float32."""
        u, v = np.meshgrid(
            np.arange(self.width, dtype=np.float64), np.arange(self.height, dtype=np.float64)
        )
        pixels = np.stack([u.ravel(), v.ravel()], axis=1).reshape(-1, 1, 2)
        criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 20, 1e-9)
        rays = cv2.undistortPoints(pixels, self.K, self.dist, R=None, P=None, criteria=criteria)
        return rays.reshape(self.height, self.width, 2).astype(np.float32)
