"""Tracker service configuration."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from fleetsight.common.settings import StrictModel, choice_of

from .deepsort.settings import DeepSortSettings
from .nearest import NearestNeighbourSettings

# The algorithm its `type` names: the adapted DeepSORT (default) or the foundation's simple
# nearest-neighbour tracker.
AlgorithmSettings = choice_of(DeepSortSettings, NearestNeighbourSettings, default="deepsort")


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
        description="DeepSORT: save the tracks here (on stop and every state_save_period_s) and "
        "restore them at start, so IDs survive a restart",
    )
    state_save_period_s: float = Field(5.0, gt=0)
    default_frame_interval_s: float = Field(
        1 / 30, gt=0, description="nearest_neighbour: assumed time step for a stream's first frame"
    )
