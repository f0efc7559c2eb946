"""Pre-rendered arena recordings for the system benches, cached outside the repository.

A bench that used the live `sim` camera would charge the renderer (tens to hundreds of
milliseconds a frame at 1080p) to the machine perception runs on. A recording is rendered once
with `fleetsight sim export`'s code (JPEG frames, its exact calibration in camera.json) into
``$FLEETSIGHT_BENCH_CACHE`` or ~/.cache/fleetsight/bench, and played by the `images` camera
source, looping.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

CACHE_ENV = "FLEETSIGHT_BENCH_CACHE"
RECORDING_SEED = 0
"""A training-side seed (< 10,000): the benches choose nothing on it, but keep to the split."""


def cache_dir() -> Path:
    return Path(os.environ.get(CACHE_ENV) or Path.home() / ".cache" / "fleetsight" / "bench")


@dataclass(frozen=True)
class Recording:
    frame: str
    """"640x480" or "1920x1080"."""
    robots: int
    frames: int = 150
    fps: float = 30.0
    keyframe_every: int = 1
    """n: every n-th frame of the full-rate simulation (a low-frame-rate recording at fps / n)."""

    @property
    def name(self) -> str:
        rate = f"-every{self.keyframe_every}" if self.keyframe_every > 1 else ""
        return f"{self.frame}-r{self.robots}-f{self.frames}{rate}-s{RECORDING_SEED}"

    @property
    def playback_fps(self) -> float:
        return self.fps / self.keyframe_every


def arena_config(frame: str, robots: int) -> dict[str, Any]:
    """The renderer bench's scene (fleetsight.arena.benchmark): robots roaming inside the view,
    the camera 1.5 m up for up to 6 robots and 2.5 m up for more, so they fit in the image."""
    from fleetsight.arena.settings import PRESET_BY_FRAME

    return {
        "camera": {"preset": PRESET_BY_FRAME[frame], "height_m": camera_height_m(robots)},
        "motion": {"mode": "random", "robots": robots, "outside_margin_m": 0.0},
    }


def camera_height_m(robots: int) -> float:
    return 1.5 if robots <= 6 else 2.5


def ensure_recording(recording: Recording, *, say: Any = print) -> Path:
    """The recording's folder (img1/ frames, camera.json), rendered now if not cached."""
    from fleetsight.arena.export import export_sequence
    from fleetsight.arena.settings import ArenaConfig, ExportSettings

    folder = cache_dir() / recording.name
    if (folder / "camera.json").exists() and (folder / "img1").is_dir():
        return folder
    say(f"rendering recording {recording.name} into {folder} (once; cached)")
    folder.parent.mkdir(parents=True, exist_ok=True)
    sequence = ExportSettings(
        robots=recording.robots,
        frames=recording.frames,
        fps=recording.fps,
        height_m=camera_height_m(recording.robots),
        seed=RECORDING_SEED,
        image_format="jpg",
        keyframe_every=recording.keyframe_every,
    )
    config = ArenaConfig.model_validate(arena_config(recording.frame, recording.robots))
    partial = folder.with_name(folder.name + ".partial")
    export_sequence(partial, sequence, config=config, overwrite=partial.exists())
    partial.rename(folder)  # a cache entry is whole or absent
    return folder


def camera_entry(recording: Recording, folder: Path, camera_id: str = "cam0") -> dict[str, Any]:
    """A `cameras` entry playing the recording in a loop, with its exact calibration."""
    calibration = json.loads((folder / "camera.json").read_text())
    calibration["camera_id"] = camera_id
    return {
        "id": camera_id,
        "source": {
            "type": "images",
            "path": str(folder / "img1"),
            "fps": recording.playback_fps,
            "loop": True,
        },
        "calibration": calibration,
    }


def sim_camera_entry(frame: str, robots: int, fps: float, camera_id: str = "cam0") -> dict:
    """A live `sim` camera rendering the same scene as the recording."""
    return {
        "id": camera_id,
        "source": {"type": "sim", "arena": {"fps": fps, **arena_config(frame, robots)}},
    }
