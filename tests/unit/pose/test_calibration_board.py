"""`fleetsight calibrate board` → photographs of the printed page → `calibrate intrinsics` →
`calibrate world` → the system config, each step through the command line as a user runs it,
checked against the camera that took the photographs."""

from __future__ import annotations

import re
import subprocess
import sys

import cv2
import numpy as np
import pytest
from PIL import Image
from support import REPO, clean_environment

from fleetsight.cli import build_parser, main
from fleetsight.common.calibration_file import read_calibration
from fleetsight.common.geometry import invert, rotation_from_quaternion, transform
from fleetsight.common.pinhole import camera_matrix, world_from_camera
from fleetsight.pose.calibration.boards import BoardSpec, board_page
from fleetsight.pose.calibration.synthetic import render_page
from fleetsight.pose.calibration.world import world_from_board
from fleetsight.settings import FleetSightSettings

K = np.array([[900.0, 0.0, 640.0], [0.0, 902.0, 362.0], [0.0, 0.0, 1.0]])
DIST = np.array([0.05, -0.1, 0.001, -0.0005, 0.02])
SIZE = (1280, 720)
A4_LANDSCAPE_MM, LETTER_LANDSCAPE_MM = (297.0, 210.0), (279.4, 215.9)


def look_at(centre: np.ndarray, target: np.ndarray) -> np.ndarray:
    """T_world_camera of a camera at `centre` looking at `target`, image x level with the floor."""
    forward = (target - centre) / np.linalg.norm(target - centre)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    return transform(np.column_stack([right, np.cross(forward, right), forward]), centre)


class PrintedBoard:
    """The page `calibrate board` wrote, as paper: pixels, resolution, where the board is."""

    def __init__(self, path):
        with Image.open(path) as image:
            self.dpi = image.info["dpi"]  # PNG keeps pixels per metre, an integer: 299.9994
            self.pixels = np.asarray(image.convert("L"))
        layout = board_page(BoardSpec(), round(self.dpi[0]))
        self.pixels_per_m = layout.pixels_per_m
        assert np.array_equal(self.pixels, layout.image)  # the file is the layout below
        self.origin_px = layout.board_origin_px

    def photograph(self, camera_from_board: np.ndarray) -> np.ndarray:
        return render_page(
            self.pixels, self.pixels_per_m, self.origin_px, K, DIST, camera_from_board, SIZE
        )


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    return tmp_path_factory.mktemp("calibrate")


@pytest.fixture(scope="module")
def printed(workdir) -> PrintedBoard:
    assert main(["calibrate", "board", "--out", str(workdir / "board.png")]) == 0
    return PrintedBoard(workdir / "board.png")


@pytest.fixture(scope="module")
def intrinsics_file(workdir, printed):
    """15 hand-held views of the board, 0.4-0.55 m away, spread over the image."""
    views = workdir / "views"
    views.mkdir()
    width, height = BoardSpec().size_m()
    rng = np.random.default_rng(1)
    for index in range(15):
        tilt = rng.uniform(-0.7, 0.7, 3) * [1.0, 1.0, 0.4]
        rotation = cv2.Rodrigues(tilt.reshape(3, 1))[0]
        offset = [rng.uniform(-0.14, 0.14), rng.uniform(-0.07, 0.07), rng.uniform(0.4, 0.55)]
        camera_from_board = transform(rotation, offset - rotation @ [width / 2, height / 2, 0])
        cv2.imwrite(str(views / f"{index:02d}.png"), printed.photograph(camera_from_board))
    out = workdir / "cam0.json"
    argv = ["calibrate", "intrinsics", "--images", str(views), "--camera-id", "cam0"]
    assert main([*argv, "--out", str(out)]) == 0
    return out


CAMERA_IN_WORLD = look_at(np.array([0.42, -0.58, 1.2]), np.array([0.12, -0.08, 0.0]))
"""1.2 m up, looking down at the floor board's centre from 0.58 m aside."""


@pytest.fixture(scope="module")
def floor_image(workdir, printed):
    """The board on the floor at the world origin, as the README's example lays it."""
    camera_from_board = invert(CAMERA_IN_WORLD) @ world_from_board()
    path = workdir / "floor.png"
    cv2.imwrite(str(path), printed.photograph(camera_from_board))
    return path


def test_the_page_prints_the_board_at_its_size_on_a4_and_letter(printed):
    assert printed.dpi == pytest.approx((300, 300), rel=1e-5)
    height_px, width_px = printed.pixels.shape
    size_mm = (width_px / printed.pixels_per_m * 1000, height_px / printed.pixels_per_m * 1000)
    assert size_mm[0] <= LETTER_LANDSCAPE_MM[0] and size_mm[1] <= A4_LANDSCAPE_MM[1]
    # 6 squares of 40 mm across: near its top edge (above the markers) the first row alternates
    x0, y0 = printed.origin_px
    square_px = 0.04 * printed.pixels_per_m
    row = printed.pixels[int(y0 + square_px / 10), x0 : int(x0 + 6 * square_px)] < 128
    edges = np.flatnonzero(np.diff(row.astype(int)) != 0)
    assert len(edges) >= 5 and np.allclose(np.diff(edges[:5]), square_px, atol=1.5)


def test_the_caption_names_the_board(workdir, capsys):
    assert (
        main(["calibrate", "board", "--out", str(workdir / "other.pdf"), "--squares", "7x5"]) == 0
    )
    printed = capsys.readouterr().out
    assert "7x5 ChArUco board (DICT_4X4_50, 40 mm squares, 30 mm markers)" in printed
    assert "at 300 dpi" in printed and "100 %" in printed
    pdf = (workdir / "other.pdf").read_bytes()
    width_pt, height_pt = (
        float(v) for v in re.search(rb"MediaBox \[ ?0 0 ([\d.]+) ([\d.]+)", pdf).groups()
    )
    page = board_page(BoardSpec(squares_x=7, squares_y=5))
    assert (width_pt / 72 * 25.4, height_pt / 72 * 25.4) == pytest.approx(page.size_mm, abs=0.5)


def test_intrinsics_from_the_printed_board(intrinsics_file):
    calibration = read_calibration(intrinsics_file)
    assert (calibration.width, calibration.height) == SIZE
    assert calibration.rms_px < 0.3
    assert [calibration.fx, calibration.fy] == pytest.approx([K[0, 0], K[1, 1]], rel=0.004)
    # The principal point is the least certain (15 views: 3 px here); the pose the world step
    # solves with it is checked to a centimetre below.
    assert [calibration.cx, calibration.cy] == pytest.approx([K[0, 2], K[1, 2]], abs=5.0)
    assert calibration.source.startswith("charuco 6x4 0.04 m")


def test_world_pose_from_the_printed_board_on_the_floor(workdir, intrinsics_file, floor_image):
    # The README's command as written: default board, board origin at the world origin.
    argv = ["calibrate", "world", "--image", str(floor_image), "--calibration"]
    assert main([*argv, str(intrinsics_file), "--out", str(workdir / "cam0_world.json")]) == 0
    solved = read_calibration(workdir / "cam0_world.json")
    np.testing.assert_allclose(solved.position_m, CAMERA_IN_WORLD[:3, 3], atol=0.01)
    error = rotation_from_quaternion(solved.rotation_xyzw).T @ CAMERA_IN_WORLD[:3, :3]
    assert np.degrees(np.arccos(np.clip((np.trace(error) - 1) / 2, -1, 1))) < 0.5
    np.testing.assert_allclose(
        camera_matrix(solved), camera_matrix(read_calibration(intrinsics_file))
    )
    # ... and the system config takes that file by path, and its content inline.
    by_path = FleetSightSettings(
        cameras=[
            {
                "id": "cam0",
                "source": {"type": "device"},
                "calibration": str(workdir / "cam0_world.json"),
            }
        ]
    )
    assert by_path.cameras[0].calibration == solved
    inline = FleetSightSettings.model_validate(
        {
            "cameras": [
                {
                    "id": "cam0",
                    "source": {"type": "device"},
                    "calibration": __import__("json").loads(
                        (workdir / "cam0_world.json").read_text()
                    ),
                }
            ]
        }
    )
    np.testing.assert_allclose(
        world_from_camera(inline.cameras[0].calibration), world_from_camera(solved), atol=1e-12
    )


def test_both_steps_look_for_the_board_calibrate_board_prints():
    parser = build_parser()
    board_flags = ("board", "squares", "square_m", "marker_m", "dictionary")
    parsed = [
        parser.parse_args(["calibrate", "board", "--out", "b.png"]),
        parser.parse_args(
            ["calibrate", "intrinsics", "--images", "d", "--camera-id", "c", "--out", "o"]
        ),
        parser.parse_args(["calibrate", "world", "--image", "f.png", "--calibration", "c.json"]),
    ]
    defaults = {tuple(getattr(arguments, flag) for flag in board_flags) for arguments in parsed}
    spec = BoardSpec()
    assert defaults == {
        ("charuco", f"{spec.squares_x}x{spec.squares_y}", 0.04, 0.03, "DICT_4X4_50")
    }


def test_help_shows_the_board_defaults():
    result = subprocess.run(
        [sys.executable, "-m", "fleetsight.cli", "calibrate", "intrinsics", "--help"],
        capture_output=True,
        text=True,
        env=clean_environment(),
        cwd=REPO,
        check=True,
    )
    text = " ".join(result.stdout.split())
    assert "(default: charuco)" in text and "(default: 6x4)" in text
    assert "(default: DICT_4X4_50)" in text and "(default: 0.04)" in text


def test_a_wrong_squares_says_what_was_looked_for(workdir, intrinsics_file, floor_image):
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "fleetsight.cli",
            "calibrate",
            "world",
            "--image",
            str(floor_image),
            "--calibration",
            str(intrinsics_file),
            "--out",
            str(workdir / "unused.json"),
            "--squares",
            "7x5",
        ],
        capture_output=True,
        text=True,
        env=clean_environment(),
        cwd=REPO,
    )
    assert result.returncode == 2 and result.stdout == ""
    assert result.stderr.count("\n") == 1 and "Traceback" not in result.stderr
    message = result.stderr
    assert (
        f"no 7x5 ChArUco board (DICT_4X4_50, 40 mm squares, 30 mm markers) found in {floor_image}"
        in message
    )
    assert "12 DICT_4X4_50 markers seen" in message and "check --squares" in message
    assert "print `fleetsight calibrate board`" in message
    assert not (workdir / "unused.json").exists()


def test_a_board_nowhere_in_the_views_is_named(tmp_path, capsys):
    views = tmp_path / "views"
    views.mkdir()
    for index in range(3):
        cv2.imwrite(str(views / f"{index}.png"), np.full((480, 640), 128, np.uint8))
    argv = ["calibrate", "intrinsics", "--images", str(views), "--camera-id", "cam0"]
    assert main([*argv, "--out", str(tmp_path / "cam0.json")]) == 2
    message = capsys.readouterr().err
    assert (
        "no 6x4 ChArUco board (DICT_4X4_50, 40 mm squares, 30 mm markers) found in any of 3 views"
        " (no DICT_4X4_50 markers seen either" in message
    )
    assert "A chessboard needs --board chessboard" in message
    assert not (tmp_path / "cam0.json").exists()
