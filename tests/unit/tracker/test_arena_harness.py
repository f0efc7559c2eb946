"""The arena harness's tracking glue (eval tracking --arena): floor trackers on poses, the cache.

The poses here are made from the simulator's truth plus noise (no pixels: the real chain is
measured by the benchmark, not here); what is tested is what the harness does with them.
"""

from __future__ import annotations

import numpy as np
import pytest

from fleetsight.arena.export import mot_lines
from fleetsight.arena.scene import Arena
from fleetsight.arena.settings import CROWDED_MOTION, ArenaConfig
from fleetsight.common.errors import ConfigError
from fleetsight.common.geometry import quaternion_from_yaw
from fleetsight.proto.messages import Pose, Transform
from fleetsight.tracker.evaluation.arena import (
    arena_config,
    evaluate_world_gap,
    world_tracker_factory,
)
from fleetsight.tracker.evaluation.mot import MotSequence
from fleetsight.tracker.evaluation.perception import (
    PerceivedFrame,
    PerceivedSequence,
    _read,
    _write,
    box_projector,
    cache_key,
)
from fleetsight.tracker.evaluation.settings import DeepSortBenchmarkSettings

FRAMES = 60
NOISE_M = 0.01


def noisy_poses(truth, rng: np.random.Generator) -> list[Pose]:
    """One pose per robot in view: its floor position plus NOISE_M, with that as covariance."""
    poses = []
    for index, robot in enumerate(truth.in_view()):
        x, y = robot.T_world_robot[:2, 3] + rng.normal(0.0, NOISE_M, 2)
        yaw = float(np.arctan2(robot.T_world_robot[1, 0], robot.T_world_robot[0, 0]))
        covariance = np.diag([NOISE_M**2, NOISE_M**2, 1e-4, 1e-3, 1e-3, 1e-3]).tolist()
        at = Transform(translation_m=[x, y, 0.0], rotation_xyzw=quaternion_from_yaw(yaw))
        poses.append(
            Pose(
                detection_index=index,
                class_id=robot.class_id,
                class_name=robot.class_name,
                score=0.9,
                camera=at,
                world=at,
                covariance=covariance,
            )
        )
    return poses


@pytest.fixture(scope="module")
def crowded() -> PerceivedSequence:
    """FRAMES frames of the crowded scenario (a training seed), poses from truth plus noise."""
    arena = Arena.from_config(arena_config(7, "crowded"))
    rng = np.random.default_rng(0)
    gt, frames = [], []
    for index in range(FRAMES):
        truth = arena.truth(index)
        gt += [[float(v) for v in line.split(",")] for line in mot_lines(truth, index + 1)]
        frames.append(PerceivedFrame(np.zeros((0, 4)), np.zeros(0), noisy_poses(truth, rng)))
    sequence = MotSequence(
        "arena-7", arena.fps, FRAMES, arena.camera.width, arena.camera.height,
        np.array(gt).reshape(-1, 9), np.zeros((0, 7)),
    )  # fmt: skip
    return PerceivedSequence(sequence, frames, box_projector(arena))


def test_crowded_config_is_20_robots_under_a_camera_at_2_5_m():
    config = ArenaConfig(**arena_config(10100, "crowded"))
    assert config.camera.height_m == 2.5 and config.motion == CROWDED_MOTION
    assert config.motion.robots == 20 and config.motion.random.max_speed_mps == 1.5
    assert ArenaConfig(**arena_config(10100)).camera.height_m == 2.0  # default unchanged


@pytest.mark.parametrize("tracker", ["deepsort", "glomot"])
@pytest.mark.parametrize("gap", [1, 5])
def test_floor_trackers_hold_the_crowd_on_good_poses(crowded, tracker, gap):
    make = world_tracker_factory(tracker, DeepSortBenchmarkSettings())
    metrics = evaluate_world_gap([crowded], gap, make).metrics
    # 1 cm pose noise at 30 / 6 fps: both must keep nearly every robot and its ID; a harness that
    # dropped the tracks, mis-timed the frames or projected the boxes wrongly scores far lower.
    assert metrics["IDF1"] > 90, metrics
    assert metrics["MOTA"] > 85, metrics


def test_a_tracker_that_is_not_a_floor_tracker_is_refused():
    with pytest.raises(ValueError, match="does not track on the floor"):
        world_tracker_factory("sort", DeepSortBenchmarkSettings())


def test_the_cache_gives_back_what_was_perceived(crowded, tmp_path):
    path = tmp_path / "seq.npz"
    _write(path, crowded.sequence, crowded.frames)
    sequence, frames = _read(path)
    assert np.array_equal(sequence.gt, crowded.sequence.gt)
    assert (sequence.name, sequence.length, sequence.frame_rate) == ("arena-7", FRAMES, 30.0)
    assert [f.poses for f in frames] == [f.poses for f in crowded.frames]
    assert not list(tmp_path.glob("*.partial.npz"))
    path.write_bytes(b"not a cache file")
    with pytest.raises(ConfigError, match="unreadable"):
        _read(path)


def test_the_cache_key_changes_with_the_scene_and_the_frames():
    config = arena_config(10100, "crowded")
    key = cache_key(config, 300, None)
    assert key == cache_key(arena_config(10100, "crowded"), 300, None)
    assert key != cache_key(config, 301, None)
    assert key != cache_key(arena_config(10101, "crowded"), 300, None)
    assert key != cache_key(arena_config(10100, "fast"), 300, None)


def test_the_floor_heading_gate_prunes_a_turned_robot_unless_its_yaw_is_unreliable():
    from fleetsight.tracker.deepsort.observation import Observation
    from fleetsight.tracker.glomot.settings import GlomotSettings
    from fleetsight.tracker.glomot.tracker import GlomotTracker

    def pose(yaw: float, flags: list[str]) -> Observation:
        at = Transform(translation_m=[0.0, 0.0, 0.0], rotation_xyzw=quaternion_from_yaw(yaw))
        covariance = np.diag([1e-4, 1e-4, 1e-4, 1e-3, 1e-3, 1e-3]).tolist()
        return Observation.from_pose(
            Pose(detection_index=0, class_id=0, class_name="r", score=0.9, camera=at, world=at,
                 covariance=covariance, flags=flags)
        )  # fmt: skip

    tracker = GlomotTracker(GlomotSettings(state_space="world"))
    tracker.step(0, 0.0, [pose(0.0, [])])
    # At the same spot: the same heading scores, a robot facing the other way is pruned (score
    # 0), a pose read back to front (flagged unreliable) is not.
    same, turned, flipped = (
        tracker.scores([pose(yaw, flags)])[0, 0]
        for yaw, flags in ((0.1, []), (3.0, []), (3.0, ["unreliable"]))
    )
    assert same > 0.2 and turned == 0.0 and flipped > 0.2
    ungated = GlomotTracker(GlomotSettings(state_space="world", world={"heading_gate_deg": None}))
    ungated.step(0, 0.0, [pose(0.0, [])])
    assert ungated.scores([pose(3.0, [])])[0, 0] > 0.0
