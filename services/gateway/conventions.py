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

What has a frame depends on the set's ``frame_id``: world sets turn with A; camera-frame
transforms keep OpenCV's camera axes (only units and order change); image sets are pixels and pass
unchanged. A covariance Σ becomes J Σ Jᵀ, J the Jacobian of the change, for the two layouts the
pipeline publishes (COVARIANCE_LAYOUTS); any other shape cannot be converted and is refused with
UnconvertibleMessage rather than guessed at.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal, get_args

import numpy as np

from fleetsight.common.errors import FleetSightError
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


class UnconvertibleMessage(FleetSightError):
    """A message the gateway cannot express in another convention (e.g. a covariance of unknown
    layout); the native convention still serves it as published."""


@dataclass(frozen=True)
class CovarianceLayout:
    """Which entries of a covariance's state are vectors, pseudo-vectors and yaw angles."""

    name: str
    size: int
    vectors: tuple[tuple[int, int, int], ...]
    """Index triples (x, y, z) of lengths and linear rates: turned by A, scaled by the units."""
    pseudo_vectors: tuple[tuple[int, int, int], ...] = ()
    """Index triples of small rotations about the world axes: turned by det(A) A."""
    yaws: tuple[int, ...] = ()
    """Indices of yaw angles and yaw rates about the vertical axis: their sign follows the frame's
    vertical axis and handedness (the angular velocity rule applied to the vertical)."""


POSE_COVARIANCE = CovarianceLayout(
    "pose (tx, ty, tz, rx, ry, rz)", 6, vectors=((0, 1, 2),), pseudo_vectors=((3, 4, 5),)
)
DEEPSORT_WORLD_COVARIANCE = CovarianceLayout(
    "DeepSORT world state (x, y, yaw, z, vx, vy, yaw_rate, vz)",
    8,
    vectors=((0, 1, 3), (4, 5, 7)),
    yaws=(2, 6),
)
COVARIANCE_LAYOUTS = {
    layout.size: layout for layout in (POSE_COVARIANCE, DEEPSORT_WORLD_COVARIANCE)
}
"""The layouts by size. A track's covariance in a world or camera set is DeepSORT's 8x8 world
state (tracker/deepsort/spaces.py) or a pose's 6x6; a pose's is always 6x6 (the schema's rule)."""


@dataclass(frozen=True)
class Convention:
    frame: Frame = "enu"
    quaternion: QuaternionOrder = "xyzw"
    units: Units = "m"

    @property
    def is_native(self) -> bool:
        return self.frame == "enu" and self.quaternion == "xyzw" and self.units == "m"

    def apply(self, message: dict[str, Any]) -> dict[str, Any]:
        """A TrackSet or PoseSet (JSON dict) in this convention; the input is not modified.

        Raises UnconvertibleMessage when part of it cannot be converted."""
        if self.is_native:
            return message
        converted = dict(message)
        if "tracks" in message:
            frame_id = message["frame_id"]
            converted["tracks"] = [self.apply_track(t, frame_id) for t in message["tracks"]]
        if "poses" in message:
            converted["poses"] = [self._pose(p) for p in message["poses"]]
        converted["convention"] = {
            "frame": self.frame,
            "quaternion": self.quaternion,
            "units": self.units,
        }
        return converted

    def apply_track(self, track: dict[str, Any], frame_id: str) -> dict[str, Any]:
        """One track of a set whose ``frame_id`` is world, camera or image."""
        if self.is_native or frame_id == "image":
            # Pixels (boxes, px/s, the image state's covariance) have no world axes or metres.
            return track
        world_axes = frame_id == "world"
        converted = dict(track)
        if track.get("pose") is not None:
            converted["pose"] = self._transform(track["pose"], world_axes=world_axes)
        if track.get("velocity") is not None:
            converted["velocity"] = self._velocity(track["velocity"], world_axes=world_axes)
        if track.get("covariance") is not None:
            try:
                converted["covariance"] = self._covariance(
                    track["covariance"], world_axes=world_axes
                )
            except UnconvertibleMessage as error:
                raise UnconvertibleMessage(f"track {track.get('track_id')}: {error}") from None
        return converted

    def _pose(self, pose: dict[str, Any]) -> dict[str, Any]:
        converted = dict(pose)
        # The camera-frame pose stays in OpenCV's camera axes: only units and order change.
        converted["camera"] = self._transform(pose["camera"], world_axes=False)
        if pose.get("world") is not None:
            converted["world"] = self._transform(pose["world"])
        if pose.get("covariance") is not None:  # world frame (proto Pose.covariance)
            converted["covariance"] = self._covariance(pose["covariance"])
        return converted

    def _axes(self, world_axes: bool) -> tuple[np.ndarray, np.ndarray]:
        return _AXES[self.frame] if world_axes else (np.eye(3), np.eye(3))

    def _transform(self, transform: dict[str, Any], *, world_axes: bool = True) -> dict[str, Any]:
        world, body = self._axes(world_axes)
        rotation = world @ rotation_from_quaternion(transform["rotation_xyzw"]) @ body.T
        translation = world @ np.asarray(transform["translation_m"]) * self._scale
        x, y, z, w = quaternion_from_rotation(rotation)
        key, order = (
            ("rotation_xyzw", [x, y, z, w])
            if self.quaternion == "xyzw"
            else ("rotation_wxyz", [w, x, y, z])
        )
        return {self._translation_key: [float(v) for v in translation], key: order}

    def _velocity(self, velocity: dict[str, Any], *, world_axes: bool = True) -> dict[str, Any]:
        world, _ = self._axes(world_axes)
        linear = world @ np.asarray(velocity["linear_mps"]) * self._scale
        angular = np.linalg.det(world) * world @ np.asarray(velocity["angular_radps"])
        linear_key = "linear_mps" if self.units == "m" else "linear_mmps"
        return {
            linear_key: [float(v) for v in linear],
            "angular_radps": [float(v) for v in angular],
        }

    def _covariance(
        self, covariance: list[list[float]], *, world_axes: bool = True
    ) -> list[list[float]]:
        matrix = np.asarray(covariance, dtype=float) if _is_square(covariance) else None
        layout = COVARIANCE_LAYOUTS.get(len(covariance)) if matrix is not None else None
        if matrix is None or layout is None:
            known = " or ".join(
                f"{n}x{n} ({layout.name})" for n, layout in COVARIANCE_LAYOUTS.items()
            )
            raise UnconvertibleMessage(
                f"a covariance of shape {_shape(covariance)} has no known layout, so it cannot be "
                f"converted to frame={self.frame}, units={self.units}; expected {known}"
            )
        jacobian = self.covariance_jacobian(layout, world_axes=world_axes)
        converted: list[list[float]] = (jacobian @ matrix @ jacobian.T).tolist()
        return converted

    def covariance_jacobian(
        self, layout: CovarianceLayout, *, world_axes: bool = True
    ) -> np.ndarray:
        """J with Σ' = J Σ Jᵀ for a covariance of ``layout``."""
        world, _ = self._axes(world_axes)
        jacobian = np.zeros((layout.size, layout.size))
        for triple in layout.vectors:
            jacobian[np.ix_(triple, triple)] = world * self._scale
        for triple in layout.pseudo_vectors:
            jacobian[np.ix_(triple, triple)] = np.linalg.det(world) * world
        # A yaw about world up is the angular velocity (0, 0, w); in the new frame that is
        # det(A) A (0, 0, w), along the frame's own vertical axis (NED's z down, Unity's y up).
        turned_up = np.linalg.det(world) * world[:, 2]
        yaw_sign = float(turned_up[int(np.argmax(np.abs(turned_up)))])
        for index in layout.yaws:
            jacobian[index, index] = yaw_sign
        return jacobian

    @property
    def _scale(self) -> float:
        return 1000.0 if self.units == "mm" else 1.0

    @property
    def _translation_key(self) -> str:
        return "translation_m" if self.units == "m" else "translation_mm"


def _is_square(rows: list[list[float]]) -> bool:
    return bool(rows) and all(isinstance(r, list) and len(r) == len(rows) for r in rows)


def _shape(rows: list[list[float]]) -> str:
    widths = sorted({len(r) if isinstance(r, list) else 0 for r in rows})
    return f"{len(rows)}x{'/'.join(str(w) for w in widths) or 0}"
