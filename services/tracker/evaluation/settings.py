"""How `fleetsight eval tracking` runs our tracker on MOT data (its --config file's shape)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from fleetsight.common.settings import StrictModel

from ..deepsort.settings import DeepSortSettings
from ..glomot.settings import GlomotSettings


class DeepSortBenchmarkSettings(StrictModel):
    """How our tracker runs on MOT data (chosen on the MOT17 training half, see docs/tracker.md)."""

    min_score: float = Field(0.5, ge=0, le=1, description="detections scored below are dropped")
    reported_box: Literal["filtered", "detection"] = Field(
        "filtered", description="filtered: the Kalman box; detection: the matched detection's box"
    )
    tracker: DeepSortSettings = Field(default_factory=DeepSortSettings)
    glomot: GlomotSettings = Field(
        default_factory=GlomotSettings, description="GLoMOT's settings (--tracker glomot)"
    )
