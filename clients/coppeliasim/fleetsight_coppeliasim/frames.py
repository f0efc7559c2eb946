"""FleetSight's world to CoppeliaSim's scene, and the pose list CoppeliaSim takes.

Conventions, both sides:

* FleetSight (the gateway's native convention): world right-handed, x forward/east, y left/north,
  z up, floor at z = 0, metres; a robot's body frame x forward, y left, z up (FLU); quaternions
  (x, y, z, w).
* CoppeliaSim: right-handed, z up, metres; ``sim.setObjectPose(handle, pose, relativeTo)`` takes
  ``pose = [x, y, z, qx, qy, qz, qw]`` (vector part first, like FleetSight, unlike Unity or
  Eigen's constructor order).

So the axes agree and no swap or unit change is needed: what remains is where FleetSight's world
sits in the scene (``WorldPlacement``: the pose of FleetSight's world origin in the scene, or in a
parent object's frame) and how each scene model is built (``body_rotation_xyzw``: the rotation from
the FleetSight body frame to the model's own frame, for a model whose forward axis is not +x).

    T_scene_model = T_scene_world * T_world_body * R_body_model
"""

from __future__ import annotations

import math
from collections.abc import Sequence

Quaternion = tuple[float, float, float, float]
"""(x, y, z, w), unit norm."""
Vector = tuple[float, float, float]


def normalised(q: Sequence[float]) -> Quaternion:
    x, y, z, w = (float(v) for v in q)
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if not math.isfinite(norm) or norm < 1e-9:
        raise ValueError(f"not a rotation quaternion: {list(q)}")
    return (x / norm, y / norm, z / norm, w / norm)


def multiply(a: Quaternion, b: Quaternion) -> Quaternion:
    """a * b (apply b, then a), both (x, y, z, w)."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    )


def rotate(q: Quaternion, v: Sequence[float]) -> Vector:
    """v turned by q."""
    x, y, z, _ = multiply(multiply(q, (float(v[0]), float(v[1]), float(v[2]), 0.0)), conjugate(q))
    return (x, y, z)


def conjugate(q: Quaternion) -> Quaternion:
    return (-q[0], -q[1], -q[2], q[3])


def scene_pose(
    world_position_m: Sequence[float],
    world_rotation_xyzw: Sequence[float],
    translation_m: Sequence[float],
    rotation_xyzw: Sequence[float],
    body_rotation_xyzw: Sequence[float] = (0.0, 0.0, 0.0, 1.0),
) -> list[float]:
    """CoppeliaSim's ``[x, y, z, qx, qy, qz, qw]`` of a model, relative to the frame FleetSight's
    world is placed in (world_position_m, world_rotation_xyzw: that placement; translation_m,
    rotation_xyzw: the robot in FleetSight's world; body_rotation_xyzw: body to model)."""
    placement = normalised(world_rotation_xyzw)
    turned = rotate(placement, translation_m)
    position = [p + float(o) for p, o in zip(turned, world_position_m, strict=True)]
    rotation = multiply(
        multiply(placement, normalised(rotation_xyzw)), normalised(body_rotation_xyzw)
    )
    if rotation[3] < 0:  # one of the two equal quaternions, w >= 0, so logs compare
        rotation = (-rotation[0], -rotation[1], -rotation[2], -rotation[3])
    return [*position, *rotation]
