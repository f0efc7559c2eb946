"""Render a board as a known camera would see it: ground truth for calibration tests.

Each output pixel is undistorted to its ray, the ray meets the board plane through the inverse of
the plane-to-image homography H = K_n [r1 r2 t], and the board image is sampled there (cv2.remap),
so the render obeys the camera's distortion exactly and only the board's printed pixels limit it.
`render_page` does the same with a printed page (`fleetsight calibrate board`'s file).
"""

from __future__ import annotations

import cv2
import numpy as np

from .boards import BoardSpec

_RAY_CACHE: dict[tuple[bytes, bytes, tuple[int, int]], np.ndarray] = {}


def render_board(
    board: BoardSpec,
    camera_matrix: np.ndarray,
    distortion: np.ndarray,
    camera_from_board: np.ndarray,
    size: tuple[int, int],
    pixels_per_m: float = 4000.0,
    background: int = 160,
) -> np.ndarray:
    """(H, W) uint8 image of `board` at T_camera_board (4, 4), camera (K, dist), size (W, H)."""
    texture = board.image(pixels_per_m)
    margin = 40  # white border: detectors need the quiet zone round the outer squares
    texture = cv2.copyMakeBorder(
        texture, margin, margin, margin, margin, cv2.BORDER_CONSTANT, value=255
    )
    return render_page(
        texture,
        pixels_per_m,
        (margin, margin),
        camera_matrix,
        distortion,
        camera_from_board,
        size,
        background,
    )


def render_page(
    page: np.ndarray,
    pixels_per_m: float,
    board_origin_px: tuple[int, int],
    camera_matrix: np.ndarray,
    distortion: np.ndarray,
    camera_from_board: np.ndarray,
    size: tuple[int, int],
    background: int = 160,
) -> np.ndarray:
    """(H, W) uint8 image of a printed page (H', W') at `pixels_per_m`, whose board's top-left
    corner is at `board_origin_px`, the board at T_camera_board (4, 4), camera (K, dist)."""
    width, height = size
    rays = _pixel_rays(
        np.asarray(camera_matrix, np.float64).tobytes(),
        np.asarray(distortion, np.float64).tobytes(),
        (width, height),
    )
    # normalised image point ~ [r1 r2 t] (X, Y, 1) for board points (X, Y, 0)
    plane_to_rays = camera_from_board[:3, [0, 1, 3]]
    homogeneous = np.column_stack([rays, np.ones(len(rays))]) @ np.linalg.inv(plane_to_rays).T
    in_front = homogeneous[:, 2] > 0
    board_xy = homogeneous[:, :2] / homogeneous[:, 2:3]
    map_x = (board_xy[:, 0] * pixels_per_m + board_origin_px[0] - 0.5).astype(np.float32)
    map_y = (board_xy[:, 1] * pixels_per_m + board_origin_px[1] - 0.5).astype(np.float32)
    map_x[~in_front] = -1e6
    # The texture is finer than the camera's pixels: blur it first (in proportion) so sampling
    # does not alias; 1.2 texture pixels at the 4000 px/m render_board uses.
    texture = cv2.GaussianBlur(page, (0, 0), 1.2 * pixels_per_m / 4000.0)
    return cv2.remap(
        texture,
        map_x.reshape(height, width),
        map_y.reshape(height, width),
        cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=background,
    )


def _pixel_rays(camera_matrix: bytes, distortion: bytes, size: tuple[int, int]) -> np.ndarray:
    """(W*H, 2) normalised rays of every pixel, row-major; kept for the last camera (a series of
    views of one camera undistorts once: it is most of a render's time)."""
    key = (camera_matrix, distortion, size)
    if key not in _RAY_CACHE:
        width, height = size
        u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
        criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 20, 1e-10)
        _RAY_CACHE.clear()
        _RAY_CACHE[key] = cv2.undistortPoints(
            np.stack([u.ravel(), v.ravel()], 1).reshape(-1, 1, 2),
            np.frombuffer(camera_matrix).reshape(3, 3),
            np.frombuffer(distortion),
            R=None,
            P=None,
            criteria=criteria,
        ).reshape(-1, 2)
    return _RAY_CACHE[key]
