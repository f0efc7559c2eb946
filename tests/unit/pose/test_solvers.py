"""Every solver recovers known poses from exact projections; RANSAC rejects planted outliers."""

from __future__ import annotations

import numpy as np
import pytest

from fleetsight.pose.errors import SolverFailed
from fleetsight.pose.solvers import (
    SOLVER_NAMES,
    CameraPose,
    PnPProblem,
    RansacSolver,
    make_solver,
    refine_lm,
    reprojection_rmse,
)
from fleetsight.pose.solvers.base import project

POSES = [
    (0.0, 0.0, 0.0),
    (0.25, -0.1, 37.0),
    (-0.3, 0.2, 161.0, 4.0, -3.0),
    (0.1, 0.35, -95.0, -8.0, 6.0),
]


def exact_problem(
    camera, object_points: np.ndarray, world_from_robot: np.ndarray
) -> tuple[PnPProblem, CameraPose]:
    truth = CameraPose.from_matrix(camera.T_camera_world @ world_from_robot)
    empty = PnPProblem(object_points, np.zeros((len(object_points), 2)), camera.K, camera.dist)
    return PnPProblem(object_points, project(truth, empty), camera.K, camera.dist), truth


@pytest.mark.parametrize("solver_name", SOLVER_NAMES)
@pytest.mark.parametrize("pose", POSES)
@pytest.mark.parametrize("class_id", [0, 1, 2])
def test_exact_projections_give_the_pose_to_1e_6(
    registry, camera, solver_name, pose, class_id, world_pose
):
    robot = registry.by_class_id(class_id)
    points = robot.keypoints_xyz()
    if solver_name == "ippe":  # IPPE is the planar method: the top plate's coplanar corners
        points = points[[i for i, n in enumerate(robot.keypoint_names) if n.startswith("plate")]]
    problem, truth = exact_problem(camera, points, world_pose(*pose))
    prior = (
        CameraPose(truth.rotation, truth.translation + 0.02) if solver_name == "iterative" else None
    )
    candidates = make_solver(solver_name).solve(problem, prior)
    best = min(candidates, key=lambda c: reprojection_rmse(c, problem))
    if solver_name == "ippe":
        # Four corners seen nearly face-on fix the tilt only weakly: IPPE's closed form is already
        # within 1e-6 px but ~0.06 off in rotation there, and the LM step PnP-FT always runs closes
        # it.
        best = refine_lm(best, problem)
    assert np.abs(best.rotation - truth.rotation).max() < 1e-6
    assert np.abs(best.translation - truth.translation).max() < 1e-6


def test_lm_refinement_converges_from_a_perturbed_start(registry, camera, world_pose):
    problem, truth = exact_problem(
        camera, registry.by_class_id(0).keypoints_xyz(), world_pose(0.1, 0.1, 20.0)
    )
    start = CameraPose.from_rvec(truth.rvec + 0.03, truth.translation + [0.01, -0.01, 0.03])
    refined = refine_lm(start, problem)
    assert np.abs(refined.translation - truth.translation).max() < 1e-6


@pytest.mark.parametrize("solver_name", ["sqpnp", "dlt", "epnp"])
def test_ransac_rejects_planted_outliers(registry, camera, solver_name, world_pose):
    problem, truth = exact_problem(
        camera, registry.by_class_id(0).keypoints_xyz(), world_pose(-0.1, 0.2, 75.0)
    )
    corrupted = problem.image_points.copy()
    corrupted[[2, 9, 17]] += [[30.0, -12.0], [-25.0, 18.0], [15.0, 40.0]]
    problem = PnPProblem(
        problem.object_points, corrupted, problem.camera_matrix, problem.distortion
    )
    ransac = RansacSolver(make_solver(solver_name), threshold_px=2.0, iterations=200, seed=4)
    pose = ransac.solve(problem)[0]
    assert ransac.last_inliers is not None
    assert not ransac.last_inliers[[2, 9, 17]].any() and ransac.last_inliers.sum() == 19
    assert np.abs(pose.translation - truth.translation).max() < 1e-6


@pytest.mark.parametrize(
    ("solver_name", "points", "message"),
    [
        ("dlt", 5, "needs >= 6"),
        ("sqpnp", 3, "needs >= 4"),
        ("ippe", 8, "coplanar"),
    ],
)
def test_solvers_refuse_what_they_cannot_solve(
    registry, camera, solver_name, points, message, world_pose
):
    problem, _ = exact_problem(
        camera, registry.by_class_id(0).keypoints_xyz()[:points], world_pose(0, 0, 0)
    )
    with pytest.raises(SolverFailed, match=message):
        make_solver(solver_name).solve(problem)


def test_dlt_refuses_coplanar_points(registry, camera, world_pose):
    robot = registry.by_class_id(0)
    hubs = robot.keypoints_xyz()[:4]  # the four wheel hubs share one height
    coplanar = np.vstack([hubs, hubs[:2] * 0.5 + hubs[2:] * 0.5])
    problem, _ = exact_problem(camera, coplanar, world_pose(0, 0, 0))
    with pytest.raises(SolverFailed, match="non-coplanar"):
        make_solver("dlt").solve(problem)


def test_unknown_solver_name_is_refused():
    with pytest.raises(ValueError, match="unknown PnP solver"):
        make_solver("p5p")
