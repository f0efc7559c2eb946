"""Ultralytics-format pose ONNX backend: a YOLOv8/YOLO11-pose model a lab trained elsewhere.

Such an export has one output [B, 4 + C + K·dims, N]: per anchor column, box centre x, y, width,
height in input pixels, C class scores, then K × (x, y, visibility) in input pixels. It has no
appearance embedding, so its candidates carry zero-length embeddings (run its Detector with
DetectorParams(embeddings=False)). No Ultralytics code is used or needed (AGPL): this module only
reads the tensor layout. Names and layout: ultralytics_map.py.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pydantic import Field

from fleetsight.common.errors import ModelError

from ..model_metadata import ModelMetadata
from ..network.decode import Candidates
from ..network.spec import NetworkSpec
from .base import Backend
from .onnx_backend import open_onnx_session, run_session, session_input_shape
from .ultralytics_map import (
    PoseLayout,
    UltralyticsPoseMap,
    load_pose_map,
    resolve_layout,
    ultralytics_properties,
)


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 + np.tanh(0.5 * x))  # tanh form: no overflow for large |x|


class ForeignModelMetadata(ModelMetadata):
    """ModelMetadata of a model not built here: no KeypointNet spec to rebuild."""

    network: NetworkSpec | None = None  # type: ignore[assignment]
    source: str = Field("ultralytics_onnx", description="where the model came from")


class UltralyticsOnnxBackend(Backend):
    """`map_path`: optional JSON map (class and keypoint names, score kinds, input size);
    thread_spinning: see open_onnx_session."""

    name = "ultralytics_onnx"
    embedding_dim = 0

    def __init__(
        self,
        model_path: str | Path,
        map_path: str | Path | None = None,
        threads: int | None = None,
        thread_spinning: bool = False,
    ) -> None:
        self.weights_path = Path(model_path)
        self.pose_map = load_pose_map(map_path) if map_path is not None else UltralyticsPoseMap()
        self.session = open_onnx_session(self.weights_path, threads, thread_spinning)
        properties = ultralytics_properties(self.session.get_modelmeta().custom_metadata_map)
        input_shape = session_input_shape(self.weights_path, self.session)
        # Ultralytics exports a fixed batch of 1 unless exported with dynamic=True.
        self.fixed_batch = input_shape[0] if isinstance(input_shape[0], int) else None
        height, width = self._input_size(input_shape, properties)
        self.layout = self._layout(properties)
        self.metadata = ForeignModelMetadata(
            class_names=list(self.layout.class_names),
            keypoint_names=[list(self.layout.keypoint_names)] * self.layout.num_classes,
            input_height=height,
            input_width=width,
        )

    def _input_size(
        self, shape: list[int | str | None], properties: dict[str, object]
    ) -> tuple[int, int]:
        if isinstance(shape[2], int) and isinstance(shape[3], int):
            return shape[2], shape[3]
        if self.pose_map.input_height and self.pose_map.input_width:
            return self.pose_map.input_height, self.pose_map.input_width
        imgsz = properties.get("imgsz")
        if isinstance(imgsz, (list, tuple)) and len(imgsz) == 2:
            return int(imgsz[0]), int(imgsz[1])
        raise ModelError(
            f"detector model {self.weights_path}: input size is dynamic ({shape}); give "
            "input_height and input_width in the map file"
        )

    def _layout(self, properties: dict[str, object]) -> PoseLayout:
        outputs = self.session.get_outputs()
        shape = list(outputs[0].shape)
        if len(outputs) != 1 or len(shape) != 3 or not isinstance(shape[1], int):
            raise ModelError(
                f"detector model {self.weights_path}: expected one output "
                f"[1, 4 + classes + 3K, N], found {[list(o.shape) for o in outputs]} "
                "(an end-to-end/NMS export is not supported)"
            )
        try:
            return resolve_layout(shape[1], self.pose_map, properties)
        except ModelError as error:
            raise ModelError(f"detector model {self.weights_path}: {error}") from error

    def forward(self, batch: np.ndarray) -> np.ndarray:
        """batch (B, 3, H, W) -> (B, N, 4 + C + K·dims): anchors along axis 1, like our layout."""
        if self.fixed_batch is not None and len(batch) != self.fixed_batch:
            if self.fixed_batch != 1:
                raise ValueError(
                    f"this model takes batches of exactly {self.fixed_batch}, got {len(batch)}"
                )
            raw = np.concatenate(
                [
                    run_session(self.session, batch[i : i + 1], self.input_size)
                    for i in range(len(batch))
                ]
            )
        else:
            raw = run_session(self.session, batch, self.input_size)
        if raw.ndim != 3 or raw.shape[1] != self.layout.channels:
            raise ModelError(
                f"detector model {self.weights_path}: output shape {raw.shape}, expected "
                f"(B, {self.layout.channels}, N)"
            )
        return np.ascontiguousarray(raw.transpose(0, 2, 1))

    def decode(self, raw: np.ndarray, score_threshold: float) -> Candidates:
        """One image's rows (N, 4 + C + K·dims) -> candidates (input px) at >= score_threshold."""
        layout = self.layout
        if raw.ndim != 2 or raw.shape[1] != layout.channels:
            raise ValueError(
                f"Ultralytics pose output rows {raw.shape} do not have {layout.channels} channels"
            )
        class_scores = raw[:, 4 : 4 + layout.num_classes]
        if self.pose_map.class_scores == "logit":
            class_scores = _sigmoid(class_scores)
        class_ids = class_scores.argmax(axis=1)
        scores = class_scores[np.arange(len(raw)), class_ids]
        keep = np.flatnonzero(scores >= score_threshold)
        centre, size = raw[keep, 0:2], raw[keep, 2:4]
        boxes = np.concatenate([centre - size / 2.0, centre + size / 2.0], axis=1)
        keypoints = self._keypoints(raw, keep, scores[keep])
        return Candidates(
            boxes.astype(np.float32),
            scores[keep].astype(np.float32),
            class_ids[keep].astype(np.int64),
            keypoints.astype(np.float32),
            np.zeros((len(keep), 0), dtype=np.float32),
        )

    def _keypoints(self, raw: np.ndarray, keep: np.ndarray, kept_scores: np.ndarray) -> np.ndarray:
        layout = self.layout
        start = 4 + layout.num_classes
        block = raw[:, start:].reshape(len(raw), layout.num_keypoints, layout.keypoint_dims)
        if layout.keypoint_dims == 2:
            # No visibility channel: the detection's own score is the best confidence there is.
            confidence = np.repeat(kept_scores[:, None, None], layout.num_keypoints, axis=1)
            return np.concatenate([block[keep], confidence], axis=2)
        visibility = block[..., 2]
        as_logits = self.pose_map.keypoint_confidence == "logit" or (
            self.pose_map.keypoint_confidence == "auto"
            and bool(((visibility < 0) | (visibility > 1)).any())
        )
        confidence = _sigmoid(visibility[keep]) if as_logits else visibility[keep]
        return np.concatenate([block[keep, :, :2], confidence[..., None]], axis=2)
