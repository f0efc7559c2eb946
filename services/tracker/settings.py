"""Tracker service configuration: the algorithm (DeepSORT, deepsort/settings.py, or the
foundation's nearest-neighbour tracker) and the service's own state file and time step.

Every default is written here or in deepsort/settings.py once; docs/tracker.md says why. The
implementations (nearest.py, deepsort/) import these models, never the reverse.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Final, Literal

from pydantic import Field

from fleetsight.common.settings import StrictModel, choice_of

from .deepsort.settings import NAME as DEEPSORT
from .deepsort.settings import DeepSortSettings
from .glomot.settings import GlomotSettings

NEAREST_NEIGHBOUR: Final = "nearest_neighbour"


class NearestNeighbourSettings(StrictModel):
    type: Literal["nearest_neighbour"] = NEAREST_NEIGHBOUR
    gate_m: float = Field(0.25, gt=0, description="largest distance a robot moves between matches")
    n_init: int = Field(3, ge=1, description="hits before a track is confirmed")
    max_age: int = Field(15, ge=1, description="missed frames before a lost track is deleted")
    position_gain: float = Field(0.7, gt=0, le=1, description="alpha: weight of the new position")
    velocity_gain: float = Field(0.3, gt=0, le=1, description="beta: weight of the new velocity")


class AutoSettings(StrictModel):
    """Per camera: GLoMOT when the measured keyframe rate is low, DeepSORT otherwise."""

    type: Literal["auto"] = "auto"
    glomot_below_hz: float = Field(
        10.0, gt=0, description="GLoMOT where the camera's keyframe rate is under this"
    )
    measure_frames: int = Field(
        5,
        ge=2,
        description="frames whose capture times measure the rate (the median interval); DeepSORT "
        "tracks the first ones meanwhile; measured on over the last this many, a rate 10 % "
        "across the threshold switches again (a warm-up, a change of load); a switch starts the "
        "tracks afresh",
    )
    deepsort: DeepSortSettings = Field(default_factory=DeepSortSettings)
    glomot: GlomotSettings = Field(default_factory=GlomotSettings)


# The algorithm its `type` names: the adapted DeepSORT (default), the foundation's simple
# nearest-neighbour tracker, GLoMOT (glomot/settings.py) for low keyframe rates, or auto (one of the
# two per camera by its measured keyframe rate).
if TYPE_CHECKING:  # what the validated field holds
    AlgorithmSettings = DeepSortSettings | NearestNeighbourSettings | GlomotSettings | AutoSettings
else:  # chosen by its `type` key, deepsort when absent
    AlgorithmSettings = choice_of(
        DeepSortSettings, NearestNeighbourSettings, GlomotSettings, AutoSettings, default=DEEPSORT
    )


class TrackerSettings(StrictModel):
    cameras: str = Field("*", description="camera id to serve, or * for every camera")
    input: Literal["poses", "detections"] = Field(
        "poses",
        description="poses: track on the floor in metres; detections: track image boxes "
        "(when no pose service runs). DeepSORT's state_space follows this.",
    )
    algorithm: AlgorithmSettings = Field(default_factory=DeepSortSettings)
    state_file: str | None = Field(
        None,
        description="DeepSORT and GLoMOT: save the tracks here (on stop and every "
        "state_save_period_s) and restore them at start, so IDs survive a restart",
    )
    state_save_period_s: float = Field(5.0, gt=0)
    default_frame_interval_s: float = Field(
        1 / 30, gt=0, description="nearest_neighbour: assumed time step for a stream's first frame"
    )
    clock_resync_frames: int = Field(
        30,
        ge=2,
        description="frames in a row, each captured before the camera's last accepted frame but "
        "in order among themselves, after which the tracker follows the camera's clock (a clock "
        "stepped back, a stamp restored from the state file); the ones before are refused as "
        "time_backwards or out_of_order",
    )
