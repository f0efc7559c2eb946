"""Motion: determinism, limits, formations, keyframes."""

from __future__ import annotations

import numpy as np
import pytest

from fleetsight.arena.motion import MotionSimulator, formation_offsets, resolve_contacts
from fleetsight.arena.motion import wrap_angle as motion_wrap
from fleetsight.arena.settings import FAST_ERRATIC_MOTION, MotionConfig

REGION = (-1.0, 1.0, -0.8, 0.8)


def simulate(config: MotionConfig, frames: int, seed: int = 0, drives=None, chunks: int = 1):
    drives = drives or ["mecanum"] * config.robots
    sim = MotionSimulator(
        config, np.zeros(config.robots, int), drives, REGION, 30.0, np.random.default_rng(seed)
    )
    for end in np.linspace(0, frames - 1, chunks + 1)[1:].astype(int):
        sim.advance_to(int(end))
    return sim.trajectory(frames)


@pytest.mark.parametrize("mode", ["formation", "random", "mixed"])
def test_same_seed_same_motion_whatever_the_chunking(mode):
    config = MotionConfig(mode=mode, robots=6)
    one, many = simulate(config, 200, seed=3), simulate(config, 200, seed=3, chunks=7)
    assert np.array_equal(one.poses, many.poses)
    assert not np.array_equal(one.poses, simulate(config, 200, seed=4).poses)


@pytest.mark.parametrize("count", [1, 20])
def test_robot_counts(count):
    trajectory = simulate(MotionConfig(mode="random", robots=count), 60)
    assert trajectory.poses.shape == (60, count, 3)
    assert list(trajectory.robot_ids) == list(range(1, count + 1))


def test_random_motion_respects_limits():
    config = MotionConfig(mode="random", robots=5, min_separation_m=0.0)
    trajectory = simulate(config, 600, seed=1)
    speed = np.linalg.norm(trajectory.velocities[:, :, :2], axis=2)
    accel = np.linalg.norm(np.diff(trajectory.velocities[:, :, :2], axis=0), axis=2) * 30.0
    assert speed.max() <= config.random.max_speed_mps * 1.5 + 1e-9
    assert accel.max() <= config.random.max_accel_mps2 + 1e-6
    assert (
        np.abs(trajectory.velocities[:, :, 2]).max()
        <= np.deg2rad(config.random.max_yaw_rate_dps) + 1e-6
    )
    stopped = speed < 1e-3
    assert stopped.any() and (~stopped).any()  # stop-and-go happens


def test_followers_hold_their_slots():
    config = MotionConfig(mode="formation", robots=5)
    trajectory = simulate(config, 300)
    slots = formation_offsets(config.formation.shape, 4, config.formation.spacing_m)
    leader = trajectory.poses[-1, 0]
    rotation = np.array(
        [[np.cos(leader[2]), -np.sin(leader[2])], [np.sin(leader[2]), np.cos(leader[2])]]
    )
    expected = leader[:2] + slots @ rotation.T
    assert np.linalg.norm(trajectory.poses[-1, 1:, :2] - expected, axis=1).max() < 0.1


def test_differential_drive_never_slides_sideways():
    trajectory = simulate(MotionConfig(mode="random", robots=3), 300, drives=["differential"] * 3)
    heading = np.stack(
        [np.cos(trajectory.poses[..., 2]), np.sin(trajectory.poses[..., 2])], axis=-1
    )
    sideways = np.abs(
        heading[..., 0] * trajectory.velocities[..., 1]
        - heading[..., 1] * trajectory.velocities[..., 0]
    )
    assert sideways.max() < 1e-9


def test_keyframes_make_a_low_frame_rate_copy():
    trajectory = simulate(MotionConfig(), 90)
    low = trajectory.keyframes(5)
    assert low.fps == 6.0 and len(low) == 18
    assert np.array_equal(low.poses[3], trajectory.poses[15]) and low.frame_indices[3] == 15
    assert trajectory.world_poses(0).shape == (5, 4, 4)


def test_contacts_are_resolved_by_hand():
    positions = np.array([[0.0, 0.0], [0.1, 0.0], [5.0, 5.0]])
    both = resolve_contacts(positions, 0.3, np.array([True, True, True]))
    np.testing.assert_allclose(both, [[-0.1, 0.0], [0.2, 0.0], [5.0, 5.0]], atol=1e-12)
    only_second = resolve_contacts(positions, 0.3, np.array([False, True, True]))
    np.testing.assert_allclose(only_second, [[0.0, 0.0], [0.3, 0.0], [5.0, 5.0]], atol=1e-12)


@pytest.mark.parametrize("seed", [2, 5])
def test_formation_robots_never_drive_through_each_other(seed):
    config = MotionConfig(
        mode="formation", robots=5, formation={"leader_path": "figure_eight", "path_scale": 0.5}
    )
    poses = simulate(config, 900, seed=seed).poses[:, :, :2]
    distance = np.linalg.norm(poses[:, :, None] - poses[:, None], axis=3) + np.eye(5) * 9
    assert distance.min() >= config.contact_distance_m - 0.01
    unsolid = simulate(config.model_copy(update={"contact_distance_m": 0.0}), 900, seed=seed).poses[
        :, :, :2
    ]
    distance = np.linalg.norm(unsolid[:, :, None] - unsolid[:, None], axis=3) + np.eye(5) * 9
    assert distance.min() < 0.2, (
        "the scene no longer needs the contact constraint: the test proves nothing"
    )


# The fast, erratic scenario (issue 13: `eval tracking --arena --scenario fast`), in the region the
# benchmark's camera (2 m up) sees.
FAST_REGION = (-0.885, 0.884, -0.623, 0.628)
FAST_SECONDS = 60


def simulate_fast(seed: int, config: MotionConfig = FAST_ERRATIC_MOTION):
    sim = MotionSimulator(
        config,
        np.zeros(config.robots, int),
        ["mecanum"] * config.robots,
        FAST_REGION,
        30.0,
        np.random.default_rng(seed),
    )
    return sim.trajectory(FAST_SECONDS * 30)


@pytest.mark.parametrize("seed", [0, 10100])
def test_fast_robots_reach_2_mps_and_3_radps_and_no_more(seed):
    trajectory = simulate_fast(seed)
    speed = np.linalg.norm(trajectory.velocities[:, :, :2], axis=2)
    turn = np.abs(trajectory.velocities[:, :, 2])
    assert 1.95 <= speed.max() <= 2.0 + 1e-9
    assert 2.95 <= turn.max() <= 3.0 + 1e-9
    assert (speed.max(axis=0) >= 1.9).all() and (turn.max(axis=0) >= 2.9).all()  # every robot
    # The stored yaw rate is what moves the heading (no turn hides between frames).
    step = np.abs(motion_wrap(np.diff(trajectory.poses[:, :, 2], axis=0))) * 30.0
    assert step.max() <= 3.0 + 1e-6


@pytest.mark.parametrize("seed", [0, 10100])
def test_every_fast_robot_stops_and_reverses(seed):
    velocity = simulate_fast(seed).velocities[:, :, :2]
    speed = np.linalg.norm(velocity, axis=2)
    # A stop: at rest (< 1 mm/s) for a third of a second running.
    rest = speed < 1e-3
    run = np.zeros(rest.shape[1], int)
    longest = np.zeros(rest.shape[1], int)
    for row in rest:
        run = np.where(row, run + 1, 0)
        longest = np.maximum(longest, run)
    assert (longest >= 10).all(), longest
    # A reversal: moving at > 0.5 m/s, and 2/3 s later at > 0.5 m/s the opposite way.
    lag = 20
    before, after = velocity[:-lag], velocity[lag:]
    cosine = (before * after).sum(axis=2) / np.maximum(speed[:-lag] * speed[lag:], 1e-9)
    reversed_ = (cosine < -0.9) & (speed[:-lag] > 0.5) & (speed[lag:] > 0.5)
    assert reversed_.any(axis=0).all(), reversed_.sum(axis=0)


@pytest.mark.parametrize("seed", [0, 10100])
def test_fast_robots_never_overlap(seed):
    poses = simulate_fast(seed).poses[:, :, :2]
    robots = poses.shape[1]
    distance = np.linalg.norm(poses[:, :, None] - poses[:, None], axis=3) + np.eye(robots) * 9
    assert distance.min() >= FAST_ERRATIC_MOTION.contact_distance_m - 0.01


def test_fast_motion_is_deterministic_per_seed_and_differs_between_seeds():
    one, again, other = simulate_fast(3), simulate_fast(3), simulate_fast(4)
    assert np.array_equal(one.poses, again.poses)
    assert np.array_equal(one.velocities, again.velocities)
    assert not np.array_equal(one.poses, other.poses)


def test_fast_motion_is_a_plain_config_whose_erratic_part_can_be_turned_off():
    # The scenario is plain settings (a MotionConfig that round-trips), and its mid-drive stops and
    # reversals are one of them: turned off, the motion changes but keeps its limits.
    calm = FAST_ERRATIC_MOTION.model_copy(
        update={
            "random": FAST_ERRATIC_MOTION.random.model_copy(update={"interrupt_rate_per_s": 0.0})
        }
    )
    assert MotionConfig(**FAST_ERRATIC_MOTION.model_dump()) == FAST_ERRATIC_MOTION
    assert FAST_ERRATIC_MOTION.random.max_speed_mps == 2.0
    assert np.deg2rad(FAST_ERRATIC_MOTION.random.max_yaw_rate_dps) == pytest.approx(3.0)
    calm_speed = np.linalg.norm(simulate_fast(0, calm).velocities[:, :, :2], axis=2)
    assert calm_speed.max() <= 2.0 + 1e-9
    assert not np.array_equal(
        calm_speed, np.linalg.norm(simulate_fast(0).velocities[:, :, :2], axis=2)
    )


# The crowded scenario (issue 14: `eval tracking --arena --scenario crowded`): 20 robots under a
# camera 2.5 m up, in the region that camera sees.
def simulate_crowded(seed: int, seconds: float = 20):
    from fleetsight.arena.scene import Arena
    from fleetsight.arena.settings import CROWDED_MOTION

    arena = Arena.from_config(
        {"seed": seed, "camera": {"height_m": 2.5}, "motion": CROWDED_MOTION.model_dump()}
    )
    return arena, arena.trajectory(int(seconds * 30))


@pytest.mark.parametrize("seed", [0, 10100])
def test_crowded_robots_are_fast_solid_and_come_and_go(seed):
    from fleetsight.arena.scene import floor_view_region
    from fleetsight.arena.settings import CROWDED_MOTION

    arena, trajectory = simulate_crowded(seed)
    xy = trajectory.poses[:, :, :2]
    speed = np.linalg.norm(trajectory.velocities[:, :, :2], axis=2)
    assert xy.shape[1] == 20
    assert 1.45 <= speed.max() <= 1.5 + 1e-9
    distance = np.linalg.norm(xy[:, :, None] - xy[:, None], axis=3) + np.eye(20) * 9
    assert distance.min() >= CROWDED_MOTION.contact_distance_m - 0.02
    # Close passes: pairs within 0.45 m of each other while closing in at over 0.5 m/s.
    closing = -np.diff(distance, axis=0) * 30
    assert ((distance[1:] < 0.45) & (closing > 0.5)).sum() > 100
    # Exits and returns: a robot whose centre is 0.2 m beyond the image's floor is out of it.
    x0, x1, y0, y1 = floor_view_region(arena.camera)
    out = (xy[..., 0] < x0 - 0.2) | (xy[..., 0] > x1 + 0.2) | (xy[..., 1] < y0 - 0.2)
    out |= xy[..., 1] > y1 + 0.2
    exits = out[1:] & ~out[:-1]
    returns = ~out[1:] & out[:-1]
    assert exits.sum() >= 3 and returns.sum() >= 3, (exits.sum(), returns.sum())
    assert out.mean() < 0.1  # most robots are in view most of the time
