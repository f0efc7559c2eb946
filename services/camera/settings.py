"""Camera service configuration: one entry per camera in the system config's `cameras` list.

A leaf: the pose process reads the cameras' calibrations (fleetsight.camera.calibration) without
loading any source.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any, Literal

from pydantic import Field, field_validator, model_validator

from fleetsight.common.calibration import CameraCalibration, read_calibration_json
from fleetsight.common.errors import ConfigError
from fleetsight.common.settings import StrictModel
from fleetsight.proto.messages import CameraId

from .sources.settings import SimSourceSettings, SourceSettings

SOURCES_WITH_THEIR_OWN_CALIBRATION = ("sim", "synthetic")
"""`sim` computes its exact calibration from its arena camera; `synthetic` renders through the
configured calibration, the default camera when none is given. Every other source is a real
camera (or its recording) whose calibration only `fleetsight calibrate` can tell."""

HOW_TO_CALIBRATE = (
    "print a board (`fleetsight calibrate board --out board.png`), then "
    "`fleetsight calibrate intrinsics --images DIR --camera-id {id} --out {id}.json` and "
    "`fleetsight calibrate world --image floor.png --calibration {id}.json`, and set "
    "`calibration: {id}.json` on the camera (README: Real camera quick start)"
)


class CameraSettings(StrictModel):
    id: CameraId = "cam0"
    source: SourceSettings = Field(default_factory=SimSourceSettings)
    calibration: CameraCalibration | None = Field(
        None,
        description="the file `fleetsight calibrate` writes: its path (relative to the working "
        "directory) or its content inline (camera_id, width, height, K, dist, T_world_camera); "
        "required for real cameras; `sim` and `synthetic` sources bring their own",
    )
    encoding: Literal["bgr8", "jpeg"] = Field(
        "bgr8", description="bgr8 (raw) on one host; jpeg for links between hosts"
    )
    jpeg_quality: int = Field(90, ge=1, le=100)

    @field_validator("calibration", mode="before")
    @classmethod
    def _a_path_is_read(cls, value: Any) -> Any:
        """A path: the file read here (the standard library's json; the leaf loads no numpy)."""
        if isinstance(value, str | Path):
            return read_calibration_json(value)
        return value

    @model_validator(mode="after")
    def _the_calibration_is_this_cameras(self) -> CameraSettings:
        owner = self.calibration.camera_id if self.calibration else None
        if owner is not None and owner != self.id:
            raise ValueError(
                f"the calibration belongs to camera_id {owner!r}, not to camera {self.id!r}: "
                "point to this camera's file, or correct camera_id in it"
            )
        return self

    @property
    def brings_its_own_calibration(self) -> bool:
        return self.source.type in SOURCES_WITH_THEIR_OWN_CALIBRATION


def require_calibrations(cameras: Sequence[CameraSettings], calibration_dir: str | None) -> None:
    """ConfigError naming the first real camera without a calibration. With `calibration_dir`
    the pose service reads `<dir>/<id>.json` (and says so when it is missing), so none is
    needed in the entry."""
    if calibration_dir is not None:
        return
    for index, camera in enumerate(cameras):
        if camera.calibration is None and not camera.brings_its_own_calibration:
            raise ConfigError(
                f"cameras.{index}.calibration: camera {camera.id!r} ({camera.source.type} "
                "source) has no calibration, and poses from a guessed camera would be silently "
                f"wrong: {HOW_TO_CALIBRATE.format(id=camera.id)}"
            )
