"""`fleetsight calibrate intrinsics` and `fleetsight calibrate world`."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from fleetsight.cli import CommandRegistry

    from .boards import BoardSpec


def _board_arguments(parser: argparse.ArgumentParser, default_kind: str) -> None:
    parser.add_argument(
        "--board", choices=["chessboard", "charuco", "aruco_grid"], default=default_kind
    )
    parser.add_argument("--squares", default="7x5", help="squares (markers for aruco_grid) as XxY")
    parser.add_argument("--square-m", type=float, default=0.04, help="square side in metres")
    parser.add_argument("--marker-m", type=float, default=0.03, help="ArUco marker side in metres")
    parser.add_argument("--dictionary", default="DICT_4X4_50", help="cv2.aruco dictionary name")


def register_calibration(registry: CommandRegistry) -> None:
    intrinsics = registry.noun(
        "calibrate", "intrinsics", help="camera intrinsics from chessboard/ChArUco views"
    )
    source = intrinsics.add_mutually_exclusive_group(required=True)
    source.add_argument("--images", type=Path, help="folder of board images")
    source.add_argument(
        "--video", type=Path, help="video of the board moved in front of the camera"
    )
    intrinsics.add_argument("--every", type=int, default=15, help="video: use every n-th frame")
    _board_arguments(intrinsics, "chessboard")
    intrinsics.add_argument("--camera-id", required=True)
    intrinsics.add_argument("--out", type=Path, required=True, help="calibration file to write")
    intrinsics.add_argument(
        "--max-rms", type=float, default=1.0, help="refuse a calibration above this RMS (px)"
    )
    intrinsics.set_defaults(handler=_intrinsics)

    world = registry.noun(
        "calibrate", "world", help="camera pose in the world from a board on the floor"
    )
    world.add_argument(
        "--image", type=Path, required=True, help="image of the board lying on the floor"
    )
    world.add_argument(
        "--calibration", type=Path, required=True, help="intrinsics file (updated in place)"
    )
    world.add_argument("--out", type=Path, help="write here instead of updating --calibration")
    _board_arguments(world, "charuco")
    world.add_argument(
        "--board-origin", default="0,0", help="world x,y (m) of the board's top-left corner"
    )
    world.add_argument(
        "--board-yaw-deg", type=float, default=0.0, help="world yaw of the board's x axis"
    )
    world.set_defaults(handler=_world)


def _board(arguments: argparse.Namespace) -> BoardSpec:
    from fleetsight.common.errors import ConfigError

    from .boards import BoardSpec

    try:
        squares_x, squares_y = (int(v) for v in arguments.squares.lower().split("x"))
        return BoardSpec(
            kind=arguments.board,
            squares_x=squares_x,
            squares_y=squares_y,
            square_m=arguments.square_m,
            marker_m=arguments.marker_m,
            dictionary=arguments.dictionary,
        )
    except ValueError as error:  # pydantic's ValidationError is a ValueError
        raise ConfigError(f"invalid board: {error}") from error


def _intrinsics(arguments: argparse.Namespace) -> int:
    from fleetsight.common.calibration_file import write_calibration

    from .intrinsics import calibrate_intrinsics, images_in, video_frames

    views = (
        images_in(arguments.images)
        if arguments.images
        else video_frames(arguments.video, arguments.every)
    )
    calibration = calibrate_intrinsics(
        views, _board(arguments), arguments.camera_id, arguments.max_rms
    )
    write_calibration(calibration, arguments.out)
    print(
        f"RMS {calibration.rms_px:.3f} px; fx {calibration.fx:.1f} fy {calibration.fy:.1f} "
        f"cx {calibration.cx:.1f} cy {calibration.cy:.1f}; wrote {arguments.out}"
    )
    return 0


def _world(arguments: argparse.Namespace) -> int:
    import cv2

    from fleetsight.common.calibration_file import read_calibration, write_calibration

    from ..errors import CalibrationError
    from .world import calibrate_world, world_from_board

    image = cv2.imread(str(arguments.image), cv2.IMREAD_GRAYSCALE)
    if image is None:
        raise CalibrationError(f"cannot read image {arguments.image}")
    origin = tuple(float(v) for v in arguments.board_origin.split(","))
    if len(origin) != 2:
        raise CalibrationError("--board-origin needs x,y")
    calibration = calibrate_world(
        image,
        _board(arguments),
        read_calibration(arguments.calibration),
        world_from_board(origin, arguments.board_yaw_deg),
    )
    out = write_calibration(calibration, arguments.out or arguments.calibration)
    print(
        f"camera at {[round(v, 4) for v in calibration.position_m]} m, rotation xyzw "
        f"{[round(v, 4) for v in calibration.rotation_xyzw]}; wrote {out}"
    )
    return 0
