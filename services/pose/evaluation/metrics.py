"""Per-axis pose errors in the layout of the seed's Tables 2 and 3."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from fleetsight.common.geometry import rotation_from_quaternion
from fleetsight.proto.messages import Pose

AXES = ("x_m", "y_m", "z_m", "roll_deg", "pitch_deg", "yaw_deg")
GROSS_POSITION_M = 0.05
"""A pose is a gross error when its position is off by more than this (euclidean, m) ..."""
GROSS_ANGLE_DEG = 10.0
"""... or any of its roll, pitch, yaw is off by more than this (deg)."""
PERCENTILES = (("median_abs_error", 50.0), ("p95_abs_error", 95.0), ("p99_abs_error", 99.0))


def pose_errors(pose: Pose, world_from_robot_true: np.ndarray) -> np.ndarray:
    """(6,) absolute errors: world position x, y, z (m), roll, pitch, yaw (deg, in [0, 180]).

    Angles are world-frame roll-pitch-yaw (extrinsic x-y-z), compared axis by axis as the seed does.
    """
    if pose.world is None:
        raise ValueError("the pose has no world transform (its calibration has no extrinsics)")
    estimated = np.asarray(pose.world.translation_m)
    position = np.abs(estimated - world_from_robot_true[:3, 3])
    estimated_angles = Rotation.from_matrix(
        rotation_from_quaternion(pose.world.rotation_xyzw)
    ).as_euler("xyz", degrees=True)
    true_angles = Rotation.from_matrix(world_from_robot_true[:3, :3]).as_euler("xyz", degrees=True)
    angles = np.abs((estimated_angles - true_angles + 180.0) % 360.0 - 180.0)
    return np.concatenate([position, angles])


@dataclass
class ErrorSummary:
    """Accumulates (6,) error rows, whether each pose was flagged `unreliable`, and misses;
    `as_dict` gives the issue's JSON layout."""

    errors: list[np.ndarray] = field(default_factory=list)
    unreliable: list[bool] = field(default_factory=list)
    missed: int = 0

    def add(self, errors: np.ndarray | None, unreliable: bool = False) -> None:
        if errors is None:
            self.missed += 1
        else:
            self.errors.append(errors)
            self.unreliable.append(unreliable)

    def as_dict(self) -> dict[str, Any]:
        """mean, median, p95, p99 and max |error| per axis (None without poses), the gross-error
        count, the gross errors published without the `unreliable` flag, the flagged poses,
        poses and missed."""
        table = np.array(self.errors) if self.errors else np.full((1, 6), np.nan)
        document: dict[str, Any] = {"mean_abs_error": _per_axis(table.mean(axis=0))}
        for key, percentile in PERCENTILES:
            document[key] = _per_axis(np.percentile(table, percentile, axis=0))
        document["max_abs_error"] = _per_axis(table.max(axis=0))
        document["gross_errors"] = gross_error_count(self.errors)
        document["gross_errors_unflagged"] = gross_error_count(
            [row for row, flagged in zip(self.errors, self.unreliable, strict=True) if not flagged]
        )
        document["unreliable"] = sum(self.unreliable)
        document["poses"] = len(self.errors)
        document["missed"] = self.missed
        return document


def is_gross_error(errors: np.ndarray) -> bool:
    """Position error > 5 cm (euclidean) or any angle error > 10 deg."""
    return bool(
        np.linalg.norm(errors[:3]) > GROSS_POSITION_M or np.any(errors[3:] > GROSS_ANGLE_DEG)
    )


def gross_error_count(errors: list[np.ndarray]) -> int:
    return sum(is_gross_error(row) for row in errors)


def _per_axis(values: np.ndarray) -> dict[str, float | None]:
    return {axis: _number(v) for axis, v in zip(AXES, values, strict=True)}


def _number(value: float) -> float | None:
    return None if not np.isfinite(value) else round(float(value), 6)
