"""Every camera source on files the test writes, and a clear error for what cannot be opened."""

import cv2
import numpy as np
import pytest
from support import free_port

from fleetsight.arena.scene import camera_from_config
from fleetsight.camera.calibration import effective_calibration
from fleetsight.camera.service import make_source
from fleetsight.camera.settings import CameraSettings
from fleetsight.camera.sources.device import DeviceSource, RealSenseSource
from fleetsight.camera.sources.files import ImagesSource, VideoSource
from fleetsight.camera.sources.settings import (
    DeviceSourceSettings,
    ImagesSourceSettings,
    RealSenseSourceSettings,
    SimSourceSettings,
    VideoSourceSettings,
)
from fleetsight.common.errors import SourceError
from fleetsight.common.projection import project
from fleetsight.common.simple_robot import SimpleRobotModel


def frames_of(source, count):
    source.open()
    try:
        return [source.read() for _ in range(count)]
    finally:
        source.close()


def grey(level: int, shape=(48, 64)) -> np.ndarray:
    return np.full((*shape, 3), level, np.uint8)


@pytest.fixture
def video(tmp_path):
    path = tmp_path / "clip.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 12, (64, 48))
    for level in (0, 80, 160):
        writer.write(grey(level))
    writer.release()
    return path


def test_video_reads_frames_at_the_files_rate_and_ends(video):
    source = VideoSource(VideoSourceSettings(path=str(video)))
    frames = frames_of(source, 4)
    assert source.fps == 12.0
    assert [round(float(f.image.mean()), -1) for f in frames[:3]] == [0, 80, 160]
    assert frames[3] is None
    assert all(frames[i].capture_ns < frames[i + 1].capture_ns for i in range(2))


def test_video_loops(video):
    frames = frames_of(VideoSource(VideoSourceSettings(path=str(video), loop=True, fps=5)), 5)
    assert all(f is not None for f in frames)
    assert round(float(frames[3].image.mean()), -1) == 0


def test_images_are_read_in_sorted_order(tmp_path):
    for name, level in (("b.png", 100), ("a.png", 50), ("c.jpg", 200)):
        cv2.imwrite(str(tmp_path / name), grey(level))
    (tmp_path / "notes.txt").write_text("not an image")
    frames = frames_of(ImagesSource(ImagesSourceSettings(path=str(tmp_path))), 4)
    assert [round(float(f.image.mean()), -1) for f in frames[:3]] == [50, 100, 200]
    assert frames[3] is None
    looped = frames_of(ImagesSource(ImagesSourceSettings(path=str(tmp_path), loop=True)), 4)
    assert round(float(looped[3].image.mean()), -1) == 50


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda p: VideoSource(VideoSourceSettings(path=str(p / "missing.mp4"))), "no such file"),
        (
            lambda p: VideoSource(VideoSourceSettings(path=str(_garbage(p / "broken.mp4")))),
            "cannot open",
        ),
        (lambda p: ImagesSource(ImagesSourceSettings(path=str(p / "nowhere"))), "no such folder"),
        (lambda p: ImagesSource(ImagesSourceSettings(path=str(p))), "no images"),
        (lambda p: DeviceSource(DeviceSourceSettings(device=97)), "cannot open 97"),
        (
            lambda p: DeviceSource(
                DeviceSourceSettings(device=f"http://127.0.0.1:{free_port()}/stream.mjpg")
            ),
            "cannot open",
        ),
        (
            lambda p: DeviceSource(DeviceSourceSettings(device="webcam please")),
            "neither a device index nor",
        ),
        (lambda p: RealSenseSource(RealSenseSourceSettings()), "pyrealsense2"),
    ],
)
def test_sources_that_cannot_open_say_why(tmp_path, make, message):
    with pytest.raises(SourceError, match=message):
        make(tmp_path).open()


def test_an_undecodable_image_is_a_source_error(tmp_path):
    _garbage(tmp_path / "frame.png")
    source = ImagesSource(ImagesSourceSettings(path=str(tmp_path)))
    source.open()
    with pytest.raises(SourceError, match="cannot decode"):
        source.read()


def test_sim_source_renders_with_truth_and_its_own_calibration():
    settings = CameraSettings(
        id="simcam", source=SimSourceSettings(arena={"camera": {"height_m": 2.0}}, frames=2)
    )
    frames = frames_of(make_source(settings, SimpleRobotModel()), 3)
    assert frames[0].image.shape == (480, 640, 3) and frames[2] is None
    truth = frames[0].truth
    assert truth.camera_id == "simcam" and len(truth.robots) == 5
    calibration = effective_calibration(settings)
    arena_camera = camera_from_config(settings.source.arena.camera)
    points = np.array([[0.1, 0.2, 0.0], [-0.3, 0.1, 0.15]])
    assert np.allclose(project(calibration, points), arena_camera.project(points)[0], atol=1e-6)
    assert calibration.position_m == pytest.approx([0, 0, 2.0])


def _garbage(path):
    path.write_bytes(np.random.default_rng(0).integers(0, 256, 2000, dtype=np.uint8).tobytes())
    return path
