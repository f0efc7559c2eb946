"""Pinhole camera math (numpy only): a camera's matrices from how it is built and mounted.

World frame: right-handed, Z up, floor z = 0, metres. Camera frame: OpenCV (x right, y down,
z forward). `T_world_camera` maps camera-frame points into the world (its translation is the
camera centre). Pixel coordinates follow OpenCV: the centre of the top-left pixel is (0, 0).

The arena's Camera is a `Pinhole`, and a sim camera's calibration (what the pose service solves
with) is `calibration_of(Pinhole.placed(arena camera settings))`: one computation for both, without
the simulator. Common sits below the arena, so the arena's camera settings are described here
by the attributes read (the `Placement` protocol), not imported. Projecting through a calibration
(OpenCV's distortion model) is fleetsight.common.projection.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol, Self

import numpy as np

from .calibration import FILE_KEYS, CameraCalibration
from .geometry import quaternion_from_rotation, rotation_from_quaternion, transform

CALIBRATION_KEYS = FILE_KEYS
"""The calibration dict's keys (Pinhole.to_dict; calibration files add optional ones)."""


class Intrinsics(Protocol):
    """Image size (px), focal lengths and principal point (px), distortion (k1, k2, p1, p2, k3)."""

    @property
    def width(self) -> int: ...
    @property
    def height(self) -> int: ...
    @property
    def fx(self) -> float: ...
    @property
    def fy(self) -> float: ...
    @property
    def cx(self) -> float: ...
    @property
    def cy(self) -> float: ...
    @property
    def dist(self) -> Sequence[float]: ...


class Mounting(Protocol):
    """Where a camera hangs: centre (x_m, y_m, height_m), tilt and yaw in degrees (see
    mount_pose); `distortion` False gives an ideal lens."""

    @property
    def height_m(self) -> float: ...
    @property
    def tilt_deg(self) -> float: ...
    @property
    def yaw_deg(self) -> float: ...
    @property
    def x_m(self) -> float: ...
    @property
    def y_m(self) -> float: ...
    @property
    def distortion(self) -> bool: ...


class Placement(Mounting, Protocol):
    """A camera preset and its mounting, or a full calibration dict that overrides both (the
    arena's CameraConfig)."""

    @property
    def camera_id(self) -> str: ...
    @property
    def intrinsics(self) -> Intrinsics: ...
    @property
    def calibration(self) -> dict[str, Any] | None: ...


@dataclass(frozen=True)
class Mount:
    """A Mounting given field by field."""

    height_m: float
    tilt_deg: float
    yaw_deg: float
    x_m: float
    y_m: float
    distortion: bool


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


def intrinsic_matrix(fx: float, fy: float, cx: float, cy: float) -> np.ndarray:
    """(3, 3) K without skew, pixels."""
    return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class Pinhole:
    """Intrinsics K (3, 3) px, distortion (5,) in OpenCV order, pose T_world_camera (4, 4) m."""

    camera_id: str
    width: int
    height: int
    K: np.ndarray
    dist: np.ndarray
    T_world_camera: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "K", np.asarray(self.K, dtype=np.float64).reshape(3, 3))
        object.__setattr__(self, "dist", np.asarray(self.dist, dtype=np.float64).reshape(5))
        object.__setattr__(
            self, "T_world_camera", np.asarray(self.T_world_camera, dtype=np.float64).reshape(4, 4)
        )

    @classmethod
    def mounted(cls, camera_id: str, intrinsics: Intrinsics, mount: Mounting) -> Self:
        """A camera model (`intrinsics`) hung where `mount` says."""
        return cls(
            camera_id,
            intrinsics.width,
            intrinsics.height,
            intrinsic_matrix(intrinsics.fx, intrinsics.fy, intrinsics.cx, intrinsics.cy),
            np.asarray(intrinsics.dist) if mount.distortion else np.zeros(5),
            mount_pose(mount.height_m, mount.tilt_deg, mount.yaw_deg, mount.x_m, mount.y_m),
        )

    @classmethod
    def placed(cls, placement: Placement) -> Self:
        """The camera the arena's camera settings describe (its calibration dict, if given)."""
        if placement.calibration is not None:
            return cls.from_dict(placement.calibration)
        return cls.mounted(placement.camera_id, placement.intrinsics, placement)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Self:
        """From the calibration dict (exactly CALIBRATION_KEYS); ValueError otherwise."""
        if set(data) != CALIBRATION_KEYS:
            raise ValueError(
                f"calibration keys must be {sorted(CALIBRATION_KEYS)}, got {sorted(data)}"
            )
        return cls(
            str(data["camera_id"]),
            int(data["width"]),
            int(data["height"]),
            np.asarray(data["K"]),
            np.asarray(data["dist"]),
            np.asarray(data["T_world_camera"]),
        )

    def to_dict(self) -> dict[str, Any]:
        """Calibration dict: camera_id, width, height, K (3x3), dist (5), T_world_camera (4x4)."""
        return {
            "camera_id": self.camera_id,
            "width": int(self.width),
            "height": int(self.height),
            "K": self.K.tolist(),
            "dist": self.dist.tolist(),
            "T_world_camera": self.T_world_camera.tolist(),
        }


def calibration_of(camera: Pinhole) -> CameraCalibration:
    """The camera's exact calibration, as a lab's calibration file would give it (no camera_id:
    the configuration names the camera)."""
    K = camera.K
    return CameraCalibration(
        width=camera.width,
        height=camera.height,
        fx=float(K[0, 0]),
        fy=float(K[1, 1]),
        cx=float(K[0, 2]),
        cy=float(K[1, 2]),
        distortion=[float(d) for d in camera.dist],
        position_m=[float(v) for v in camera.T_world_camera[:3, 3]],
        rotation_xyzw=quaternion_from_rotation(camera.T_world_camera[:3, :3]),
    )


def camera_matrix(calibration: CameraCalibration) -> np.ndarray:
    """(3, 3) intrinsic matrix K of a calibration, pixels."""
    return intrinsic_matrix(calibration.fx, calibration.fy, calibration.cx, calibration.cy)


def world_from_camera(calibration: CameraCalibration) -> np.ndarray:
    """(4, 4) T_world_camera of a calibration."""
    return transform(rotation_from_quaternion(calibration.rotation_xyzw), calibration.position_m)
