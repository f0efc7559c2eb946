"""A real camera's calibration in the system config: the file `fleetsight calibrate` writes, by
path or inline; refused when missing; its image size checked against the frames, by the camera
service (first frame on) and the pose service."""

from __future__ import annotations

import json
import logging
import subprocess
import sys

import numpy as np
import pytest
from support import REPO, clean_environment

from fleetsight.arena.camera import Camera
from fleetsight.camera.calibration import effective_calibration
from fleetsight.camera.service import CameraService
from fleetsight.camera.settings import CameraSettings
from fleetsight.camera.sources.base import CapturedFrame, FrameSource
from fleetsight.camera.sources.device import RealSenseSource
from fleetsight.camera.sources.settings import RealSenseSourceSettings
from fleetsight.common.calibration import CameraCalibration
from fleetsight.common.calibration_file import calibration_from_dict, write_calibration
from fleetsight.common.codec import encode_message
from fleetsight.common.errors import ConfigError, MessageRejected, SourceError
from fleetsight.common.runtime import InboundSample, StatusCounters
from fleetsight.common.settings import load_settings
from fleetsight.common.simple_robot import SimpleRobotModel
from fleetsight.pose.service import PoseService
from fleetsight.pose.settings import PoseSettings
from fleetsight.proto.messages import DetectionSet
from fleetsight.settings import FleetSightSettings

REAL_SOURCES = [
    {"type": "device", "device": 0},
    {"type": "realsense"},
    {"type": "video", "path": "lab.mp4"},
    {"type": "images", "path": "frames"},
]


@pytest.fixture
def calibration_file(tmp_path):
    """A calibration file as `fleetsight calibrate` writes it (its full round trip through the
    commands: tests/unit/pose/test_calibration_board.py)."""
    camera = Camera.from_preset("d435i_1920x1080", height=1.8, tilt_deg=15.0)
    calibration = calibration_from_dict({**camera.to_dict(), "rms_px": 0.2, "source": "test"})
    return write_calibration(calibration, tmp_path / "cam0.json"), calibration


@pytest.mark.parametrize("source", REAL_SOURCES, ids=lambda s: s["type"])
def test_a_real_camera_without_a_calibration_is_refused(source):
    settings = FleetSightSettings(
        cameras=[{"id": "sim", "source": {"type": "sim"}}, {"source": source}]
    )
    with pytest.raises(ConfigError) as refused:
        settings.require_calibrations()
    message = str(refused.value)
    assert message.startswith(f"cameras.1.calibration: camera 'cam0' ({source['type']} source)")
    assert "fleetsight calibrate board" in message and "fleetsight calibrate intrinsics" in message
    assert "fleetsight calibrate world" in message and "\n" not in message


def test_sources_that_bring_their_own_calibration_need_none(tmp_path):
    settings = FleetSightSettings(
        cameras=[
            {"id": "a", "source": {"type": "sim"}},
            {"id": "b", "source": {"type": "synthetic"}},
        ]
    )
    assert [c.calibration for c in settings.cameras] == [None, None]
    assert effective_calibration(settings.cameras[1]) == CameraCalibration()
    # ... and a calibration_dir supplies real cameras' (the pose service reads <dir>/<id>.json).
    with_dir = FleetSightSettings(
        cameras=[{"source": {"type": "device"}}], pose={"calibration_dir": str(tmp_path)}
    )
    assert effective_calibration(with_dir.cameras[0]) is None


def test_the_calibration_file_by_path_and_inline(calibration_file):
    path, calibration = calibration_file
    by_path = CameraSettings(source={"type": "device"}, calibration=str(path))
    inline = CameraSettings(source={"type": "device"}, calibration=json.loads(path.read_text()))
    assert by_path.calibration == inline.calibration == calibration
    # The model's own field names stay valid inline.
    fields = CameraSettings(calibration={"fx": 700.0, "width": 1280, "height": 720})
    assert fields.calibration.fx == 700.0


def test_reading_the_config_with_a_calibration_file_loads_no_numpy(tmp_path, calibration_file):
    """The settings are leaves: the file is read with the standard library."""
    config = tmp_path / "cam.yaml"
    config.write_text(
        f"cameras:\n  - id: cam0\n    source: {{type: device}}\n"
        f"    calibration: {calibration_file[0]}\n"
    )
    code = (
        "import sys\n"
        "from fleetsight.common.settings import load_settings\n"
        "from fleetsight.settings import FleetSightSettings\n"
        f"settings = load_settings(FleetSightSettings, {str(config)!r})\n"
        "assert settings.cameras[0].calibration.width == 1920\n"
        "print(sorted(m for m in ('numpy', 'cv2') if m in sys.modules))\n"
    )
    result = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        check=True,
        env=clean_environment(),
    )
    assert result.stdout.strip() == "[]"


@pytest.mark.parametrize(
    ("calibration", "message"),
    [
        (
            "nowhere.json",
            "cameras.0.calibration: Value error, cannot read calibration nowhere.json",
        ),
        ({"K": [[600, 0, 320], [0, 600, 240], [0, 0, 1]]}, "calibration keys: missing"),
        ({"fx": 600.0, "dist": [0, 0, 0, 0, 0]}, "unknown ['fx']"),
        ("other.json", "the calibration belongs to camera_id 'cam9', not to camera 'cam0'"),
    ],
)
def test_a_bad_calibration_entry_names_the_key(tmp_path, monkeypatch, calibration, message):
    monkeypatch.chdir(tmp_path)  # a relative path is the working directory's
    write_calibration(CameraCalibration(camera_id="cam9"), tmp_path / "other.json")
    config = tmp_path / "cam.json"
    entry = {"id": "cam0", "source": {"type": "device"}, "calibration": calibration}
    config.write_text(json.dumps({"cameras": [entry]}))
    with pytest.raises(ConfigError) as refused:
        load_settings(FleetSightSettings, config)
    assert message in str(refused.value)


def test_a_camera_alone_needs_no_calibration():
    """Recording frames (for fine-tuning, say) solves no pose: nothing to refuse."""
    settings = FleetSightSettings(
        cameras=[{"source": {"type": "device"}}], supervisor={"services": ["camera"]}
    )
    settings.require_calibrations()


@pytest.mark.parametrize(
    "command", [["run", "pose"], ["up"], ["config", "check"]], ids=lambda c: " ".join(c)
)
def test_the_cli_refuses_an_uncalibrated_camera_in_one_line(tmp_path, command):
    config = tmp_path / "cam.yaml"
    config.write_text("cameras:\n  - id: lab\n    source: {type: device, device: 0}\n")
    arguments = (
        [*command, str(config)] if command[0] == "config" else [*command, "--config", str(config)]
    )
    result = subprocess.run(
        [sys.executable, "-m", "fleetsight.cli", *arguments],
        capture_output=True,
        text=True,
        env=clean_environment(),
        cwd=REPO,
        timeout=60,
    )
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert result.stderr.startswith("fleetsight: error: cameras.0.calibration: camera 'lab'")
    assert result.stderr.count("\n") == 1


class _Frames(FrameSource):
    """Frames of the given sizes, then the end."""

    def __init__(self, sizes):
        self._sizes = list(sizes)

    def open(self):
        pass

    @property
    def fps(self):
        return 1000.0

    def read(self):
        if not self._sizes:
            return None
        width, height = self._sizes.pop(0)
        return CapturedFrame(np.zeros((height, width, 3), np.uint8), capture_ns=1)


class _Runtime:
    """What CameraService uses of ServiceRuntime, recording the states it went through."""

    def __init__(self):
        self.counters = StatusCounters()
        self.log = logging.getLogger("test.camera")
        self.published = []
        self.states = []
        self._state, self.detail = "running", ""

    @property
    def state(self):
        return self._state

    @state.setter
    def state(self, value):
        self._state = value
        self.states.append(value)

    stopping = False

    def wait(self, seconds):
        self.states.append((self._state, self.detail))
        return False

    def wait_until_stopped(self):
        pass

    def publish_bytes(self, key, payload, encoding, attachment):
        self.published.append(key)

    def record_output(self, message, stage_start_ns):
        self.counters.record_processed(0.0)


def test_frames_of_another_size_than_the_calibration_are_refused_and_reported(caplog):
    settings = CameraSettings(
        source={"type": "device"}, calibration={"camera_id": "cam0", "width": 640, "height": 480}
    )
    runtime = _Runtime()
    service = CameraService(runtime, settings, _Frames([(1280, 720)] * 3 + [(640, 480)]))
    with caplog.at_level(logging.ERROR, "test.camera"):
        service.run()
    assert runtime.published == ["fleetsight/cam0/frame"]  # only the frame of the right size
    assert runtime.counters.rejected_by_reason == {"calibration_size": 3}
    state, detail = runtime.states[1]
    assert state == "degraded"
    assert detail.startswith("frames are 1280x720 but the calibration of camera 'cam0' is 640x480")
    assert "set the source's width/height to 640x480, or calibrate at 1280x720" in detail
    assert len([r for r in caplog.records if "refusing frames" in r.message]) == 1  # not per frame
    assert runtime.states[-1] == ("running", "")  # the right size again: running


def _detections(width, height):
    message = DetectionSet(
        camera_id="cam0", seq=1, capture_ns=1, image_width=width, image_height=height, detector="t"
    )
    return InboundSample("fleetsight/cam0/detections", encode_message(message), "", None, 0)


def test_the_pose_service_refuses_frames_its_calibration_does_not_fit():
    service = PoseService(
        None, PoseSettings(), {"cam0": CameraCalibration(), "cam1": None}, SimpleRobotModel()
    )
    with pytest.raises(MessageRejected) as mismatch:
        service.handle(_detections(1280, 720))
    assert mismatch.value.reason == "calibration_size"
    assert "frames are 1280x720 but its calibration is 640x480" in str(mismatch.value)
    with pytest.raises(MessageRejected) as missing:
        service._calibration("cam1")
    assert missing.value.reason == "no_calibration"


def test_the_realsense_hint_names_a_package_that_exists():
    with pytest.raises(SourceError) as missing:
        RealSenseSource(RealSenseSourceSettings()).open()
    assert "pip install pyrealsense2" in str(missing.value)
    assert "fleetsight[" not in str(missing.value)  # no such extra
