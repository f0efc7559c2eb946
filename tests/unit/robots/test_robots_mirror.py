"""Left and right in a mirror image: the index the refiner's flip test and training read by."""

from __future__ import annotations

import numpy as np

from fleetsight.robots.mirror import mirror_index, mirror_name
from fleetsight.robots.registry import load_registry

REGISTRY = load_registry()


def test_every_registry_robot_is_mirror_symmetric_under_the_flip_index():
    flips = mirror_index(REGISTRY)
    assert len(flips) == len(REGISTRY.robot_types)
    for robot, flip in zip(REGISTRY.robot_types, flips, strict=True):
        xyz = np.array([k.xyz for k in robot.keypoints])
        assert np.allclose(xyz[flip], xyz * [1, -1, 1], atol=1e-9), robot.name
        assert (flip[flip] == np.arange(22)).all()
        mirrored = sorted(
            (p.material, round(p.xyz[0], 4), round(-p.xyz[1], 4), round(p.xyz[2], 4))
            for p in robot.primitives
        )
        original = sorted(
            (p.material, round(p.xyz[0], 4), round(p.xyz[1], 4), round(p.xyz[2], 4))
            for p in robot.primitives
        )
        assert mirrored == original, f"{robot.name}: its mesh is not mirror-symmetric"
    assert (
        mirror_name("plate_rear_left") == "plate_rear_right"
        and mirror_name("rear_marker") == "rear_marker"
    )
