"""Gated minimum-cost matching and the cascade's order (most recently updated first)."""

import numpy as np
import pytest

from fleetsight.tracker.deepsort.matching import matching_cascade, min_cost_matching


def table_cost(table):
    table = np.asarray(table, dtype=float)
    return lambda tracks, detections: table[np.ix_(tracks, detections)]


def test_min_cost_matching_takes_the_cheapest_assignment():
    matches, tracks, detections = min_cost_matching(
        table_cost([[1.0, 0.1], [0.2, 1.0]]), [0, 1], [0, 1]
    )
    assert sorted(matches) == [(0, 1), (1, 0)] and tracks == [] and detections == []


def test_forbidden_pairs_never_match_even_when_the_only_option():
    matches, tracks, detections = min_cost_matching(
        table_cost([[np.inf, 0.3], [np.inf, np.inf]]), [0, 1], [0, 1]
    )
    assert matches == [(0, 1)] and tracks == [1] and detections == [0]


@pytest.mark.parametrize("tracks, detections", [([], [0]), ([0], []), ([], [])])
def test_empty_sides_match_nothing(tracks, detections):
    matches, unmatched_tracks, unmatched_detections = min_cost_matching(
        table_cost([[0.0]]), tracks, detections
    )
    assert matches == [] and unmatched_tracks == tracks and unmatched_detections == detections


def test_cascade_gives_the_detection_to_the_fresher_track_even_if_the_older_is_closer():
    # Track 0 was missed for 3 frames and is the closer one; track 1 was matched last frame.
    cost = table_cost([[0.01], [0.5]])
    matches, tracks, detections = matching_cascade(
        cost, [0, 1], [0], time_since_update=[3, 1], cascade_depth=30
    )
    assert matches == [(1, 0)] and tracks == [0] and detections == []


def test_cascade_lets_an_older_track_take_what_fresher_ones_could_not():
    cost = table_cost([[np.inf, 0.2], [0.3, np.inf]])
    matches, _, detections = matching_cascade(
        cost, [0, 1], [0, 1], time_since_update=[1, 5], cascade_depth=30
    )
    assert sorted(matches) == [(0, 1), (1, 0)] and detections == []


def test_cascade_ignores_tracks_beyond_its_depth():
    matches, tracks, _ = matching_cascade(
        table_cost([[0.1]]), [0], [0], time_since_update=[4], cascade_depth=3
    )
    assert matches == [] and tracks == [0]
