"""Square, scale-normalised crops around detection boxes, and the maps between crop and frame pixels.

A crop is the box's centre with side `expand` × the box's longer side, resampled to S×S pixels, so a
robot fills about the same share of the crop at every camera height. Padding outside the frame is
the letterbox grey. The same function cuts training and inference crops, so both see the same pixels.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ..network.letterbox import PAD_VALUE

DEFAULT_EXPAND = 1.25


@dataclass(frozen=True)
class CropWindow:
    """One crop: frame point p maps to crop point (p - origin) * scale. origin (2,) px, scale crop px / frame px."""

    origin: np.ndarray
    scale: float

    def to_crop(self, points_xy: np.ndarray) -> np.ndarray:
        return (np.asarray(points_xy, dtype=np.float64) - self.origin) * self.scale

    def to_frame(self, points_xy: np.ndarray) -> np.ndarray:
        return np.asarray(points_xy, dtype=np.float64) / self.scale + self.origin

    def matrix(self) -> np.ndarray:
        """2×3 affine frame -> crop, for cv2.warpAffine."""
        return np.array([[self.scale, 0.0, -self.origin[0] * self.scale],
                         [0.0, self.scale, -self.origin[1] * self.scale]])


def crop_window(box_xyxy: np.ndarray, crop_size: int, expand: float = DEFAULT_EXPAND) -> CropWindow:
    """The window of box (4,) x1, y1, x2, y2 px: centred on it, side expand × its longer side."""
    x1, y1, x2, y2 = (float(v) for v in box_xyxy)
    side = max(x2 - x1, y2 - y1, 1.0) * expand
    centre = np.array([(x1 + x2) / 2.0, (y1 + y2) / 2.0])
    return CropWindow(centre - side / 2.0, crop_size / side)


def cut_crop(image_bgr: np.ndarray, window: CropWindow, crop_size: int) -> np.ndarray:
    """(S, S, 3) uint8 crop of the frame through `window`; area-averaged when shrinking (no aliasing)."""
    if window.scale < 0.5:
        # Shrink the region first with INTER_AREA: warpAffine alone would skip most source pixels.
        return _cut_by_resize(image_bgr, window, crop_size)
    return cv2.warpAffine(image_bgr, window.matrix(), (crop_size, crop_size), flags=cv2.INTER_LINEAR,
                          borderMode=cv2.BORDER_CONSTANT, borderValue=(PAD_VALUE,) * 3)


def _cut_by_resize(image_bgr: np.ndarray, window: CropWindow, crop_size: int) -> np.ndarray:
    side = crop_size / window.scale
    x0, y0 = int(np.floor(window.origin[0])), int(np.floor(window.origin[1]))
    x1, y1 = int(np.ceil(window.origin[0] + side)) + 1, int(np.ceil(window.origin[1] + side)) + 1
    height, width = image_bgr.shape[:2]
    region = np.full((y1 - y0, x1 - x0, 3), PAD_VALUE, dtype=np.uint8)
    sx0, sy0, sx1, sy1 = max(x0, 0), max(y0, 0), min(x1, width), min(y1, height)
    if sx1 > sx0 and sy1 > sy0:
        region[sy0 - y0:sy1 - y0, sx0 - x0:sx1 - x0] = image_bgr[sy0:sy1, sx0:sx1]
    shrunk = cv2.resize(region, (crop_size, crop_size), interpolation=cv2.INTER_AREA)
    # cv2.resize maps region pixel u to (u + 0.5)·s − 0.5; compose with the region's offset so the
    # result matches window.to_crop exactly (pixel centres at integer coordinates, as warpAffine has it).
    matrix = np.zeros((2, 3))
    for axis, (start_px, length) in enumerate(((x0, x1 - x0), (y0, y1 - y0))):
        resize_scale = crop_size / length
        matrix[axis, axis] = window.scale / resize_scale
        matrix[axis, 2] = (0.5 / resize_scale - 0.5 + start_px - window.origin[axis]) * window.scale
    return cv2.warpAffine(shrunk, matrix, (crop_size, crop_size), flags=cv2.INTER_LINEAR,
                          borderMode=cv2.BORDER_CONSTANT, borderValue=(PAD_VALUE,) * 3)
