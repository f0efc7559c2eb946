"""KeypointRefiner: detection boxes in, precise keypoints and class probabilities out (frame pixels).

Per box: cut the crop (crops.py), run RefinerNet (torch, from the .pt weights, or ONNX Runtime,
from their export: the file's suffix decides), take each keypoint's heatmap peak plus the
sub-cell offset there, map back through the crop window. A keypoint's confidence is its heatmap
peak probability: high where the network sees the keypoint, low where it only guesses (occluded).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fleetsight.robots.registry import RobotRegistry, load_registry

from .crops import crop_window, cut_crop
from .model_file import DEFAULT_REFINER_PATH
from .network import OUTPUT_STRIDE


@dataclass(frozen=True)
class RefinedKeypoints:
    """keypoints (M, K, 3): x px, y px (frame), confidence [0, 1]; class_probabilities (M, C)."""

    keypoints: np.ndarray
    class_probabilities: np.ndarray


@dataclass(frozen=True)
class RawRefinerOutput:
    """numpy twin of RefinerOutput: heatmaps (B, K, H, W), offsets (B, K, 2, H, W), class logits (B, C),
    visibility logits (B, K)."""

    heatmaps: np.ndarray
    offsets: np.ndarray
    class_logits: np.ndarray
    visibility_logits: np.ndarray


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 + np.tanh(0.5 * x))


def decode_heatmaps(output: RawRefinerOutput) -> tuple[np.ndarray, np.ndarray]:
    """-> (keypoints (B, K, 2) crop px, peak probability (B, K)) from each keypoint's best cell."""
    batch, keypoints, height, width = output.heatmaps.shape
    flat = output.heatmaps.reshape(batch, keypoints, height * width)
    peak = flat.argmax(axis=2)
    rows, columns = peak // width, peak % width
    b, k = np.meshgrid(np.arange(batch), np.arange(keypoints), indexing="ij")
    offsets = output.offsets[b, k, :, rows, columns]  # (B, K, 2) in cells
    crop_xy = (np.stack([columns, rows], axis=-1) + offsets) * OUTPUT_STRIDE
    return crop_xy, _sigmoid(np.take_along_axis(flat, peak[..., None], axis=2)[..., 0])


def _softmax(logits: np.ndarray) -> np.ndarray:
    shifted = np.exp(logits - logits.max(axis=1, keepdims=True))
    return shifted / shifted.sum(axis=1, keepdims=True)


class KeypointRefiner:
    """Loads the refiner (the shipped .pt by default; an .onnx export runs under ONNX Runtime) and
    refuses a missing or mismatched file at construction."""

    def __init__(self, weights_path: str | Path | None = None, registry: RobotRegistry | None = None,
                 device: str = "cpu", threads: int | None = None) -> None:
        self.weights_path = Path(weights_path) if weights_path is not None else DEFAULT_REFINER_PATH
        registry = registry or load_registry()
        if self.weights_path.suffix == ".onnx":
            from .onnx_refiner import OnnxRefinerRuntime

            self._runtime = OnnxRefinerRuntime(self.weights_path, registry, threads)
        else:
            from .torch_refiner import TorchRefinerRuntime

            self._runtime = TorchRefinerRuntime(self.weights_path, registry, device)
        self.metadata = self._runtime.metadata
        self.spec = self.metadata.network

    @property
    def class_names(self) -> list[str]:
        return list(self.metadata.class_names)

    def refine(self, images_bgr: list[np.ndarray], boxes_xyxy: list[np.ndarray]) -> list[RefinedKeypoints]:
        """Per image, its boxes (M, 4) frame px -> their refined keypoints; one forward for all boxes."""
        windows, crops, owners = [], [], []
        for index, (image, boxes) in enumerate(zip(images_bgr, boxes_xyxy)):
            for box in np.asarray(boxes, dtype=np.float64).reshape(-1, 4):
                window = crop_window(box, self.spec.crop_size, self.spec.expand)
                windows.append(window)
                crops.append(cut_crop(image, window, self.spec.crop_size))
                owners.append(index)
        if not crops:
            empty = RefinedKeypoints(np.zeros((0, self.spec.num_keypoints, 3)), np.zeros((0, self.spec.num_classes)))
            return [empty for _ in images_bgr]
        batch = np.stack(crops)[..., ::-1].transpose(0, 3, 1, 2).astype(np.float32) / np.float32(255.0)
        output = self._runtime.forward(np.ascontiguousarray(batch))
        crop_xy, confidence = decode_heatmaps(output)
        frame_xy = np.stack([w.to_frame(xy) for w, xy in zip(windows, crop_xy)])
        keypoints = np.concatenate([frame_xy, confidence[..., None]], axis=2)
        classes = _softmax(output.class_logits.astype(np.float64))
        owner = np.array(owners)
        return [RefinedKeypoints(keypoints[owner == i], classes[owner == i]) for i in range(len(images_bgr))]
