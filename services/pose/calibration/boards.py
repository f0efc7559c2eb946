"""Calibration boards (chessboard, ChArUco, ArUco grid): specs, OpenCV objects, printable pages.

Board frame (OpenCV's): origin at the board's top-left corner as printed, x along the columns,
y down the rows, z into the board. Sizes in metres. The parameters and their defaults (and why
those): fleetsight.pose.calibration.settings.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from pydantic import model_validator

from .settings import BoardKind, BoardSettings

__all__ = ["BoardKind", "BoardPage", "BoardSpec", "board_page"]

KIND_NAMES: dict[str, str] = {
    "chessboard": "chessboard",
    "charuco": "ChArUco board",
    "aruco_grid": "ArUco grid",
}
METRES_PER_INCH = 0.0254


class BoardSpec(BoardSettings):
    """A board as OpenCV detects and draws it."""

    @model_validator(mode="after")
    def _marker_fits(self) -> BoardSpec:
        if self.kind != "chessboard" and self.marker_m >= self.square_m:
            raise ValueError("marker_m must be smaller than square_m")
        if not hasattr(cv2.aruco, self.dictionary):
            raise ValueError(f"unknown ArUco dictionary {self.dictionary!r}")
        return self

    def describe(self) -> str:
        """What is looked for, as an error message names it: '6x4 ChArUco board (DICT_4X4_50,
        40 mm squares, 30 mm markers)'."""
        squares, marker = f"{self.square_m * 1000:g} mm", f"{self.marker_m * 1000:g} mm"
        if self.kind == "chessboard":
            columns, rows = self.inner_corners
            details = f"{columns}x{rows} inner corners, {squares} squares"
        elif self.kind == "charuco":
            details = f"{self.dictionary}, {squares} squares, {marker} markers"
        else:
            details = f"{self.dictionary}, {marker} markers, {squares} pitch"
        return f"{self.squares_x}x{self.squares_y} {KIND_NAMES[self.kind]} ({details})"

    def flags(self) -> str:
        """The `fleetsight calibrate` flags that describe this board."""
        flags = f"--board {self.kind} --squares {self.squares_x}x{self.squares_y} "
        flags += f"--square-m {self.square_m:g}"
        if self.kind != "chessboard":
            flags += f" --marker-m {self.marker_m:g} --dictionary {self.dictionary}"
        return flags

    @property
    def marker_count(self) -> int:
        """ArUco markers on the board (ChArUco: on every other square)."""
        if self.kind == "charuco":
            return self.squares_x * self.squares_y // 2
        if self.kind == "aruco_grid":
            return self.squares_x * self.squares_y
        return 0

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


@dataclass(frozen=True)
class BoardPage:
    """A print-ready page: the board at its true size, a quiet margin, and a caption with its
    parameters and a 100 mm bar to check the print's scale against."""

    image: np.ndarray
    """(H, W) uint8."""
    dpi: float
    board_origin_px: tuple[int, int]
    """(x, y) of the board's top-left corner in the page, pixels."""

    @property
    def pixels_per_m(self) -> float:
        return self.dpi / METRES_PER_INCH

    @property
    def size_mm(self) -> tuple[float, float]:
        height, width = self.image.shape
        return (width / self.pixels_per_m * 1000, height / self.pixels_per_m * 1000)


def board_page(board: BoardSpec, dpi: float = 300.0, margin_m: float = 0.01) -> BoardPage:
    """`board` at `dpi` with `margin_m` of white round it and its caption below."""
    pixels_per_m = dpi / METRES_PER_INCH
    board_image = board.image(pixels_per_m)
    margin = int(round(margin_m * pixels_per_m))
    width = board_image.shape[1] + 2 * margin
    lines = [
        f"FleetSight calibration board: {board.describe()}",
        f"calibrate intrinsics / world flags: {board.flags()}"
        + (" (the defaults)" if board == BoardSpec() else ""),
        "Print at 100 % (actual size, no fit to page); the bar is 100 mm. Keep it flat.",
    ]
    scale, thickness = _caption_font(lines, width - 2 * margin, dpi)
    line_height = int(round(cv2.getTextSize("Hg", _FONT, scale, thickness)[0][1] * 1.9))
    bar_length = int(round(min(0.1, board.size_m()[0]) * pixels_per_m))
    bar_height = max(2, int(round(0.001 * pixels_per_m)))
    gap = int(round(0.004 * pixels_per_m))
    caption_height = gap + line_height * len(lines) + gap + 4 * bar_height
    height = board_image.shape[0] + 2 * margin + caption_height
    page = np.full((height, width), 255, np.uint8)
    page[margin : margin + board_image.shape[0], margin : width - margin] = board_image
    y = margin + board_image.shape[0] + gap
    for line in lines:
        y += line_height
        cv2.putText(page, line, (margin, y), _FONT, scale, 0, thickness, cv2.LINE_AA)
    y += gap
    page[y : y + bar_height, margin : margin + bar_length] = 0
    for end in (margin, margin + bar_length - bar_height):  # end ticks: measure between them
        page[y - bar_height : y + 2 * bar_height, end : end + bar_height] = 0
    return BoardPage(page, dpi, (margin, margin))


_FONT = cv2.FONT_HERSHEY_SIMPLEX


def _caption_font(lines: list[str], width_px: int, dpi: float) -> tuple[float, int]:
    """Font scale and thickness for 2.5 mm letters, smaller where a line would not fit."""
    scale = 2.5 / 25.4 * dpi / 22.0  # Hershey simplex capitals are 22 px high at scale 1
    widest = max(cv2.getTextSize(line, _FONT, scale, 1)[0][0] for line in lines)
    scale *= min(1.0, width_px / widest)
    return scale, max(1, int(round(scale * 1.5)))
