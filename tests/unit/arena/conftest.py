"""Shared fixtures for the arena and robot-registry tests."""

from __future__ import annotations

import numpy as np
import pytest

from fleetsight.arena.models import build_robot_models
from fleetsight.robots import load_registry


@pytest.fixture(scope="session")
def registry():
    return load_registry()


@pytest.fixture(scope="session")
def models(registry):
    return build_robot_models(registry)


@pytest.fixture(scope="session")
def cube():
    """A cube robot model (0.2 m): keypoints 0-10 on its top face (10 = centre), 11-21 on its
    bottom."""
    return build_robot_models(_box_robot_registry())["cube"]


@pytest.fixture(scope="session")
def place():
    """pose(x, y, z=0, yaw=0) -> 4x4 T_world_robot."""
    return _pose


def _box_robot_registry(height: float = 0.2):
    """A test-only registry: one cube robot, 11 keypoints on its top face, 11 on its bottom."""
    from fleetsight.robots.registry import RobotRegistry

    grid = [(x, y) for x in (-0.08, -0.04, 0.0, 0.04, 0.08) for y in (-0.06, 0.06)] + [(0.0, 0.0)]
    top = [{"name": f"top_{k}", "xyz": [x, y, height]} for k, (x, y) in enumerate(grid)]
    bottom = [{"name": f"bottom_{k}", "xyz": [x, y, 0.0]} for k, (x, y) in enumerate(grid)]
    names = [k["name"] for k in top + bottom]
    return RobotRegistry.model_validate(
        {
            "materials": {"grey": [128, 128, 128]},
            "robots": [
                {
                    "class_id": 0,
                    "name": "cube",
                    "drive": "omni",
                    "primitives": [
                        {
                            "name": "body",
                            "shape": "box",
                            "size": [0.2, 0.2, height],
                            "xyz": [0.0, 0.0, height / 2],
                            "material": "grey",
                        }
                    ],
                    "keypoints": top + bottom,
                    "skeleton": [[names[k], names[(k + 1) % 22]] for k in range(22)],
                }
            ],
        }
    )


def _pose(x: float, y: float, z: float = 0.0, yaw: float = 0.0) -> np.ndarray:
    matrix = np.eye(4)
    matrix[:2, :2] = [[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]]
    matrix[:3, 3] = (x, y, z)
    return matrix
