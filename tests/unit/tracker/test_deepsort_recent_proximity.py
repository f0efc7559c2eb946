"""image.proximity_max_lost_s: a box missed for a few frames that comes back off its
constant-velocity prediction (it stopped behind the occluder) is found again by the IoU stage
instead of starting a new track (issue 13, MOT15 ID switches)."""

import pytest

from fleetsight.tracker.deepsort.observation import Observation
from fleetsight.tracker.deepsort.settings import DeepSortSettings, ImageSpaceSettings
from fleetsight.tracker.deepsort.tracker import DeepSortTracker


def _box(cx: float, cy: float = 300.0, width: float = 40.0, height: float = 100.0) -> Observation:
    return Observation.from_box_xyxy(
        [cx - width / 2, cy - height / 2, cx + width / 2, cy + height / 2]
    )


def _confirmed_ids(proximity_max_lost_s: float, back_px: float, missed: int = 3) -> set[int]:
    """A 40 x 100 px box walking right at 3 px per frame, missed for `missed` frames, then seen
    standing back_px behind where it was last seen."""
    tracker = DeepSortTracker(
        DeepSortSettings(image=ImageSpaceSettings(proximity_max_lost_s=proximity_max_lost_s))
    )
    frames = [[_box(300.0 + 3.0 * k)] for k in range(30)]
    frames += [[] for _ in range(missed)] + [[_box(387.0 - back_px)] for _ in range(10)]
    ids = set()
    for number, frame in enumerate(frames):
        for track in tracker.step(number, number / 30.0, frame).tracks:
            if track.state == "confirmed" and track.time_since_update == 0:
                ids.add(track.track_id)
    return ids


@pytest.mark.parametrize("back_px", [6.0, 8.0])
def test_a_box_found_again_off_its_prediction_keeps_its_id(back_px):
    # Outside the Mahalanobis gate (the cascade), inside the IoU test: only the IoU stage helps.
    assert _confirmed_ids(0.0, back_px) == {1, 2}
    assert _confirmed_ids(0.2, back_px) == {1}


def test_a_box_that_no_longer_overlaps_its_prediction_is_a_new_track():
    assert _confirmed_ids(0.2, 14.0) == {1, 2}


def test_a_miss_longer_than_proximity_max_lost_s_leaves_it_to_the_cascade():
    # 8 frames at 30 fps is 0.27 s: past 0.2 s, the IoU stage no longer sees the lost track.
    assert _confirmed_ids(0.2, 6.0, missed=8) == {1, 2}
