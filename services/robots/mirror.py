"""Left and right in a mirror image: which keypoint each keypoint of a robot type becomes.

Every registry robot is mirror-symmetric about its forward axis (a unit test checks the keypoint
coordinates and the mesh), so a mirrored robot looks like the robot itself with its left and right
keypoints swapped; names say which is which (a `_left` / `_fl` / ... suffix and its twin). The
keypoint refiner reads mirrored crops with this index (flip test) and its training mirrors crops.
"""

from __future__ import annotations

import numpy as np

from .registry import RobotRegistry

_SIDE_PAIRS = (
    ("_fl", "_fr"),
    ("_rl", "_rr"),
    ("_left", "_right"),
    ("_front_left", "_front_right"),
    ("_rear_left", "_rear_right"),
)


def mirror_name(name: str) -> str:
    """The keypoint name `name` becomes in a mirror image (itself for a keypoint on the axis)."""
    for left, right in sorted(_SIDE_PAIRS, key=lambda pair: -len(pair[0])):  # longest suffix first
        if name.endswith(left):
            return name[: -len(left)] + right
        if name.endswith(right):
            return name[: -len(right)] + left
    return name


def mirror_index(registry: RobotRegistry) -> np.ndarray:
    """(C, K) int: per class, the keypoint each keypoint becomes in a mirror image."""
    indices = []
    for robot in registry.robot_types:
        names = robot.keypoint_names
        try:
            indices.append([names.index(mirror_name(n)) for n in names])
        except ValueError as error:
            raise ValueError(
                f"robot type {robot.name!r}: a keypoint's mirror twin is missing ({error})"
            ) from None
    return np.array(indices, dtype=np.int64)
