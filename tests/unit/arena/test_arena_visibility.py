"""Keypoint visibility on hand-built scenes, checked against geometry and the rendered depth."""

from __future__ import annotations

import numpy as np
import pytest

from fleetsight.arena.camera import Camera
from fleetsight.arena.render import Renderer
from fleetsight.arena.settings import RenderConfig
from fleetsight.arena.truth import OCCLUDED, OUTSIDE, VISIBLE, SceneRobot, compute_truth

TOP, BOTTOM = slice(0, 11), slice(11, 22)


@pytest.fixture(scope="module")
def camera():
    return Camera.from_preset(height=1.5, distortion=True)


@pytest.fixture(scope="module")
def depth_renderer(camera):
    config = RenderConfig.model_validate(
        {
            "depth": {"enabled": True, "noise": False, "holes": False},
            "effects": {"exposure_ms": [0, 0], "noise_sigma": [0, 0]},
        }
    )
    return Renderer(camera, config, seed=0)


def test_top_face_visible_bottom_face_hidden_by_own_body(camera, cube, place):
    truth = compute_truth(camera, [SceneRobot(1, cube, place(0.1, 0.05))])
    flags = truth.robots[0].visibility
    assert (flags[TOP] == VISIBLE).all()
    assert (flags[BOTTOM] == OCCLUDED).all()


def test_robot_under_another_is_occluded(camera, cube, place):
    lower, upper = SceneRobot(1, cube, place(0.0, 0.0)), SceneRobot(2, cube, place(0.0, 0.0, z=0.5))
    truth = compute_truth(camera, [lower, upper])
    assert (truth.robots[0].visibility[TOP] == OCCLUDED).all()
    assert (truth.robots[1].visibility[TOP] == VISIBLE).all()


def test_keypoint_behind_a_box(camera, cube, place):
    target = SceneRobot(1, cube, place(0.45, 0.0))
    top_centre = np.array([0.45, 0.0, 0.2])
    midpoint = (
        camera.centre_world + top_centre
    ) / 2.0  # a floating cube right on the line of sight
    blocker = SceneRobot(2, cube, place(midpoint[0], midpoint[1], z=midpoint[2] - 0.1))
    flags = compute_truth(camera, [target, blocker]).robots[0].visibility
    assert flags[10] == OCCLUDED  # top_10 is the top-face centre
    alone = compute_truth(camera, [target]).robots[0].visibility
    assert alone[10] == VISIBLE


def test_keypoints_outside_the_image(camera, cube, place):
    truth = compute_truth(
        camera, [SceneRobot(1, cube, place(0.66, 0.0))]
    )  # straddles the right border
    flags = truth.robots[0].visibility
    assert (flags == OUTSIDE).any() and (flags == VISIBLE).any()
    far = compute_truth(camera, [SceneRobot(1, cube, place(5.0, 0.0))]).robots[0]
    assert (far.visibility == OUTSIDE).all() and not far.in_view


def test_visibility_agrees_with_rendered_depth(camera, cube, depth_renderer, place):
    robots = [
        SceneRobot(1, cube, place(0.0, 0.0)),
        SceneRobot(2, cube, place(0.0, 0.0, z=0.5)),
        SceneRobot(3, cube, place(0.3, -0.2, yaw=0.7)),
    ]
    _, depth = depth_renderer.render(robots)
    truth = compute_truth(camera, robots)
    checked = 0
    for robot in truth.robots:
        for point, z, flag in zip(
            robot.keypoints_px, robot.keypoints_depth, robot.visibility, strict=True
        ):
            if flag == OUTSIDE:
                continue
            u, v = np.round(point).astype(int)
            window = depth[max(v - 1, 0) : v + 2, max(u - 1, 0) : u + 2]
            if flag == VISIBLE:
                assert np.abs(window - z).min() < 0.01
            else:
                assert window.max() < z - 0.01
            checked += 1
    assert checked >= 60


def test_registry_robots_show_mostly_top_keypoints_from_above(models, place):
    camera = Camera.from_preset(height=1.5)
    for model in models.values():
        flags = (
            compute_truth(camera, [SceneRobot(1, model, place(0.0, 0.0, yaw=0.3))])
            .robots[0]
            .visibility
        )
        assert (flags == VISIBLE).sum() >= 14, model.name
