"""Camera service configuration: one entry per camera in the system config's `cameras` list."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field

from fleetsight.common.calibration import CameraCalibration
from fleetsight.common.settings import StrictModel
from fleetsight.proto.messages import CameraId

from .sources.synthetic import SyntheticSourceSettings

# One member per source type, chosen by its `type` field (video, images, device... join here).
SourceSettings = Annotated[SyntheticSourceSettings, Field(discriminator="type")]


class CameraSettings(StrictModel):
    id: CameraId = "cam0"
    source: SourceSettings = Field(default_factory=SyntheticSourceSettings)
    calibration: CameraCalibration = Field(default_factory=CameraCalibration)
    encoding: Literal["bgr8", "jpeg"] = Field(
        "bgr8", description="bgr8 (raw) on one host; jpeg for links between hosts"
    )
    jpeg_quality: int = Field(90, ge=1, le=100)
