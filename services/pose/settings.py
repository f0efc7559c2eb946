"""Pose service configuration. Calibrations come from the system config's `cameras` list, or from
per-camera calibration files that are reloaded when they change."""

from __future__ import annotations

from pydantic import Field

from fleetsight.common.settings import StrictModel, choice_of

from .planar import PlanarSolverSettings
from .pnp_ft import PnPFTSettings

# The solver its `type` names: the foundation's planar one (for the synthetic box robots and
# their 5 keypoints) or PnP-FT (the registry's robots and their 22 keypoints).
SolverSettings = choice_of(PlanarSolverSettings, PnPFTSettings, default="pnp_ft")


class PoseSettings(StrictModel):
    cameras: str = Field("*", description="camera id to serve, or * for every calibrated camera")
    solver: SolverSettings = Field(default_factory=PnPFTSettings)
    calibration_dir: str | None = Field(
        None,
        description="folder of <camera_id>.json calibration files, reloaded on change; "
        "overrides the config's calibrations",
    )
    track_priors: bool = Field(
        True,
        description="use each robot's last tracked pose as the prior of PnP-FT's consistency test",
    )
