"""What the tracker consumes: one measurement in its state space, validated at construction.

Image space measures (cx, cy, aspect w/h, height) in pixels; world space measures (x, y, yaw, z)
in metres and radians from a pose's world transform. Construction refuses bad input with an
``InvalidObservation`` whose ``reason`` is the word it is counted under.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Iterable
from typing import NamedTuple, TypeVar

import numpy as np

from fleetsight.common.errors import MessageRejected
from fleetsight.common.geometry import yaw_from_quaternion
from fleetsight.proto.messages import Detection, Pose

T = TypeVar("T")

UNRELIABLE_YAW_STD_RAD = 1.0e3
"""Yaw std of a pose flagged unreliable: its innovation variance (1e6 rad^2) leaves a Kalman gain
~1e-6 on the heading and nothing of the yaw in the gate; finite, so the 4x4 inverse stays exact."""


class InvalidObservation(MessageRejected):
    """One detection or pose refused by the tracker; the rest of its frame still counts."""

    reason = "invalid_observation"


class Observation(NamedTuple):
    """measurement (4,) in the state space's units; embedding (D,) unit norm or None.

    measurement_std (4,) overrides the space's default noise (a pose's own covariance).
    box_xyxy (4,) pixels, kept for output in image space.
    (A NamedTuple: immutable like a frozen dataclass, built in a third of the time, which counts
    at one observation per object per frame.)
    """

    class_id: int
    class_name: str
    score: float
    measurement: np.ndarray
    embedding: np.ndarray | None = None
    measurement_std: np.ndarray | None = None
    box_xyxy: np.ndarray | None = None

    @classmethod
    def from_box_xyxy(
        cls,
        box_xyxy: Iterable[float],
        class_id: int = 0,
        class_name: str = "object",
        score: float = 1.0,
        embedding: Iterable[float] | None = None,
    ) -> Observation:
        """An image box [x1, y1, x2, y2] in pixels."""
        box = _finite_vector(box_xyxy, 4, "box")
        width, height = box[2] - box[0], box[3] - box[1]
        if width < 0 or height < 0:
            raise InvalidObservation(
                f"box {box.tolist()} has a negative size", reason="negative_box"
            )
        if width == 0 or height == 0:
            raise InvalidObservation(f"box {box.tolist()} has zero area", reason="degenerate_box")
        measurement = np.array([box[0] + width / 2, box[1] + height / 2, width / height, height])
        return cls(
            class_id=_class_id(class_id),
            class_name=class_name,
            score=_score(score),
            measurement=measurement,
            embedding=_embedding(embedding),
            box_xyxy=box,
        )

    @classmethod
    def from_box_xywh(cls, box_xywh: Iterable[float], **fields: object) -> Observation:
        """A MOTChallenge box [left, top, width, height] in pixels."""
        box = _finite_vector(box_xywh, 4, "box")
        if box[2] < 0 or box[3] < 0:
            raise InvalidObservation(
                f"box {box.tolist()} has a negative size", reason="negative_box"
            )
        return cls.from_box_xyxy([box[0], box[1], box[0] + box[2], box[1] + box[3]], **fields)  # type: ignore[arg-type]

    @classmethod
    def from_detection(cls, detection: Detection) -> Observation:
        return cls.from_box_xyxy(
            detection.box_xyxy,
            detection.class_id,
            detection.class_name,
            detection.score,
            detection.embedding,
        )

    @classmethod
    def from_pose(cls, pose: Pose, embedding: Iterable[float] | None = None) -> Observation:
        """A pose's world transform on the floor; its covariance, where given, sets the noise.

        A pose flagged `unreliable` (a solve its estimator doubts: turned or flipped, proto Pose)
        gives its position only: its yaw std is UNRELIABLE_YAW_STD_RAD, so the Kalman update
        leaves the track's heading where it was and the Mahalanobis gate ignores the yaw. Without
        a covariance nothing bounds such a pose's position either: refused (`unreliable_pose`).
        """
        if pose.world is None:
            raise InvalidObservation(
                "pose has no world transform (camera not calibrated to the world)",
                reason="no_world_pose",
            )
        translation = _finite_vector(pose.world.translation_m, 3, "translation")
        yaw = yaw_from_quaternion(pose.world.rotation_xyzw)
        measurement = np.array([translation[0], translation[1], yaw, translation[2]])
        measurement_std = _pose_std(pose.covariance)
        if "unreliable" in pose.flags:
            if measurement_std is None:
                raise InvalidObservation(
                    "pose flagged unreliable carries no covariance", reason="unreliable_pose"
                )
            measurement_std = measurement_std.copy()
            measurement_std[2] = UNRELIABLE_YAW_STD_RAD
        return cls(
            class_id=_class_id(pose.class_id),
            class_name=pose.class_name,
            score=_score(pose.score),
            measurement=_finite_vector(measurement, 4, "pose"),
            embedding=_embedding(embedding),
            measurement_std=measurement_std,
        )


def observations_from_boxes(
    boxes_xyxy: np.ndarray, scores: np.ndarray, class_id: int = 0, class_name: str = "object"
) -> tuple[list[Observation], Counter[str]]:
    """Many image boxes (N, 4) [x1, y1, x2, y2] px with scores (N,) in [0, 1] at once (vectorised
    checks, same reasons as from_box_xyxy), and the count of refusals by reason."""
    boxes = np.asarray(boxes_xyxy, dtype=float).reshape(-1, 4)
    scores = np.asarray(scores, dtype=float).reshape(-1)
    if len(scores) != len(boxes):
        raise ValueError(f"{len(boxes)} boxes but {len(scores)} scores")
    size = boxes[:, 2:] - boxes[:, :2]
    with np.errstate(invalid="ignore"):
        good = (
            np.isfinite(boxes).all(axis=1)
            & (size > 0).all(axis=1)
            & (scores >= 0.0)
            & (scores <= 1.0)
        )
    rejected: Counter[str] = Counter()
    if (
        not good.all()
    ):  # the common case, every box fine, skips the per-reason accounting and the indexing
        rejected = _refusal_reasons(boxes, size, scores)
        boxes, size, scores = boxes[good], size[good], scores[good]
    measurements = np.empty((len(boxes), 4))
    measurements[:, :2] = boxes[:, :2] + size / 2
    measurements[:, 2] = size[:, 0] / size[:, 1]
    measurements[:, 3] = size[:, 1]
    class_id = _class_id(class_id)
    observations = [
        Observation(class_id, class_name, score, measurement, box_xyxy=box)
        for score, measurement, box in zip(scores.tolist(), measurements, boxes, strict=True)
    ]
    return observations, rejected


def _refusal_reasons(boxes: np.ndarray, size: np.ndarray, scores: np.ndarray) -> Counter[str]:
    """Refused boxes counted by reason, each under the first check it fails."""
    checks = [
        ("non_finite", ~np.isfinite(boxes).all(axis=1)),
        ("negative_box", (size < 0).any(axis=1)),
        ("degenerate_box", (size == 0).any(axis=1)),
        ("bad_score", ~(np.isfinite(scores) & (scores >= 0.0) & (scores <= 1.0))),
    ]
    refused = np.zeros(len(boxes), dtype=bool)
    rejected: Counter[str] = Counter()
    for reason, failing in checks:
        newly = failing & ~refused
        if newly.any():
            rejected[reason] += int(newly.sum())
        refused |= failing
    return rejected


def build_observations(
    items: Iterable[T], build: Callable[[T], Observation]
) -> tuple[list[Observation], Counter[str]]:
    """Observations built from items, and the count of refusals by reason."""
    observations: list[Observation] = []
    rejected: Counter[str] = Counter()
    for item in items:
        try:
            observations.append(build(item))
        except InvalidObservation as refusal:
            rejected[refusal.reason] += 1
    return observations, rejected


def _finite_vector(values: Iterable[float], length: int, what: str) -> np.ndarray:
    try:
        vector = np.asarray(list(values), dtype=float)
    except (TypeError, ValueError) as error:
        raise InvalidObservation(f"{what} is not numeric: {error}", reason="not_numeric") from error
    if vector.shape != (length,):
        raise InvalidObservation(
            f"{what} needs {length} numbers, got {vector.size}", reason="wrong_shape"
        )
    if not np.all(np.isfinite(vector)):
        raise InvalidObservation(f"{what} {vector.tolist()} is not finite", reason="non_finite")
    return vector


def _class_id(class_id: int) -> int:
    if not isinstance(class_id, (int, np.integer)) or class_id < 0:
        raise InvalidObservation(
            f"class id {class_id!r} is not a non-negative integer", reason="unknown_class"
        )
    return int(class_id)


def _score(score: float) -> float:
    if not np.isfinite(score) or not 0.0 <= score <= 1.0:
        raise InvalidObservation(f"score {score!r} is not in [0, 1]", reason="bad_score")
    return float(score)


def _embedding(embedding: Iterable[float] | None) -> np.ndarray | None:
    if embedding is None:
        return None
    vector = np.asarray(list(embedding), dtype=float)
    norm = float(np.linalg.norm(vector)) if vector.ndim == 1 and vector.size else 0.0
    if not np.all(np.isfinite(vector)) or norm == 0.0:
        raise InvalidObservation("embedding is empty, zero or not finite", reason="bad_embedding")
    # Cosine distance assumes unit vectors; normalising here makes the wire's promise a fact.
    return vector / norm


def _pose_std(covariance: list[list[float]] | None) -> np.ndarray | None:
    """Std (4,) of (x, y, yaw, z) from a 6x6 (tx, ty, tz, rx, ry, rz) covariance, or None."""
    if covariance is None:
        return None
    variances = np.diag(np.asarray(covariance, dtype=float))[[0, 1, 5, 2]]
    if not np.all(np.isfinite(variances)) or np.any(variances <= 0):
        return None
    return np.sqrt(variances)
