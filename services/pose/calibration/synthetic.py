"""Render a board as a known camera would see it: ground truth for calibration tests.

Each output pixel is undistorted to its ray, the ray meets the board plane through the inverse of
the plane-to-image homography H = K_n [r1 r2 t], and the board image is sampled there (cv2.remap),
so the render obeys the camera's distortion exactly and only the board's printed pixels limit it.
"""

from __future__ import annotations

import cv2
import numpy as np

from .boards import BoardSpec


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
    width, height = size
    texture = board.image(pixels_per_m)
    margin = 40  # white border: detectors need the quiet zone round the outer squares
    texture = cv2.copyMakeBorder(
        texture, margin, margin, margin, margin, cv2.BORDER_CONSTANT, value=255
    )
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 20, 1e-10)
    rays = cv2.undistortPoints(
        np.stack([u.ravel(), v.ravel()], 1).reshape(-1, 1, 2),
        camera_matrix,
        distortion,
        R=None,
        P=None,
        criteria=criteria,
    ).reshape(-1, 2)
    # normalised image point ~ [r1 r2 t] (X, Y, 1) for board points (X, Y, 0)
    plane_to_rays = camera_from_board[:3, [0, 1, 3]]
    homogeneous = np.column_stack([rays, np.ones(len(rays))]) @ np.linalg.inv(plane_to_rays).T
    in_front = homogeneous[:, 2] > 0
    board_xy = homogeneous[:, :2] / homogeneous[:, 2:3]
    map_x = (board_xy[:, 0] * pixels_per_m + margin - 0.5).astype(np.float32)
    map_y = (board_xy[:, 1] * pixels_per_m + margin - 0.5).astype(np.float32)
    map_x[~in_front] = -1e6
    # The texture is ~3x finer than the camera's pixels: blur it first so sampling does not alias.
    texture = cv2.GaussianBlur(texture, (0, 0), 1.2)
    return cv2.remap(
        texture,
        map_x.reshape(height, width),
        map_y.reshape(height, width),
        cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=background,
    )
