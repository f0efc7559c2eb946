"""Configuration of a simulated arena (pydantic, unknown keys rejected).

Ranges are (low, high) pairs: each sequence draws one value from its seed, so a fixed value is
written as (v, v). Defaults: 5 robots in formation, camera 1.5 m up, 640x480, 30 fps.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from fleetsight.arena.camera import CameraPresetName
from fleetsight.arena.floor import FloorStyle
from fleetsight.arena.motion import MotionConfig

Range = tuple[float, float]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


def _ordered(value: Range) -> Range:
    if value[0] > value[1]:
        raise ValueError(f"range low > high: {value}")
    return value


class CameraConfig(_Strict):
    camera_id: str = "cam0"
    preset: CameraPresetName = "d435i_640x480"
    height_m: float = Field(1.5, ge=0.3, le=4.0)
    tilt_deg: float = Field(0.0, ge=0.0, le=45.0)
    yaw_deg: float = 0.0
    x_m: float = 0.0
    y_m: float = 0.0
    distortion: bool = True
    calibration: dict[str, Any] | None = Field(
        None,
        description="a full calibration dict (Camera.to_dict format); overrides every other field",
    )


class LightingConfig(_Strict):
    elevation_deg: Range = (40.0, 80.0)
    ambient: Range = (0.35, 0.55)
    diffuse: Range = (0.45, 0.7)
    gain: Range = (0.8, 1.15)
    flicker_amplitude: Range = (0.0, 0.12)
    flicker_period_s: Range = (6.0, 30.0)

    @model_validator(mode="after")
    def _ranges(self) -> LightingConfig:
        for name in type(self).model_fields:
            _ordered(getattr(self, name))
        return self


class EffectsConfig(_Strict):
    noise_sigma: Range = (1.5, 4.0)
    exposure_ms: Range = (4.0, 12.0)
    shadow_strength: Range = (0.3, 0.6)
    jpeg_quality: int | None = Field(None, ge=10, le=100, description="None: no JPEG artefacts")
    antialias: bool = True


class DepthConfig(_Strict):
    enabled: bool = False
    noise: bool = True
    holes: bool = True


class RenderConfig(_Strict):
    floor_style: FloorStyle | Literal["random"] = "random"
    lighting: LightingConfig = LightingConfig()
    effects: EffectsConfig = EffectsConfig()
    depth: DepthConfig = DepthConfig()


class ArenaConfig(_Strict):
    seed: int = Field(0, ge=0)
    fps: float = Field(30.0, gt=0.0, le=240.0)
    camera: CameraConfig = CameraConfig()
    motion: MotionConfig = MotionConfig()
    render: RenderConfig = RenderConfig()
    robot_types: list[str] | None = Field(
        None,
        description="type name per robot; None: robot 0 is the leader type (class 0), the rest cycle "
        "through the other types",
    )
    registry_path: str | None = None

    @model_validator(mode="after")
    def _types_match_count(self) -> ArenaConfig:
        if self.robot_types is not None and len(self.robot_types) != self.motion.robots:
            raise ValueError(
                f"robot_types has {len(self.robot_types)} names for {self.motion.robots} robots"
            )
        return self
