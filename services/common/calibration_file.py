"""The calibration file: JSON {camera_id, width, height, K (3x3), dist (5), T_world_camera (4x4),
optional rms_px, source, created}; the arena's Camera.to_dict() writes the same shape.

Every problem is a ConfigError that names the key, so a hand-edited file fails with the reason.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np
import pydantic

from .calibration import CameraCalibration
from .errors import ConfigError
from .geometry import quaternion_from_rotation
from .pinhole import CALIBRATION_KEYS, camera_matrix, world_from_camera

_OPTIONAL_FILE_KEYS = frozenset({"rms_px", "source", "created"})


def calibration_from_dict(data: dict[str, Any]) -> CameraCalibration:
    """The calibration a file's JSON object describes; ConfigError with the reason otherwise."""
    if not isinstance(data, dict):
        raise ConfigError("a calibration must be a JSON object")
    missing = CALIBRATION_KEYS - set(data)
    unknown = set(data) - CALIBRATION_KEYS - _OPTIONAL_FILE_KEYS
    if missing or unknown:
        raise ConfigError(f"calibration keys: missing {sorted(missing)}, unknown {sorted(unknown)}")
    K = _matrix(data, "K", (3, 3))
    pose = _matrix(data, "T_world_camera", (4, 4))
    if abs(K[0, 1]) > 1e-9 or not np.allclose(K[2], [0, 0, 1]):
        raise ConfigError("calibration 'K' must be [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] (no skew)")
    try:
        return CameraCalibration(
            camera_id=data["camera_id"],
            width=data["width"],
            height=data["height"],
            fx=K[0, 0],
            fy=K[1, 1],
            cx=K[0, 2],
            cy=K[1, 2],
            distortion=[float(v) for v in _matrix(data, "dist", (5,))],
            position_m=[float(v) for v in pose[:3, 3]],
            rotation_xyzw=quaternion_from_rotation(_rigid_rotation(pose)),
            rms_px=data.get("rms_px"),
            source=data.get("source"),
            created=data.get("created"),
        )
    except pydantic.ValidationError as error:
        raise ConfigError(f"invalid calibration: {error}") from error


def calibration_to_dict(calibration: CameraCalibration) -> dict[str, Any]:
    """The file's JSON object (optional keys only where set)."""
    data: dict[str, Any] = {
        "camera_id": calibration.camera_id,
        "width": calibration.width,
        "height": calibration.height,
        "K": camera_matrix(calibration).tolist(),
        "dist": [float(v) for v in calibration.distortion],
        "T_world_camera": world_from_camera(calibration).tolist(),
    }
    for key in sorted(_OPTIONAL_FILE_KEYS):
        if getattr(calibration, key) is not None:
            data[key] = getattr(calibration, key)
    return data


def read_calibration(path: str | Path) -> CameraCalibration:
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise ConfigError(f"cannot read calibration {path}: {error}") from error
    return calibration_from_dict(data)


def write_calibration(calibration: CameraCalibration, path: str | Path) -> Path:
    """Write atomically (temporary file, then rename) so a watcher never reads half a file."""
    if calibration.camera_id is None:
        raise ConfigError("a calibration file needs a camera_id")
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    temporary = target.with_name(f".{target.name}.{os.getpid()}.tmp")
    text = json.dumps(calibration_to_dict(calibration), indent=2) + "\n"
    temporary.write_text(text, encoding="utf-8")
    os.replace(temporary, target)
    return target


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
