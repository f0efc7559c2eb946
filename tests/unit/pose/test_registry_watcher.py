"""The pose service's robot registry file: reloaded when it changes, the last good one kept when
it breaks, the packaged one when it is absent."""

import json

from fleetsight.pose.registry_watcher import RegistryWatcher
from fleetsight.robots.registry import load_registry


def _write(path, registry):
    path.write_text(json.dumps(registry.model_dump(mode="json")), encoding="utf-8")


def test_absent_broken_and_edited_files(tmp_path):
    path = tmp_path / "robots.json"
    watcher = RegistryWatcher(path, poll_interval_s=0.0)
    packaged = load_registry()
    assert watcher.current() == packaged and watcher.error is None
    data = packaged.model_dump(mode="json")
    data["robots"][2]["keypoints"][0]["xyz"] = [0.5, 0.0, 0.25]
    path.write_text(json.dumps(data), encoding="utf-8")
    assert watcher.current().by_class_id(2).keypoints[0].xyz == (0.5, 0.0, 0.25)
    path.write_text('{"robots": []}', encoding="utf-8")  # does not validate
    assert watcher.current().by_class_id(2).keypoints[0].xyz == (0.5, 0.0, 0.25)
    assert "not taken up" in watcher.error and watcher.reloads == 1
    path.unlink()
    assert watcher.current() == packaged and watcher.error is None


def test_the_file_is_checked_at_most_every_poll_interval(tmp_path):
    clock = [0.0]
    path = tmp_path / "robots.json"
    watcher = RegistryWatcher(path, poll_interval_s=1.0, clock=lambda: clock[0])
    watcher.current()
    _write(path, load_registry())
    watcher.current()
    assert watcher.reloads == 0
    clock[0] = 1.5
    watcher.current()
    assert watcher.reloads == 1


def test_the_pose_service_solves_with_the_edited_registry(tmp_path):
    """A fourth robot type written to pose.registry_file: PnP-FT no longer refuses class id 3
    as unknown (it now fails later, on the keypoints this detection lacks)."""
    from fleetsight.common.calibration import CameraCalibration
    from fleetsight.common.simple_robot import SimpleRobotModel
    from fleetsight.pose.service import PoseService
    from fleetsight.pose.settings import PoseSettings
    from fleetsight.proto.messages import Detection

    path = tmp_path / "robots.json"
    service = PoseService(
        None,
        PoseSettings(registry_file=str(path)),
        {"cam0": CameraCalibration()},
        SimpleRobotModel(),
    )
    service._registry = RegistryWatcher(path, poll_interval_s=0.0)  # no waiting in a test
    detection = Detection(class_id=3, class_name="omni_big", score=0.9, box_xyxy=[0, 0, 10, 10])
    calibration = CameraCalibration()
    (before,) = service._solve_frame("cam0", [detection], calibration)
    assert "class id 3 is not in the robot registry" in before.reason
    data = load_registry().model_dump(mode="json")
    data["robots"].append({**data["robots"][2], "name": "omni_big", "class_id": 3})
    path.write_text(json.dumps(data), encoding="utf-8")
    (after,) = service._solve_frame("cam0", [detection], calibration)
    assert "not in the robot registry" not in after.reason, after.reason
