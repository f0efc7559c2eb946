"""A frame's robots solved together (`PnPFT.estimate_frame`, batched_refinement.py) give what
solving each alone gives: the same poses to round-off, the same flags, failures and counters,
for robots that converge at different iterations, fail, are read mirrored or back to front; and
the batched pieces (Jacobians, Levenberg-Marquardt, covariances, residuals, ambiguity verdicts,
quaternions) equal their one-robot versions."""

from __future__ import annotations

import numpy as np
import pytest
from pose_builders import detection_for, with_keypoints

from fleetsight.common.geometry import invert, quaternion_from_rotation
from fleetsight.pose.batched_refinement import BatchedRefiner
from fleetsight.pose.covariance import world_pose_covariance, world_pose_covariances
from fleetsight.pose.jacobian import (
    StackedProblems,
    UndistortedProblem,
    residuals_and_jacobian,
    residuals_and_jacobian_many,
)
from fleetsight.pose.pnp_ft import PnPFT
from fleetsight.pose.pnp_ft.ambiguity import resolve_ambiguities, resolve_ambiguity
from fleetsight.pose.pnp_ft.report import as_transform
from fleetsight.pose.refinement import PoseRefiner
from fleetsight.pose.settings import PnPFTSettings
from fleetsight.pose.solvers import CameraPose
from fleetsight.pose.solvers.base import reprojection_rmse, reprojection_rmse_many
from fleetsight.proto.messages import Pose, PoseFailure
from fleetsight.robots.mirror import mirror_index


def _mixed_frame(registry, camera, world_pose):
    """(detections, priors) of one frame with every kind of robot a frame can hold."""
    mirror = mirror_index(registry)
    clean = detection_for(camera, registry.by_class_id(0), world_pose(0.15, -0.1, 35.0), 0.5, 1)
    mirrored = detection_for(camera, registry.by_class_id(0), world_pose(-0.2, 0.1, 80.0), 0.5, 3)
    mirrored = with_keypoints(mirrored, np.asarray(mirrored.keypoints)[mirror[0]])
    wrong = detection_for(camera, registry.by_class_id(2), world_pose(0.1, 0.05, -40.0), 0.3, 6)
    rows = np.asarray(wrong.keypoints)
    rows[[20, 21], 1] += 20.0  # two confident keypoints on the wrong part: Huber's far side
    wrong = with_keypoints(wrong, rows)
    truth = world_pose(-0.1, 0.2, 60.0)
    turned = detection_for(camera, registry.by_class_id(1), world_pose(-0.1, 0.2, 240.0), 0.5, 4)
    hidden = detection_for(camera, registry.by_class_id(1), world_pose(0.25, 0.2, 10.0), 0.5, 7)
    rows = np.asarray(hidden.keypoints)
    rows[3:, 2] = 0.1  # three confident keypoints: too few for PnP, the floor solve's case
    hidden = with_keypoints(hidden, rows)
    tilted = detection_for(
        camera, registry.by_class_id(0), world_pose(0.0, 0.0, 10.0, roll_deg=30.0, z=0.05), 0.5, 5
    )
    unknown = clean.model_copy(update={"class_id": 99})
    short = with_keypoints(clean, np.asarray(clean.keypoints)[:20])
    detections = [clean, mirrored, wrong, turned, hidden, tilted, unknown, short]
    priors = [None, None, world_pose(0.1, 0.05, -40.0), truth, None, None, None, None]
    return detections, priors


def _assert_same(together, alone):
    assert len(together) == len(alone)
    for a, b in zip(together, alone, strict=True):
        assert type(a) is type(b)
        assert a.detection_index == b.detection_index
        if isinstance(a, PoseFailure):
            assert a.reason == b.reason
            continue
        assert a.flags == b.flags and a.keypoints_used == b.keypoints_used
        for frame in ("world", "camera"):
            x, y = getattr(a, frame), getattr(b, frame)
            np.testing.assert_allclose(x.translation_m, y.translation_m, atol=1e-8)
            np.testing.assert_allclose(x.rotation_xyzw, y.rotation_xyzw, atol=1e-8)
        np.testing.assert_allclose(a.reprojection_error_px, b.reprojection_error_px, atol=1e-6)
        scale = np.abs(np.asarray(b.covariance)).max()
        np.testing.assert_allclose(a.covariance, b.covariance, atol=1e-6 * scale)


def test_a_frame_solved_together_equals_each_robot_solved_alone(
    registry, camera, calibration, world_pose
):
    detections, priors = _mixed_frame(registry, camera, world_pose)
    batched, single = PnPFT(registry=registry), PnPFT(registry=registry)
    re_solved = []
    upright_alternative = batched._upright_alternative

    def spied(*arguments):
        re_solved.append(arguments[1].class_id)
        return upright_alternative(*arguments)

    batched._upright_alternative = spied  # type: ignore[method-assign]
    together = batched.estimate_frame(detections, calibration, priors)
    alone = [
        single.estimate(d, calibration, p, detection_index=i)
        for i, (d, p) in enumerate(zip(detections, priors, strict=True))
    ]
    _assert_same(together, alone)
    assert batched.failures == single.failures
    assert (batched.floor_solves, batched.unreliable) == (single.floor_solves, single.unreliable)
    # the frame holds what it was built to hold (so each path above was taken)
    assert {"unknown_class", "keypoint_count"} <= set(batched.failures)
    assert batched.unreliable == 1 and batched.floor_solves >= 1
    assert len(re_solved) >= 2  # the mirrored and the tilted robot were re-solved upright
    assert sum(isinstance(r, Pose) for r in together) >= 4


def test_no_robots_and_one_robot(registry, camera, calibration, world_pose):
    estimator = PnPFT(registry=registry)
    assert estimator.estimate_frame([], calibration) == []
    detection = detection_for(camera, registry.by_class_id(1), world_pose(0.1, 0.1, 5.0), 0.5, 2)
    (together,) = estimator.estimate_frame([detection], calibration)
    _assert_same([together], [PnPFT(registry=registry).estimate(detection, calibration)])
    assert isinstance(together, Pose)
    # two detections, one refused before PnP: the batched steps run on a batch of one
    unknown = detection.model_copy(update={"class_id": 99})
    pair = PnPFT(registry=registry).estimate_frame([unknown, detection], calibration)
    single = PnPFT(registry=registry)
    _assert_same(
        pair,
        [
            single.estimate(unknown, calibration),
            single.estimate(detection, calibration, detection_index=1),
        ],
    )


def test_a_frame_without_a_calibration_fails_every_detection(registry, camera, world_pose):
    detection = detection_for(camera, registry.by_class_id(1), world_pose(0.1, 0.1, 5.0))
    results = PnPFT(registry=registry).estimate_frame([detection, detection], None)
    assert [r.reason.split(":")[0] for r in results] == ["no_calibration"] * 2
    with pytest.raises(ValueError, match="2 priors for 1 detections"):
        PnPFT(registry=registry).estimate_frame([detection], None, [None, None])


@pytest.mark.parametrize(
    "settings", [{"ground_plane": {"enabled": False}}, {"robust_scale_px": None}]
)
def test_other_settings_give_the_one_by_one_results_too(
    registry, camera, calibration, world_pose, settings
):
    detections, priors = _mixed_frame(registry, camera, world_pose)
    chosen = PnPFTSettings.model_validate(settings)
    together = PnPFT(chosen, registry=registry).estimate_frame(detections, calibration, priors)
    single = PnPFT(chosen, registry=registry)
    alone = [
        single.estimate(d, calibration, p, detection_index=i)
        for i, (d, p) in enumerate(zip(detections, priors, strict=True))
    ]
    _assert_same(together, alone)


def _problems(registry, camera, calibration, world_pose):
    """Undistorted problems of robots of different keypoint counts, and their true poses."""
    estimator = PnPFT(registry=registry)
    truths = [world_pose(0.15, -0.1, 35.0), world_pose(-0.2, 0.1, 80.0), world_pose(0.1, 0, -40)]
    problems = []
    for index, (truth, count) in enumerate(zip(truths, (22, 9, 15), strict=True)):
        detection = detection_for(camera, registry.by_class_id(index), truth, 0.8, index)
        keypoints = estimator._read(detection, calibration)
        problems.append(UndistortedProblem.of(keypoints.problem.subset(np.arange(count))))
    return problems, truths


def test_the_stacked_jacobians_are_each_robots(registry, camera, calibration, world_pose):
    problems, truths = _problems(registry, camera, calibration, world_pose)
    camera_from_world = invert(np.asarray(camera.to_dict()["T_world_camera"]))
    stacked = StackedProblems.of(problems)
    poses = np.stack(truths)
    residuals, jacobians, depths = residuals_and_jacobian_many(
        poses, camera_from_world, stacked.object_points, stacked.normalised, stacked.focal
    )
    for index, problem in enumerate(problems):
        one, jacobian, depth = residuals_and_jacobian(poses[index], camera_from_world, problem)
        size = len(problem)
        np.testing.assert_allclose(residuals[index, :size], one, atol=1e-9)
        np.testing.assert_allclose(jacobians[index, :size].reshape(-1, 6), jacobian, atol=1e-9)
        np.testing.assert_allclose(depths[index, :size], depth, atol=1e-12)
        assert not stacked.mask[index, size:].any() and stacked.mask[index, :size].all()


def _counting_refiner(settings: PnPFTSettings) -> tuple[PoseRefiner, list[int]]:
    refiner = PoseRefiner(
        settings.keypoint_sigma_px, settings.ground_plane, settings.depth, settings.robust_scale_px
    )
    calls: list[int] = []
    system = refiner._system

    def counted(*arguments):
        calls[-1] += 1
        return system(*arguments)

    refiner._system = counted  # type: ignore[method-assign]
    return refiner, calls


def test_batched_levenberg_marquardt_takes_each_robots_steps(
    registry, camera, calibration, world_pose
):
    problems, truths = _problems(registry, camera, calibration, world_pose)
    world_from_camera = np.asarray(camera.to_dict()["T_world_camera"])
    # starts: at the truth, 3 cm and 8 degrees off, 10 cm and 30 degrees off, and behind the
    # camera (every step refused: the start comes back)
    starts = [truths[0], truths[1].copy(), truths[2].copy(), truths[0].copy()]
    starts[1][:3, 3] += (0.03, -0.02, 0.01)
    starts[1][:3, :3] = world_pose(0, 0, 8.0)[:3, :3] @ starts[1][:3, :3]
    starts[2][:3, 3] += (-0.1, 0.05, 0.0)
    starts[2][:3, :3] = world_pose(0, 0, 30.0, roll_deg=5.0)[:3, :3] @ starts[2][:3, :3]
    starts[3][:3, 3] = world_from_camera[:3, 3] + 2.0 * world_from_camera[:3, 2] * -1.0
    chosen = problems + [problems[0]]
    refiner, calls = _counting_refiner(PnPFTSettings())
    alone = []
    for start, problem in zip(starts, chosen, strict=True):
        calls.append(0)
        alone.append(refiner.refine(start, world_from_camera, problem, None))
    assert len(set(calls)) >= 3, calls  # the robots stop at different iterations
    together = BatchedRefiner(refiner).refine(np.stack(starts), world_from_camera, chosen)
    np.testing.assert_allclose(together, np.stack(alone), atol=1e-9)
    np.testing.assert_array_equal(together[3], starts[3])  # behind the camera: left as it was
    assert BatchedRefiner(refiner).refine(np.empty((0, 4, 4)), world_from_camera, []).shape == (
        0,
        4,
        4,
    )


def test_the_stacked_covariances_and_residuals_are_each_robots(
    registry, camera, calibration, world_pose
):
    estimator = PnPFT(registry=registry)
    world_from_camera = np.asarray(camera.to_dict()["T_world_camera"])
    problems, poses = [], []
    for index, count in enumerate((22, 7, 12)):
        truth = world_pose(0.1 * index, -0.05 * index, 20.0 * index)
        detection = detection_for(camera, registry.by_class_id(index), truth, 0.7, index)
        problems.append(estimator._read(detection, calibration).problem.subset(np.arange(count)))
        poses.append(truth)
    ground = PoseRefiner(1.0, PnPFTSettings().ground_plane, PnPFTSettings().depth)
    information = ground.ground_information()
    many = world_pose_covariances(
        np.stack(poses),
        world_from_camera,
        [UndistortedProblem.of(p) for p in problems],
        0.5,
        information,
    )
    camera_poses = [CameraPose.from_matrix(invert(world_from_camera) @ pose) for pose in poses]
    behind = CameraPose(camera_poses[0].rotation, camera_poses[0].translation * -1.0)
    matrices = np.stack([pose.matrix for pose in [*camera_poses, behind]])
    stacked = [*problems, problems[0]]
    count = max(len(p) for p in stacked)
    objects, pixels = np.zeros((4, count, 3)), np.zeros((4, count, 2))
    mask = np.zeros((4, count), dtype=bool)
    for index, problem in enumerate(stacked):
        objects[index, : len(problem)] = problem.object_points
        pixels[index, : len(problem)] = problem.image_points
        mask[index, : len(problem)] = True
    rmse = reprojection_rmse_many(
        matrices, objects, pixels, mask, problems[0].camera_matrix, problems[0].distortion
    )
    for index, (pose, problem) in enumerate(zip(poses, problems, strict=True)):
        one = world_pose_covariance(pose, world_from_camera, problem, 0.5, information)
        np.testing.assert_allclose(many[index], one, atol=1e-9 * np.abs(one).max())
        assert rmse[index] == pytest.approx(reprojection_rmse(camera_poses[index], problem), 1e-7)
    assert rmse[3] == np.inf == reprojection_rmse(behind, problems[0])


def test_the_ambiguity_verdicts_are_each_robots(registry, camera, calibration, world_pose):
    estimator = PnPFT(registry=registry)
    world_from_camera = np.asarray(camera.to_dict()["T_world_camera"])
    up = invert(world_from_camera)[:3, 2]
    poses, problems = [], []
    for index, (x, yaw) in enumerate(((0.0, 0.0), (0.3, 45.0), (-0.4, 120.0), (0.05, -30.0))):
        truth = world_pose(x, 0.1, yaw)
        detection = detection_for(camera, registry.by_class_id(index % 3), truth, 0.5, index)
        problems.append(estimator._read(detection, calibration).problem)
        poses.append(CameraPose.from_matrix(invert(world_from_camera) @ truth))
    settings = PnPFTSettings()
    for world_up in (up, None):
        many = resolve_ambiguities(poses, problems, settings, world_up)
        for (pose, flag), one, problem in zip(many, poses, problems, strict=True):
            expected, expected_flag = resolve_ambiguity(one, problem, settings, world_up)
            assert flag == expected_flag
            np.testing.assert_allclose(pose.matrix, expected.matrix, atol=1e-12)


def test_the_wire_quaternion_is_the_common_one():
    rng = np.random.default_rng(0)
    matrices = [np.diag([1.0, -1.0, -1.0]), np.diag([-1.0, 1.0, -1.0]), np.diag([-1.0, -1, 1])]
    for vector in rng.normal(size=(200, 3)) * 2.0:
        import cv2

        matrices.append(cv2.Rodrigues(vector.reshape(3, 1))[0])
    for rotation in [np.eye(3), *matrices]:
        matrix = np.eye(4)
        matrix[:3, :3] = rotation
        matrix[:3, 3] = (0.1, -0.2, 1.5)
        wire = as_transform(matrix)
        np.testing.assert_allclose(wire.rotation_xyzw, quaternion_from_rotation(rotation), 0, 1e-15)
        assert wire.translation_m == [0.1, -0.2, 1.5]
