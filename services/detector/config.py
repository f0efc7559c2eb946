"""Detector service configuration."""

from __future__ import annotations

from pydantic import Field

from fleetsight.common.settings import StrictModel

from .colour_blob import ColourBlobSettings


class DetectorSettings(StrictModel):
    cameras: str = Field("*", description="camera id to serve, or * for every camera")
    model: ColourBlobSettings = Field(default_factory=ColourBlobSettings)
