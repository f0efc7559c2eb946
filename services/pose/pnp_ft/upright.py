"""Flipped and turned solves: the checks PnP-FT runs after the prior refinement (step 5).

Why such solves pass the ground-plane prior and the residual check (docs/pose.md, "Flipped and
turned solves"):

* the prior's tilt residuals are the up axis's x and y in the world, which vanish for an
  upside-down robot as much as for an upright one: a solve that starts upside down stays there;
* every registry robot is mirror-symmetric about its forward axis, so keypoints read with left and
  right swapped (a mirrored reading) are the robot rolled 180 degrees up to its small height, and
  fit it within a few pixels;
* keypoints read back to front (front and rear swapped as well) are the robot turned by 180
  degrees, upright: only the front cues (bumper, arm) and the track's last pose tell.

So an upright robot is required where the prior holds (tilt above `max_tilt_deg`: re-solved from
upright, and with left and right swapped; refused `not_upright` when neither is upright), and a
pose that turns or jumps away from its track's prior is published flagged `unreliable`.
"""

from __future__ import annotations

import math

import numpy as np

from fleetsight.common.geometry import planar_pose, wrap_angle

from ..settings import PnPFTSettings
from ..solvers import PnPProblem
from .keypoints import DetectedKeypoints


def tilt_deg(world_from_robot: np.ndarray) -> float:
    """Angle between the robot's up axis and the world's, degrees (180: upside down)."""
    return math.degrees(math.acos(min(1.0, max(-1.0, float(world_from_robot[2, 2])))))


def yaw_of(world_from_robot: np.ndarray) -> float:
    """Heading of the robot's forward axis projected on the floor, radians."""
    return math.atan2(float(world_from_robot[1, 0]), float(world_from_robot[0, 0]))


def upright(world_from_robot: np.ndarray) -> np.ndarray:
    """(4, 4) the same floor position and heading, level on the floor (z = 0)."""
    x, y = (float(v) for v in world_from_robot[:2, 3])
    return planar_pose(x, y, yaw_of(world_from_robot))


def mirrored(keypoints: DetectedKeypoints, mirror: np.ndarray) -> DetectedKeypoints:
    """The keypoints with left and right swapped: (K,) mirror[k] is the keypoint k becomes in a
    mirror image (robots/mirror.py)."""
    problem = keypoints.problem
    swapped = PnPProblem(
        problem.object_points,
        problem.image_points[mirror],
        problem.camera_matrix,
        problem.distortion,
    )
    return DetectedKeypoints(keypoints.robot, swapped, keypoints.response[mirror])


def disagrees_with_prior(
    world_from_robot: np.ndarray, prior_world: np.ndarray | None, settings: PnPFTSettings
) -> bool:
    """Does the pose turn by more than prior_max_turn_deg, or move by more than prior_max_jump_m
    on the floor, from the track's last (4, 4) T_world_robot?"""
    if prior_world is None:
        return False
    turn = abs(wrap_angle(yaw_of(world_from_robot) - yaw_of(prior_world)))
    jump = float(np.linalg.norm(world_from_robot[:2, 3] - prior_world[:2, 3]))
    return turn > math.radians(settings.prior_max_turn_deg) or jump > settings.prior_max_jump_m
