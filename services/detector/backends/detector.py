"""Detector: frames in, proto Detections out.

letterbox → backend forward → decode → Soft-NMS → inverse letterbox; only the forward pass (and
reading its raw output) differs between backends.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fleetsight.common.errors import InvalidMessage
from fleetsight.proto.messages import Detection

from ..network.decode import Candidates
from ..network.letterbox import LetterboxTransform, letterbox, to_network_batch
from ..softnms import SoftNmsParams, soft_nms
from .base import Backend


@dataclass(frozen=True)
class DetectorParams:
    """candidate_score_threshold: decode keeps anchors scoring at least this (before Soft-NMS);
    max_candidates: best-scoring candidates handed to Soft-NMS (its cost is quadratic in them)."""

    candidate_score_threshold: float = 0.1
    max_candidates: int = 300
    soft_nms: SoftNmsParams = field(default_factory=SoftNmsParams)
    embeddings: bool = True


class Detector:
    """Runs one backend over frames of any size; outputs are in each frame's own pixels."""

    def __init__(self, backend: Backend, params: DetectorParams | None = None) -> None:
        self.backend = backend
        self.params = params or DetectorParams()
        self.class_names = list(backend.metadata.class_names)

    def detect(self, images_bgr: list[np.ndarray]) -> list[list[Detection]]:
        """BGR uint8 frames (H, W, 3) -> per frame, its detections (best score first)."""
        if not images_bgr:
            return []
        inputs, transforms = self._letterbox_all(images_bgr)
        raw = self.backend.forward(to_network_batch(inputs))
        return [self._postprocess(raw[i], transforms[i]) for i in range(len(images_bgr))]

    def _letterbox_all(self, images_bgr: list[np.ndarray]) -> tuple[list[np.ndarray], list[LetterboxTransform]]:
        height, width = self.backend.input_size
        inputs, transforms = [], []
        for index, image in enumerate(images_bgr):
            if not isinstance(image, np.ndarray) or image.ndim != 3 or image.shape[2] != 3 \
                    or image.dtype != np.uint8 or image.shape[0] < 2 or image.shape[1] < 2:
                shape = getattr(image, "shape", None)
                dtype = getattr(image, "dtype", type(image).__name__)
                raise InvalidMessage(f"frame {index}: expected (H, W, 3) uint8 BGR, got shape {shape} dtype {dtype}",
                                     reason="bad_frame")
            letterboxed, transform = letterbox(image, height, width)
            inputs.append(letterboxed)
            transforms.append(transform)
        return inputs, transforms

    def _postprocess(self, raw: np.ndarray, transform: LetterboxTransform) -> list[Detection]:
        candidates = self._best_candidates(self.backend.decode(raw, self.params.candidate_score_threshold))
        kept, scores = soft_nms(candidates.boxes_xyxy, candidates.scores, candidates.class_ids, self.params.soft_nms)
        survivors = candidates.take(kept)
        return self._to_messages(survivors, scores, transform)

    def _best_candidates(self, candidates: Candidates) -> Candidates:
        if len(candidates) <= self.params.max_candidates:
            return candidates
        best = np.argpartition(-candidates.scores, self.params.max_candidates)[:self.params.max_candidates]
        return candidates.take(best)

    def _to_messages(self, candidates: Candidates, scores: np.ndarray,
                     transform: LetterboxTransform) -> list[Detection]:
        boxes = transform.boxes_to_source(candidates.boxes_xyxy)
        keypoint_xy = transform.to_source(candidates.keypoints[..., :2])
        confidence = np.clip(candidates.keypoints[..., 2:], 0.0, 1.0)
        keypoints = np.concatenate([keypoint_xy, confidence], axis=2).astype(np.float64)
        detections = []
        for k in range(len(candidates)):
            class_id = int(candidates.class_ids[k])
            detections.append(Detection(
                class_id=class_id, class_name=self.class_names[class_id], score=float(np.clip(scores[k], 0.0, 1.0)),
                box_xyxy=[float(v) for v in boxes[k]], keypoints=keypoints[k].tolist(),
                embedding=candidates.embeddings[k].astype(np.float64).tolist() if self.params.embeddings else None))
        return detections
