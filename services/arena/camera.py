"""Pinhole camera with OpenCV radial/tangential distortion, and its mounting pose.

World frame: right-handed, Z up, floor z = 0, metres. Camera frame: OpenCV (x right, y down,
z forward). `T_world_camera` maps camera-frame points into the world (its translation is the
camera centre). Pixel coordinates follow OpenCV: the centre of the top-left pixel is (0, 0).

The calibration dict ({"camera_id", "width", "height", "K", "dist", "T_world_camera"}) is the
format the pose service reads.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

import cv2
import numpy as np

CameraPresetName = Literal["d435i_640x480", "d435i_1920x1080"]

# Intel RealSense D435i colour stream, typical factory values; distortion is small and made up
# (RealSense reports ~zero), enough to exercise the distortion path everywhere downstream.
_PRESETS: dict[str, dict[str, Any]] = {
    "d435i_640x480": {
        "width": 640,
        "height": 480,
        "fx": 615.0,
        "fy": 615.0,
        "cx": 320.0,
        "cy": 240.0,
        "dist": (0.05, -0.10, 0.0008, -0.0005, 0.02),
    },
    "d435i_1920x1080": {
        "width": 1920,
        "height": 1080,
        "fx": 1380.0,
        "fy": 1380.0,
        "cx": 960.0,
        "cy": 540.0,
        "dist": (0.05, -0.10, 0.0008, -0.0005, 0.02),
    },
}


def mount_pose(
    height: float, tilt_deg: float = 0.0, yaw_deg: float = 0.0, x: float = 0.0, y: float = 0.0
) -> np.ndarray:
    """T_world_camera (4, 4) for a camera at (x, y, height) metres looking down.

    At tilt 0 the optical axis points straight down and the image's up direction is world +Y
    rotated by `yaw_deg` about Z; a positive tilt pitches the optical axis from the nadir
    towards that direction (the camera then sees further ahead of itself).
    """
    tilt, yaw = np.deg2rad(tilt_deg), np.deg2rad(yaw_deg)
    x_axis = np.array([1.0, 0.0, 0.0])
    y_axis = np.array([0.0, -np.cos(tilt), -np.sin(tilt)])
    z_axis = np.array([0.0, np.sin(tilt), -np.cos(tilt)])
    rz = np.array(
        [[np.cos(yaw), -np.sin(yaw), 0.0], [np.sin(yaw), np.cos(yaw), 0.0], [0.0, 0.0, 1.0]]
    )
    pose = np.eye(4)
    pose[:3, :3] = rz @ np.column_stack([x_axis, y_axis, z_axis])
    pose[:3, 3] = (x, y, height)
    return pose


def invert_pose(pose: np.ndarray) -> np.ndarray:
    """Inverse of a rigid 4x4 transform."""
    inverse = np.eye(4)
    inverse[:3, :3] = pose[:3, :3].T
    inverse[:3, 3] = -pose[:3, :3].T @ pose[:3, 3]
    return inverse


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
class Camera:
    """Intrinsics K (3, 3), distortion (5,) in OpenCV order, pose T_world_camera (4, 4)."""

    camera_id: str
    width: int
    height: int
    K: np.ndarray
    dist: np.ndarray
    T_world_camera: np.ndarray
    T_camera_world: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "K", np.asarray(self.K, dtype=np.float64).reshape(3, 3))
        object.__setattr__(self, "dist", np.asarray(self.dist, dtype=np.float64).reshape(5))
        object.__setattr__(
            self, "T_world_camera", np.asarray(self.T_world_camera, dtype=np.float64).reshape(4, 4)
        )
        object.__setattr__(self, "T_camera_world", invert_pose(self.T_world_camera))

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
        spec = _PRESETS[preset]
        K = np.array(
            [[spec["fx"], 0.0, spec["cx"]], [0.0, spec["fy"], spec["cy"]], [0.0, 0.0, 1.0]]
        )
        dist = np.asarray(spec["dist"]) if distortion else np.zeros(5)
        return cls(
            camera_id,
            spec["width"],
            spec["height"],
            K,
            dist,
            mount_pose(height, tilt_deg, yaw_deg, x, y),
        )

    @property
    def centre_world(self) -> np.ndarray:
        """Camera centre in the world frame, (3,) metres."""
        return self.T_world_camera[:3, 3].copy()

    def world_to_camera(self, points_world: np.ndarray) -> np.ndarray:
        """World points (N, 3) metres -> camera-frame points (N, 3) metres."""
        points = np.asarray(points_world, dtype=np.float64).reshape(-1, 3)
        return points @ self.T_camera_world[:3, :3].T + self.T_camera_world[:3, 3]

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
        """World points (N, 3) metres -> (pixels (N, 2), depth (N,) metres along the optical axis)."""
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

    def to_dict(self) -> dict[str, Any]:
        """Calibration dict: camera_id, width, height, K (3x3 list), dist (5 list), T_world_camera (4x4 list)."""
        return {
            "camera_id": self.camera_id,
            "width": int(self.width),
            "height": int(self.height),
            "K": self.K.tolist(),
            "dist": self.dist.tolist(),
            "T_world_camera": self.T_world_camera.tolist(),
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Camera:
        expected = {"camera_id", "width", "height", "K", "dist", "T_world_camera"}
        if set(data) != expected:
            raise ValueError(f"calibration keys must be {sorted(expected)}, got {sorted(data)}")
        return cls(
            str(data["camera_id"]),
            int(data["width"]),
            int(data["height"]),
            np.asarray(data["K"]),
            np.asarray(data["dist"]),
            np.asarray(data["T_world_camera"]),
        )
