"""Intrinsic calibration from board views (images in a folder, or frames of a video).

Corners: chessboard via findChessboardCorners + cornerSubPix; ChArUco via CharucoDetector. Then
cv2.calibrateCamera (k1, k2, p1, p2, k3). The result is refused when its RMS reprojection error
exceeds `max_rms_px`: a bad calibration silently ruins every pose downstream.
"""

from __future__ import annotations

import datetime
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from fleetsight.common.calibration import CameraCalibration

from ..errors import CalibrationError
from .boards import BoardSpec

IMAGE_SUFFIXES = {".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff"}
_SUBPIX = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 50, 1e-4)


@dataclass(frozen=True)
class BoardView:
    """One detected view: object points (N, 3) metres in the board frame, image points (N, 2)
    pixels."""

    object_points: np.ndarray
    image_points: np.ndarray


def detect_board(image: np.ndarray, board: BoardSpec, minimum_corners: int = 6) -> BoardView | None:
    """The board's corners in a (H, W[, 3]) image, or None when it is not (fully enough) seen."""
    gray: np.ndarray = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    if board.kind == "chessboard":
        return _chessboard_view(gray, board)
    if board.kind == "charuco":
        return _charuco_view(gray, board, minimum_corners)
    return _aruco_grid_view(gray, board, minimum_corners)


def markers_seen(image: np.ndarray, board: BoardSpec) -> set[int]:
    """Ids of the markers of `board`'s dictionary in the image, whatever board they belong to:
    what a failed search reports, so a wrong --squares or --dictionary shows as such."""
    gray: np.ndarray = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    _, ids, _ = cv2.aruco.ArucoDetector(board.aruco_dictionary()).detectMarkers(gray)
    return set() if ids is None else {int(i) for i in ids.ravel()}


def not_found(board: BoardSpec, where: str, marker_ids: set[int]) -> str:
    """'no 6x4 ChArUco board (...) found in floor.png (what was seen): what to do'."""
    seen = ""
    if marker_ids:
        ids = f"ids {min(marker_ids)}-{max(marker_ids)}"
        if board.kind == "chessboard":
            seen = f" ({len(marker_ids)} {board.dictionary} markers seen: pass --board charuco)"
        else:
            seen = (
                f" ({len(marker_ids)} {board.dictionary} markers seen, {ids}; this board has "
                f"{board.marker_count}, ids 0-{board.marker_count - 1}: check --squares)"
            )
    elif board.kind != "chessboard":
        seen = (
            f" (no {board.dictionary} markers seen either: is the board in view, sharp and large "
            "enough, about 20 px a square? A chessboard needs --board chessboard, other markers "
            "--dictionary)"
        )
    return (
        f"no {board.describe()} found in {where}{seen}: print `fleetsight calibrate board`, "
        "or pass --board/--squares/--square-m/--marker-m/--dictionary to match yours"
    )


def _chessboard_view(gray: np.ndarray, board: BoardSpec) -> BoardView | None:
    found, corners = cv2.findChessboardCorners(
        gray,
        board.inner_corners,
        flags=cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE,
    )
    if not found:
        return None
    corners = cv2.cornerSubPix(gray, corners, (5, 5), (-1, -1), _SUBPIX)
    return BoardView(board.chessboard_points(), corners.reshape(-1, 2).astype(np.float64))


def _charuco_view(gray: np.ndarray, board: BoardSpec, minimum_corners: int) -> BoardView | None:
    charuco = board.charuco_board()
    corners, ids, _, _ = cv2.aruco.CharucoDetector(charuco).detectBoard(gray)
    if ids is None or len(ids) < minimum_corners:
        return None
    object_points = np.asarray(charuco.getChessboardCorners())[ids.ravel()]
    return BoardView(
        np.asarray(object_points, np.float64), corners.reshape(-1, 2).astype(np.float64)
    )


def _aruco_grid_view(gray: np.ndarray, board: BoardSpec, minimum_corners: int) -> BoardView | None:
    parameters = cv2.aruco.DetectorParameters()
    # Sub-pixel corners: the default (no refinement) leaves them about half a pixel off.
    parameters.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    aruco = cv2.aruco.ArucoDetector(board.aruco_dictionary(), parameters)
    corners, ids, _ = aruco.detectMarkers(gray)
    if ids is None or len(ids) == 0:
        return None
    object_points, image_points = board.opencv_board().matchImagePoints(corners, ids)
    if object_points is None or len(object_points) < minimum_corners:
        return None
    return BoardView(
        object_points.reshape(-1, 3).astype(np.float64),
        image_points.reshape(-1, 2).astype(np.float64),
    )


def images_in(folder: Path) -> Iterator[tuple[str, np.ndarray]]:
    paths = sorted(p for p in Path(folder).iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
    if not paths:
        raise CalibrationError(f"no images ({', '.join(sorted(IMAGE_SUFFIXES))}) in {folder}")
    for path in paths:
        image = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        if image is None:
            raise CalibrationError(f"cannot read image {path}")
        yield path.name, image


def video_frames(path: Path, every: int) -> Iterator[tuple[str, np.ndarray]]:
    capture = cv2.VideoCapture(str(path))
    if not capture.isOpened():
        raise CalibrationError(f"cannot open video {path}")
    index = 0
    try:
        while True:
            ok, frame = capture.read()
            if not ok:
                break
            if index % every == 0:
                yield f"frame {index}", frame
            index += 1
    finally:
        capture.release()


def calibrate_intrinsics(
    views: Iterable[tuple[str, np.ndarray]],
    board: BoardSpec,
    camera_id: str,
    max_rms_px: float = 1.0,
    minimum_views: int = 5,
) -> CameraCalibration:
    """A calibration (T_world_camera = identity until `calibrate world`), or CalibrationError."""
    detected, size, total, sizes = [], None, 0, set()
    marker_ids: set[int] = set()
    for _name, image in views:
        size = (image.shape[1], image.shape[0])
        sizes.add(size)
        total += 1
        view = detect_board(image, board)
        if view is not None:
            detected.append(view)
        elif not detected:  # only what a "not found" message needs
            marker_ids |= markers_seen(image, board)
    if len(sizes) > 1:
        raise CalibrationError(
            f"the views have different sizes {sorted(sizes)}: calibrate one camera mode at a time"
        )
    if size is None or not detected:
        raise CalibrationError(not_found(board, f"any of {total} views", marker_ids))
    if len(detected) < minimum_views:
        raise CalibrationError(
            f"{board.describe()} found in {len(detected)} of {total} views; at least "
            f"{minimum_views} are needed: take more views, the board at different angles"
        )
    rms, camera_matrix, distortion, _, _ = cv2.calibrateCamera(
        [v.object_points.astype(np.float32) for v in detected],
        [v.image_points.astype(np.float32) for v in detected],
        size,
        None,
        None,
    )
    if not rms <= max_rms_px:
        raise CalibrationError(
            f"calibration RMS {rms:.3f} px exceeds the limit {max_rms_px} px; "
            "retake the views (sharper, more angles) or raise --max-rms"
        )
    return CameraCalibration(
        camera_id=camera_id,
        width=size[0],
        height=size[1],
        fx=camera_matrix[0, 0],
        fy=camera_matrix[1, 1],
        cx=camera_matrix[0, 2],
        cy=camera_matrix[1, 2],
        distortion=[float(v) for v in distortion.ravel()[:5]],
        position_m=[0.0, 0.0, 0.0],
        rotation_xyzw=[0.0, 0.0, 0.0, 1.0],
        rms_px=float(rms),
        source=(
            f"{board.kind} {board.squares_x}x{board.squares_y} {board.square_m} m, "
            f"{len(detected)} views"
        ),
        created=datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
    )
