"""Per-client coordinate conventions, applied at the gateway and nowhere else in the pipeline.

FleetSight's world is ROS's ENU convention (x forward/east, y left/north, z up, metres) with robot
bodies in FLU (x forward, y left, z up) and quaternions (x, y, z, w). A client may ask for:

* ``frame=ned``: world north-east-down, bodies forward-right-down (aerospace, PX4);
* ``frame=unity``: Unity's left-handed, Y-up frame (x right, y up, z forward), as Unity's ROS
  integration maps it (Unity x = -ROS y, y = ROS z, z = ROS x) for both world and bodies;
* ``quaternion=wxyz``: scalar-first quaternions (the key becomes ``rotation_wxyz``);
* ``units=mm``: millimetres (and mm/s, mm² in covariances).

A pose p_world = R p_body + t becomes p_world' = A p_world, p_body' = B p_body, so
R' = A R Bᵀ and t' = A t. Angular velocities are pseudo-vectors: ω' = det(A) A ω.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal, get_args

import numpy as np

from fleetsight.common.geometry import quaternion_from_rotation, rotation_from_quaternion

Frame = Literal["enu", "ned", "unity"]
QuaternionOrder = Literal["xyzw", "wxyz"]
Units = Literal["m", "mm"]
# The accepted values, for the query parsers (params.py) and the API docs; the Literals stay the one
# definition.
FRAMES: tuple[Frame, ...] = get_args(Frame)
QUATERNION_ORDERS: tuple[QuaternionOrder, ...] = get_args(QuaternionOrder)
UNITS: tuple[Units, ...] = get_args(Units)

_ENU_TO_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
_FLU_TO_FRD = np.diag([1.0, -1.0, -1.0])
_ROS_TO_UNITY = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
_AXES: dict[str, tuple[np.ndarray, np.ndarray]] = {
    "enu": (np.eye(3), np.eye(3)),
    "ned": (_ENU_TO_NED, _FLU_TO_FRD),
    "unity": (_ROS_TO_UNITY, _ROS_TO_UNITY),
}


@dataclass(frozen=True)
class Convention:
    frame: Frame = "enu"
    quaternion: QuaternionOrder = "xyzw"
    units: Units = "m"

    @property
    def is_native(self) -> bool:
        return self.frame == "enu" and self.quaternion == "xyzw" and self.units == "m"

    def apply(self, message: dict[str, Any]) -> dict[str, Any]:
        """A TrackSet or PoseSet (JSON dict) in this convention; the input is not modified."""
        if self.is_native:
            return message
        converted = dict(message)
        if "tracks" in message:
            converted["tracks"] = [self._track(t) for t in message["tracks"]]
        if "poses" in message:
            converted["poses"] = [self._pose(p) for p in message["poses"]]
        converted["convention"] = {
            "frame": self.frame,
            "quaternion": self.quaternion,
            "units": self.units,
        }
        return converted

    def apply_track(self, track: dict[str, Any]) -> dict[str, Any]:
        return track if self.is_native else self._track(track)

    def _track(self, track: dict[str, Any]) -> dict[str, Any]:
        converted = dict(track)
        if track.get("pose") is not None:
            converted["pose"] = self._transform(track["pose"])
        if track.get("velocity") is not None:
            converted["velocity"] = self._velocity(track["velocity"])
        if track.get("covariance") is not None:
            converted["covariance"] = self._covariance(track["covariance"])
        return converted

    def _pose(self, pose: dict[str, Any]) -> dict[str, Any]:
        converted = dict(pose)
        # The camera-frame pose stays in OpenCV's camera axes: only units and order change.
        converted["camera"] = self._transform(pose["camera"], world_axes=False)
        if pose.get("world") is not None:
            converted["world"] = self._transform(pose["world"])
        if pose.get("covariance") is not None:
            converted["covariance"] = self._covariance(pose["covariance"])
        return converted

    def _transform(self, transform: dict[str, Any], *, world_axes: bool = True) -> dict[str, Any]:
        world, body = _AXES[self.frame] if world_axes else (np.eye(3), np.eye(3))
        rotation = world @ rotation_from_quaternion(transform["rotation_xyzw"]) @ body.T
        translation = world @ np.asarray(transform["translation_m"]) * self._scale
        x, y, z, w = quaternion_from_rotation(rotation)
        key, order = (
            ("rotation_xyzw", [x, y, z, w])
            if self.quaternion == "xyzw"
            else ("rotation_wxyz", [w, x, y, z])
        )
        return {self._translation_key: [float(v) for v in translation], key: order}

    def _velocity(self, velocity: dict[str, Any]) -> dict[str, Any]:
        world, _ = _AXES[self.frame]
        linear = world @ np.asarray(velocity["linear_mps"]) * self._scale
        angular = np.linalg.det(world) * world @ np.asarray(velocity["angular_radps"])
        linear_key = "linear_mps" if self.units == "m" else "linear_mmps"
        return {
            linear_key: [float(v) for v in linear],
            "angular_radps": [float(v) for v in angular],
        }

    def _covariance(self, covariance: list[list[float]]) -> list[list[float]]:
        world, _ = _AXES[self.frame]
        jacobian = np.zeros((6, 6))
        jacobian[:3, :3] = world * self._scale
        jacobian[3:, 3:] = np.linalg.det(world) * world
        converted: list[list[float]] = (jacobian @ np.asarray(covariance) @ jacobian.T).tolist()
        return converted

    @property
    def _scale(self) -> float:
        return 1000.0 if self.units == "mm" else 1.0

    @property
    def _translation_key(self) -> str:
        return "translation_m" if self.units == "m" else "translation_mm"
