"""Tracker service configuration."""

from __future__ import annotations

from pydantic import Field

from fleetsight.common.settings import StrictModel

from .nearest import NearestNeighbourSettings


class TrackerSettings(StrictModel):
    cameras: str = Field("*", description="camera id to serve, or * for every camera")
    algorithm: NearestNeighbourSettings = Field(default_factory=NearestNeighbourSettings)
    default_frame_interval_s: float = Field(
        1 / 30, gt=0, description="assumed time step for a stream's first frame"
    )
