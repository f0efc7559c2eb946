"""The pose stage's fast paths against the slow, obvious computations they replace: the analytic
Jacobian against central differences, the batched projection against cv2.projectPoints, the
floor hypotheses against the robot they came from, and RANSAC's shortcut and hypotheses."""

from __future__ import annotations

import numpy as np
import pytest

from fleetsight.common.geometry import invert, planar_pose
from fleetsight.pose.covariance import perturbed
from fleetsight.pose.floor_solve import upright_hypotheses
from fleetsight.pose.jacobian import UndistortedProblem, residuals_and_jacobian
from fleetsight.pose.solvers import CameraPose, PnPProblem, RansacSolver, make_solver
from fleetsight.pose.solvers.base import project, project_many

_K = np.array([[610.0, 0.0, 322.0], [0.0, 605.0, 238.0], [0.0, 0.0, 1.0]])
_DISTORTION = np.array([0.05, -0.1, 0.0008, -0.0005, 0.02])


def _camera_in_world() -> np.ndarray:
    """(4, 4) T_world_camera: 1.5 m up, looking down 40 degrees along +x (OpenCV axes)."""
    tilt = np.deg2rad(40.0)
    # Camera z (optical axis) forward and down, x to the right (-y world), y down the image.
    z_axis = np.array([np.cos(tilt), 0.0, -np.sin(tilt)])
    x_axis = np.array([0.0, -1.0, 0.0])
    y_axis = np.cross(z_axis, x_axis)
    pose = np.eye(4)
    pose[:3, :3] = np.column_stack([x_axis, y_axis, z_axis])
    pose[:3, 3] = [-1.2, 0.1, 1.5]
    return pose


def _problem(world_from_robot: np.ndarray, noise_px: float = 0.0, seed: int = 0) -> PnPProblem:
    rng = np.random.default_rng(seed)
    points = rng.uniform([-0.2, -0.15, 0.0], [0.2, 0.15, 0.25], size=(14, 3))
    camera = invert(_camera_in_world()) @ world_from_robot
    pose = CameraPose.from_matrix(camera)
    exact = PnPProblem(points, np.zeros((14, 2)), _K, _DISTORTION)
    pixels = project(pose, exact) + rng.normal(0.0, noise_px, size=(14, 2))
    return PnPProblem(points, pixels, _K, _DISTORTION)


def test_analytic_jacobian_matches_central_differences() -> None:
    truth = planar_pose(0.3, -0.2, 0.7)
    problem = UndistortedProblem.of(_problem(truth, noise_px=1.0))
    start = perturbed(truth, np.array([0.01, -0.02, 0.005, 0.02, -0.01, 0.03]))
    camera_from_world = invert(_camera_in_world())
    residuals, jacobian, depth = residuals_and_jacobian(start, camera_from_world, problem)
    step, columns = 1e-6, []
    for axis in range(6):
        delta = np.zeros(6)
        delta[axis] = step
        plus = residuals_and_jacobian(perturbed(start, delta), camera_from_world, problem)[0]
        minus = residuals_and_jacobian(perturbed(start, -delta), camera_from_world, problem)[0]
        columns.append((plus - minus).reshape(-1) / (2 * step))
    assert np.all(depth > 0) and residuals.shape == (14, 2)
    np.testing.assert_allclose(jacobian, np.column_stack(columns), rtol=1e-5, atol=1e-4)


def test_batched_projection_matches_opencv() -> None:
    problem = _problem(planar_pose(0.1, 0.2, -1.0))
    rng = np.random.default_rng(1)
    poses = [
        CameraPose.from_rvec(
            rng.normal(0, 0.3, 3), np.array([0.0, 0.0, 1.5]) + rng.normal(0, 0.1, 3)
        )
        for _ in range(5)
    ]
    pixels, depth = project_many(
        np.stack([p.rotation for p in poses]), np.stack([p.translation for p in poses]), problem
    )
    for index, pose in enumerate(poses):
        np.testing.assert_allclose(pixels[index], project(pose, problem), atol=1e-9)
        expected_depth = problem.object_points @ pose.rotation[2] + pose.translation[2]
        np.testing.assert_allclose(depth[index], expected_depth, atol=1e-12)


def test_upright_hypotheses_contain_the_level_robot() -> None:
    truth = planar_pose(0.25, -0.1, 2.2)
    rotations, translations = upright_hypotheses(_problem(truth), _camera_in_world())
    assert len(rotations) == 14 * 13 // 2
    poses = [CameraPose(r, t).matrix for r, t in zip(rotations, translations, strict=True)]
    world = _camera_in_world() @ np.array(poses)
    # Exact keypoints: every pair gives the true pose back.
    np.testing.assert_allclose(world, np.broadcast_to(truth, world.shape), atol=1e-9)


@pytest.mark.parametrize("with_hypotheses", [False, True])
def test_ransac_sets_outliers_aside_with_samples_or_hypotheses(with_hypotheses: bool) -> None:
    truth = planar_pose(-0.2, 0.15, 0.4)
    problem = _problem(truth, noise_px=0.3, seed=2)
    pixels = problem.image_points.copy()
    pixels[[1, 6, 9]] += [[35.0, -20.0], [-30.0, 25.0], [28.0, 31.0]]
    corrupted = PnPProblem(problem.object_points, pixels, _K, _DISTORTION)
    ransac = RansacSolver(make_solver("sqpnp"), threshold_px=4.0, iterations=60, seed=3)
    hypotheses = upright_hypotheses(corrupted, _camera_in_world()) if with_hypotheses else None
    best = ransac.solve(corrupted, None, hypotheses)[0]
    assert ransac.last_inliers is not None
    assert not ransac.last_inliers[[1, 6, 9]].any() and ransac.last_inliers.sum() == 11
    world = _camera_in_world() @ best.matrix
    assert np.linalg.norm(world[:3, 3] - truth[:3, 3]) < 0.01


def test_ransac_takes_the_fit_on_every_point_when_it_explains_them_all() -> None:
    problem = _problem(planar_pose(0.0, 0.0, 0.0), noise_px=0.3, seed=5)
    ransac = RansacSolver(make_solver("sqpnp"), threshold_px=4.0, iterations=60, seed=0)
    state = ransac._rng.bit_generator.state
    candidates = ransac.solve(problem)
    assert ransac.last_inliers is not None and ransac.last_inliers.all()
    assert ransac._rng.bit_generator.state == state  # no sample drawn
    whole = make_solver("sqpnp").solve(problem)[0]
    np.testing.assert_allclose(candidates[0].matrix, whole.matrix, atol=1e-12)


def test_the_final_solve_reuses_the_initial_one_only_where_it_would_repeat_it() -> None:
    from fleetsight.pose.pnp_ft.solve import InitialFit, PoseSolvers
    from fleetsight.pose.settings import PnPFTSettings

    problem = _problem(planar_pose(0.1, 0.05, 1.1), noise_px=0.5, seed=7)
    solvers = PoseSolvers(PnPFTSettings(), seed=0)
    response = np.full(len(problem), 0.9)
    fit = solvers.initial_fit(problem, response, _camera_in_world())
    everything = np.ones(len(problem), dtype=bool)
    assert fit.solved_on is not None and fit.solved_on.all()
    assert solvers.final(problem, fit.pose, everything, fit) is fit.pose
    fresh = solvers.final(problem, fit.pose)  # solved anew: the same pose
    np.testing.assert_allclose(fresh.matrix, fit.pose.matrix, atol=1e-9)
    fewer = everything.copy()
    fewer[3] = False
    subset = problem.subset(fewer)
    assert solvers.final(subset, fit.pose, fewer, fit) is not fit.pose
    set_aside = InitialFit(fit.pose, None)  # RANSAC set keypoints aside: solve again
    assert solvers.final(problem, fit.pose, everything, set_aside) is not fit.pose


def test_the_ambiguity_test_leaves_a_flip_the_ground_prior_refuses() -> None:
    from fleetsight.pose.pnp_ft.ambiguity import planar_flip, resolve_ambiguity
    from fleetsight.pose.settings import PnPFTSettings

    truth = planar_pose(0.2, 0.0, 0.3)
    problem = _problem(truth, noise_px=0.5, seed=8)
    pose = CameraPose.from_matrix(invert(_camera_in_world()) @ truth)
    world_up = invert(_camera_in_world())[:3, 2]
    flipped = planar_flip(pose, problem.object_points)
    assert flipped is not None and flipped.rotation[:, 2] @ world_up < np.cos(np.deg2rad(8.0))
    settings = PnPFTSettings()
    kept, ambiguous = resolve_ambiguity(pose, problem, settings, world_up)
    assert kept is pose and not ambiguous
    # Without the prior the flip is refined and compared: LM brings it back near the upright
    # truth, which it then fits better than the unrefined pose.
    best, _ = resolve_ambiguity(pose, problem, settings)
    assert best is not pose and best.rotation[:, 2] @ world_up > np.cos(np.deg2rad(2.0))


def test_the_refinement_ends_at_the_robust_cost_minimum() -> None:
    from fleetsight.pose.refinement import PoseRefiner
    from fleetsight.pose.settings import DepthSettings, GroundPlaneSettings

    truth = planar_pose(-0.1, 0.2, 2.0)
    problem = _problem(truth, noise_px=1.0, seed=9)
    pixels = problem.image_points.copy()
    pixels[[2, 5]] += [[9.0, -6.0], [-7.0, 8.0]]  # beyond the Huber scale: linear cost
    problem = PnPProblem(problem.object_points, pixels, _K, _DISTORTION)
    refiner = PoseRefiner(1.0, GroundPlaneSettings(), DepthSettings(), robust_scale_px=2.0)
    start = perturbed(truth, np.array([0.01, 0.01, 0.01, 0.02, -0.02, 0.05]))
    undistorted = UndistortedProblem.of(problem)
    camera_from_world = invert(_camera_in_world())
    refined = refiner.refine(start, _camera_in_world(), undistorted, None)
    cost = refiner._system(refined, camera_from_world, undistorted, None)[0]
    for axis in range(6):
        for sign in (-1.0, 1.0):
            delta = np.zeros(6)
            delta[axis] = sign * 1e-5
            moved = perturbed(refined, delta)
            assert refiner._system(moved, camera_from_world, undistorted, None)[0] >= cost - 1e-9
    gradient = refiner._system(refined, camera_from_world, undistorted, None)[1][1]
    assert np.max(np.abs(gradient)) < 1e-4
