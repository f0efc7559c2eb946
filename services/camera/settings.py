"""Camera service configuration: one entry per camera in the system config's `cameras` list.

A leaf: the pose process reads the cameras' calibrations (fleetsight.camera.calibration) without
loading any source.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from fleetsight.common.calibration import CameraCalibration
from fleetsight.common.settings import StrictModel
from fleetsight.proto.messages import CameraId

from .sources.settings import SimSourceSettings, SourceSettings


class CameraSettings(StrictModel):
    id: CameraId = "cam0"
    source: SourceSettings = Field(default_factory=SimSourceSettings)
    calibration: CameraCalibration = Field(
        default_factory=CameraCalibration,
        description="intrinsics and pose in the world; a `sim` source brings its own exact one",
    )
    encoding: Literal["bgr8", "jpeg"] = Field(
        "bgr8", description="bgr8 (raw) on one host; jpeg for links between hosts"
    )
    jpeg_quality: int = Field(90, ge=1, le=100)
