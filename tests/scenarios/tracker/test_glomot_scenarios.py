"""GLoMOT with its shipped weights, keyframe by keyframe: re-identification from the node buffer
pool after a gap, the pool's age limit, IDs per instance, the shipped weights against an
untrained model, bad frames, save and restore, and world-space poses."""

from __future__ import annotations

import json

import numpy as np
import pytest
from deepsort_builders import robot

from fleetsight.tracker.deepsort.observation import Observation
from fleetsight.tracker.evaluation.harness import track_sequence
from fleetsight.tracker.evaluation.mot import MotSequence, apply_protocol
from fleetsight.tracker.evaluation.scoring import score
from fleetsight.tracker.glomot.network import GlomotWeightsError, load_weights, random_model
from fleetsight.tracker.glomot.settings import GlomotSettings
from fleetsight.tracker.glomot.state import GlomotStateError, state_from_dict, state_to_dict
from fleetsight.tracker.glomot.tracker import GlomotTracker

FPS = 5.0


@pytest.fixture(scope="module")
def shipped():
    return load_weights()


def box(cx: float, cy: float, width: float = 40.0, height: float = 100.0) -> Observation:
    return Observation.from_box_xyxy(
        [cx - width / 2, cy - height / 2, cx + width / 2, cy + height / 2], score=0.9
    )


def walkers(frame: int) -> dict[str, tuple[float, float]]:
    """Three pedestrians 100 px tall walking apart at 5 fps (about a height per second)."""
    t = frame / FPS
    return {"a": (100 + 80 * t, 300), "b": (400, 200 + 60 * t), "c": (700 - 90 * t, 420)}


def run(tracker: GlomotTracker, frames: range, hidden=(), hidden_frames=()) -> list[dict]:
    """Step the walkers; returns per frame {name: track id} of the confirmed tracks matched."""
    out = []
    for frame in frames:
        names = [n for n in walkers(frame) if not (n in hidden and frame in hidden_frames)]
        observations = [box(*walkers(frame)[n]) for n in names]
        tracker.step(frame, frame / FPS, observations, image_height=720.0)
        seen = {}
        for name, observation in zip(names, observations, strict=True):
            for track in tracker.tracks:
                if (
                    track.time_since_update == 0
                    and track.confirmed
                    and np.allclose(track.box_xyxy, observation.box_xyxy)
                ):
                    seen[name] = track.track_id
        out.append(seen)
    return out


def test_a_walker_hidden_for_a_second_returns_from_the_pool_with_its_id(shipped):
    tracker = GlomotTracker(GlomotSettings(), model=shipped)
    seen = run(tracker, range(0, 16), hidden={"b"}, hidden_frames=range(5, 10))
    before, after = seen[4], seen[12]
    assert before.keys() == {"a", "b", "c"} and after.keys() == {"a", "b", "c"}
    assert before == after
    # While hidden, b waited in the pool as a lost track.
    tracker = GlomotTracker(GlomotSettings(), model=shipped)
    run(tracker, range(0, 8), hidden={"b"}, hidden_frames=range(5, 10))
    assert [t.track_id for t in tracker.pool.nodes] == [before["b"]]
    assert {t.track_id: t.state for t in tracker.step(8, 8 / FPS, [], 720.0).tracks}[
        before["b"]
    ] == "lost"


def test_a_walker_hidden_past_max_age_leaves_the_pool_and_returns_as_a_new_track(shipped):
    tracker = GlomotTracker(GlomotSettings(max_age_s=0.5), model=shipped)
    seen = run(tracker, range(0, 16), hidden={"b"}, hidden_frames=range(5, 10))
    assert seen[4]["a"] == seen[14]["a"]
    assert seen[14]["b"] != seen[4]["b"]
    assert not any(t.track_id == seen[4]["b"] for t in tracker.tracks)


def test_a_new_track_is_confirmed_after_n_init_hits_and_a_one_frame_ghost_never(shipped):
    tracker = GlomotTracker(GlomotSettings(n_init=2), model=shipped)
    result = tracker.step(0, 0.0, [box(100, 300), box(600, 600)], image_height=720.0)
    assert {t.state for t in result.tracks} == {"tentative"}
    result = tracker.step(1, 0.2, [box(116, 300)], image_height=720.0)
    assert [(t.state, t.hits) for t in result.tracks] == [("confirmed", 2)]


def test_ids_belong_to_the_instance(shipped):
    first = GlomotTracker(GlomotSettings(), model=shipped)
    second = GlomotTracker(GlomotSettings(), model=shipped)
    assert first.step(0, 0.0, [box(100, 100)]).tracks[0].track_id == 1
    assert second.step(0, 0.0, [box(300, 300)]).tracks[0].track_id == 1


def _walk_sequence(frames: int = 120, walkers: int = 8) -> MotSequence:
    """Pedestrians on crossing straight lines at 25 fps in a 960x540 image, 10 % missed."""
    rng = np.random.default_rng(7)
    start = rng.uniform([100, 200], [860, 440], (walkers, 2))
    velocity = rng.normal(0, 2.5, (walkers, 2))
    gt, det = [], []
    for f in range(1, frames + 1):
        for k in range(walkers):
            x, y = start[k] + velocity[k] * f
            gt.append([f, k + 1, x - 20, y - 50, 40, 100, 1, 1, 1.0])
            if rng.uniform() > 0.1:
                jx, jy = rng.normal(0, 2, 2)
                det.append([f, -1, x - 20 + jx, y - 50 + jy, 40, 100, 0.9])
    return MotSequence("WALK", 25.0, frames, 960, 540, np.array(gt), np.array(det))


def _hota(model, gap: int) -> float:
    from fleetsight.tracker.evaluation.box_trackers import GlomotBoxes
    from fleetsight.tracker.evaluation.settings import DeepSortBenchmarkSettings

    sequence = apply_protocol(_walk_sequence(), "all", gap)
    boxes = GlomotBoxes(sequence.frame_rate, DeepSortBenchmarkSettings())
    boxes._tracker.model = model
    boxes.set_image_size(sequence.width, sequence.height)
    return score([sequence], {sequence.name: track_sequence(boxes, sequence)})["HOTA"]


def test_the_shipped_weights_track_better_than_an_untrained_model(shipped):
    trained = _hota(shipped, 5)
    untrained = max(_hota(random_model(seed), 5) for seed in (0, 1))
    assert trained > untrained + 10
    assert trained > 60


def test_bad_frames_are_refused_counted_and_leave_tracks_untouched(shipped):
    tracker = GlomotTracker(GlomotSettings(known_class_ids=[0]), model=shipped)
    tracker.step(5, 1.0, [box(100, 100)])
    before = [(t.track_id, t.box.tolist()) for t in tracker.tracks]
    assert tracker.step(5, 1.0, [box(500, 500)]).frame_rejected == "duplicate"
    assert tracker.step(4, 0.5, [box(500, 500)]).frame_rejected == "out_of_order"
    assert tracker.step(6, float("nan"), []).frame_rejected == "non_finite_time"
    assert [(t.track_id, t.box.tolist()) for t in tracker.tracks] == before
    result = tracker.step(6, 1.2, [Observation.from_box_xyxy([0, 0, 10, 10], class_id=3)])
    assert result.observations_rejected == {"unknown_class": 1}
    assert tracker.counters.rejected_by_reason() == {
        "duplicate": 1,
        "out_of_order": 1,
        "non_finite_time": 1,
        "unknown_class": 1,
    }


def test_a_missing_weight_file_is_refused_with_the_reason(tmp_path):
    with pytest.raises(GlomotWeightsError, match="cannot read"):
        GlomotTracker(GlomotSettings(weights=str(tmp_path / "none.npz")))


def test_save_and_restore_keep_ids_pool_and_clock(shipped):
    tracker = GlomotTracker(GlomotSettings(), model=shipped)
    run(tracker, range(0, 7), hidden={"b"}, hidden_frames=range(5, 10))
    document = json.loads(json.dumps(state_to_dict(tracker)))
    restored = GlomotTracker(GlomotSettings(), state_from_dict(document, "image"), shipped)
    assert [t.track_id for t in restored.pool.nodes] == [t.track_id for t in tracker.pool.nodes]
    assert restored.step(6, 6 / FPS, []).frame_rejected == "duplicate"
    a = run(tracker, range(7, 14))
    b = run(restored, range(7, 14))
    assert a == b
    with pytest.raises(GlomotStateError, match="space"):
        state_from_dict(document, "world")
    with pytest.raises(GlomotStateError, match="format"):
        state_from_dict({**document, "format": "other"}, "image")
    broken = json.loads(json.dumps(document))
    broken["active"][0]["box"] = [1, 2, 3]
    with pytest.raises(GlomotStateError, match="shape"):
        state_from_dict(broken, "image")
    with pytest.raises(GlomotStateError, match="reissue"):
        state_from_dict({**document, "next_id": 1}, "image")


def test_robots_on_the_floor_keep_their_ids_through_a_miss(shipped):
    tracker = GlomotTracker(GlomotSettings(state_space="world"), model=shipped)
    ids = []
    for frame in range(12):
        t = frame / FPS
        poses = [robot(0.5 * t, 0.0), robot(2.0, 1.0 - 0.4 * t, yaw=-1.57)]
        if frame == 6:
            poses = poses[:1]
        result = tracker.step(frame, t, poses)
        ids.append(sorted(tr.track_id for tr in result.tracks if tr.state == "confirmed"))
    assert ids[3] == ids[11] == [1, 2]
    pose = next(tr for tr in tracker.step(12, 12 / FPS, []).tracks if tr.track_id == 1).pose
    assert pose is not None and pose.translation_m[0] == pytest.approx(0.5 * 11 / FPS)


def test_the_velocity_spans_the_baseline_not_the_last_two_jittered_boxes(shipped):
    tracker = GlomotTracker(GlomotSettings(velocity_baseline_s=0.3), model=shipped)
    # 100 px per second to the right, the box at 0.2 s jittered 6 px back.
    for seq, (t, x) in enumerate([(0.0, 100.0), (0.1, 110.0), (0.2, 114.0), (0.4, 140.0)]):
        tracker.step(seq, t, [box(x, 300)], image_height=720.0)
    (track,) = tracker.tracks
    # From the observation at 0.1 s (the newest at least 0.3 s back): 30 px in 0.3 s.
    assert track.velocity[0] == pytest.approx(100.0)
    assert [t for t, _ in track.history] == pytest.approx([0.1, 0.2])


def test_on_the_floor_a_low_scored_pose_starts_a_track_where_a_box_would_not(shipped):
    # Pose scores run lower than MOT17's boxes: the floor has its own birth threshold (0.3).
    floor = GlomotTracker(GlomotSettings(state_space="world"), model=shipped)
    result = floor.step(0, 0.0, [robot(0.0, 0.0, score=0.4), robot(2.0, 0.0, score=0.2)])
    assert [(t.state, t.pose.translation_m[0]) for t in result.tracks if t.pose] == [
        ("confirmed", 0.0)
    ]
    image = GlomotTracker(GlomotSettings(), model=shipped)
    low = Observation.from_box_xyxy([80, 250, 120, 350], score=0.4)
    assert image.step(0, 0.0, [low], image_height=720.0).tracks == []


def test_a_robot_out_of_view_for_over_two_seconds_at_n_10_returns_with_its_id(shipped):
    # 30 fps at n = 10: keyframes 1/3 s apart. Robot b is out of view for 7 keyframes (2.3 s;
    # seen again 2.67 s after it was last seen, within max_age_s, which is in seconds).
    tracker = GlomotTracker(GlomotSettings(state_space="world"), model=shipped)
    ids = []
    for frame in range(20):
        t = frame / 3.0
        poses = [robot(0.4 * t, 0.0), robot(3.0 - 0.3 * t, 2.0, yaw=3.14159)]
        if 6 <= frame <= 12:
            poses = poses[:1]
        result = tracker.step(frame, t, poses)
        ids.append(sorted(tr.track_id for tr in result.tracks if tr.time_since_update == 0))
    assert ids[5] == [1, 2] and ids[9] == [1]
    assert ids[13] == ids[19] == [1, 2]
