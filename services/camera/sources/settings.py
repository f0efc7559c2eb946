"""Every camera source's settings, chosen by `type`: a leaf, so reading a camera's configuration
loads no source (the sim's arena, OpenCV, pyrealsense2); make_source imports only the chosen one.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Literal

from pydantic import Field, model_validator

from fleetsight.arena.settings import ArenaConfig
from fleetsight.common.settings import StrictModel, choice_of


class SyntheticSourceSettings(StrictModel):
    type: Literal["synthetic"] = "synthetic"
    robots: int = Field(5, ge=0, le=20)
    seed: int = Field(0, ge=0)
    fps: float = Field(30.0, gt=0, le=240)
    formation_radius_m: float = Field(0.5, gt=0)
    angular_speed_radps: float = Field(0.5, description="formation's speed around the circle")
    noise_sigma: float = Field(3.0, ge=0, description="Gaussian sensor noise, grey levels")
    frames: int | None = Field(None, ge=1, description="stop after this many; None runs forever")


def demo_arena() -> ArenaConfig:
    """The demo's lab: 5 look-alike robots in a double-column formation whose leader drives a
    figure-eight, seen from 2 m (high enough that the formation stays in view), at 15 fps so the
    detector's CPU is not spent rendering frames it would skip."""
    return ArenaConfig.model_validate(
        {
            "fps": 15.0,
            "camera": {"height_m": 2.0},
            "motion": {
                "mode": "formation",
                "robots": 5,
                "formation": {"leader_path": "figure_eight", "path_scale": 0.5},
            },
        }
    )


class SimSourceSettings(StrictModel):
    type: Literal["sim"] = "sim"
    arena: ArenaConfig = Field(
        default_factory=demo_arena, description="robots, camera, motion, rendering"
    )
    frames: int | None = Field(
        None, ge=1, description="stop (or loop) after this many; None: forever"
    )
    loop: bool = Field(False, description="with `frames`: start the sequence again")

    @property
    def fps(self) -> float:
        return self.arena.fps

    @model_validator(mode="before")
    @classmethod
    def _arena_over_the_demo(cls, data: Any) -> Any:
        """`arena: {seed: 3}` changes the demo scene's seed and keeps the rest of it."""
        if isinstance(data, dict) and isinstance(data.get("arena"), dict):
            data = {**data, "arena": _deep_merge(demo_arena().model_dump(), data["arena"])}
        return data


def _deep_merge(base: dict[str, Any], override: dict[str, Any]) -> dict[str, Any]:
    merged = dict(base)
    for key, value in override.items():
        merged[key] = (
            _deep_merge(base[key], value)
            if isinstance(value, dict) and isinstance(base.get(key), dict)
            else value
        )
    return merged


PipelineService = Literal["detector", "pose", "tracker", "gateway"]


class FileStartSettings(StrictModel):
    """When a file source plays its first frame. A live camera's frames are now or never; a
    recording's are not, and one played while the detector still loads its model is lost."""

    wait_for: list[PipelineService] | None = Field(
        None,
        description="services that must be alive on Zenoh before the first frame; None: the "
        "stages the frames go through (detector, pose unless the tracker tracks detections, "
        "tracker); []: start at once",
    )
    start_timeout_s: float = Field(
        60.0, gt=0, description="start anyway (with a warning) after waiting this long"
    )


class VideoSourceSettings(FileStartSettings):
    type: Literal["video"] = "video"
    path: str = Field(description="a video file OpenCV can read (mp4, avi, mkv...)")
    fps: float | None = Field(None, gt=0, le=240, description="default: the file's own frame rate")
    loop: bool = Field(False, description="start again at the end instead of ending")


class ImagesSourceSettings(FileStartSettings):
    type: Literal["images"] = "images"
    path: str = Field(description="a folder of images, read in sorted file-name order")
    fps: float = Field(10.0, gt=0, le=240)
    loop: bool = False


class DeviceSourceSettings(StrictModel):
    type: Literal["device"] = "device"
    device: int | str = Field(
        0, description="V4L2 index (0 is /dev/video0) or an rtsp:// or http:// URL"
    )
    width: int | None = Field(None, gt=0, description="request this width from the device")
    height: int | None = Field(None, gt=0)
    fps: float = Field(30.0, gt=0, le=240)


class RealSenseSourceSettings(StrictModel):
    type: Literal["realsense"] = "realsense"
    serial: str | None = Field(None, description="device serial number; None: the first one found")
    width: int = Field(640, gt=0)
    height: int = Field(480, gt=0)
    fps: int = Field(30, gt=0, le=90)
    depth: bool = Field(True, description="also stream depth aligned to the colour image")


if TYPE_CHECKING:  # what choice_of builds, as a type checker can read it
    SourceSettings = (
        SyntheticSourceSettings
        | SimSourceSettings
        | VideoSourceSettings
        | ImagesSourceSettings
        | DeviceSourceSettings
        | RealSenseSourceSettings
    )
else:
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
