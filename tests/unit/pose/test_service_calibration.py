"""The pose service's calibration lookup: files in calibration_dir are reloaded when they change."""

import os

import pytest

from fleetsight.common.calibration import CameraCalibration
from fleetsight.common.calibration_file import write_calibration
from fleetsight.common.errors import MessageRejected
from fleetsight.common.simple_robot import SimpleRobotModel
from fleetsight.pose.calibration.watcher import CalibrationDirectory
from fleetsight.pose.service import PoseService
from fleetsight.pose.settings import PoseSettings


def test_calibration_files_are_reloaded_on_change(tmp_path):
    service = PoseService(None, PoseSettings(calibration_dir=str(tmp_path)), {}, SimpleRobotModel())
    service._directory = CalibrationDirectory(tmp_path, poll_interval_s=0.0)  # no waiting in a test
    with pytest.raises(MessageRejected) as missing:
        service._calibration("cam0")
    assert missing.value.reason == "no_calibration" and "cam0.json" in str(missing.value)
    path = tmp_path / "cam0.json"
    write_calibration(CameraCalibration(camera_id="cam0", fx=600.0), path)
    assert service._calibration("cam0").fx == 600.0
    write_calibration(CameraCalibration(camera_id="cam0", fx=610.0), path)
    os.utime(path, ns=(1, 10**18))  # a different mtime, whatever the file system's resolution
    assert service._calibration("cam0").fx == 610.0


def test_config_calibrations_without_a_directory():
    service = PoseService(None, PoseSettings(), {"cam0": CameraCalibration()}, SimpleRobotModel())
    assert service._calibration("cam0").fx == 615.0
    with pytest.raises(MessageRejected) as unknown:
        service._calibration("cam9")
    assert unknown.value.reason == "unknown_camera"
