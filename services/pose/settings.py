"""Pose service configuration: the solver (the foundation's planar one or PnP-FT) and its priors.

Calibrations come from the system config's `cameras` list, or from per-camera calibration files
that are reloaded when they change. Every default is written here once; docs/pose.md, "Settings",
says why each PnP-FT default is what it is. The implementations (planar.py, pnp_ft/,
refinement.py, floor_solve.py) import these models, never the reverse.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Final, Literal, get_args

from pydantic import Field

from fleetsight.common.settings import StrictModel, choice_of

PLANAR: Final = "planar"
PNP_FT: Final = "pnp_ft"

# The PnP methods of fleetsight.pose.solvers, by name.
SolverName = Literal["dlt", "sqpnp", "iterative", "epnp", "ippe"]
SOLVER_NAMES: tuple[str, ...] = get_args(SolverName)


class PlanarSolverSettings(StrictModel):
    type: Literal["planar"] = PLANAR
    keypoint_confidence_threshold: float = Field(0.3, ge=0, le=1)
    high_residual_px: float = Field(3.0, gt=0, description="flag poses whose RMSE exceeds this")
    max_residual_px: float = Field(15.0, gt=0, description="refuse poses whose RMSE exceeds this")


class GroundPlaneSettings(StrictModel):
    enabled: bool = Field(
        True,
        description="robots drive on the floor: z ~ 0, roll ~ pitch ~ 0 (on by default: it shrinks "
        "the errors with detector keypoints, docs/pose.md)",
    )
    height_sigma_m: float = Field(0.005, gt=0, description="how far off the floor a robot may sit")
    tilt_sigma_deg: float = Field(
        1.0, gt=0, description="how much floor unevenness may tilt a robot"
    )


class DepthSettings(StrictModel):
    enabled: bool = Field(True, description="use aligned depth when the frame has it")
    sigma_constant_m: float = Field(
        0.001, gt=0, description="depth noise a in a + b z^2 (RealSense-like)"
    )
    sigma_quadratic_per_m: float = Field(0.0015, ge=0, description="depth noise b in a + b z^2")
    gate_m: float = Field(0.03, gt=0, description="drop samples this far from the PnP prediction")
    minimum_samples: int = Field(3, ge=1, description="fewer usable samples: depth is ignored")


class FloorSolveSettings(StrictModel):
    enabled: bool = Field(
        True,
        description="solve (x, y, yaw) on the floor when too few keypoints for PnP "
        "survive (needs the ground-plane prior switched on)",
    )
    keypoint_confidence: float = Field(
        0.3, ge=0, le=1, description="detector confidence S a keypoint needs"
    )
    minimum_keypoints: int = Field(2, ge=2, description="fewer usable keypoints: no pose")
    minimum_inliers: int = Field(
        2, ge=2, description="fewer keypoints agreeing with the best fit: no pose"
    )
    minimum_inlier_fraction: float = Field(
        0.5,
        gt=0,
        le=1,
        description="... or fewer than this share of the "
        "usable keypoints: two points always fit, so the others must vouch",
    )
    inlier_distance_m: float = Field(
        0.02, gt=0, description="a keypoint agrees within this floor distance"
    )
    position_std_floor_m: float = Field(
        0.02, gt=0, description="smallest position std the pose claims"
    )


class PnPFTSettings(StrictModel):
    """Defaults chosen by `fleetsight bench pnp-ft` on training seeds (docs/pose.md)."""

    type: Literal["pnp_ft"] = PNP_FT
    alpha: float = Field(0.5, ge=0, description="weight of the detector's keypoint confidence S")
    beta: float = Field(0.5, ge=0, description="weight of the geometric consistency G")
    sigma_fraction: float = Field(
        0.04, gt=0, description="sigma of G as a fraction of the box diagonal"
    )
    tau: float = Field(0.6, ge=0, description="keep keypoints with C >= tau")
    initial_confidence: float = Field(
        0.3,
        ge=0,
        le=1,
        description="S needed to enter the initial solve and to serve as a neighbour in G",
    )
    consistency_passes: int = Field(
        2,
        ge=1,
        le=5,
        description="pass n>1 judges each keypoint only by "
        "neighbours that passed pass n-1, so an outlier stops dragging its "
        "neighbours' G down",
    )
    initial_solve_ransac: bool = Field(True, description="robust initial solve (no track prior)")
    solver: SolverName = "sqpnp"
    ransac: bool = Field(False, description="run the final solve inside RANSAC")
    ransac_threshold_px: float = Field(4.0, gt=0)
    ransac_iterations: int = Field(60, ge=1)
    refine_lm: bool = True
    minimum_keypoints: int = Field(4, ge=4, description="for every solver but DLT")
    minimum_keypoints_dlt: int = Field(6, ge=6)
    few_keypoints_below: int = Field(8, ge=4, description="flag few_keypoints under this many")
    high_residual_px: float = Field(3.0, gt=0, description="flag high_residual above this RMSE")
    max_residual_px: float = Field(12.0, gt=0, description="no pose above this RMSE")
    ambiguity_ratio: float = Field(
        1.5, ge=1, description="flip solution within this RMSE ratio: ambiguous"
    )
    ambiguity_min_angle_deg: float = Field(
        5.0, gt=0, description="flips closer than this are the same pose"
    )
    keypoint_sigma_px: float = Field(
        1.0, gt=0, description="keypoint noise assumed by the prior refinement"
    )
    covariance_noise_floor_px: float = Field(
        0.5, gt=0, description="smallest pixel sigma the covariance assumes"
    )
    ground_plane: GroundPlaneSettings = Field(default_factory=GroundPlaneSettings)
    depth: DepthSettings = Field(default_factory=DepthSettings)
    floor_solve: FloorSolveSettings = Field(default_factory=FloorSolveSettings)

    @property
    def minimum_keypoints_for_solver(self) -> int:
        """The fewest kept keypoints the configured solver can pose from (DLT needs more)."""
        return self.minimum_keypoints_dlt if self.solver == "dlt" else self.minimum_keypoints


# The solver its `type` names: the foundation's planar one (for the synthetic box robots and
# their 5 keypoints) or PnP-FT (the registry's robots and their 22 keypoints).
if TYPE_CHECKING:  # what the validated field holds
    SolverSettings = PlanarSolverSettings | PnPFTSettings
else:  # chosen by its `type` key, pnp_ft when absent
    SolverSettings = choice_of(PlanarSolverSettings, PnPFTSettings, default=PNP_FT)


class PoseSettings(StrictModel):
    cameras: str = Field("*", description="camera id to serve, or * for every calibrated camera")
    solver: SolverSettings = Field(default_factory=PnPFTSettings)
    calibration_dir: str | None = Field(
        None,
        description="folder of <camera_id>.json calibration files, reloaded on change; "
        "overrides the config's calibrations",
    )
    registry_file: str | None = Field(
        None,
        description="robot registry YAML/JSON file PnP-FT solves with, reloaded on change (the "
        "gateway's PUT /v1/robots/{name} writes it); absent or unset: the packaged robots.yaml",
    )
    track_priors: bool = Field(
        True,
        description="use each robot's last tracked pose as the prior of PnP-FT's consistency test",
    )
