"""Step 5 of PnP-FT, the ambiguity test: a nearly flat robot seen from afar has a second pose.

Its keypoints project almost the same when its up axis is mirrored about the viewing ray; the
flip is refined and compared with the solve, the better one kept, and the pose flagged
`ambiguous` when the other is a distinct pose that explains the keypoints nearly as well.

Under the ground-plane prior an upright solve whose flip is tilted past `max_tilt_deg` keeps its
pose unflagged without refining the flip: the prior refuses that flip whatever its residual (a
tilted pose is re-solved upright or refused, upright.py), so it is no second reading.
"""

from __future__ import annotations

import cv2
import numpy as np

from ..settings import PnPFTSettings
from ..solvers import CameraPose, PnPProblem, refine_lm
from ..solvers.base import reprojection_rmse


def resolve_ambiguity(
    pose: CameraPose,
    problem: PnPProblem,
    settings: PnPFTSettings,
    world_up: np.ndarray | None = None,
) -> tuple[CameraPose, bool]:
    """(better of pose and its planar flip, whether the other explains the keypoints nearly as
    well). world_up: (3,) the world's up axis in the camera frame where the ground prior holds."""
    flipped = planar_flip(pose, problem.object_points)
    if flipped is None or _prior_decides(pose, flipped, world_up, settings):
        return pose, False
    flipped = refine_lm(flipped, problem)
    errors = reprojection_rmse(pose, problem), reprojection_rmse(flipped, problem)
    best, other = (pose, flipped) if errors[0] <= errors[1] else (flipped, pose)
    best_error, other_error = min(errors), max(errors)
    apart = rotation_angle_deg(best.rotation.T @ other.rotation) > settings.ambiguity_min_angle_deg
    near = other_error <= settings.ambiguity_ratio * max(
        best_error, settings.covariance_noise_floor_px
    )
    return best, bool(apart and near)


def _prior_decides(
    pose: CameraPose, flipped: CameraPose, world_up: np.ndarray | None, settings: PnPFTSettings
) -> bool:
    """Is `pose` upright and its flip tilted past max_tilt_deg from (3,) world_up (camera frame)?"""
    if world_up is None:
        return False
    cosine = np.cos(np.deg2rad(settings.ground_plane.max_tilt_deg))
    return bool(pose.rotation[:, 2] @ world_up >= cosine > flipped.rotation[:, 2] @ world_up)


def planar_flip(pose: CameraPose, object_points: np.ndarray) -> CameraPose | None:
    """The pose with the robot's up axis mirrored about the viewing ray (the flat-object ambiguity).

    Rotating about the (N, 3) keypoints' centroid keeps the robot's image centre in place. None
    when the normal already lies along the ray (no distinct flip).
    """
    centroid = object_points.mean(axis=0)
    centre_camera = pose.rotation @ centroid + pose.translation
    ray = centre_camera / np.linalg.norm(centre_camera)
    normal = pose.rotation[:, 2]
    mirrored = 2 * float(normal @ ray) * ray - normal
    axis = _cross(normal, mirrored)
    length = float(np.sqrt(axis @ axis))
    if length < 1e-6:
        return None
    angle = float(np.arccos(np.clip(normal @ mirrored, -1.0, 1.0)))
    turn = cv2.Rodrigues((axis * (angle / length)).reshape(3, 1))[0]
    rotation = turn @ pose.rotation
    return CameraPose(rotation, centre_camera - rotation @ centroid)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(3,) a x b of two (3,) vectors (np.cross costs more than its arithmetic here)."""
    return np.array(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )


def rotation_angle_deg(rotation: np.ndarray) -> float:
    """The angle of a (3, 3) rotation, degrees."""
    return float(np.degrees(np.arccos(np.clip((np.trace(rotation) - 1) / 2, -1.0, 1.0))))


def resolve_ambiguities(
    poses: list[CameraPose],
    problems: list[PnPProblem],
    settings: PnPFTSettings,
    world_up: np.ndarray | None = None,
) -> list[tuple[CameraPose, bool]]:
    """`resolve_ambiguity` for B robots of one camera: the prior's verdict (an upright solve
    whose flip tilts past max_tilt_deg keeps its pose unflagged) taken for all of them at once,
    `resolve_ambiguity` for the rest. The flip's up axis is the normal mirrored about the viewing
    ray, which `planar_flip`'s rotation reproduces to round-off (where the normal lies along the
    ray there is no flip, and the pose stays unflagged either way)."""
    if world_up is None or not poses:
        return [
            resolve_ambiguity(p, q, settings, world_up)
            for p, q in zip(poses, problems, strict=True)
        ]
    rotations = np.stack([pose.rotation for pose in poses])  # (B, 3, 3)
    translations = np.stack([pose.translation for pose in poses])
    centroids = np.stack([problem.object_points.mean(axis=0) for problem in problems])
    centres = (rotations @ centroids[..., None])[..., 0] + translations
    rays = centres / np.sqrt((centres * centres).sum(axis=1))[:, None]
    normals = rotations[:, :, 2]
    mirrored = 2 * (normals * rays).sum(axis=1)[:, None] * rays - normals
    cosine = np.cos(np.deg2rad(settings.ground_plane.max_tilt_deg))
    decided = ((normals @ world_up) >= cosine) & (cosine > mirrored @ world_up)
    return [
        (pose, False) if prior_decides else resolve_ambiguity(pose, problem, settings, world_up)
        for pose, problem, prior_decides in zip(poses, problems, decided.tolist(), strict=True)
    ]
