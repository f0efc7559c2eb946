"""Letterbox: scale a frame to fit the network input keeping its aspect ratio, pad the rest.

Padding is split evenly (to whole pixels) on both sides (grey 114, as YOLO trains), so the inverse
mapping of a point is (x - pad_x) / scale, (y - pad_y) / scale. The frame is resampled by
network/resample.py: bilinear with warpAffine's pixel convention, exactly as training warps its
frames (area-averaged below half size).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from .resample import PAD_VALUE, resample

__all__ = [
    "PAD_VALUE",
    "LetterboxTransform",
    "letterbox",
    "letterbox_transform",
    "to_network_batch",
]


@dataclass(frozen=True)
class LetterboxTransform:
    """How a (source_height, source_width) frame sits in the input: x_in = x * scale + pad_x."""

    scale: float
    pad_x: float
    pad_y: float
    source_height: int
    source_width: int

    def to_source(self, points_xy: np.ndarray) -> np.ndarray:
        """Input-pixel points (..., 2) -> source-frame pixels (..., 2), not clipped."""
        points = np.asarray(points_xy, dtype=np.float32)
        return (points - np.array([self.pad_x, self.pad_y], dtype=np.float32)) / self.scale

    def to_input(self, points_xy: np.ndarray) -> np.ndarray:
        """Source-frame points (..., 2) -> input pixels (..., 2)."""
        points = np.asarray(points_xy, dtype=np.float32)
        return points * self.scale + np.array([self.pad_x, self.pad_y], dtype=np.float32)

    def boxes_to_source(self, boxes_xyxy: np.ndarray) -> np.ndarray:
        """Input-pixel boxes (M, 4) -> source-frame boxes (M, 4), clipped to the frame."""
        corners = self.to_source(
            np.asarray(boxes_xyxy, dtype=np.float32).reshape(-1, 2, 2)
        ).reshape(-1, 4)
        corners[:, 0::2] = corners[:, 0::2].clip(0.0, self.source_width)
        corners[:, 1::2] = corners[:, 1::2].clip(0.0, self.source_height)
        return corners


def letterbox_transform(
    source_height: int, source_width: int, input_height: int, input_width: int, zoom: float = 1.0
) -> LetterboxTransform:
    """zoom < 1 shrinks the frame further inside the input, centred (the detector's close-range
    pass: robots that overflow the frame come out at sizes the network knows)."""
    scale = min(input_height / source_height, input_width / source_width) * zoom
    resized_w, resized_h = round(source_width * scale), round(source_height * scale)
    # Whole-pixel padding, so the image placed on the canvas is exactly where the transform says.
    return LetterboxTransform(
        scale,
        float((input_width - resized_w) // 2),
        float((input_height - resized_h) // 2),
        source_height,
        source_width,
    )


def letterbox(
    image_bgr: np.ndarray, input_height: int, input_width: int, zoom: float = 1.0
) -> tuple[np.ndarray, LetterboxTransform]:
    """BGR frame (H, W, 3) uint8 -> (input image (input_height, input_width, 3) uint8 BGR,
    transform); the input image is the frame itself (not a copy) when the frame already has the
    input size and zoom is 1. zoom: letterbox_transform."""
    if (
        image_bgr.ndim != 3
        or image_bgr.shape[2] != 3
        or image_bgr.dtype != np.uint8
        or image_bgr.size == 0
    ):
        raise ValueError(
            f"expected a non-empty (H, W, 3) uint8 BGR image, got shape {image_bgr.shape} "
            f"dtype {image_bgr.dtype}"
        )
    height, width = image_bgr.shape[:2]
    transform = letterbox_transform(height, width, input_height, input_width, zoom)
    if (height, width) == (input_height, input_width) and zoom == 1.0:
        return image_bgr, transform  # the frame is the input: nothing to scale or pad
    origin = -np.array([transform.pad_x, transform.pad_y]) / transform.scale
    return resample(image_bgr, origin, transform.scale, input_width, input_height), transform


def to_network_batch(images_bgr: list[np.ndarray]) -> np.ndarray:
    """BGR uint8 images (H, W, 3) of one size -> float32 batch (B, 3, H, W), RGB, values in [0, 1].
    (OpenCV's blob builder does it in one pass, faster than numpy's stack, flip, transpose and
    scale: docs/detector.md, "Speed".)"""
    return cv2.dnn.blobFromImages(images_bgr, 1.0 / 255.0, swapRB=True)
