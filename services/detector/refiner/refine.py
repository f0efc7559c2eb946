"""KeypointRefiner: detection boxes in, precise keypoints and class probabilities out (frame
pixels).

Per box: cut the crop (crops.py), run the refiner network through its runtime (runtime.py: torch
from the .pt weights, or ONNX Runtime from their export; the file's suffix decides), read each
keypoint from its heatmap peak and the peak's neighbours, each voting for its cell plus the sub-cell
offset there (decode_heatmaps), map back through the crop window. A keypoint's confidence is its
heatmap peak probability: high where the network sees the keypoint, low where it only guesses
(occluded).

With flip_test the mirrored crop is read too (test-time augmentation): its keypoints are mirrored
back (x -> S - 1 - x, pixel centres), renamed by the class's mirror index (its left wheel is our
right wheel) and averaged with the direct reading, weighted by confidence; class probabilities are
averaged. Twice the refiner's work for a smaller error (docs/detector.md).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fleetsight.robots.mirror import mirror_index
from fleetsight.robots.registry import RobotRegistry, load_registry

from ..network.letterbox import to_network_batch
from .crops import crop_window, cut_crop
from .metadata import DEFAULT_REFINER_PATH
from .runtime import RefinerRuntime, open_refiner_runtime
from .spec import OUTPUT_STRIDE, RawRefinerOutput


@dataclass(frozen=True)
class RefinedKeypoints:
    """keypoints (M, K, 3): x px, y px (frame), confidence [0, 1]; class_probabilities (M, C)."""

    keypoints: np.ndarray
    class_probabilities: np.ndarray


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 + np.tanh(0.5 * x))


PEAK_TEMPERATURE = 0.75
"""Logit temperature of the peak-neighbourhood vote (decode_heatmaps); chosen on tuning seeds
(docs/detector.md, the table of temperatures)."""


def decode_heatmaps(
    output: RawRefinerOutput,
    temperature: float | None = PEAK_TEMPERATURE,
) -> tuple[np.ndarray, np.ndarray]:
    """-> (keypoints (B, K, 2) crop px, peak probability (B, K)).

    Each keypoint's best cell and its 3×3 neighbours vote for their own cell + offset, weighted
    by exp((logit − peak logit) / temperature): a keypoint between two cells is read from both,
    where the peak cell's offset alone snaps it towards one. temperature None: the best cell's
    vote only."""
    batch, keypoints, height, width = output.heatmaps.shape
    flat = output.heatmaps.reshape(batch, keypoints, height * width)
    peak = flat.argmax(axis=2)
    top = np.take_along_axis(flat, peak[..., None], axis=2)[..., 0]
    step = np.array([-1, 0, 1]) if temperature is not None else np.array([0])
    rows = (peak // width)[..., None, None] + step[:, None]  # (B, K, 3, 1)
    columns = (peak % width)[..., None, None] + step[None, :]  # (B, K, 1, 3)
    rows, columns = np.broadcast_arrays(rows, columns)
    inside = (rows >= 0) & (rows < height) & (columns >= 0) & (columns < width)
    rows, columns = rows.clip(0, height - 1), columns.clip(0, width - 1)
    b = np.arange(batch)[:, None, None, None]
    k = np.arange(keypoints)[None, :, None, None]
    weights = np.where(
        inside,
        np.exp(
            (output.heatmaps[b, k, rows, columns] - top[..., None, None]) / (temperature or 1.0)
        ),
        0.0,
    )  # (B, K, n, n); the peak's is 1
    votes = (
        np.stack([columns, rows], axis=-1) + output.offsets[b, k, :, rows, columns]
    )  # (B, K, n, n, 2) cells
    crop_xy = (
        (weights[..., None] * votes).sum(axis=(2, 3))
        / weights.sum(axis=(2, 3))[..., None]
        * OUTPUT_STRIDE
    )
    return crop_xy, _sigmoid(top)


def _softmax(logits: np.ndarray) -> np.ndarray:
    shifted = np.exp(logits - logits.max(axis=1, keepdims=True))
    probabilities: np.ndarray = shifted / shifted.sum(axis=1, keepdims=True)
    return probabilities


class KeypointRefiner:
    """Reads keypoints through an injected runtime (runtime.py); `from_file` opens one from a model
    file. flip_test (on, as in the service): also read each crop mirrored (module doc)."""

    def __init__(
        self,
        runtime: RefinerRuntime,
        registry: RobotRegistry | None = None,
        flip_test: bool = True,
    ) -> None:
        self._runtime = runtime
        self.weights_path = runtime.path
        self.flip_test = flip_test
        self._mirror = mirror_index(registry or load_registry())  # (C, K)
        self.metadata = runtime.metadata
        self.spec = self.metadata.network

    @classmethod
    def from_file(
        cls,
        weights_path: str | Path | None = None,
        registry: RobotRegistry | None = None,
        device: str = "cpu",
        threads: int | None = None,
        flip_test: bool = True,
    ) -> KeypointRefiner:
        """The refiner in `weights_path` (None: the shipped .pt; an .onnx export runs under ONNX
        Runtime); a missing or mismatched file is refused here."""
        path = Path(weights_path) if weights_path is not None else DEFAULT_REFINER_PATH
        registry = registry or load_registry()
        return cls(open_refiner_runtime(path, registry, device, threads), registry, flip_test)

    @property
    def class_names(self) -> list[str]:
        return list(self.metadata.class_names)

    def refine(
        self, images_bgr: list[np.ndarray], boxes_xyxy: list[np.ndarray]
    ) -> list[RefinedKeypoints]:
        """Per image, its boxes (M, 4) frame px -> their refined keypoints; one forward for all."""
        windows, crops, owners = [], [], []
        for index, (image, boxes) in enumerate(zip(images_bgr, boxes_xyxy, strict=True)):
            for box in np.asarray(boxes, dtype=np.float64).reshape(-1, 4):
                window = crop_window(box, self.spec.crop_size, self.spec.expand)
                windows.append(window)
                crops.append(cut_crop(image, window, self.spec.crop_size))
                owners.append(index)
        if not crops:
            empty = RefinedKeypoints(
                np.zeros((0, self.spec.num_keypoints, 3)), np.zeros((0, self.spec.num_classes))
            )
            return [empty for _ in images_bgr]
        batch = to_network_batch(crops)
        if self.flip_test:  # one forward for both; mirroring the float batch's columns gives
            # the same values as batching mirrored crops, without a copy of each crop
            batch = np.concatenate([batch, batch[..., ::-1]])
        crop_xy, confidence, classes = self._read(batch)
        if self.flip_test:
            crop_xy, confidence, classes = self._merge_mirror_reading(crop_xy, confidence, classes)
        frame_xy = np.stack([w.to_frame(xy) for w, xy in zip(windows, crop_xy, strict=True)])
        keypoints = np.concatenate([frame_xy, confidence[..., None]], axis=2)
        owner = np.array(owners)
        return [
            RefinedKeypoints(keypoints[owner == i], classes[owner == i])
            for i in range(len(images_bgr))
        ]

    def _read(self, batch: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """crops (B, 3, S, S) -> keypoints (B, K, 2) crop px, confidence (B, K), class probabilities
        (B, C)."""
        output = self._runtime.forward(batch)
        crop_xy, confidence = decode_heatmaps(output)
        return crop_xy, confidence, _softmax(output.class_logits.astype(np.float64))

    def _merge_mirror_reading(
        self, both_xy: np.ndarray, both_confidence: np.ndarray, both_classes: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Readings of B direct then B mirrored crops -> the direct ones averaged with the mirrored
        ones, mirrored back and renamed."""
        count = len(both_xy) // 2
        crop_xy, confidence, classes = (
            both_xy[:count],
            both_confidence[:count],
            both_classes[:count],
        )
        mirrored_xy, mirrored_confidence = both_xy[count:], both_confidence[count:]
        mirrored_classes = both_classes[count:]
        mirrored_xy[..., 0] = self.spec.crop_size - 1 - mirrored_xy[..., 0]
        classes = (classes + mirrored_classes) / 2
        # Mirrored keypoint k is keypoint mirror[class, k] of the robot as seen.
        twin = self._mirror[classes.argmax(axis=1)]  # (B, K)
        rows = np.arange(len(twin))[:, None]
        back_xy, back_confidence = np.empty_like(mirrored_xy), np.empty_like(mirrored_confidence)
        back_xy[rows, twin] = mirrored_xy
        back_confidence[rows, twin] = mirrored_confidence
        weight = np.maximum(confidence + back_confidence, 1e-9)[..., None]
        averaged = (crop_xy * confidence[..., None] + back_xy * back_confidence[..., None]) / weight
        return averaged, np.maximum(confidence, back_confidence), classes
