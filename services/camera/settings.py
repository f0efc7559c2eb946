"""Camera service configuration: one entry per camera in the system config's `cameras` list."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from fleetsight.common.calibration import CameraCalibration
from fleetsight.common.settings import StrictModel, choice_of
from fleetsight.proto.messages import CameraId

from .sources.device import DeviceSourceSettings, RealSenseSourceSettings
from .sources.files import ImagesSourceSettings, VideoSourceSettings
from .sources.sim import SimSourceSettings
from .sources.synthetic import SyntheticSourceSettings

# One member per source type, chosen by its `type` field.
SourceSettings = choice_of(
    SyntheticSourceSettings,
    SimSourceSettings,
    VideoSourceSettings,
    ImagesSourceSettings,
    DeviceSourceSettings,
    RealSenseSourceSettings,
    default="sim",
)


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

    def effective_calibration(self) -> CameraCalibration:
        """What the pose service solves with: the simulator's own for `sim`, else `calibration`."""
        if isinstance(self.source, SimSourceSettings):
            from fleetsight.arena.scene import camera_from_config

            from .sources.sim import calibration_of

            return calibration_of(camera_from_config(self.source.arena.camera))
        return self.calibration
