"""A camera's calibration as configured: pinhole intrinsics, distortion, pose in the world.

The camera service renders or captures with it and the pose service solves with it; neither
learns anything from the other at run time. World frame: Z up, floor z = 0, metres. Camera frame:
OpenCV's (x right, y down, z forward).

Two shapes validate into the same model: the model's own fields (fx, fy, cx, cy, distortion,
position_m, rotation_xyzw, ...) and the calibration file's (`fleetsight calibrate` writes it; the
arena's Camera.to_dict too): {camera_id, width, height, K (3x3), dist (5), T_world_camera (4x4),
optional rms_px, source, created}. A config's `calibration:` takes either, or a file's path.

A leaf (pydantic and the standard library only: it sits inside the camera settings, and reading
the system config must load no numpy), so the file's matrices are checked and turned into fields
here in plain Python. Matrices, projection and writing files: fleetsight.common.pinhole,
.projection and .calibration_file.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

from pydantic import Field, field_validator, model_validator

from .settings import StrictModel

LOOKING_STRAIGHT_DOWN = [1.0, 0.0, 0.0, 0.0]
"""Camera rotation in the world for a camera looking down: camera x = world x, y = -y, z = -z."""

FILE_KEYS = frozenset({"camera_id", "width", "height", "K", "dist", "T_world_camera"})
"""The calibration file's required keys."""
OPTIONAL_FILE_KEYS = frozenset({"rms_px", "source", "created"})
_MATRIX_KEYS = frozenset({"K", "dist", "T_world_camera"})
"""Keys only the file shape has: any of them marks a dict as the file shape."""


class CameraCalibration(StrictModel):
    """Defaults: a RealSense D435i-like colour stream at 640x480, 2 m above the floor.

    Files: fleetsight.common.calibration_file (read_calibration, write_calibration, ...).
    """

    camera_id: str | None = Field(
        None, description="camera this calibration belongs to (files carry it)"
    )
    rms_px: float | None = Field(
        None, ge=0, description="reprojection RMS of the intrinsic calibration"
    )
    source: str | None = Field(
        None, description="how it was made, e.g. 'charuco 6x4 0.04 m, 23 views'"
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

    @model_validator(mode="before")
    @classmethod
    def _from_the_file_shape(cls, data: Any) -> Any:
        if isinstance(data, dict) and _MATRIX_KEYS & set(data):
            return fields_of_file(data)
        return data

    @field_validator("distortion")
    @classmethod
    def _five_coefficients(cls, values: list[float]) -> list[float]:
        if len(values) != 5:
            raise ValueError("distortion needs 5 coefficients: k1, k2, p1, p2, k3")
        return values


def read_calibration_json(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The JSON object in a calibration file; ValueError with the path and the reason."""
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as error:
        raise ValueError(f"cannot read calibration {path}: {error.strerror or error}") from error
    except (UnicodeDecodeError, json.JSONDecodeError) as error:
        raise ValueError(f"cannot read calibration {path}: not JSON ({error})") from error
    if not isinstance(data, dict):
        raise ValueError(f"calibration {path} must hold a JSON object")
    return data


def fields_of_file(data: dict[str, Any]) -> dict[str, Any]:
    """The model's fields from the file shape; ValueError naming the key that is wrong."""
    missing = FILE_KEYS - set(data)
    unknown = set(data) - FILE_KEYS - OPTIONAL_FILE_KEYS
    if missing or unknown:
        raise ValueError(f"calibration keys: missing {sorted(missing)}, unknown {sorted(unknown)}")
    K = _matrix(data, "K", 3, 3)
    pose = _matrix(data, "T_world_camera", 4, 4)
    if abs(K[0][1]) > 1e-9 or abs(K[1][0]) > 1e-9 or not _close(K[2], [0.0, 0.0, 1.0], 1e-9):
        raise ValueError("calibration 'K' must be [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] (no skew)")
    fields = {
        "camera_id": data["camera_id"],
        "width": data["width"],
        "height": data["height"],
        "fx": K[0][0],
        "fy": K[1][1],
        "cx": K[0][2],
        "cy": K[1][2],
        "distortion": _matrix(data, "dist", 1, 5)[0],
        "position_m": [row[3] for row in pose[:3]],
        "rotation_xyzw": quaternion_from_rotation_rows(_rigid_rotation(pose)),
    }
    return fields | {key: data[key] for key in OPTIONAL_FILE_KEYS if key in data}


def _matrix(data: dict[str, Any], key: str, rows: int, columns: int) -> list[list[float]]:
    """`data[key]` as `rows` lists of `columns` finite floats (a vector: rows == 1, unnested)."""
    value = data[key]
    nested = [value] if rows == 1 else value
    shape = f"({columns},)" if rows == 1 else f"({rows}, {columns})"
    if not isinstance(nested, list) or len(nested) != rows:
        raise ValueError(f"calibration {key!r} must be finite numbers with shape {shape}")
    matrix = []
    for row in nested:
        if not isinstance(row, list) or len(row) != columns:
            raise ValueError(f"calibration {key!r} must be finite numbers with shape {shape}")
        if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in row):
            raise ValueError(f"calibration {key!r} is not numeric: {row!r}")
        if not all(math.isfinite(v) for v in row):
            raise ValueError(f"calibration {key!r} must be finite numbers with shape {shape}")
        matrix.append([float(v) for v in row])
    return matrix


def _close(values: list[float], expected: list[float], tolerance: float) -> bool:
    return all(abs(a - b) <= tolerance for a, b in zip(values, expected, strict=True))


def _rigid_rotation(world_from_camera: list[list[float]]) -> list[list[float]]:
    if not _close(world_from_camera[3], [0.0, 0.0, 0.0, 1.0], 1e-9):
        raise ValueError("calibration 'T_world_camera' last row must be [0, 0, 0, 1]")
    r = [row[:3] for row in world_from_camera[:3]]
    orthonormal = all(
        abs(sum(r[i][k] * r[j][k] for k in range(3)) - (1.0 if i == j else 0.0)) <= 1e-5
        for i in range(3)
        for j in range(3)
    )
    determinant = (
        r[0][0] * (r[1][1] * r[2][2] - r[1][2] * r[2][1])
        - r[0][1] * (r[1][0] * r[2][2] - r[1][2] * r[2][0])
        + r[0][2] * (r[1][0] * r[2][1] - r[1][1] * r[2][0])
    )
    if not orthonormal or determinant < 0:
        raise ValueError("calibration 'T_world_camera' rotation block is not a rotation")
    return r


def quaternion_from_rotation_rows(m: list[list[float]]) -> list[float]:
    """Unit (x, y, z, w) quaternion, w >= 0, of the rotation in the rows of a (4, 4) or (3, 3)
    matrix: fleetsight.common.geometry.quaternion_from_rotation's branches in Python floats (no
    numpy here; the same to round-off, at a tenth of the cost for one matrix)."""
    trace = m[0][0] + m[1][1] + m[2][2]
    if trace > 0:
        s = 2.0 * math.sqrt(trace + 1.0)
        q = [(m[2][1] - m[1][2]) / s, (m[0][2] - m[2][0]) / s, (m[1][0] - m[0][1]) / s, s / 4]
    elif m[0][0] > m[1][1] and m[0][0] > m[2][2]:
        s = 2.0 * math.sqrt(1.0 + m[0][0] - m[1][1] - m[2][2])
        q = [s / 4, (m[0][1] + m[1][0]) / s, (m[0][2] + m[2][0]) / s, (m[2][1] - m[1][2]) / s]
    elif m[1][1] > m[2][2]:
        s = 2.0 * math.sqrt(1.0 + m[1][1] - m[0][0] - m[2][2])
        q = [(m[0][1] + m[1][0]) / s, s / 4, (m[1][2] + m[2][1]) / s, (m[0][2] - m[2][0]) / s]
    else:
        s = 2.0 * math.sqrt(1.0 + m[2][2] - m[0][0] - m[1][1])
        q = [(m[0][2] + m[2][0]) / s, (m[1][2] + m[2][1]) / s, s / 4, (m[1][0] - m[0][1]) / s]
    norm = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    sign = -1.0 if q[3] < 0 else 1.0
    return [sign * c / norm for c in q]
