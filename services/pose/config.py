"""Pose service configuration. Calibrations come from the system config's `cameras` list."""

from __future__ import annotations

from pydantic import Field

from fleetsight.common.settings import StrictModel

from .planar import PlanarSolverSettings


class PoseSettings(StrictModel):
    cameras: str = Field("*", description="camera id to serve, or * for every calibrated camera")
    solver: PlanarSolverSettings = Field(default_factory=PlanarSolverSettings)
