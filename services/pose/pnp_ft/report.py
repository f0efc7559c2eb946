"""Step 6 of PnP-FT: our own reprojection check, then the quality flags and the wire Pose.

A solver's own error report is never trusted: the residual is recomputed from the final pose and
a pose above `max_residual_px` is refused.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fleetsight.common.calibration import quaternion_from_rotation_rows
from fleetsight.proto.messages import Detection, Pose, Transform

from ..errors import NoPose
from ..settings import PnPFTSettings
from ..solvers import CameraPose, PnPProblem
from ..solvers.base import padded_rows, reprojection_rmse, reprojection_rmse_many


@dataclass(frozen=True, kw_only=True)
class SolvedPose:
    """What PnP (or the floor solve) found for one detection, before it becomes a wire Pose.

    camera_pose: T_camera_robot; world_from_robot: (4, 4) T_world_robot; residual_px: our
    reprojection RMSE over the keypoints used; covariance: (6, 6) world-frame (tx, ty, tz [m],
    rx, ry, rz [rad]); ambiguous: the planar flip explains the keypoints nearly as well;
    floor_solve: posed by the floor solve, not PnP; unreliable: the pose turns or jumps away
    from the track's prior (upright.py): its orientation must not be trusted.
    """

    camera_pose: CameraPose
    world_from_robot: np.ndarray
    residual_px: float
    keypoints_used: int
    covariance: np.ndarray
    ambiguous: bool = False
    floor_solve: bool = False
    unreliable: bool = False


def checked_residual(pose: CameraPose, problem: PnPProblem, settings: PnPFTSettings) -> float:
    """Our reprojection RMSE of `pose` over `problem`, pixels; NoPose above max_residual_px."""
    residual = reprojection_rmse(pose, problem)
    failure = residual_failure(residual, settings)
    if failure is not None:
        raise failure
    return residual


def checked_residuals(
    camera_from_robot: np.ndarray, problems: list[PnPProblem], settings: PnPFTSettings
) -> list[float | NoPose]:
    """`checked_residual` of B robots of one camera at once: (B, 4, 4) T_camera_robot, each
    robot's problem; per robot its RMSE (px) or the NoPose it would raise."""
    objects, mask = padded_rows([problem.object_points for problem in problems])
    pixels, _ = padded_rows([problem.image_points for problem in problems])
    residuals = reprojection_rmse_many(
        camera_from_robot,
        objects,
        pixels,
        mask,
        problems[0].camera_matrix,
        problems[0].distortion,
    ).tolist()
    failures = [residual_failure(r, settings) for r in residuals]
    return [
        r if failure is None else failure for r, failure in zip(residuals, failures, strict=True)
    ]


def residual_failure(residual: float, settings: PnPFTSettings) -> NoPose | None:
    """NoPose(high_residual) for an RMSE (px) above max_residual_px (or NaN), else None."""
    if residual <= settings.max_residual_px:
        return None
    return NoPose(
        "high_residual", f"reprojection RMSE {residual:.1f} px > {settings.max_residual_px} px"
    )


def quality_flags(solved: SolvedPose, settings: PnPFTSettings) -> list[str]:
    """The wire Pose's flags, in their documented order."""
    flags: list[str] = ["floor_solve"] if solved.floor_solve else []
    if solved.ambiguous:
        flags.append("ambiguous")
    if solved.keypoints_used < settings.few_keypoints_below:
        flags.append("few_keypoints")
    if solved.residual_px > settings.high_residual_px:
        flags.append("high_residual")
    if settings.ground_plane.enabled:
        flags.append("ground_plane_prior")
    if solved.unreliable:
        flags.append("unreliable")
    return flags


def as_pose(solved: SolvedPose, detection: Detection, index: int, settings: PnPFTSettings) -> Pose:
    """The wire Pose of detection number `index`; a non-finite covariance is left out."""
    covariance = solved.covariance
    return Pose(
        detection_index=index,
        class_id=detection.class_id,
        class_name=detection.class_name,
        score=detection.score,
        camera=as_transform(solved.camera_pose.matrix),
        world=as_transform(solved.world_from_robot),
        reprojection_error_px=solved.residual_px,
        keypoints_used=solved.keypoints_used,
        covariance=covariance.tolist() if np.all(np.isfinite(covariance)) else None,
        flags=quality_flags(solved, settings),
    )


def as_transform(matrix: np.ndarray) -> Transform:
    """Wire Transform of a (4, 4) rigid transform."""
    rows = matrix.tolist()  # Python floats: a dozen element reads cost less than numpy's
    return Transform(
        translation_m=[rows[0][3], rows[1][3], rows[2][3]],
        rotation_xyzw=quaternion_from_rotation_rows(rows),
    )
