"""Calibration round trips on rendered boards, the calibration file, and the reloading watcher."""

from __future__ import annotations

import json
import re

import cv2
import numpy as np
import pytest

from fleetsight.arena.camera import Camera
from fleetsight.common.calibration import CameraCalibration
from fleetsight.common.calibration_file import (
    calibration_from_dict,
    calibration_to_dict,
    read_calibration,
    write_calibration,
)
from fleetsight.common.errors import ConfigError
from fleetsight.common.geometry import rotation_from_quaternion, transform
from fleetsight.common.pinhole import camera_matrix, world_from_camera
from fleetsight.pose.calibration.boards import BoardSpec
from fleetsight.pose.calibration.intrinsics import calibrate_intrinsics, detect_board
from fleetsight.pose.calibration.synthetic import render_board
from fleetsight.pose.calibration.watcher import CalibrationWatcher
from fleetsight.pose.calibration.world import calibrate_world, world_from_board
from fleetsight.pose.errors import CalibrationError

K = np.array([[600.0, 0.0, 322.0], [0.0, 605.0, 238.0], [0.0, 0.0, 1.0]])
DIST = np.array([0.06, -0.12, 0.001, -0.0008, 0.03])
SIZE = (640, 480)


def board_views(board: BoardSpec, count: int) -> list[tuple[str, np.ndarray]]:
    """The board seen from `count` tilted viewpoints 0.45-0.6 m away, centred in the image."""
    width, height = board.size_m()
    rng = np.random.default_rng(3)
    views = []
    for index in range(count):
        tilt = rng.uniform(-0.5, 0.5, 3) * [1.0, 1.0, 0.6]
        rotation = cv2.Rodrigues(tilt.reshape(3, 1))[0]
        centre = np.array([width / 2, height / 2, 0.0])
        translation = np.array(
            [rng.uniform(-0.04, 0.04), rng.uniform(-0.03, 0.03), rng.uniform(0.45, 0.6)]
        )
        camera_from_board = transform(rotation, translation - rotation @ centre)
        views.append((f"view{index}", render_board(board, K, DIST, camera_from_board, SIZE)))
    return views


@pytest.fixture(scope="module", params=["chessboard", "charuco"])
def board(request) -> BoardSpec:
    return BoardSpec(kind=request.param, squares_x=8, squares_y=6, square_m=0.035, marker_m=0.026)


def test_intrinsics_round_trip(board):
    calibration = calibrate_intrinsics(board_views(board, 8), board, "cam7", max_rms_px=0.5)
    assert calibration.rms_px < 0.5
    np.testing.assert_allclose(camera_matrix(calibration), K, rtol=0.01, atol=1.5)
    # The distortion's effect, not its coefficients (they trade off): reprojected image corners
    # agree.
    corners = np.array([[0.3, 0.2, 1.0], [-0.3, -0.2, 1.0], [0.3, -0.2, 1.0]])
    expected, _ = cv2.projectPoints(corners, np.zeros(3), np.zeros(3), K, DIST)
    got, _ = cv2.projectPoints(
        corners,
        np.zeros(3),
        np.zeros(3),
        camera_matrix(calibration),
        np.asarray(calibration.distortion),
    )
    assert np.abs(got - expected).max() < 1.5


def test_intrinsics_refuse_above_the_rms_threshold(board):
    with pytest.raises(CalibrationError, match="exceeds the limit"):
        calibrate_intrinsics(board_views(board, 6), board, "cam7", max_rms_px=1e-4)


def test_intrinsics_need_enough_views(board):
    blank = [("blank", np.full((480, 640), 128, np.uint8))] * 6
    with pytest.raises(
        CalibrationError, match=re.escape(f"no {board.describe()} found in any of 6 views")
    ):
        calibrate_intrinsics(blank, board, "cam7")
    with pytest.raises(CalibrationError, match="found in 3 of 5 views; at least 5 are needed"):
        calibrate_intrinsics(board_views(board, 3) + blank[:2], board, "cam7")


def test_views_of_different_sizes_are_refused(board):
    small = [("small", np.full((240, 320), 128, np.uint8))]
    with pytest.raises(CalibrationError, match="different sizes"):
        calibrate_intrinsics(board_views(board, 5) + small, board, "cam7")


@pytest.mark.parametrize("kind", ["charuco", "aruco_grid"])
def test_world_pose_from_a_floor_board(kind):
    board = BoardSpec(kind=kind, squares_x=6, squares_y=4, square_m=0.08, marker_m=0.06)
    camera = Camera.from_preset(
        "d435i_640x480", height=1.2, tilt_deg=15.0, yaw_deg=20.0, x=0.2, y=0.1
    )
    board_in_world = world_from_board((0.0, 0.3), yaw_deg=10.0)
    image = render_board(board, camera.K, camera.dist, camera.T_camera_world @ board_in_world, SIZE)
    intrinsics = calibration_from_dict(camera.to_dict()).model_copy(
        update={"position_m": [0.0, 0.0, 0.0], "rotation_xyzw": [0.0, 0.0, 0.0, 1.0]}
    )
    solved = calibrate_world(image, board, intrinsics, board_pose=board_in_world)
    np.testing.assert_allclose(solved.position_m, camera.centre_world, atol=0.01)
    rotation_error = (
        rotation_from_quaternion(solved.rotation_xyzw).T @ camera.T_world_camera[:3, :3]
    )
    assert np.degrees(np.arccos(np.clip((np.trace(rotation_error) - 1) / 2, -1, 1))) < 0.5
    assert world_from_camera(solved)[2, 2] < 0  # looking down: optical axis has negative world z


def test_world_needs_the_image_at_the_calibrated_size():
    intrinsics = CameraCalibration(camera_id="cam0", width=1280, height=720)
    with pytest.raises(
        CalibrationError, match="floor.png is 640x480 but the intrinsics are 1280x720"
    ):
        calibrate_world(np.zeros((480, 640), np.uint8), BoardSpec(), intrinsics, name="floor.png")


def test_world_frame_of_the_board_has_z_up():
    board_in_world = world_from_board()
    np.testing.assert_allclose(
        board_in_world[:3, :3] @ [0, 0, -1], [0, 0, 1]
    )  # out of the board = up


def test_charuco_detection_finds_the_rendered_corners():
    board = BoardSpec(kind="charuco", squares_x=8, squares_y=6, square_m=0.035, marker_m=0.026)
    camera_from_board = transform(np.eye(3), [-0.14, -0.105, 0.5])
    view = detect_board(render_board(board, K, np.zeros(5), camera_from_board, SIZE), board)
    assert view is not None and len(view.object_points) == 35
    expected, _ = cv2.projectPoints(
        view.object_points, np.zeros(3), camera_from_board[:3, 3], K, np.zeros(5)
    )
    assert np.abs(expected.reshape(-1, 2) - view.image_points).max() < 0.3


def test_calibration_file_round_trip(tmp_path):
    camera = Camera.from_preset("d435i_640x480", height=2.5, tilt_deg=20.0, yaw_deg=45.0)
    calibration = calibration_from_dict({**camera.to_dict(), "rms_px": 0.21, "source": "test"})
    path = write_calibration(calibration, tmp_path / "cam0.json")
    loaded = read_calibration(path)
    assert loaded == calibration
    np.testing.assert_allclose(world_from_camera(loaded), camera.T_world_camera, atol=1e-12)
    np.testing.assert_allclose(
        json.loads(path.read_text())["T_world_camera"], camera.T_world_camera, atol=1e-12
    )
    assert (
        Camera.from_dict(
            {k: v for k, v in calibration_to_dict(loaded).items() if k not in ("rms_px", "source")}
        ).width
        == 640
    )


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"K": [[1, 0], [0, 1]]}, "shape"),
        ({"T_world_camera": np.eye(4).tolist()[:3]}, "shape"),
        ({"dist": [0.0] * 4}, "shape"),
        ({"extra": 1}, "unknown"),
        ({"K": [[600, 2, 320], [0, 600, 240], [0, 0, 1]]}, "skew"),
        ({"T_world_camera": (np.eye(4) * 2).tolist()}, "last row"),
        ({"width": -3}, "invalid calibration"),
    ],
)
def test_bad_calibration_dicts_are_refused(change, message):
    data = {**Camera.from_preset().to_dict(), **change}
    with pytest.raises(ConfigError, match=message):
        calibration_from_dict(data)


def test_the_watcher_reloads_a_changed_file(tmp_path):
    now = [0.0]
    path = tmp_path / "cam0.json"
    watcher = CalibrationWatcher(path, poll_interval_s=1.0, clock=lambda: now[0])
    assert watcher.current() is None and "missing" in watcher.error
    first = calibration_from_dict(Camera.from_preset(height=1.5).to_dict())
    write_calibration(first, path)
    now[0] = 1.0
    assert watcher.current() == first
    second = first.model_copy(update={"position_m": [0.0, 0.0, 2.0]})
    write_calibration(second, path)
    assert watcher.current() == first  # not polled again yet
    now[0] = 2.0
    assert watcher.current() == second and watcher.reloads == 2
    path.write_text("{not json")
    now[0] = 3.0
    assert watcher.current() is None and "cannot read calibration" in watcher.error


def test_a_calibration_file_needs_a_camera_id(tmp_path):
    with pytest.raises(ConfigError, match="camera_id"):
        write_calibration(CameraCalibration(), tmp_path / "x.json")
