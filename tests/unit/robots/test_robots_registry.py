"""The robot registry: every entry loads, 22 unique keypoints, a sound skeleton, renderable
meshes."""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from pydantic import ValidationError

from fleetsight.robots import DEFAULT_REGISTRY_PATH, NUM_KEYPOINTS, RobotRegistry, load_registry
from fleetsight.robots.mesh import build_robot_mesh, distance_to_surface


def test_at_least_three_look_alike_types_with_contiguous_ids(registry):
    assert len(registry) >= 3
    assert [r.class_id for r in registry.robot_types] == list(range(len(registry)))
    assert registry.by_class_id(0).name == "mecanum_arm"
    assert registry.by_name("mecanum_standard").class_id == 1
    assert registry.by_class_id(2).drive in {"omni", "differential"}
    materials = [{p.material for p in r.primitives} for r in registry.robot_types]
    assert set.intersection(*materials) >= {
        "chassis",
        "plate",
        "wheel",
        "bumper",
    }  # one colour scheme


def test_unknown_lookups_raise_key_error(registry):
    with pytest.raises(KeyError):
        registry.by_name("nope")
    with pytest.raises(KeyError):
        registry.by_class_id(99)


@pytest.mark.parametrize("class_id", [0, 1, 2])
def test_keypoints_are_22_unique_and_distinct(registry, class_id):
    robot = registry.by_class_id(class_id)
    assert len(set(robot.keypoint_names)) == NUM_KEYPOINTS
    points = robot.keypoints_xyz()
    assert points.shape == (NUM_KEYPOINTS, 3)
    gaps = np.linalg.norm(points[:, None] - points[None], axis=2) + np.eye(NUM_KEYPOINTS)
    assert gaps.min() > 0.02  # metres: distinct enough to label and to solve PnP with


@pytest.mark.parametrize("class_id", [0, 1, 2])
def test_skeleton_refers_to_keypoints_and_gives_two_neighbours_each(registry, class_id):
    robot = registry.by_class_id(class_id)
    names = set(robot.keypoint_names)
    assert all(a in names and b in names for a, b in robot.edges)
    degree = np.bincount(robot.skeleton_indices().ravel(), minlength=NUM_KEYPOINTS)
    assert degree.min() >= 2


@pytest.mark.parametrize("class_id", [0, 1, 2])
def test_keypoints_lie_on_the_mesh_surface(registry, class_id):
    robot = registry.by_class_id(class_id)
    mesh = build_robot_mesh(robot, registry)
    points = robot.keypoints_xyz()
    distance = np.min([distance_to_surface(part, points) for part in mesh.parts], axis=0)
    assert distance.max() < 1e-3, dict(zip(robot.keypoint_names, distance.round(4), strict=True))


@pytest.mark.parametrize("class_id", [0, 1, 2])
def test_front_differs_from_back(registry, class_id):
    """Mirroring front to back must not map the keypoint set onto itself (yaw is unambiguous)."""
    points = registry.by_class_id(class_id).keypoints_xyz()
    mirrored = points * np.array([-1.0, 1.0, 1.0])
    nearest = np.linalg.norm(mirrored[:, None] - points[None], axis=2).min(axis=1)
    assert nearest.max() > 0.03


def test_default_path_is_packaged_file():
    assert load_registry().model_dump() == load_registry(DEFAULT_REGISTRY_PATH).model_dump()


def _raw():
    return yaml.safe_load(DEFAULT_REGISTRY_PATH.read_text())


@pytest.mark.parametrize(
    "breakage", ["extra_key", "21_keypoints", "unknown_edge", "bad_material", "duplicate_id"]
)
def test_invalid_entries_are_rejected(breakage):
    data = _raw()
    robot = data["robots"][1]
    if breakage == "extra_key":
        robot["colour"] = "red"
    elif breakage == "21_keypoints":
        robot["keypoints"].pop()
    elif breakage == "unknown_edge":
        robot["extra_skeleton"].append(["front_marker", "nowhere"])
    elif breakage == "bad_material":
        robot["primitives"][0]["material"] = "unobtainium"
    else:
        robot["class_id"] = 0
    with pytest.raises(ValidationError):
        RobotRegistry.model_validate(data)
