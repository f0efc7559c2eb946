"""Save and restore: IDs and filter state survive a restart; bad files are refused with a reason."""

import json

import numpy as np
import pytest
from deepsort_builders import robot, run

from fleetsight.tracker.deepsort.settings import DeepSortSettings
from fleetsight.tracker.deepsort.tracker import DeepSortTracker
from fleetsight.tracker.state_io import TrackerStateError, load_state, save_state, state_to_dict

SETTINGS = DeepSortSettings(state_space="world")


def tracked(frames: int = 10) -> DeepSortTracker:
    tracker = DeepSortTracker(SETTINGS)
    run(
        tracker,
        [[robot(0.01 * f, 0.0, embedding=[1.0, 0.0]), robot(1.0, 0.01 * f)] for f in range(frames)],
    )
    return tracker


def test_restored_tracker_continues_with_the_same_ids_and_state(tmp_path):
    original = tracked()
    save_state(original, tmp_path / "state.json")
    restored = load_state(tmp_path / "state.json", SETTINGS)
    for a, b in zip(original.tracks, restored.tracks, strict=True):
        assert (a.track_id, a.life, a.hits, a.age) == (b.track_id, b.life, b.hits, b.age)
        assert (a.class_id, a.class_votes) == (b.class_id, b.class_votes)
        np.testing.assert_allclose(a.mean, b.mean)
        np.testing.assert_allclose(a.covariance, b.covariance)
    assert len(restored.tracks[0].gallery) == 10
    frame = [robot(0.10, 0.0, embedding=[1.0, 0.0]), robot(1.0, 0.10), robot(3.0, 3.0)]
    after_original = original.step(10, 10 / 30, frame)
    after_restored = restored.step(10, 10 / 30, frame)
    assert [t.model_dump() for t in after_original.tracks] == [
        t.model_dump() for t in after_restored.tracks
    ]
    assert sorted(t.track_id for t in after_restored.tracks) == [1, 2, 3]


def test_restored_clock_refuses_a_frame_older_than_the_saved_one(tmp_path):
    save_state(tracked(), tmp_path / "state.json")
    restored = load_state(tmp_path / "state.json", SETTINGS)
    assert restored.step(3, 3 / 30, []).frame_rejected == "out_of_order"


def corrupt(data: dict, change: str) -> dict:
    if change == "format":
        data["format"] = "other"
    elif change == "space":
        data["state_space"] = "image"
    elif change == "next_id":
        data["next_id"] = 1
    elif change == "nan":
        data["tracks"][0]["mean"][0] = float("nan")
    elif change == "shape":
        data["tracks"][0]["covariance"] = [[1.0]]
    elif change == "missing":
        del data["tracks"][0]["mean"]
    elif change == "vote":
        data["tracks"][0]["class_votes"][0][2] = float("inf")
    return data


@pytest.mark.parametrize(
    "change, message",
    [
        ("format", "format"),
        ("space", "space"),
        ("next_id", "reissue"),
        ("nan", "non-finite"),
        ("shape", "shape"),
        ("missing", "malformed"),
        ("vote", "class vote is not finite"),
    ],
)
def test_bad_state_files_are_refused_with_the_reason(tmp_path, change, message):
    path = tmp_path / "state.json"
    path.write_text(json.dumps(corrupt(state_to_dict(tracked()), change)))
    with pytest.raises(TrackerStateError, match=message):
        load_state(path, SETTINGS)


def test_a_state_saved_before_class_votes_restores_the_saved_class(tmp_path):
    data = state_to_dict(tracked())
    for track in data["tracks"]:
        del track["class_votes"]
    path = tmp_path / "state.json"
    path.write_text(json.dumps(data))
    restored = load_state(path, SETTINGS)
    assert [(t.class_id, t.class_votes) for t in restored.tracks] == [
        (0, {0: 10.0}),
        (0, {0: 10.0}),
    ]


@pytest.mark.parametrize("content, message", [("{not json", "not JSON"), ("[1, 2]", "object")])
def test_unreadable_files_are_refused(tmp_path, content, message):
    path = tmp_path / "state.json"
    path.write_text(content)
    with pytest.raises(TrackerStateError, match=message):
        load_state(path, SETTINGS)
    with pytest.raises(TrackerStateError, match="cannot read"):
        load_state(tmp_path / "absent.json", SETTINGS)
