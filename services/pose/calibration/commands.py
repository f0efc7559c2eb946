"""`fleetsight calibrate board`, `calibrate intrinsics` and `calibrate world`.

The three take the same board flags with the same defaults (BoardSettings, a leaf: building the
parser loads no OpenCV), so the board `calibrate board` prints is the one the other two look for
unless told otherwise.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from .settings import BoardSettings

if TYPE_CHECKING:
    from fleetsight.cli import CommandRegistry

    from .boards import BoardSpec

_DEFAULTS = BoardSettings()
_PAGE_SUFFIXES = (".png", ".pdf")


def _board_arguments(parser: argparse.ArgumentParser) -> None:
    board = parser.add_argument_group(
        "board", "what is printed; the defaults are the board `fleetsight calibrate board` prints"
    )
    board.add_argument(
        "--board",
        choices=["chessboard", "charuco", "aruco_grid"],
        default=_DEFAULTS.kind,
        help="board type (default: %(default)s)",
    )
    board.add_argument(
        "--squares",
        default=f"{_DEFAULTS.squares_x}x{_DEFAULTS.squares_y}",
        help="squares (markers for aruco_grid) as XxY, not inner corners (default: %(default)s)",
    )
    board.add_argument(
        "--square-m",
        type=float,
        default=_DEFAULTS.square_m,
        help="square side as printed, metres; aruco_grid: marker pitch (default: %(default)s)",
    )
    board.add_argument(
        "--marker-m",
        type=float,
        default=_DEFAULTS.marker_m,
        help="ArUco marker side as printed, metres (default: %(default)s)",
    )
    board.add_argument(
        "--dictionary",
        default=_DEFAULTS.dictionary,
        help="ArUco dictionary, a cv2.aruco name (default: %(default)s)",
    )


def register_calibration(registry: CommandRegistry) -> None:
    _register_board(registry)
    _register_intrinsics(registry)
    _register_world(registry)


def _register_board(registry: CommandRegistry) -> None:
    board = registry.noun(
        "calibrate", "board", help="print-ready calibration board, its parameters written on it"
    )
    board.add_argument(
        "--out", type=Path, required=True, help="page to write: .png (with its DPI) or .pdf"
    )
    board.add_argument(
        "--dpi", type=float, default=300.0, help="print resolution (default: %(default)s)"
    )
    board.add_argument(
        "--margin-mm",
        type=float,
        default=10.0,
        help="white margin round the board (default: %(default)s)",
    )
    _board_arguments(board)
    board.set_defaults(handler=_print_board)


def _register_intrinsics(registry: CommandRegistry) -> None:
    intrinsics = registry.noun(
        "calibrate", "intrinsics", help="camera intrinsics from views of the board"
    )
    source = intrinsics.add_mutually_exclusive_group(required=True)
    source.add_argument("--images", type=Path, help="folder of board images")
    source.add_argument(
        "--video", type=Path, help="video of the board moved in front of the camera"
    )
    intrinsics.add_argument(
        "--every", type=int, default=15, help="video: use every n-th frame (default: %(default)s)"
    )
    intrinsics.add_argument("--camera-id", required=True)
    intrinsics.add_argument("--out", type=Path, required=True, help="calibration file to write")
    intrinsics.add_argument(
        "--max-rms",
        type=float,
        default=1.0,
        help="refuse a calibration above this RMS, px (default: %(default)s)",
    )
    _board_arguments(intrinsics)
    intrinsics.set_defaults(handler=_intrinsics)


def _register_world(registry: CommandRegistry) -> None:
    world = registry.noun(
        "calibrate", "world", help="camera pose in the world from the board on the floor"
    )
    world.add_argument(
        "--image", type=Path, required=True, help="image of the board lying on the floor"
    )
    world.add_argument(
        "--calibration", type=Path, required=True, help="intrinsics file (updated in place)"
    )
    world.add_argument("--out", type=Path, help="write here instead of updating --calibration")
    world.add_argument(
        "--board-origin",
        default="0,0",
        help="world x,y (m) of the board's top-left corner as printed (default: %(default)s)",
    )
    world.add_argument(
        "--board-yaw-deg",
        type=float,
        default=0.0,
        help="world yaw of the board's x axis (default: %(default)s)",
    )
    _board_arguments(world)
    world.set_defaults(handler=_world)


def _board(arguments: argparse.Namespace) -> BoardSpec:
    from fleetsight.common.errors import ConfigError

    from .boards import BoardSpec

    try:
        squares_x, squares_y = (int(v) for v in arguments.squares.lower().split("x"))
    except ValueError as error:
        raise ConfigError(f"--squares {arguments.squares!r}: give squares as XxY, e.g. 6x4") from (
            error
        )
    try:
        return BoardSpec(
            kind=arguments.board,
            squares_x=squares_x,
            squares_y=squares_y,
            square_m=arguments.square_m,
            marker_m=arguments.marker_m,
            dictionary=arguments.dictionary,
        )
    except ValueError as error:  # pydantic's ValidationError is a ValueError
        problems = "; ".join(
            str(problem["msg"]) for problem in getattr(error, "errors", lambda: [])()
        )
        raise ConfigError(f"invalid board: {problems or error}") from error


def _print_board(arguments: argparse.Namespace) -> int:
    from PIL import Image

    from fleetsight.common.errors import ConfigError

    from .boards import board_page

    out: Path = arguments.out
    if out.suffix.lower() not in _PAGE_SUFFIXES:
        raise ConfigError(f"--out {out}: write a .png or a .pdf")
    if not 72 <= arguments.dpi <= 1200 or arguments.margin_mm < 0:
        raise ConfigError("--dpi must be 72-1200 and --margin-mm at least 0")
    board = _board(arguments)
    page = board_page(board, arguments.dpi, arguments.margin_mm / 1000)
    out.parent.mkdir(parents=True, exist_ok=True)
    image = Image.fromarray(page.image)
    try:
        if out.suffix.lower() == ".pdf":
            image.save(out, resolution=page.dpi)  # the PDF page is the board's true size
        else:
            image.save(out, dpi=(page.dpi, page.dpi))
    except OSError as error:
        raise ConfigError(f"cannot write {out}: {error}") from error
    width_mm, height_mm = page.size_mm
    square_mm = board.square_m * 1000
    print(
        f"wrote {out}: {board.describe()}; page {width_mm:.0f} x {height_mm:.0f} mm at "
        f"{page.dpi:g} dpi. Print it at 100 % (actual size, no fit to page) on a sheet at least "
        f"that large, landscape, and check that a square measures {square_mm:g} mm and the bar "
        "100 mm; glue it flat on card."
    )
    return 0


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
        f"{calibration.source}, {calibration.width}x{calibration.height}: "
        f"RMS {calibration.rms_px:.3f} px; fx {calibration.fx:.1f} fy {calibration.fy:.1f} "
        f"cx {calibration.cx:.1f} cy {calibration.cy:.1f}; wrote {arguments.out}"
    )
    return 0


def _world(arguments: argparse.Namespace) -> int:
    import cv2

    from fleetsight.common.calibration_file import read_calibration, write_calibration

    from ..errors import CalibrationError
    from .world import calibrate_world, world_from_board

    try:
        origin = tuple(float(v) for v in arguments.board_origin.split(","))
    except ValueError:
        origin = ()
    if len(origin) != 2:
        raise CalibrationError(f"--board-origin {arguments.board_origin!r}: give x,y in metres")
    board = _board(arguments)
    intrinsics = read_calibration(arguments.calibration)
    image = cv2.imread(str(arguments.image), cv2.IMREAD_GRAYSCALE)
    if image is None:
        raise CalibrationError(f"cannot read image {arguments.image}")
    calibration = calibrate_world(
        image,
        board,
        intrinsics,
        world_from_board(origin, arguments.board_yaw_deg),
        name=str(arguments.image),
    )
    out = write_calibration(calibration, arguments.out or arguments.calibration)
    print(
        f"camera at {[round(v, 4) for v in calibration.position_m]} m, rotation xyzw "
        f"{[round(v, 4) for v in calibration.rotation_xyzw]}; wrote {out}"
    )
    return 0
