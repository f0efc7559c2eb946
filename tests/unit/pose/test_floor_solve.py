"""The floor solve: (x, y, yaw) of a level robot from two or more keypoints, and PnP-FT's use of
it."""

from __future__ import annotations

import numpy as np
import pytest
from pose_builders import detection_for, with_keypoints

from fleetsight.common.pinhole import camera_matrix, world_from_camera
from fleetsight.pose.errors import NoPose
from fleetsight.pose.floor_solve import floor_points, rigid_fit_2d, solve_on_floor
from fleetsight.pose.pnp_ft import PnPFT
from fleetsight.pose.settings import FloorSolveSettings, PnPFTSettings
from fleetsight.pose.solvers.base import PnPProblem
from fleetsight.proto.messages import Pose, PoseFailure


def problem_for(camera, calibration, robot, world_from_robot, noise_px=0.0, seed=0) -> PnPProblem:
    object_points = robot.keypoints_xyz()
    pixels, _ = camera.project(object_points @ world_from_robot[:3, :3].T + world_from_robot[:3, 3])
    pixels = pixels + np.random.default_rng(seed).normal(0.0, noise_px, pixels.shape)
    return PnPProblem(
        object_points, pixels, camera_matrix(calibration), np.asarray(calibration.distortion)
    )


def test_rays_meet_their_planes_where_the_points_are(camera, calibration):
    world = np.array([[0.1, -0.2, 0.0], [-0.3, 0.25, 0.08], [0.0, 0.0, 0.2]])
    pixels, _ = camera.project(world)
    problem = PnPProblem(
        world, pixels, camera_matrix(calibration), np.asarray(calibration.distortion)
    )
    found = floor_points(
        problem.normalized_image_points(), world[:, 2], world_from_camera(calibration)
    )
    np.testing.assert_allclose(found, world[:, :2], atol=1e-6)


def test_a_plane_above_the_camera_gives_no_point(calibration):
    found = floor_points(np.zeros((1, 2)), np.array([5.0]), world_from_camera(calibration))
    assert np.isnan(found).all()


def test_the_2d_rigid_fit_recovers_a_hand_made_motion():
    model = np.array([[0.1, 0.0], [-0.1, 0.05], [0.0, -0.12]])
    yaw, shift = 0.7, np.array([0.3, -0.4])
    rotation = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
    found_yaw, found_shift = rigid_fit_2d(model, model @ rotation.T + shift)
    assert found_yaw == pytest.approx(yaw, abs=1e-12)
    np.testing.assert_allclose(found_shift, shift, atol=1e-12)


def test_two_keypoints_fix_a_level_robot(registry, camera, calibration, world_pose):
    truth = world_pose(0.2, -0.1, 40.0)
    problem = problem_for(camera, calibration, registry.by_class_id(1), truth).subset(
        np.array([0, 3])
    )
    fit = solve_on_floor(problem, world_from_camera(calibration), FloorSolveSettings())
    np.testing.assert_allclose(fit.world_from_robot, truth, atol=1e-6)
    assert fit.inliers.tolist() == [True, True] and fit.rms_m < 1e-6


def test_a_wrong_keypoint_is_left_out(registry, camera, calibration, world_pose):
    truth = world_pose(-0.1, 0.15, -75.0)
    problem = problem_for(camera, calibration, registry.by_class_id(0), truth, noise_px=0.3, seed=4)
    problem = problem.subset(np.array([0, 2, 8, 11, 18]))
    problem.image_points[2] += [30.0, -12.0]
    fit = solve_on_floor(problem, world_from_camera(calibration), FloorSolveSettings())
    assert fit.inliers.tolist() == [True, True, False, True, True]
    assert np.linalg.norm(fit.world_from_robot[:2, 3] - truth[:2, 3]) < 0.005


def test_one_keypoint_is_not_enough(registry, camera, calibration, world_pose):
    problem = problem_for(
        camera, calibration, registry.by_class_id(2), world_pose(0.0, 0.0, 0.0)
    ).subset(np.array([5]))
    with pytest.raises(NoPose, match="1 usable keypoints, 2 needed"):
        solve_on_floor(problem, world_from_camera(calibration), FloorSolveSettings())


def only_confident(detection, keep: list[int]):
    """The detection with every keypoint but `keep` at confidence 0: a robot mostly hidden."""
    rows = np.asarray(detection.keypoints)
    rows[[k for k in range(len(rows)) if k not in keep], 2] = 0.0
    return with_keypoints(detection, rows)


def test_pnp_ft_falls_back_to_the_floor_when_pnp_lacks_keypoints(
    registry, camera, calibration, world_pose
):
    truth = world_pose(0.1, 0.2, 120.0)
    detection = only_confident(
        detection_for(camera, registry.by_class_id(1), truth, noise_px=0.3, seed=2), [0, 5, 10]
    )
    estimator = PnPFT(registry=registry)
    pose = estimator.estimate(detection, calibration)
    assert isinstance(pose, Pose), pose
    # Three keypoints are fewer than few_keypoints_below; a level robot: the ground-plane prior.
    assert pose.flags == ["floor_solve", "few_keypoints", "ground_plane_prior"]
    assert pose.keypoints_used == 3 and pose.reprojection_error_px < 1.0
    assert np.linalg.norm(np.array(pose.world.translation_m) - truth[:3, 3]) < 0.01
    assert np.sqrt(pose.covariance[0][0]) >= FloorSolveSettings().position_std_floor_m
    assert estimator.floor_solves == 1 and not estimator.failures


@pytest.mark.parametrize(
    "settings",
    [
        PnPFTSettings(floor_solve={"enabled": False}),
        PnPFTSettings(ground_plane={"enabled": False}),
    ],
)
def test_without_the_floor_solve_or_the_ground_prior_too_few_keypoints_give_no_pose(
    registry, camera, calibration, world_pose, settings
):
    truth = world_pose(0.1, 0.2, 120.0)
    detection = only_confident(detection_for(camera, registry.by_class_id(1), truth), [0, 5, 10])
    result = PnPFT(settings, registry=registry).estimate(detection, calibration)
    assert isinstance(result, PoseFailure) and result.reason.startswith("few_keypoints:")


def test_a_failed_floor_solve_reports_both_reasons(registry, camera, calibration, world_pose):
    detection = only_confident(
        detection_for(camera, registry.by_class_id(1), world_pose(0.0, 0.0, 0.0)), [4]
    )
    estimator = PnPFT(registry=registry)
    result = estimator.estimate(detection, calibration)
    assert isinstance(result, PoseFailure)
    assert (
        result.reason.startswith("few_keypoints:")
        and "floor solve: 1 usable keypoints" in result.reason
    )
    assert estimator.failures == {"few_keypoints": 1} and estimator.floor_solves == 0
