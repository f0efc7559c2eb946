"""DeepSORT frame by frame: crossings, occlusion, false positives, look-alikes, classes, bad
input."""

import math

import numpy as np
import pydantic
import pytest
from deepsort_builders import box, ids_near, robot, run

from fleetsight.tracker.deepsort.observation import Observation, build_observations
from fleetsight.tracker.deepsort.settings import DeepSortSettings
from fleetsight.tracker.deepsort.tracker import DeepSortTracker


def test_a_track_is_tentative_until_n_init_hits_then_confirmed(image_tracker):
    results = run(image_tracker(n_init=3), [[box(100 + 2 * f, 200)] for f in range(4)])
    assert [r.tracks[0].state for r in results] == [
        "tentative",
        "tentative",
        "confirmed",
        "confirmed",
    ]
    assert {r.tracks[0].track_id for r in results} == {1}


def test_a_one_frame_false_positive_never_becomes_confirmed(image_tracker):
    tracker = image_tracker(n_init=3)
    frames = [[box(100 + 2 * f, 200)] for f in range(6)]
    frames[2].append(box(600, 300))  # a ghost, once
    results = run(tracker, frames)
    assert all(t.track_id == 1 for r in results[3:] for t in r.tracks)
    assert all(t.state != "confirmed" for t in results[2].tracks if t.track_id != 1)


def test_crossing_boxes_keep_their_ids(image_tracker):
    tracker = image_tracker()
    frames = [[box(100 + 8 * f, 300), box(500 - 8 * f, 310)] for f in range(50)]
    results = run(tracker, frames)
    left_id = ids_near(results[5], np.array([140, 300]))
    right_id = ids_near(results[5], np.array([460, 310]))
    # After the crossing (frame 25) each keeps its heading: the left starter is now on the right.
    assert ids_near(results[-1], np.array([100 + 8 * 49, 300])) == left_id
    assert ids_near(results[-1], np.array([500 - 8 * 49, 310])) == right_id
    assert tracker.state.ids.next_id == 3


def test_crossing_robots_on_the_floor_keep_their_ids(world_tracker):
    tracker = world_tracker()
    frames = [[robot(-1 + 0.04 * f, 0.0), robot(1 - 0.04 * f, 0.02)] for f in range(50)]
    results = run(tracker, frames)
    first = ids_near(results[3], np.array([-0.88, 0.0]), key="floor")
    assert ids_near(results[-1], np.array([-1 + 0.04 * 49, 0.0]), key="floor") == first
    assert tracker.state.ids.next_id == 3


def test_an_occluded_robot_returns_with_its_id_and_is_lost_meanwhile(world_tracker):
    tracker = world_tracker(max_age=30)
    frames = [[robot(0.02 * f, 0.0)] if not 20 <= f < 35 else [] for f in range(45)]
    results = run(tracker, frames)
    assert results[25].tracks[0].state == "lost" and results[25].tracks[0].time_since_update == 6
    assert [t.track_id for t in results[-1].tracks] == [1]
    assert results[-1].tracks[0].state == "confirmed"


def test_a_confirmed_track_is_deleted_after_max_age_misses(image_tracker):
    tracker = image_tracker(max_age=5)
    results = run(tracker, [[box(100, 100)]] * 5 + [[]] * 6)
    assert [len(r.tracks) for r in results[5:]] == [1, 1, 1, 1, 1, 0]


def test_look_alikes_with_distinct_motion_keep_ids(world_tracker):
    same = [1.0, 0.0, 0.0, 0.0]  # identical appearance: the embedding cannot tell them apart
    tracker = world_tracker(motion_weight=0.5)
    frames = [
        [robot(0.03 * f, 0.0, embedding=same), robot(1.5 - 0.03 * f, 0.08, embedding=same)]
        for f in range(50)
    ]
    results = run(tracker, frames)
    mover = ids_near(results[2], np.array([0.06, 0.0]), key="floor")
    assert ids_near(results[-1], np.array([0.03 * 49, 0.0]), key="floor") == mover
    assert tracker.state.ids.next_id == 3


@pytest.mark.parametrize("embedding, expected_ids", [([0.0, 1.0], [1, 2]), ([0.99, 0.14], [1])])
def test_appearance_gate_decides_the_cascade(world_tracker, embedding, expected_ids):
    tracker = world_tracker(appearance_gate=0.2)
    # Missed one frame, the track is out of the proximity stage: only the cascade can match it.
    run(tracker, [[robot(0.0, 0.0, embedding=[1.0, 0.0])]] * 5 + [[]])
    result = tracker.step(6, 6 / 30, [robot(0.0, 0.0, embedding=embedding)])
    assert sorted(t.track_id for t in result.tracks) == expected_ids


def test_classes_never_match_each_other_where_two_robots_fit(world_tracker):
    tracker = world_tracker()
    run(tracker, [[robot(0.0, 0.0, class_id=0)]] * 5)
    result = tracker.step(
        5, 5 / 30, [robot(0.12, 0.0, class_id=1)]
    )  # inside every gate, 12 cm away
    by_id = {t.track_id: t for t in result.tracks}
    assert by_id[1].class_id == 0 and by_id[1].time_since_update == 1
    assert by_id[2].class_id == 1


@pytest.mark.parametrize("reclassify_distance_m, expected_ids", [(0.1, [1]), (0.0, [1, 2])])
def test_a_misread_type_on_the_tracks_spot_keeps_the_id_and_the_voted_class(
    world_tracker, reclassify_distance_m, expected_ids
):
    tracker = world_tracker(world={"reclassify_distance_m": reclassify_distance_m})
    run(tracker, [[robot(0.01 * f, 0.0, class_id=0)] for f in range(10)])
    results = [
        tracker.step(f + 1, f / 30, [robot(0.01 * f, 0.0, class_id=1)]) for f in range(10, 13)
    ]
    assert sorted(t.track_id for t in results[-1].tracks) == expected_ids
    if reclassify_distance_m:
        assert results[-1].tracks[0].class_id == 0, "three misreads outvoted ten right readings"
        assert results[-1].tracks[0].time_since_update == 0
        assert tracker.counters.notes["reclassified"] == 3


def test_a_track_takes_the_class_most_of_its_poses_had(world_tracker):
    tracker = world_tracker()
    frames = [[robot(0.01 * f, 0.0, class_id=0 if f < 3 else 1)] for f in range(12)]
    assert run(tracker, frames)[-1].tracks[0].class_id == 1
    assert tracker.state.ids.next_id == 2


def test_ids_belong_to_the_instance(image_tracker):
    first, second = image_tracker(), image_tracker()
    run(first, [[box(100, 100), box(300, 100)]])
    assert [t.track_id for t in run(second, [[box(100, 100)]])[0].tracks] == [1]


def test_output_carries_state_velocity_and_covariance(world_tracker):
    tracker = world_tracker()
    results = run(tracker, [[robot(0.5 * f / 30, 0.0, yaw=0.3)] for f in range(60)])
    track = results[-1].tracks[0]
    assert track.velocity.linear_mps[0] == pytest.approx(0.5, abs=0.05)
    assert track.pose.translation_m[0] == pytest.approx(0.5 * 59 / 30, abs=0.01)
    assert np.array(track.covariance).shape == (8, 8)
    assert (track.age, track.hits, track.time_since_update) == (60, 60, 0)


def test_bad_frames_are_refused_counted_and_leave_tracks_untouched(image_tracker):
    tracker = image_tracker(known_class_ids=[0])
    run(tracker, [[box(100 + f, 100)] for f in range(5)])
    before = tracker.tracks[0].mean.copy()
    assert tracker.step(4, 4 / 30, [box(300, 300)]).frame_rejected == "duplicate"
    assert tracker.step(3, 3 / 30, [box(300, 300)]).frame_rejected == "out_of_order"
    assert tracker.step(9, 1 / 30, [box(300, 300)]).frame_rejected == "time_backwards"
    np.testing.assert_array_equal(tracker.tracks[0].mean, before)
    observations, refused = build_observations(
        [[105, 50, 145, 150], [math.nan, 0, 1, 1], [10, 10, 5, 5]], Observation.from_box_xyxy
    )
    result = tracker.step(5, 5 / 30, observations + [box(400, 400, class_id=7)])
    assert refused == {"non_finite": 1, "negative_box": 1}
    assert result.observations_rejected == {"unknown_class": 1}
    assert [t.track_id for t in result.tracks] == [1] and result.tracks[0].time_since_update == 0
    assert tracker.counters.rejected_by_reason() == {
        "duplicate": 1,
        "out_of_order": 1,
        "time_backwards": 1,
        "unknown_class": 1,
    }
    assert tracker.counters.frames_processed == 6


def test_low_frame_rate_motion_is_followed_through_time_steps(image_tracker):
    tracker = image_tracker(tentative_motion_matching=True)
    # 3 fps, 45 px per frame (half a box height): IoU alone would lose it, the filter does not.
    results = run(
        tracker, [[box(100 + 45 * f, 300), box(900 - 45 * f, 420)] for f in range(12)], fps=3.0
    )
    assert tracker.state.ids.next_id == 3
    assert all(t.time_since_update == 0 for t in results[-1].tracks)


def test_an_unknown_state_space_is_refused_by_the_config_and_by_the_tracker():
    with pytest.raises(pydantic.ValidationError, match="state_space"):
        DeepSortSettings.model_validate({"state_space": "sky"})
    # Settings that skipped validation (model_copy does not validate) meet the tracker's own check.
    unchecked = DeepSortSettings().model_copy(update={"state_space": "sky"})
    with pytest.raises(ValueError, match="unknown state space 'sky': expected 'image' or 'world'"):
        DeepSortTracker(unchecked)


def test_without_tentative_motion_matching_new_tracks_at_low_frame_rate_rely_on_overlap(
    image_tracker,
):
    tracker = image_tracker(tentative_motion_matching=False)
    run(tracker, [[box(100 + 45 * f, 300)] for f in range(12)], fps=3.0)
    # The faithful Algorithm 2: a 40 px wide box that moves 45 px never overlaps its last
    # position, so each frame's tentative track dies unmatched and the next frame starts another.
    assert tracker.state.ids.next_id == 13


def test_a_duplicate_detection_of_a_robot_starts_no_track_on_the_floor(world_tracker):
    tracker = world_tracker()
    frames = [[robot(0.02 * f, 0.0)] for f in range(20)]
    for f in range(5, 15):
        frames[f].append(robot(0.02 * f + 0.06, 0.03))  # the same robot seen twice, 7 cm off
    results = run(tracker, frames)
    assert tracker.state.ids.next_id == 2, "the duplicate became a track"
    assert all(len(r.tracks) == 1 for r in results)
    notes = tracker.counters.notes
    assert notes["duplicate_suppressed"] + notes["duplicate_not_started"] == 10


def test_two_poses_of_one_robot_in_a_frame_leave_the_better_scored_one(world_tracker):
    tracker = world_tracker()
    frames = [
        [robot(0.02 * f, 0.0, score=0.9), robot(0.02 * f + 0.05, 0.0, class_id=1, score=0.4)]
        for f in range(8)
    ]
    results = run(tracker, frames)
    assert [(t.track_id, t.class_id) for t in results[-1].tracks] == [(1, 0)]
    assert tracker.counters.notes["duplicate_suppressed"] == 8


def test_two_robots_side_by_side_still_get_two_tracks(world_tracker):
    tracker = world_tracker()
    results = run(tracker, [[robot(0.02 * f, 0.0), robot(0.02 * f, 0.35)] for f in range(10)])
    assert {t.track_id for t in results[-1].tracks} == {1, 2}


def test_overlapping_image_boxes_are_never_suppressed(image_tracker):
    tracker = image_tracker()
    results = run(tracker, [[box(100 + 2 * f, 200), box(110 + 2 * f, 205)] for f in range(6)])
    assert len({t.track_id for t in results[-1].tracks}) == 2


@pytest.mark.parametrize("compensation, expected_shift", [(True, 12.0), (False, 0.0)])
def test_a_camera_pan_moves_every_prediction_even_an_occluded_ones_prediction(
    image_tracker, compensation, expected_shift
):
    tracker = image_tracker(image={"camera_motion_compensation": compensation})
    still = [box(100 + 120 * k, 300) for k in range(4)]
    run(tracker, [still] * 10)
    occluded_x = tracker.tracks[3].mean[0]
    panned = [
        box(100 + 120 * k + 12, 300) for k in range(3)
    ]  # the camera turned; robot 4 is hidden
    tracker.step(10, 10 / 30, panned)
    assert tracker.tracks[3].time_since_update == 1
    assert tracker.tracks[3].mean[0] - occluded_x == pytest.approx(expected_shift, abs=0.5)
    assert tracker.state.ids.next_id == 5


def test_confirm_first_frame_confirms_only_what_the_stream_s_first_frame_shows(image_tracker):
    tracker = image_tracker(image={"confirm_first_frame": True})
    first, second = run(
        tracker, [[box(100, 300), box(400, 300)], [box(101, 300), box(400, 300), box(800, 300)]]
    )
    assert [t.state for t in first.tracks] == ["confirmed", "confirmed"]
    states = {t.track_id: t.state for t in second.tracks}
    assert states == {1: "confirmed", 2: "confirmed", 3: "tentative"}
    plain = run(image_tracker(), [[box(100, 300)]])[0]  # off by default
    assert [t.state for t in plain.tracks] == ["tentative"]


def test_first_frame_tracks_at_low_frame_rate_are_followed_without_overlap(image_tracker):
    # As test_low_frame_rate_motion_...: 3 fps, 45 px per frame on 40 px wide boxes. Confirmed at
    # once, they do not know their velocity yet: the cascade spares them its overlap test.
    tracker = image_tracker(image={"confirm_first_frame": True})
    run(tracker, [[box(100 + 45 * f, 300), box(900 - 45 * f, 420)] for f in range(12)], fps=3.0)
    assert tracker.state.ids.next_id == 3
