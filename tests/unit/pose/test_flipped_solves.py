"""Flipped and turned solves (issue 15): keypoints read mirrored come out upright, a robot read
back to front against its track is flagged `unreliable`, a tilted solve under the ground prior is
never published as a plain pose, and one wrong keypoint cannot tilt the robot."""

from __future__ import annotations

import numpy as np
import pytest
from pose_builders import detection_for, with_keypoints

from fleetsight.common.geometry import rotation_from_quaternion
from fleetsight.pose.evaluation.metrics import pose_errors
from fleetsight.pose.pnp_ft import PnPFT
from fleetsight.pose.pnp_ft.keypoints import read_keypoints
from fleetsight.pose.pnp_ft.upright import tilt_deg
from fleetsight.pose.settings import PnPFTSettings
from fleetsight.proto.messages import Pose
from fleetsight.robots.mirror import mirror_index


def _tilt(pose: Pose) -> float:
    matrix = np.eye(4)
    matrix[:3, :3] = rotation_from_quaternion(pose.world.rotation_xyzw)
    return tilt_deg(matrix)


def test_keypoints_read_mirrored_are_a_flipped_solve_and_come_out_upright(
    registry, camera, calibration, world_pose
):
    robot = registry.by_class_id(0)
    truth = world_pose(0.15, -0.1, 35.0)
    exact = detection_for(camera, robot, truth, noise_px=0.5, seed=3)
    mirror = mirror_index(registry)[0]
    rows = np.asarray(exact.keypoints)
    detection = with_keypoints(exact, rows[mirror])  # left and right swapped
    # The case is a real flip: plain PnP on these keypoints rolls the robot over.
    keypoints = read_keypoints(detection, calibration, registry)
    estimator = PnPFT(registry=registry)
    raw = estimator._solvers.final(
        keypoints.problem, estimator._solvers.initial(keypoints.problem, keypoints.response)
    )
    camera_in_world = np.linalg.inv(np.asarray(camera.to_dict()["T_world_camera"]))
    assert tilt_deg(np.linalg.inv(camera_in_world) @ raw.matrix) > 90.0
    pose = estimator.estimate(detection, calibration)
    assert isinstance(pose, Pose)
    errors = pose_errors(pose, truth)
    assert _tilt(pose) < 2.0
    assert np.linalg.norm(errors[:3]) < 0.01 and errors[5] < 2.0


def test_a_robot_read_back_to_front_is_flagged_against_its_track(
    registry, camera, calibration, world_pose
):
    robot = registry.by_class_id(1)
    truth = world_pose(-0.1, 0.2, 60.0)
    turned = world_pose(-0.1, 0.2, 60.0 + 180.0)  # what the keypoints show
    detection = detection_for(camera, robot, turned, noise_px=0.5, seed=4)
    estimator = PnPFT(registry=registry)
    alone = estimator.estimate(detection, calibration)
    tracked = estimator.estimate(detection, calibration, prior=truth)
    assert isinstance(alone, Pose) and isinstance(tracked, Pose)
    assert "unreliable" not in alone.flags  # nothing to compare with: geometry alone cannot tell
    assert "unreliable" in tracked.flags and estimator.unreliable == 1
    agreeing = estimator.estimate(detection, calibration, prior=turned)
    assert "unreliable" not in agreeing.flags


def test_a_tilted_robot_under_the_ground_prior_is_never_a_plain_pose(
    registry, camera, calibration, world_pose
):
    # A robot lifted 30 degrees (off the floor the prior assumes): refused, or posed by the floor
    # solve (flagged), but not published as an ordinary tilted or flattened pose.
    robot = registry.by_class_id(0)
    truth = world_pose(0.0, 0.0, 10.0, roll_deg=30.0, z=0.05)
    detection = detection_for(camera, robot, truth, noise_px=0.5, seed=5)
    result = PnPFT(registry=registry).estimate(detection, calibration)
    if isinstance(result, Pose):
        assert "floor_solve" in result.flags or "high_residual" in result.flags
        assert _tilt(result) <= PnPFTSettings().ground_plane.max_tilt_deg
    else:
        assert result.reason.split(":")[0] in {"not_upright", "high_residual"}


@pytest.mark.parametrize("robust", [True, False])
def test_two_keypoints_on_the_wrong_part_cannot_tilt_the_robot(
    registry, camera, calibration, world_pose, robust
):
    # The two last keypoints 20 px off, still confident and kept by the consistency filter: under
    # the Huber loss the ground prior keeps the robot level; plain least squares lets them tilt it
    # by degrees (the control: the check can fail).
    robot = registry.by_class_id(2)
    truth = world_pose(0.1, 0.05, -40.0)
    exact = detection_for(camera, robot, truth, noise_px=0.3, seed=6)
    rows = np.asarray(exact.keypoints)
    rows[[20, 21], 1] += 20.0
    settings = PnPFTSettings(robust_scale_px=3.0 if robust else None)
    pose = PnPFT(settings, registry=registry).estimate(with_keypoints(exact, rows), calibration)
    assert isinstance(pose, Pose) and pose.keypoints_used >= 20
    roll, pitch, _ = pose_errors(pose, truth)[3:]
    if robust:
        assert max(roll, pitch) < 1.0
    else:
        assert max(roll, pitch) > 1.5


def test_a_robot_type_added_by_an_edited_registry_is_read_mirrored_too(
    registry, camera, calibration, world_pose
):
    """The service swaps in an edited registry (pose.registry_file) without a restart: a type it
    adds gets its mirror table then, not a KeyError on its first flipped reading."""
    from fleetsight.robots.registry import RobotRegistry

    estimator = PnPFT(registry=registry)
    data = registry.model_dump(mode="json")
    data["robots"].append({**data["robots"][0], "name": "added_twin", "class_id": 3})
    estimator.registry = RobotRegistry.model_validate(data)
    robot = estimator.registry.by_class_id(3)
    truth = world_pose(0.15, -0.1, 35.0)
    exact = detection_for(camera, robot, truth, noise_px=0.5, seed=3)
    rows = np.asarray(exact.keypoints)
    detection = with_keypoints(exact, rows[mirror_index(estimator.registry)[3]])
    pose = estimator.estimate(detection, calibration)
    assert isinstance(pose, Pose) and _tilt(pose) < 2.0
