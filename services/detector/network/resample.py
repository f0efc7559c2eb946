"""Resampling a frame into a network's pixels: the one place where letterbox and refiner crops
turn frame pixels into input pixels, so both follow the same pixel convention.

Output pixel p shows frame point origin + p / scale, pixel centres at integer coordinates (the
convention of cv2.warpAffine, and of the training augmentation, which warps every training frame
with bilinear interpolation). Outside the frame: the letterbox grey. Shrinking below half size
area-averages first, since bilinear sampling would skip most source pixels and alias.
"""

from __future__ import annotations

import cv2
import numpy as np

PAD_VALUE = 114
AREA_SHRINK_BELOW = 0.5


def resample(
    image_bgr: np.ndarray, origin_xy: np.ndarray, scale: float, width: int, height: int
) -> np.ndarray:
    """(height, width, 3) uint8: frame point q lands on output point (q - origin_xy) * scale."""
    if scale < AREA_SHRINK_BELOW:
        return _resample_by_area(image_bgr, origin_xy, scale, width, height)
    return cv2.warpAffine(
        image_bgr,
        _matrix(origin_xy, scale),
        (width, height),
        flags=cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=(PAD_VALUE,) * 3,
    )


def _matrix(origin_xy: np.ndarray, scale: float) -> np.ndarray:
    return np.array([[scale, 0.0, -origin_xy[0] * scale], [0.0, scale, -origin_xy[1] * scale]])


def _resample_by_area(
    image_bgr: np.ndarray, origin_xy: np.ndarray, scale: float, width: int, height: int
) -> np.ndarray:
    """Shrink the part of the frame the output covers with INTER_AREA, then place it exactly (the
    warp's border fills the rest with grey)."""
    frame_height, frame_width = image_bgr.shape[:2]
    x0, y0 = max(int(np.floor(origin_xy[0])), 0), max(int(np.floor(origin_xy[1])), 0)
    x1 = min(int(np.ceil(origin_xy[0] + width / scale)) + 1, frame_width)
    y1 = min(int(np.ceil(origin_xy[1] + height / scale)) + 1, frame_height)
    if x1 <= x0 or y1 <= y0:
        return np.full((height, width, 3), PAD_VALUE, dtype=np.uint8)
    shrunk_size = (max(1, round((x1 - x0) * scale)), max(1, round((y1 - y0) * scale)))
    shrunk = cv2.resize(image_bgr[y0:y1, x0:x1], shrunk_size, interpolation=cv2.INTER_AREA)
    # cv2.resize maps region pixel u to (u + 0.5)·r − 0.5 (r = shrunk / region length); compose with
    # the region's offset so the result matches (q − origin)·scale exactly.
    matrix = np.zeros((2, 3))
    for axis, (start_px, length, size) in enumerate(
        ((x0, x1 - x0, shrunk_size[0]), (y0, y1 - y0, shrunk_size[1]))
    ):
        resize_scale = size / length
        matrix[axis, axis] = scale / resize_scale
        matrix[axis, 2] = (0.5 / resize_scale - 0.5 + start_px - origin_xy[axis]) * scale
    return cv2.warpAffine(
        shrunk,
        matrix,
        (width, height),
        flags=cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=(PAD_VALUE,) * 3,
    )
