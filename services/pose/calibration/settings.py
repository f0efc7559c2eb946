"""A calibration board's parameters and their one set of defaults: a leaf (pydantic only), so
`fleetsight calibrate ... --help` shows the defaults without loading OpenCV.

The default board, for `calibrate intrinsics` and `calibrate world` alike and what `calibrate
board` prints: ChArUco, 6x4 squares of 40 mm with 30 mm DICT_4X4_50 markers. ChArUco because a
view that shows only part of it still counts (a chessboard must be seen whole) and its markers
say which corner is which, so a floor board's pose has no 180-degree ambiguity. 6x4 of 40 mm
(240 x 160 mm) because, with its caption, it prints at 100 % on A4 and US Letter alike; larger
squares would not fit on the page, smaller ones are found from less far away.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from fleetsight.common.settings import StrictModel

BoardKind = Literal["chessboard", "charuco", "aruco_grid"]


class BoardSettings(StrictModel):
    kind: BoardKind = Field("charuco", description="board type")
    squares_x: int = Field(6, ge=3, description="squares (markers for aruco_grid) along x")
    squares_y: int = Field(4, ge=3, description="squares (markers for aruco_grid) along y")
    square_m: float = Field(
        0.04, gt=0, description="square side as printed, metres (aruco_grid: marker pitch)"
    )
    marker_m: float = Field(0.03, gt=0, description="ArUco marker side as printed, metres")
    dictionary: str = Field("DICT_4X4_50", description="ArUco dictionary (cv2.aruco name)")
