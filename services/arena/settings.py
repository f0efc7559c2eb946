"""Configuration of a simulated arena (pydantic, unknown keys rejected): a leaf module.

Ranges are (low, high) pairs: each sequence draws one value from its seed, so a fixed value is
written as (v, v). Defaults: 5 robots in formation, camera 1.5 m up, 640x480, 30 fps.

Only pydantic and the standard library here, so that reading a configuration (the system config,
the pose process's calibrations) does not load the simulator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

from pydantic import Field, model_validator

from fleetsight.common.settings import StrictModel

Range = tuple[float, float]

CameraPresetName = Literal["d435i_640x480", "d435i_1920x1080"]
FloorStyle = Literal["tiles", "concrete", "planks", "checker", "speckle", "stripes"]


@dataclass(frozen=True)
class CameraPreset:
    """A camera model's colour stream: image size (px), intrinsics (px), OpenCV distortion."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    dist: tuple[float, float, float, float, float]
    """k1, k2, p1, p2, k3."""

    @property
    def frame(self) -> str:
        """The frame size as the benches name it, e.g. "640x480"."""
        return f"{self.width}x{self.height}"


# Intel RealSense D435i colour stream, typical factory values; distortion is small and made up
# (RealSense reports ~zero), enough to exercise the distortion path everywhere downstream.
_D435I_DISTORTION = (0.05, -0.10, 0.0008, -0.0005, 0.02)
CAMERA_PRESETS: dict[CameraPresetName, CameraPreset] = {
    "d435i_640x480": CameraPreset(640, 480, 615.0, 615.0, 320.0, 240.0, _D435I_DISTORTION),
    "d435i_1920x1080": CameraPreset(1920, 1080, 1380.0, 1380.0, 960.0, 540.0, _D435I_DISTORTION),
}
PRESET_BY_FRAME: dict[str, CameraPresetName] = {
    preset.frame: name for name, preset in CAMERA_PRESETS.items()
}
"""The benches' frame sizes ("640x480", "1920x1080") and the preset that renders each."""


def _ordered(value: Range) -> Range:
    if value[0] > value[1]:
        raise ValueError(f"range low > high: {value}")
    return value


class CameraConfig(StrictModel):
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

    @property
    def intrinsics(self) -> CameraPreset:
        """The preset's image size, intrinsics and distortion."""
        return CAMERA_PRESETS[self.preset]


class LightingConfig(StrictModel):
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


class EffectsConfig(StrictModel):
    noise_sigma: Range = (1.5, 4.0)
    exposure_ms: Range = (4.0, 12.0)
    shadow_strength: Range = (0.3, 0.6)
    jpeg_quality: int | None = Field(None, ge=10, le=100, description="None: no JPEG artefacts")
    antialias: bool = True


class DepthConfig(StrictModel):
    enabled: bool = False
    noise: bool = True
    holes: bool = True


class RenderConfig(StrictModel):
    floor_style: FloorStyle | Literal["random"] = "random"
    lighting: LightingConfig = LightingConfig()
    effects: EffectsConfig = EffectsConfig()
    depth: DepthConfig = DepthConfig()


class FormationConfig(StrictModel):
    leader_path: Literal["circle", "figure_eight", "waypoints"] = "circle"
    path_scale: float = Field(
        1.0, gt=0, le=3.0, description="path half-size / smaller half-extent of the view"
    )
    leader_speed_mps: float = Field(0.2, gt=0, le=2.0)
    shape: Literal["double_column", "wedge", "line", "column", "grid"] = "double_column"
    spacing_m: float = Field(0.44, gt=0.2, le=3.0)
    gain_per_s: float = Field(2.0, gt=0, description="how hard followers pull towards their slot")


class RandomMotionConfig(StrictModel):
    max_speed_mps: float = Field(0.4, gt=0, le=3.0)
    max_accel_mps2: float = Field(0.8, gt=0)
    max_yaw_rate_dps: float = Field(120.0, gt=0)
    max_yaw_accel_dps2: float = Field(360.0, gt=0)
    spin_probability: float = Field(0.15, ge=0, le=1)
    stop_probability: float = Field(0.2, ge=0, le=1)
    stop_seconds: tuple[float, float] = (0.5, 2.0)
    close_pass_probability: float = Field(0.25, ge=0, le=1)
    overspeed_factor: float = Field(
        1.5, ge=1.0, description="the separation push may take a robot up to this x max_speed_mps"
    )
    interrupt_rate_per_s: float = Field(
        0.0,
        ge=0,
        description="erratic driving: while faster than half max_speed_mps, how often per second "
        "a robot breaks off its drive to stop dead or reverse (0: never, no random draws)",
    )
    interrupt_reverse_share: float = Field(
        0.5, ge=0, le=1, description="of those interruptions, the share that reverse (else stop)"
    )
    reverse_distance_m: tuple[float, float] = Field(
        (0.8, 1.5), description="how far back a reversing robot drives (before the roam clip)"
    )


class MotionConfig(StrictModel):
    mode: Literal["formation", "random", "mixed"] = "formation"
    robots: int = Field(5, ge=1, le=20)
    min_separation_m: float = Field(0.42, ge=0, description="centre distance the robots keep")
    contact_distance_m: float = Field(
        0.3,
        ge=0,
        description="robots are solid: after every step, centres closer than this are pushed "
        "apart (the gentle separation push alone let followers cutting a turn drive through "
        "each other); 0 turns it off",
    )
    outside_margin_m: float = Field(
        0.4, ge=0, description="how far beyond the view random robots roam"
    )
    formation: FormationConfig = FormationConfig()
    random: RandomMotionConfig = RandomMotionConfig()


FAST_YAW_RATE_DPS = math.degrees(3.0)
"""3 rad/s: a racing robot's turn, faster than anything MOT17's pedestrians do."""

FAST_ERRATIC_MOTION = MotionConfig(
    mode="random",
    robots=5,
    random=RandomMotionConfig(
        max_speed_mps=2.0,
        max_accel_mps2=6.0,  # at 2 m/s, a path curving as hard as that is a 3 rad/s turn
        max_yaw_rate_dps=FAST_YAW_RATE_DPS,
        max_yaw_accel_dps2=1080.0,
        spin_probability=0.15,
        stop_probability=0.25,
        stop_seconds=(0.3, 1.2),
        close_pass_probability=0.35,
        overspeed_factor=1.0,  # 2 m/s is the top speed, separation push included
        interrupt_rate_per_s=0.6,
        interrupt_reverse_share=0.6,
    ),
    # Waypoints inside the view: with the random mode's 0.4 m beyond it, robot centres were outside
    # the view half the time (about 50 exits per 1000-frame sequence): re-entries, not pace.
    outside_margin_m=0.0,
)
"""Fast, erratic robots (issue 13; `eval tracking --arena --scenario fast`): 5 robots driving on
their own at up to 2 m/s, turning at up to 3 rad/s, stopping dead and reversing mid-drive; solid
as every arena robot is (contact_distance_m)."""


CROWDED_MOTION = MotionConfig(
    mode="random",
    robots=20,
    # Solid at a robot's length: the longest type is 0.36 m bumper to tail and 0.3 m wide, so two
    # robots cannot merge head-on (the default 0.3 m only keeps them apart side by side).
    contact_distance_m=0.36,
    min_separation_m=0.42,
    random=RandomMotionConfig(
        max_speed_mps=1.5,
        max_accel_mps2=3.0,
        max_yaw_rate_dps=180.0,
        max_yaw_accel_dps2=720.0,
        spin_probability=0.1,
        stop_probability=0.15,
        stop_seconds=(0.3, 1.5),
        close_pass_probability=0.5,  # half the drives aim just past another robot
        overspeed_factor=1.0,  # 1.5 m/s is the top speed, separation push included
    ),
    # Waypoints up to 0.3 m beyond the view region (0.15 m inside the image's edge): robots drive
    # out of the picture and back, about one exit per second among the 20, most back within 1.5 s
    # (0.5 m: half as many again, and more of them gone for longer than a tracker's memory).
    outside_margin_m=0.3,
)
"""The crowded case (issue 14; `eval tracking --arena --scenario crowded`): 20 look-alike robots
driving on their own at up to 1.5 m/s, crossing paths and passing close (half the drives aim just
past another robot), leaving the view and coming back; solid at 0.36 m between centres."""


class ArenaConfig(StrictModel):
    seed: int = Field(0, ge=0)
    fps: float = Field(30.0, gt=0.0, le=240.0)
    camera: CameraConfig = CameraConfig()
    motion: MotionConfig = MotionConfig()
    render: RenderConfig = RenderConfig()
    robot_types: list[str] | None = Field(
        None,
        description="type name per robot; None: robot 0 is the leader type (class 0), the rest "
        "cycle through the other types",
    )
    registry_path: str | None = None

    @model_validator(mode="after")
    def _types_match_count(self) -> ArenaConfig:
        if self.robot_types is not None and len(self.robot_types) != self.motion.robots:
            raise ValueError(
                f"robot_types has {len(self.robot_types)} names for {self.motion.robots} robots"
            )
        return self


class ExportSettings(StrictModel):
    """One sequence `fleetsight sim export` writes (its flags' defaults are these)."""

    robots: int = 5
    frames: int = 600
    height_m: float = Field(1.5, description="camera height, metres")
    fps: float = Field(30.0, description="simulation frame rate")
    seed: int = Field(0, description="below 10000: a training sequence; 10000 and up: evaluation")
    purpose: Literal["training", "evaluation"] = Field(
        "training", description="checked against the seed's side of the split"
    )
    image_format: Literal["png", "jpg"] = "png"
    keyframe_every: int = Field(
        1, description="keep every n-th frame of the full-rate simulation (fps / n)"
    )
    write_depth: bool = Field(False, description="aligned depth, 16-bit PNG in millimetres")
