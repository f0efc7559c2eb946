"""The floor solve: a robot's (x, y, yaw) from as few as two keypoints, for when PnP cannot run.

A robot standing level on the floor (z = 0, roll = pitch = 0, the ground-plane prior taken as a
fact) leaves three unknowns. Every keypoint then sits at a known height z_k above the floor (its
model z), so the camera ray through its pixel meets the plane z = z_k in one world point P_k =
(X_k, Y_k). What remains is a 2D rigid fit of the model's (x_k, y_k) onto those points
(Kabsch in the plane, closed form), which two keypoints determine. With three or more, pairs are
tried as hypotheses (RANSAC over every pair: K <= 22 gives at most 231) and the one with most
keypoints within `inlier_distance_m` is refitted on its inliers.

Used by PnP-FT when fewer keypoints pass its filter than PnP needs (a robot at the image border,
half hidden behind another): a coarser pose that keeps the tracker fed, flagged `floor_solve`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import NoPose
from .settings import FloorSolveSettings
from .solvers.base import PnPProblem


@dataclass(frozen=True)
class FloorFit:
    """world_from_robot (4, 4) level on the floor; inliers (K,) bool over the keypoints given;
    rms_m the inliers' floor residual; spread_m their largest distance from their centroid."""

    world_from_robot: np.ndarray
    inliers: np.ndarray
    rms_m: float
    spread_m: float


def floor_points(
    normalised_points: np.ndarray, heights_m: np.ndarray, world_from_camera: np.ndarray
) -> np.ndarray:
    """(K, 2) world (X, Y) where the camera rays through (K, 2) undistorted normalised points meet
    the planes z = heights_m (K,); NaN where a ray runs parallel to or away from its plane."""
    rays_camera = np.concatenate([normalised_points, np.ones((len(normalised_points), 1))], axis=1)
    directions = rays_camera @ world_from_camera[:3, :3].T
    origin = world_from_camera[:3, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        scale = (heights_m - origin[2]) / directions[:, 2]
    points = origin[:2] + scale[:, None] * directions[:, :2]
    return np.where((scale > 0)[:, None] & np.isfinite(points), points, np.nan)


def rigid_fit_2d(model_xy: np.ndarray, world_xy: np.ndarray) -> tuple[float, np.ndarray]:
    """(yaw rad, translation (2,) m) minimising sum |R(yaw) model_k + t - world_k|^2 over (K, 2)
    pairs."""
    model_centre, world_centre = model_xy.mean(axis=0), world_xy.mean(axis=0)
    a, b = model_xy - model_centre, world_xy - world_centre
    yaw = float(
        np.arctan2(
            np.sum(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]),
            np.sum(a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1]),
        )
    )
    return yaw, world_centre - _rotation(yaw) @ model_centre


def solve_on_floor(
    problem: PnPProblem, world_from_camera: np.ndarray, settings: FloorSolveSettings
) -> FloorFit:
    """The level pose best explaining the problem's keypoints; NoPose otherwise. Inliers index
    the problem's correspondences."""
    object_points = problem.object_points
    if len(object_points):
        world_xy = floor_points(
            problem.normalized_image_points(), object_points[:, 2], world_from_camera
        )
    else:
        world_xy = np.zeros((0, 2))
    usable = np.flatnonzero(np.isfinite(world_xy).all(axis=1))
    if len(usable) < settings.minimum_keypoints:
        raise NoPose(
            "few_keypoints",
            f"floor solve: {len(usable)} usable keypoints, {settings.minimum_keypoints} needed",
        )
    model_xy, world_xy = object_points[usable, :2], world_xy[usable]
    inliers = _best_hypothesis_inliers(model_xy, world_xy, settings.inlier_distance_m)
    needed = max(
        settings.minimum_inliers, int(np.ceil(settings.minimum_inlier_fraction * len(usable)))
    )
    if inliers.sum() < needed:
        raise NoPose(
            "no_solution",
            f"floor solve: {int(inliers.sum())} of {len(usable)} keypoints agree, {needed} needed",
        )
    yaw, translation = rigid_fit_2d(model_xy[inliers], world_xy[inliers])
    residual = np.linalg.norm(
        model_xy[inliers] @ _rotation(yaw).T + translation - world_xy[inliers], axis=1
    )
    world_from_robot = np.eye(4)
    world_from_robot[:2, :2] = _rotation(yaw)
    world_from_robot[:2, 3] = translation
    all_inliers = np.zeros(len(object_points), dtype=bool)
    all_inliers[usable[inliers]] = True
    spread = float(np.linalg.norm(model_xy[inliers] - model_xy[inliers].mean(axis=0), axis=1).max())
    return FloorFit(world_from_robot, all_inliers, float(np.sqrt(np.mean(residual**2))), spread)


def floor_covariance(
    fit: FloorFit, settings: FloorSolveSettings, height_sigma_m: float, tilt_sigma_rad: float
) -> np.ndarray:
    """(6, 6) diagonal covariance of (tx, ty, tz, rx, ry, rz): position from the residual (floored),
    yaw from the position error across the keypoints' spread, z and tilt from the ground prior."""
    position_std = max(fit.rms_m, settings.position_std_floor_m)
    yaw_std = position_std / max(fit.spread_m, position_std)
    return np.diag(
        [
            position_std**2,
            position_std**2,
            height_sigma_m**2,
            tilt_sigma_rad**2,
            tilt_sigma_rad**2,
            yaw_std**2,
        ]
    )


def pair_fits(model_xy: np.ndarray, world_xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The 2D rigid fit of every pair of (K, 2) model points onto their (K, 2) floor points:
    ((H, 2, 2) rotations, (H, 2) translations in metres), H = K (K - 1) / 2."""
    first, second = np.triu_indices(len(model_xy), k=1)
    model_vectors = model_xy[second] - model_xy[first]
    world_vectors = world_xy[second] - world_xy[first]
    yaws = np.arctan2(world_vectors[:, 1], world_vectors[:, 0]) - np.arctan2(
        model_vectors[:, 1], model_vectors[:, 0]
    )
    cos, sin = np.cos(yaws), np.sin(yaws)
    rotations = np.stack([np.stack([cos, -sin], -1), np.stack([sin, cos], -1)], -2)  # (H, 2, 2)
    model_mid = (model_xy[first] + model_xy[second]) / 2
    world_mid = (world_xy[first] + world_xy[second]) / 2
    translations = world_mid - np.einsum("hij,hj->hi", rotations, model_mid)
    return rotations, translations


def upright_hypotheses(
    problem: PnPProblem, world_from_camera: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Camera-frame poses ((H, 3, 3) R_camera_robot, (H, 3) t metres) of the robot level on the
    floor, one per pair of the problem's keypoints whose rays meet their heights' planes: what a
    RANSAC under the ground-plane prior may try instead of random minimal samples."""
    world_xy = floor_points(
        problem.normalized_image_points(), problem.object_points[:, 2], world_from_camera
    )
    usable = np.flatnonzero(np.isfinite(world_xy).all(axis=1))
    rotations_2d, translations_2d = pair_fits(problem.object_points[usable, :2], world_xy[usable])
    world = np.zeros((len(rotations_2d), 4, 4))
    world[:, :2, :2] = rotations_2d
    world[:, 2, 2] = world[:, 3, 3] = 1.0
    world[:, :2, 3] = translations_2d
    camera = np.linalg.inv(world_from_camera) @ world
    return camera[:, :3, :3], camera[:, :3, 3]


def _best_hypothesis_inliers(
    model_xy: np.ndarray, world_xy: np.ndarray, inlier_distance_m: float
) -> np.ndarray:
    """(K,) bool: the keypoints within inlier_distance_m of the pair hypothesis most agree with."""
    rotations, translations = pair_fits(model_xy, world_xy)
    # (H, K, 2): every keypoint placed by every hypothesis.
    predicted = np.einsum("hij,kj->hki", rotations, model_xy) + translations[:, None, :]
    distance = np.linalg.norm(predicted - world_xy[None], axis=2)  # (H, K) m
    agree = distance < inlier_distance_m
    # Ties go to the hypothesis with the smaller total residual among its inliers.
    residual = np.where(agree, distance, 0.0).sum(axis=1)
    best = np.lexsort((residual, -agree.sum(axis=1)))[0]
    inliers: np.ndarray = agree[best]
    return inliers


def _rotation(yaw: float) -> np.ndarray:
    return np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
