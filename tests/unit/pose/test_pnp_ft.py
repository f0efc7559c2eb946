"""PnP-FT: outliers filtered by G, world-frame conversion, covariance, priors, and bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pose_builders import detection_for, with_keypoints

from fleetsight.common.calibration import CameraCalibration
from fleetsight.common.pinhole import camera_matrix
from fleetsight.pose.pnp_ft import PnPFT
from fleetsight.pose.settings import PnPFTSettings
from fleetsight.proto.messages import Detection, Pose, PoseFailure


def position_error(pose: Pose, world_from_robot: np.ndarray) -> float:
    return float(np.linalg.norm(np.array(pose.world.translation_m) - world_from_robot[:3, 3]))


def test_world_frame_conversion_against_a_hand_case(registry):
    """Camera 1.5 m up looking straight down (camera x = world x, y = -y, z = -z), no distortion.

    A level robot at world (0.1, -0.2, 0) heading +x sits at camera (0.1, 0.2, 1.5) with rotation
    diag(1, -1, -1): quaternion (1, 0, 0, 0) in the camera, identity in the world.
    """
    calibration = CameraCalibration(position_m=[0.0, 0.0, 1.5], rotation_xyzw=[1.0, 0.0, 0.0, 0.0])
    robot = registry.by_class_id(1)
    camera_points = robot.keypoints_xyz() * [1, -1, -1] + [0.1, 0.2, 1.5]
    pixels = camera_matrix(calibration) @ camera_points.T
    rows = np.column_stack([(pixels[:2] / pixels[2]).T, np.full(22, 0.95)])
    detection = Detection(
        class_id=1,
        class_name=robot.name,
        score=1.0,
        box_xyxy=[100, 100, 300, 300],
        keypoints=rows.tolist(),
    )
    pose = PnPFT(registry=registry).estimate(detection, calibration)
    assert isinstance(pose, Pose), pose
    np.testing.assert_allclose(pose.camera.translation_m, [0.1, 0.2, 1.5], atol=1e-6)
    np.testing.assert_allclose(np.abs(pose.camera.rotation_xyzw), [1, 0, 0, 0], atol=1e-6)
    np.testing.assert_allclose(pose.world.translation_m, [0.1, -0.2, 0.0], atol=1e-6)
    np.testing.assert_allclose(pose.world.rotation_xyzw, [0, 0, 0, 1], atol=1e-6)
    assert pose.reprojection_error_px < 1e-6 and pose.keypoints_used == 22


@pytest.mark.parametrize("outliers", [[3], [2, 9], [5, 12, 16]])
def test_planted_outliers_are_filtered_by_geometric_consistency(
    registry, camera, calibration, world_pose, outliers
):
    robot = registry.by_class_id(0)
    truth = world_pose(0.05, 0.2, 30.0)
    detection = detection_for(camera, robot, truth, noise_px=0.5, seed=1)
    rows = np.asarray(detection.keypoints)
    # Pushed 35 px away from the robot's image centre: G compares skeleton *distances*, so a shift
    # that keeps them (a slide around the neighbours) is invisible to it by construction.
    outward = rows[outliers, :2] - rows[:, :2].mean(axis=0)
    rows[outliers, :2] += 35.0 * outward / np.linalg.norm(outward, axis=1, keepdims=True)
    corrupted = with_keypoints(detection, rows)
    estimator = PnPFT(registry=registry)
    scores = estimator.keypoint_scores(corrupted, calibration)
    clean = np.setdiff1d(np.arange(22), outliers)
    assert scores.response[outliers].min() > 0.8  # the detector is confident about them
    assert scores.consistency[outliers].max() < np.median(scores.consistency[clean]) / 2
    assert not scores.kept[outliers].any() and scores.kept[clean].all()
    pose = estimator.estimate(corrupted, calibration)
    assert isinstance(pose, Pose) and pose.keypoints_used == 22 - len(outliers)
    assert position_error(pose, truth) < 0.01


def test_without_geometry_the_outliers_are_kept(registry, camera, calibration, world_pose):
    """The control: beta = 0 keeps every confident keypoint, outliers included."""
    robot = registry.by_class_id(0)
    detection = detection_for(camera, robot, world_pose(0.05, 0.2, 30.0), noise_px=0.5, seed=1)
    rows = np.asarray(detection.keypoints)
    rows[[2, 9], :2] += [[-30.0, 25.0], [20.0, 30.0]]
    estimator = PnPFT(PnPFTSettings(alpha=1.0, beta=0.0, tau=0.5), registry=registry)
    assert estimator.keypoint_scores(with_keypoints(detection, rows), calibration).kept.all()


def test_covariance_shrinks_as_keypoints_are_added(registry, camera, calibration, world_pose):
    robot = registry.by_class_id(0)
    detection = detection_for(camera, robot, world_pose(0.0, 0.1, 60.0), noise_px=1.0, seed=3)
    estimator = PnPFT(PnPFTSettings(covariance_noise_floor_px=1.0), registry=registry)
    order = np.random.default_rng(5).permutation(22)
    traces = []
    for count in (8, 14, 22):
        rows = np.asarray(detection.keypoints)
        rows[order[count:], 2] = 0.0  # not detected
        pose = estimator.estimate(with_keypoints(detection, rows), calibration)
        assert isinstance(pose, Pose), pose
        covariance = np.asarray(pose.covariance)
        assert np.all(np.linalg.eigvalsh(covariance) > 0)
        traces.append((np.trace(covariance[:3, :3]), np.trace(covariance[3:, 3:])))
    assert traces[0][0] > traces[1][0] > traces[2][0]
    assert traces[0][1] > traces[1][1] > traces[2][1]


def test_ground_plane_prior_pulls_the_robot_onto_the_floor(
    registry, camera, calibration, world_pose
):
    robot = registry.by_class_id(1)
    truth = world_pose(-0.2, 0.1, 120.0)
    detection = detection_for(camera, robot, truth, noise_px=1.0, seed=7)
    free_settings = PnPFTSettings.model_validate({"ground_plane": {"enabled": False}})
    free = PnPFT(free_settings, registry=registry).estimate(detection, calibration)
    grounded = PnPFT(registry=registry).estimate(detection, calibration)  # the prior's default
    assert "ground_plane_prior" in grounded.flags and "ground_plane_prior" not in free.flags
    assert abs(grounded.world.translation_m[2]) < abs(free.world.translation_m[2])
    assert abs(grounded.world.translation_m[2]) < 0.005


def test_depth_refines_the_translation(registry, camera, calibration, world_pose):
    robot = registry.by_class_id(0)
    truth = world_pose(0.1, 0.05, -40.0)
    detection = detection_for(camera, robot, truth, noise_px=3.0, seed=1)
    camera_points = camera.world_to_camera(robot.keypoints_xyz() @ truth[:3, :3].T + truth[:3, 3])
    pixels, depth = camera.project_camera_points(camera_points)
    depth_image = np.zeros((camera.height, camera.width), np.float32)
    for (u, v), z in zip(
        np.rint(pixels).astype(int), depth, strict=True
    ):  # a 9x9 patch per keypoint
        depth_image[v - 4 : v + 5, u - 4 : u + 5] = z
    # Without the ground-plane prior, so that depth alone has to fix the translation.
    estimator = PnPFT(
        PnPFTSettings.model_validate({"ground_plane": {"enabled": False}}), registry=registry
    )
    without = estimator.estimate(detection, calibration)
    with_depth = estimator.estimate(detection, calibration, depth_image=depth_image)
    true_translation = (camera.T_camera_world @ truth)[:3, 3]
    error_without = np.linalg.norm(np.array(without.camera.translation_m) - true_translation)
    error_with = np.linalg.norm(np.array(with_depth.camera.translation_m) - true_translation)
    assert error_without > 0.01 and error_with < error_without / 4


def _bad(detection: Detection, **changes) -> Detection:
    return detection.model_construct(**{**detection.model_dump(), **changes})


@pytest.mark.parametrize(
    ("change", "reason"),
    [
        (
            lambda d, rows: _bad(
                d, keypoints=np.where(np.arange(22)[:, None] == 4, np.nan, rows).tolist()
            ),
            "non_finite",
        ),
        (lambda d, rows: _bad(d, box_xyxy=[0.0, 0.0, math.inf, 10.0]), "non_finite"),
        (lambda d, rows: _bad(d, class_id=7), "unknown_class"),
        (lambda d, rows: _bad(d, keypoints=rows[:10].tolist()), "keypoint_count"),
        (lambda d, rows: _bad(d, keypoints=[[1.0, 2.0]] * 22), "invalid_keypoints"),
        (lambda d, rows: _bad(d, keypoints=(rows + [5000.0, 0.0, 0.0]).tolist()), "few_keypoints"),
        (lambda d, rows: _bad(d, keypoints=(rows * [1.0, 1.0, 0.1]).tolist()), "few_keypoints"),
    ],
)
def test_bad_input_gives_a_reason_not_a_pose(
    registry, camera, calibration, world_pose, change, reason
):
    robot = registry.by_class_id(0)
    detection = detection_for(camera, robot, world_pose(0.0, 0.0, 10.0))
    estimator = PnPFT(registry=registry)
    result = estimator.estimate(
        change(detection, np.asarray(detection.keypoints)), calibration, detection_index=3
    )
    assert isinstance(result, PoseFailure) and result.detection_index == 3
    assert result.reason.startswith(reason + ":")
    assert estimator.failures == {reason: 1}


def test_missing_calibration_gives_a_reason(registry, camera, world_pose):
    detection = detection_for(camera, registry.by_class_id(0), world_pose(0.0, 0.0, 10.0))
    result = PnPFT(registry=registry).estimate(detection, None)
    assert isinstance(result, PoseFailure) and result.reason.startswith("no_calibration:")


def test_scrambled_keypoints_are_refused_not_posed(registry, camera, calibration, world_pose):
    """Every keypoint confident but in random places: no garbage pose comes out."""
    detection = detection_for(camera, registry.by_class_id(0), world_pose(0.0, 0.0, 10.0))
    rows = np.asarray(detection.keypoints)
    rows[:, :2] = np.random.default_rng(2).uniform([200, 150], [440, 330], (22, 2))
    result = PnPFT(registry=registry).estimate(with_keypoints(detection, rows), calibration)
    assert isinstance(result, PoseFailure), result


@pytest.mark.parametrize("solver", ["dlt", "sqpnp", "iterative", "epnp"])
def test_every_solver_works_inside_pnp_ft_with_a_prior(
    registry, camera, calibration, world_pose, solver
):
    robot = registry.by_class_id(2)
    truth = world_pose(0.05, -0.05, 200.0)
    detection = detection_for(camera, robot, truth)
    prior = world_pose(0.07, -0.04, 195.0)
    pose = PnPFT(PnPFTSettings(solver=solver), registry=registry).estimate(
        detection, calibration, prior=prior
    )
    assert isinstance(pose, Pose), pose
    assert position_error(pose, truth) < 1e-6
