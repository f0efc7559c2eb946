"""The calibration file: JSON {camera_id, width, height, K (3x3), dist (5), T_world_camera (4x4),
optional rms_px, source, created}; the arena's Camera.to_dict() writes the same shape.

Reading it is the settings leaf's (fleetsight.common.calibration: a config's `calibration:` takes
the same file by path or inline); this module adds the numpy side, writing, and ConfigError.
Every problem is a ConfigError that names the key, so a hand-edited file fails with the reason.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import pydantic

from .calibration import (
    OPTIONAL_FILE_KEYS,
    CameraCalibration,
    fields_of_file,
    read_calibration_json,
)
from .errors import ConfigError
from .pinhole import camera_matrix, world_from_camera


def calibration_from_dict(data: dict[str, Any]) -> CameraCalibration:
    """The calibration a file's JSON object describes; ConfigError with the reason otherwise."""
    if not isinstance(data, dict):
        raise ConfigError("a calibration must be a JSON object")
    try:
        return CameraCalibration.model_validate(fields_of_file(data))
    except pydantic.ValidationError as error:
        problems = "; ".join(
            f"{'.'.join(str(p) for p in problem['loc'])}: {problem['msg']}"
            for problem in error.errors(include_url=False)
        )
        raise ConfigError(f"invalid calibration: {problems}") from error
    except ValueError as error:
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
    for key in sorted(OPTIONAL_FILE_KEYS):
        if getattr(calibration, key) is not None:
            data[key] = getattr(calibration, key)
    return data


def read_calibration(path: str | Path) -> CameraCalibration:
    try:
        data = read_calibration_json(path)
    except ValueError as error:
        raise ConfigError(str(error)) from error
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
