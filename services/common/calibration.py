"""A camera's calibration as configured: pinhole intrinsics, distortion, pose in the world.

The camera service renders or captures with it and the pose service solves with it; neither
learns anything from the other at run time. World frame: Z up, floor z = 0, metres. Camera frame:
OpenCV's (x right, y down, z forward).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pydantic
from pydantic import Field, field_validator

from .errors import ConfigError
from .geometry import quaternion_from_rotation, rotation_from_quaternion, transform
from .settings import StrictModel

LOOKING_STRAIGHT_DOWN = [1.0, 0.0, 0.0, 0.0]
"""Camera rotation in the world for a camera looking down: camera x = world x, y = -y, z = -z."""


_FILE_KEYS = frozenset({"camera_id", "width", "height", "K", "dist", "T_world_camera"})
_OPTIONAL_FILE_KEYS = frozenset({"rms_px", "source", "created"})


def _matrix(data: dict[str, Any], key: str, shape: tuple[int, ...]) -> np.ndarray:
    try:
        matrix = np.asarray(data[key], dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise ConfigError(f"calibration {key!r} is not numeric: {error}") from error
    if matrix.shape != shape or not np.all(np.isfinite(matrix)):
        raise ConfigError(
            f"calibration {key!r} must be finite with shape {shape}, got {matrix.shape}"
        )
    return matrix


def _rigid_rotation(world_from_camera: np.ndarray) -> np.ndarray:
    rotation = world_from_camera[:3, :3]
    if not np.allclose(world_from_camera[3], [0, 0, 0, 1], atol=1e-9):
        raise ConfigError("calibration 'T_world_camera' last row must be [0, 0, 0, 1]")
    if not np.allclose(rotation @ rotation.T, np.eye(3), atol=1e-5) or np.linalg.det(rotation) < 0:
        raise ConfigError("calibration 'T_world_camera' rotation block is not a rotation")
    return rotation


class CalibrationFileMixin:
    """The calibration file: JSON {camera_id, width, height, K (3x3), dist (5), T_world_camera (4x4),
    optional rms_px, source, created}; the arena's Camera.to_dict() writes the same shape."""

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> CameraCalibration:
        if not isinstance(data, dict):
            raise ConfigError("a calibration must be a JSON object")
        missing, unknown = _FILE_KEYS - set(data), set(data) - _FILE_KEYS - _OPTIONAL_FILE_KEYS
        if missing or unknown:
            raise ConfigError(
                f"calibration keys: missing {sorted(missing)}, unknown {sorted(unknown)}"
            )
        camera_matrix = _matrix(data, "K", (3, 3))
        world_from_camera = _matrix(data, "T_world_camera", (4, 4))
        if abs(camera_matrix[0, 1]) > 1e-9 or not np.allclose(camera_matrix[2], [0, 0, 1]):
            raise ConfigError(
                "calibration 'K' must be [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] (no skew)"
            )
        try:
            return CameraCalibration(
                camera_id=data["camera_id"],
                width=data["width"],
                height=data["height"],
                fx=camera_matrix[0, 0],
                fy=camera_matrix[1, 1],
                cx=camera_matrix[0, 2],
                cy=camera_matrix[1, 2],
                distortion=[float(v) for v in _matrix(data, "dist", (5,))],
                position_m=[float(v) for v in world_from_camera[:3, 3]],
                rotation_xyzw=quaternion_from_rotation(_rigid_rotation(world_from_camera)),
                rms_px=data.get("rms_px"),
                source=data.get("source"),
                created=data.get("created"),
            )
        except pydantic.ValidationError as error:
            raise ConfigError(f"invalid calibration: {error}") from error

    def to_dict(self: CameraCalibration) -> dict[str, Any]:  # type: ignore[misc]
        data: dict[str, Any] = {
            "camera_id": self.camera_id,
            "width": self.width,
            "height": self.height,
            "K": self.camera_matrix.tolist(),
            "dist": [float(v) for v in self.distortion],
            "T_world_camera": self.world_from_camera.tolist(),
        }
        data.update(
            {
                key: getattr(self, key)
                for key in sorted(_OPTIONAL_FILE_KEYS)
                if getattr(self, key) is not None
            }
        )
        return data

    @classmethod
    def from_file(cls, path: str | Path) -> CameraCalibration:
        try:
            data = json.loads(Path(path).read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
            raise ConfigError(f"cannot read calibration {path}: {error}") from error
        return cls.from_dict(data)

    def to_file(self: CameraCalibration, path: str | Path) -> Path:  # type: ignore[misc]
        """Write atomically (temporary file, then rename) so a watcher never reads half a file."""
        if self.camera_id is None:
            raise ConfigError("a calibration file needs a camera_id")
        target = Path(path)
        target.parent.mkdir(parents=True, exist_ok=True)
        temporary = target.with_name(f".{target.name}.{os.getpid()}.tmp")
        temporary.write_text(json.dumps(self.to_dict(), indent=2) + "\n", encoding="utf-8")
        os.replace(temporary, target)
        return target


class CameraCalibration(CalibrationFileMixin, StrictModel):
    """Defaults: a RealSense D435i-like colour stream at 640x480, 2 m above the floor.

    Files: `from_file` / `to_file` / `from_dict` / `to_dict` (see CalibrationFileMixin).
    """

    camera_id: str | None = Field(
        None, description="camera this calibration belongs to (files carry it)"
    )
    rms_px: float | None = Field(
        None, ge=0, description="reprojection RMS of the intrinsic calibration"
    )
    source: str | None = Field(
        None, description="how it was made, e.g. 'chessboard 9x6, 23 images'"
    )
    created: str | None = Field(None, description="ISO 8601 time of the calibration")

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
        default_factory=lambda: [0.0, 0.0, 2.0],
        min_length=3,
        max_length=3,
        description="camera centre in the world frame",
    )
    rotation_xyzw: list[float] = Field(
        default_factory=lambda: list(LOOKING_STRAIGHT_DOWN),
        min_length=4,
        max_length=4,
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
            cv2.Rodrigues(rotation)[0],
            translation,
            self.camera_matrix,
            np.asarray(self.distortion, dtype=np.float64),
        )
        return pixels.reshape(-1, 2)

    def pixels_to_plane(self, pixels: np.ndarray, plane_z_m: float) -> np.ndarray:
        """(N, 3) world points where the rays through (N, 2) pixels meet the plane z = plane_z_m.

        Rays parallel to the plane or meeting it behind the camera give NaN rows.
        """
        undistorted = cv2.undistortPoints(
            np.asarray(pixels, dtype=np.float64).reshape(-1, 1, 2),
            self.camera_matrix,
            np.asarray(self.distortion, dtype=np.float64),
        ).reshape(-1, 2)
        rays_camera = np.column_stack([undistorted, np.ones(len(undistorted))])
        world_from_camera = self.world_from_camera
        rays_world = rays_camera @ world_from_camera[:3, :3].T
        origin = world_from_camera[:3, 3]
        with np.errstate(divide="ignore", invalid="ignore"):
            distance = (plane_z_m - origin[2]) / rays_world[:, 2]
        distance[~(distance > 0)] = np.nan
        return origin + rays_world * distance[:, None]
