"""Square, scale-normalised crops around detection boxes, and the maps between crop and frame
pixels.

A crop is the box's centre with side `expand` × the box's longer side, resampled to S×S pixels, so a
robot fills about the same share of the crop at every camera height (network/resample.py: padding
outside the frame is the letterbox grey). The same function cuts training and inference crops, so
both see the same pixels.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..network.resample import resample

DEFAULT_EXPAND = 1.25


@dataclass(frozen=True)
class CropWindow:
    """One crop: frame point p maps to crop point (p - origin) * scale. origin (2,) px, scale crop
    px / frame px."""

    origin: np.ndarray
    scale: float

    def to_crop(self, points_xy: np.ndarray) -> np.ndarray:
        crop_xy: np.ndarray = (np.asarray(points_xy, dtype=np.float64) - self.origin) * self.scale
        return crop_xy

    def to_frame(self, points_xy: np.ndarray) -> np.ndarray:
        frame_xy: np.ndarray = np.asarray(points_xy, dtype=np.float64) / self.scale + self.origin
        return frame_xy


def crop_window(box_xyxy: np.ndarray, crop_size: int, expand: float = DEFAULT_EXPAND) -> CropWindow:
    """The window of box (4,) x1, y1, x2, y2 px: centred on it, side expand × its longer side."""
    x1, y1, x2, y2 = (float(v) for v in box_xyxy)
    side = max(x2 - x1, y2 - y1, 1.0) * expand
    centre = np.array([(x1 + x2) / 2.0, (y1 + y2) / 2.0])
    return CropWindow(centre - side / 2.0, crop_size / side)


def cut_crop(image_bgr: np.ndarray, window: CropWindow, crop_size: int) -> np.ndarray:
    """(S, S, 3) uint8 crop of the frame through `window`; area-averaged when shrunk below half."""
    return resample(image_bgr, window.origin, window.scale, crop_size, crop_size)
