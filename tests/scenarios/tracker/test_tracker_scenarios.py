"""The simple tracker frame by frame: births, confirmation, loss, deletion, gating."""

import numpy as np

from fleetsight.tracker.nearest import NearestNeighbourTracker, Observation, frame_interval_s
from fleetsight.tracker.settings import NearestNeighbourSettings


def obs(x, y, class_id=0):
    return Observation(
        class_id=class_id, class_name=f"c{class_id}", position=np.array([x, y], float), yaw=0.0
    )


def make(**settings):
    counter = iter(range(1, 1000))
    return NearestNeighbourTracker(NearestNeighbourSettings(**settings), lambda: next(counter))


def test_tentative_then_confirmed_after_n_init():
    tracker = make(n_init=3)
    states = [tracker.update([obs(0.01 * i, 0)], 0.1)[0].state for i in range(3)]
    assert states == ["tentative", "tentative", "confirmed"]


def test_a_one_frame_false_positive_never_confirms():
    tracker = make(n_init=3)
    tracker.update([obs(0, 0), obs(1, 1)], 0.1)
    tracks = tracker.update([obs(0, 0)], 0.1)
    assert [t.track_id for t in tracks] == [1]


def test_lost_then_deleted_after_max_age():
    tracker = make(n_init=1, max_age=2)
    tracker.update([obs(0, 0)], 0.1)
    assert [t.state for t in tracker.update([], 0.1)] == ["lost"]
    assert [t.state for t in tracker.update([], 0.1)] == ["lost"]
    assert tracker.update([], 0.1) == []


def test_a_returning_robot_keeps_its_id():
    tracker = make(n_init=1, max_age=5)
    first = tracker.update([obs(0, 0)], 0.1)[0].track_id
    tracker.update([], 0.1)
    again = tracker.update([obs(0.05, 0)], 0.1)[0]
    assert again.track_id == first and again.state == "confirmed"


def test_gate_and_class_prevent_matches():
    tracker = make(n_init=1, gate_m=0.2)
    tracker.update([obs(0, 0)], 0.1)
    tracks = tracker.update([obs(0.5, 0)], 0.1)
    assert sorted(t.track_id for t in tracks) == [1, 2]
    tracker = make(n_init=1)
    tracker.update([obs(0, 0, class_id=0)], 0.1)
    tracks = tracker.update([obs(0, 0, class_id=1)], 0.1)
    assert sorted(t.track_id for t in tracks) == [1, 2]


def test_crossing_robots_keep_ids_by_motion():
    tracker = make(n_init=1, gate_m=0.3)
    ids_at_start = None
    for step in range(21):
        x = -0.5 + 0.05 * step
        tracks = tracker.update([obs(x, 0.02), obs(-x, -0.02)], 0.1)
        by_id = {t.track_id: t.pose.translation_m[0] for t in tracks}
        if ids_at_start is None:
            ids_at_start = sorted(by_id, key=by_id.get)  # left robot first
    final = {t.track_id: t.pose.translation_m[0] for t in tracks}
    assert final[ids_at_start[0]] > 0.4 and final[ids_at_start[1]] < -0.4


def test_ids_belong_to_the_instance():
    a, b = make(), make()
    assert a.update([obs(0, 0)], 0.1)[0].track_id == b.update([obs(0, 0)], 0.1)[0].track_id == 1


def test_frame_interval():
    assert frame_interval_s(None, 5, 0.03) == 0.03
    assert frame_interval_s(1_000_000_000, 1_100_000_000, 0.03) == 0.1
    assert frame_interval_s(2_000, 1_000, 0.03) == 0.03
