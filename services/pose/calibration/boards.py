"""Calibration boards (chessboard, ChArUco, ArUco grid): specs, OpenCV objects, printable images.

Board frame (OpenCV's): origin at the board's top-left corner as printed, x along the columns,
y down the rows, z into the board. Sizes in metres.
"""

from __future__ import annotations

from typing import Literal

import cv2
import numpy as np
from pydantic import Field, model_validator

from fleetsight.common.settings import StrictModel

BoardKind = Literal["chessboard", "charuco", "aruco_grid"]


class BoardSpec(StrictModel):
    kind: BoardKind = "charuco"
    squares_x: int = Field(7, ge=3, description="squares (markers for aruco_grid) along x")
    squares_y: int = Field(5, ge=3, description="squares (markers for aruco_grid) along y")
    square_m: float = Field(0.04, gt=0, description="square side (marker side for aruco_grid)")
    marker_m: float = Field(
        0.03, gt=0, description="ChArUco marker side; aruco_grid: the gap is square_m - marker_m"
    )
    dictionary: str = Field("DICT_4X4_50", description="cv2.aruco predefined dictionary name")

    @model_validator(mode="after")
    def _marker_fits(self) -> BoardSpec:
        if self.kind != "chessboard" and self.marker_m >= self.square_m:
            raise ValueError("marker_m must be smaller than square_m")
        if not hasattr(cv2.aruco, self.dictionary):
            raise ValueError(f"unknown ArUco dictionary {self.dictionary!r}")
        return self

    @property
    def inner_corners(self) -> tuple[int, int]:
        """(columns, rows) of a chessboard's inner corners."""
        return self.squares_x - 1, self.squares_y - 1

    def chessboard_points(self) -> np.ndarray:
        """(N, 3) inner-corner positions, row-major as findChessboardCorners orders them, metres."""
        columns, rows = self.inner_corners
        grid = np.mgrid[0:columns, 0:rows].T.reshape(-1, 2) + 1.0
        return np.column_stack([grid * self.square_m, np.zeros(len(grid))])

    def aruco_dictionary(self) -> cv2.aruco.Dictionary:
        return cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))

    def charuco_board(self) -> cv2.aruco.CharucoBoard:
        return cv2.aruco.CharucoBoard(
            (self.squares_x, self.squares_y),
            self.square_m,
            self.marker_m,
            self.aruco_dictionary(),
        )

    def opencv_board(self) -> cv2.aruco.Board:
        if self.kind == "charuco":
            return self.charuco_board()
        if self.kind == "aruco_grid":
            return cv2.aruco.GridBoard(
                (self.squares_x, self.squares_y),
                self.marker_m,
                self.square_m - self.marker_m,
                self.aruco_dictionary(),
            )
        raise ValueError("a chessboard has no ArUco board object")

    def size_m(self) -> tuple[float, float]:
        """(width, height) of the printed board, metres."""
        if self.kind == "aruco_grid":
            gap = self.square_m - self.marker_m
            return (self.squares_x * self.square_m - gap, self.squares_y * self.square_m - gap)
        return (self.squares_x * self.square_m, self.squares_y * self.square_m)

    def image(self, pixels_per_m: float = 4000.0) -> np.ndarray:
        """(H, W) uint8 printable image of exactly the board (no margin)."""
        width_m, height_m = self.size_m()
        size = (int(round(width_m * pixels_per_m)), int(round(height_m * pixels_per_m)))
        if self.kind == "chessboard":
            square = self.square_m * pixels_per_m
            v, u = np.mgrid[0 : size[1], 0 : size[0]]
            return np.where(
                ((u // square).astype(int) + (v // square).astype(int)) % 2 == 0, 0, 255
            ).astype(np.uint8)
        return self.opencv_board().generateImage(size, marginSize=0, borderBits=1)
