"""What the gateway tells about a configured camera: its calibration (intrinsics, distortion, pose
in the world) as the pose service solves with it.

The gateway may not import the camera package (its contract), so this repeats, from the settings
alone, what fleetsight.camera.calibration.effective_calibration decides: a sim camera's
calibration is computed from its arena camera (fleetsight.common.pinhole, the numbers the arena
renders with), a synthetic one's is the configured or default calibration, a real camera's is
the configured one, or the file `<pose.calibration_dir>/<id>.json` the pose service watches.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from fleetsight.common.calibration import CameraCalibration
from fleetsight.common.calibration_file import read_calibration
from fleetsight.common.errors import ConfigError
from fleetsight.common.pinhole import Pinhole, calibration_of
from fleetsight.settings import FleetSightSettings


def camera_calibration(
    settings: FleetSightSettings, camera_id: str
) -> tuple[CameraCalibration | None, str]:
    """The camera's calibration (None when it has none yet) and where it came from."""
    camera = next(c for c in settings.cameras if c.id == camera_id)
    directory = settings.pose.calibration_dir
    if directory is not None:
        path = Path(directory) / f"{camera_id}.json"
        try:
            return read_calibration(path), f"file {path} (pose.calibration_dir)"
        except ConfigError as error:
            return None, f"file {path} (pose.calibration_dir): {error}"
    source = camera.source
    if source.type == "sim":
        return (
            calibration_of(Pinhole.placed(source.arena.camera)),
            "computed from the arena camera (sim source)",
        )
    if camera.calibration is not None:
        return camera.calibration, "the config (cameras[].calibration)"
    if source.type == "synthetic":
        return CameraCalibration(), "the default camera (synthetic source)"
    return None, "none: the camera needs `fleetsight calibrate` (README: Real camera quick start)"


def calibration_json(calibration: CameraCalibration) -> dict[str, Any]:
    c = calibration
    return {
        "width": c.width,
        "height": c.height,
        "intrinsics": {"fx": c.fx, "fy": c.fy, "cx": c.cx, "cy": c.cy},
        "K": [[c.fx, 0.0, c.cx], [0.0, c.fy, c.cy], [0.0, 0.0, 1.0]],
        "distortion": list(c.distortion),
        "world_pose": {"translation_m": list(c.position_m), "rotation_xyzw": list(c.rotation_xyzw)},
        "rms_px": c.rms_px,
    }
