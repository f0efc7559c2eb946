"""Detector: frames in, proto Detections out.

letterbox → backend forward → decode → Soft-NMS → inverse letterbox → (optionally) the keypoint
refiner on each surviving box; only the forward pass (and reading its raw output) differs between
backends.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from fleetsight.common.errors import InvalidMessage, ModelError
from fleetsight.proto.messages import Detection

from ..network.decode import Candidates
from ..network.letterbox import LetterboxTransform, letterbox, to_network_batch
from ..settings import NetworkDetectorSettings
from ..softnms import SoftNmsParams, soft_nms
from .base import Backend
from .close_range import (
    concatenated,
    moved_between_inputs,
    parts_of_close_robots,
    spans_frame,
)

if TYPE_CHECKING:  # annotations only: a detector without the refiner does not load it
    from ..refiner.refine import KeypointRefiner, RefinedKeypoints


_DEFAULTS = NetworkDetectorSettings()  # the settings write each default once


@dataclass(frozen=True)
class DetectorParams:
    """candidate_score_threshold: decode keeps anchors scoring at least this (before Soft-NMS);
    max_candidates: best-scoring candidates handed to Soft-NMS (its cost is quadratic in them).
    Defaults: the detector settings' (settings.py)."""

    candidate_score_threshold: float = _DEFAULTS.candidate_score_threshold
    max_candidates: int = _DEFAULTS.max_candidates
    soft_nms: SoftNmsParams = field(default_factory=SoftNmsParams)
    embeddings: bool = _DEFAULTS.embeddings
    refined_duplicate_iou: float = _DEFAULTS.refined_duplicate_iou
    """After the refiner: boxes of the same refined class overlapping this much are one robot
    (Soft-NMS is class-aware on the one-stage classes, so a robot seen as two classes kept two
    boxes)."""
    keypoint_rescoring: bool = _DEFAULTS.keypoint_rescoring
    """After the refiner: score = box score x mean confidence of the keypoints it sees
    (FrameDetections.refined)."""
    close_range_zoom: float | None = _DEFAULTS.close_range_zoom
    """A second pass on the frame shrunk by this factor when a candidate spans more than
    close_range_trigger of the frame (close_range.py); None: one pass."""
    close_range_trigger: float = _DEFAULTS.close_range_trigger
    close_range_containment: float = _DEFAULTS.close_range_containment
    """With the close-range pass: a detection this much inside a better same-class box spanning
    more than close_range_trigger of the frame is a part of that robot, dropped."""

    @classmethod
    def from_settings(cls, settings: NetworkDetectorSettings) -> DetectorParams:
        return cls(
            candidate_score_threshold=settings.candidate_score_threshold,
            max_candidates=settings.max_candidates,
            soft_nms=SoftNmsParams.from_settings(settings),
            embeddings=settings.embeddings,
            refined_duplicate_iou=settings.refined_duplicate_iou,
            keypoint_rescoring=settings.keypoint_rescoring,
            close_range_zoom=settings.close_range_zoom,
            close_range_trigger=settings.close_range_trigger,
            close_range_containment=settings.close_range_containment,
        )


class Detector:
    """Runs one backend over frames of any size; outputs are in each frame's own pixels."""

    def __init__(
        self,
        backend: Backend,
        params: DetectorParams | None = None,
        refiner: KeypointRefiner | None = None,
    ) -> None:
        self.backend = backend
        self.params = params or DetectorParams()
        self.class_names = list(backend.metadata.class_names)
        if refiner is not None and refiner.class_names != self.class_names:
            raise ModelError(
                f"keypoint refiner {refiner.weights_path} knows classes {refiner.class_names}, the "
                f"detector model {self.class_names}: they must match (or run without the refiner)"
            )
        self.refiner = refiner
        backend.set_head_keypoints(refiner is None)  # the refiner's keypoints replace the head's

    def detect(self, images_bgr: list[np.ndarray]) -> list[list[Detection]]:
        """BGR uint8 frames (H, W, 3) -> per frame, its detections (best score first)."""
        if not images_bgr:
            return []
        inputs, transforms = self._letterbox_all(images_bgr)
        raw = self.backend.forward(to_network_batch(inputs))
        threshold = self.params.candidate_score_threshold
        candidates = [self.backend.decode(raw[i], threshold) for i in range(len(images_bgr))]
        candidates = self._with_close_range_pass(images_bgr, candidates, transforms)
        found = [self._postprocess(c, t) for c, t in zip(candidates, transforms, strict=True)]
        if self.refiner is not None:
            refined = self.refiner.refine(images_bgr, [f.boxes_xyxy for f in found])
            found = [
                f.refined(r, self.params.keypoint_rescoring).without_duplicates(
                    self.params.refined_duplicate_iou
                )
                for f, r in zip(found, refined, strict=True)
            ]
        if self.params.close_range_zoom is not None:
            found = [
                f.without_parts_of_close_robots(
                    image.shape[1::-1],
                    self.params.close_range_trigger,
                    self.params.close_range_containment,
                )
                for f, image in zip(found, images_bgr, strict=True)
            ]
        return [self._to_messages(f) for f in found]

    def _letterbox_all(
        self, images_bgr: list[np.ndarray]
    ) -> tuple[list[np.ndarray], list[LetterboxTransform]]:
        height, width = self.backend.input_size
        inputs, transforms = [], []
        for index, image in enumerate(images_bgr):
            if (
                not isinstance(image, np.ndarray)
                or image.ndim != 3
                or image.shape[2] != 3
                or image.dtype != np.uint8
                or image.shape[0] < 2
                or image.shape[1] < 2
            ):
                shape = getattr(image, "shape", None)
                dtype = getattr(image, "dtype", type(image).__name__)
                raise InvalidMessage(
                    f"frame {index}: expected (H, W, 3) uint8 BGR, got shape {shape} dtype {dtype}",
                    reason="bad_frame",
                )
            letterboxed, transform = letterbox(image, height, width)
            inputs.append(letterboxed)
            transforms.append(transform)
        return inputs, transforms

    def _with_close_range_pass(
        self,
        images_bgr: list[np.ndarray],
        candidates: list[Candidates],
        transforms: list[LetterboxTransform],
    ) -> list[Candidates]:
        """Frames with a candidate spanning most of the frame are read again, shrunk by
        close_range_zoom; those candidates join the first pass's (in its input pixels). Frames
        without one cost nothing more."""
        zoom = self.params.close_range_zoom
        if zoom is None:
            return candidates
        trigger = self.params.close_range_trigger
        wanted = [i for i, c in enumerate(candidates) if spans_frame(c, transforms[i], trigger)]
        if not wanted:
            return candidates
        height, width = self.backend.input_size
        zoomed = [letterbox(images_bgr[i], height, width, zoom) for i in wanted]
        raw = self.backend.forward(to_network_batch([image for image, _ in zoomed]))
        merged = list(candidates)
        for row, index in enumerate(wanted):
            extra = self.backend.decode(raw[row], self.params.candidate_score_threshold)
            moved = moved_between_inputs(extra, zoomed[row][1], transforms[index])
            merged[index] = concatenated(candidates[index], moved)
        return merged

    def _postprocess(
        self, candidates: Candidates, transform: LetterboxTransform
    ) -> FrameDetections:
        """Candidates (input px) -> Soft-NMS survivors in frame pixels."""
        candidates = self._best_candidates(candidates)
        kept, scores = soft_nms(
            candidates.boxes_xyxy, candidates.scores, candidates.class_ids, self.params.soft_nms
        )
        survivors = candidates.take(kept)
        keypoint_xy = transform.to_source(survivors.keypoints[..., :2])
        confidence = np.clip(survivors.keypoints[..., 2:], 0.0, 1.0)
        return FrameDetections(
            transform.boxes_to_source(survivors.boxes_xyxy),
            np.clip(scores, 0.0, 1.0),
            survivors.class_ids,
            np.concatenate([keypoint_xy, confidence], axis=2),
            survivors.embeddings,
        )

    def _best_candidates(self, candidates: Candidates) -> Candidates:
        if len(candidates) <= self.params.max_candidates:
            return candidates
        best = np.argpartition(-candidates.scores, self.params.max_candidates)[
            : self.params.max_candidates
        ]
        return candidates.take(best)

    def _to_messages(self, found: FrameDetections) -> list[Detection]:
        return [
            Detection(
                class_id=int(found.class_ids[k]),
                class_name=self.class_names[int(found.class_ids[k])],
                score=float(found.scores[k]),
                box_xyxy=[float(v) for v in found.boxes_xyxy[k]],
                keypoints=found.keypoints[k].astype(np.float64).tolist(),
                embedding=found.embeddings[k].astype(np.float64).tolist()
                if self.params.embeddings
                else None,
            )
            for k in range(len(found.scores))
        ]


SEEN_KEYPOINT_CONFIDENCE = 0.2
"""A refined keypoint above this counts towards its detection's keypoint quality."""


@dataclass(frozen=True)
class FrameDetections:
    """One frame's survivors in frame pixels: boxes (M, 4), scores (M,), class_ids (M,), keypoints
    (M, K, 3) x, y, confidence; embeddings (M, E)."""

    boxes_xyxy: np.ndarray
    scores: np.ndarray
    class_ids: np.ndarray
    keypoints: np.ndarray
    embeddings: np.ndarray

    def refined(self, refinement: RefinedKeypoints, rescore: bool = False) -> FrameDetections:
        """The refiner's keypoints and class replace the one-stage head's. rescore: the score
        becomes the box score x the mean confidence of the keypoints the refiner sees (the usual
        top-down pose scoring: a robot whose keypoints are found ranks before one whose box alone
        is sure), a box in which it sees none is dropped, and the detections are re-ordered best
        first."""
        scores = self.scores
        order = np.arange(len(scores))
        if rescore and len(scores):
            confidence = refinement.keypoints[..., 2]
            seen = confidence > SEEN_KEYPOINT_CONFIDENCE
            scores = scores * (confidence * seen).sum(axis=1) / np.maximum(seen.sum(axis=1), 1)
            order = np.flatnonzero(seen.any(axis=1))
        order = order[np.argsort(-scores[order], kind="stable")]
        return FrameDetections(
            self.boxes_xyxy[order],
            scores[order],
            refinement.class_probabilities.argmax(axis=1)[order],
            refinement.keypoints[order],
            self.embeddings[order],
        )

    def without_duplicates(self, iou_threshold: float) -> FrameDetections:
        """Hard NMS per class, best score kept: boxes overlapping >= iou_threshold are one robot."""
        if len(self.scores) < 2 or iou_threshold >= 1.0:
            return self
        kept, _ = soft_nms(
            self.boxes_xyxy,
            self.scores,
            self.class_ids,
            SoftNmsParams(method="hard", iou_threshold=iou_threshold, score_threshold=1e-9),
        )
        return self.taken(np.sort(kept))  # keep the best-first order Soft-NMS gave the survivors

    def without_parts_of_close_robots(
        self, frame_wh: tuple[int, int], trigger: float, containment: float
    ) -> FrameDetections:
        """Drop detections inside a close robot's box (close_range.parts_of_close_robots)."""
        drop = parts_of_close_robots(
            self.boxes_xyxy, self.scores, self.class_ids, frame_wh, trigger, containment
        )
        return self.taken(np.flatnonzero(~drop)) if drop.any() else self

    def taken(self, index: np.ndarray) -> FrameDetections:
        return FrameDetections(
            self.boxes_xyxy[index],
            self.scores[index],
            self.class_ids[index],
            self.keypoints[index],
            self.embeddings[index],
        )
