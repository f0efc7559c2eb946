"""Steps 2 and 3 of PnP-FT: each keypoint's confidence C = alpha S + beta G; keep C >= tau.

G(k) compares each skeleton edge's observed image length with its length in the robot model
projected at a prior pose: the track's last pose when the caller has one (`prior_from_track`),
else an initial solve (solve.py). Pass n > 1 judges each keypoint only by the neighbours that
passed pass n - 1, so one outlier stops dragging its neighbours' G down.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fleetsight.common.calibration import CameraCalibration
from fleetsight.common.geometry import invert, rotation_from_quaternion, transform
from fleetsight.common.pinhole import world_from_camera
from fleetsight.proto.messages import Transform

from ..errors import NoPose
from ..settings import PnPFTSettings
from ..solvers import CameraPose
from ..solvers.base import project
from .keypoints import DetectedKeypoints

_MIN_DETECTION_SIZE_PX = 2.0


@dataclass(frozen=True)
class KeypointScores:
    """Per keypoint (K,): detector response S, geometric consistency G, C = alpha S + beta G, and
    kept = C >= tau."""

    response: np.ndarray
    consistency: np.ndarray
    confidence: np.ndarray
    kept: np.ndarray


def prior_from_track(
    prior: Transform | np.ndarray | None,
    calibration: CameraCalibration,
    camera_from_world: np.ndarray | None = None,
) -> CameraPose | None:
    """The camera-frame pose of a track's last T_world_robot ((4, 4) or a Transform); None when
    there is none, or it is not finite, or it lies behind the camera. camera_from_world: the
    calibration's (4, 4) T_camera_world, if the caller keeps it."""
    matrix = prior_world_matrix(prior)
    if matrix is None:
        return None
    if camera_from_world is None:
        camera_from_world = invert(world_from_camera(calibration))
    pose = CameraPose.from_matrix(camera_from_world @ matrix)
    return pose if pose.translation[2] > 0 else None


def prior_world_matrix(prior: Transform | np.ndarray | None) -> np.ndarray | None:
    """(4, 4) T_world_robot of a track prior, None when there is none or it is not finite."""
    if prior is None:
        return None
    if isinstance(prior, Transform):
        prior = transform(rotation_from_quaternion(prior.rotation_xyzw), prior.translation_m)
    matrix = np.asarray(prior, dtype=np.float64)
    if matrix.shape != (4, 4) or not np.all(np.isfinite(matrix)):
        return None
    return matrix


def score_keypoints(
    keypoints: DetectedKeypoints,
    prior_pose: CameraPose,
    box_xyxy: list[float],
    settings: PnPFTSettings,
    edges: np.ndarray | None = None,
) -> KeypointScores:
    """S, G and C per keypoint, G measured against the model projected at `prior_pose`;
    edges: the robot type's (E, 2) skeleton, if the caller keeps it."""
    problem, response = keypoints.problem, keypoints.response
    sigma = settings.sigma_fraction * detection_size_px(box_xyxy, problem.image_points, response)
    if edges is None:
        edges = keypoints.robot.skeleton_indices()
    expected_pixels = project(prior_pose, problem)
    expected = np.linalg.norm(expected_pixels[edges[:, 0]] - expected_pixels[edges[:, 1]], axis=1)
    observed = np.linalg.norm(
        problem.image_points[edges[:, 0]] - problem.image_points[edges[:, 1]], axis=1
    )
    deviation = np.abs(observed - expected) / sigma
    judges = response >= settings.initial_confidence
    for _ in range(settings.consistency_passes):
        consistency = geometric_consistency(edges, deviation, judges)
        confidence = settings.alpha * response + settings.beta * consistency
        judges = confidence >= settings.tau
    return KeypointScores(response, consistency, confidence, confidence >= settings.tau)


def geometric_consistency(
    edges: np.ndarray, deviation: np.ndarray, present: np.ndarray
) -> np.ndarray:
    """(K,) G(k) = exp(-mean over present neighbours of |observed - expected| / sigma).

    edges: (E, 2) skeleton; deviation: (E,) per edge, in sigmas; present: (K,) neighbours that
    may vouch. 0 for a keypoint with no present neighbour: nothing vouches for it.
    """
    size = len(present)
    total, count = np.zeros(size), np.zeros(size)
    for end, other in ((0, 1), (1, 0)):
        counts_here = present[edges[:, other]]
        # bincount: the same sums in the same order as np.add.at, without its per-element cost
        total += np.bincount(edges[:, end], np.where(counts_here, deviation, 0.0), size)
        count += np.bincount(edges[:, end], counts_here.astype(float), size)
    with np.errstate(invalid="ignore", divide="ignore"):
        consistency = np.exp(-total / count)
    return np.where(count > 0, consistency, 0.0)


def detection_size_px(box_xyxy: list[float], pixels: np.ndarray, response: np.ndarray) -> float:
    """The box diagonal, or the confident keypoints' spread when the box is degenerate."""
    x1, y1, x2, y2 = box_xyxy
    size = float(np.hypot(x2 - x1, y2 - y1))
    if size < _MIN_DETECTION_SIZE_PX:
        present = pixels[response > 0]
        size = float(np.linalg.norm(np.ptp(present, axis=0))) if len(present) else 0.0
    if size < _MIN_DETECTION_SIZE_PX:
        raise NoPose("degenerate_detection", "box and keypoints span under 2 pixels")
    return size


def kept_keypoints(scores: KeypointScores, settings: PnPFTSettings) -> np.ndarray:
    """Step 3: (K,) bool, C(k) >= tau; refused when fewer than the solver needs."""
    needed = settings.minimum_keypoints_for_solver
    if scores.kept.sum() < needed:
        raise NoPose(
            "few_keypoints",
            f"{int(scores.kept.sum())} keypoints pass C >= {settings.tau}, "
            f"{settings.solver} needs {needed}",
        )
    return scores.kept
