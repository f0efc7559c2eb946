"""Association: gated minimum-cost matching, and the matching cascade by time since update.

Costs are (tracks, detections) matrices; an entry of +inf is a pair that may never match.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from scipy.optimize import linear_sum_assignment

Match = tuple[int, int]
CostFunction = Callable[[list[int], list[int]], np.ndarray]
"""(track indices, detection indices) -> cost (len tracks, len detections), +inf = forbidden."""

# linear_sum_assignment refuses +inf rows it cannot satisfy; forbidden pairs get a large finite
# cost.
_FORBIDDEN_COST = 1e6


def sliced(costs: np.ndarray) -> CostFunction:
    """The cost function reading a precomputed (all tracks, all detections) matrix."""

    def cost_function(track_indices: list[int], detection_indices: list[int]) -> np.ndarray:
        return costs[track_indices][:, detection_indices]

    return cost_function


def min_cost_matching(
    cost_function: CostFunction, track_indices: list[int], detection_indices: list[int]
) -> tuple[list[Match], list[int], list[int]]:
    """Hungarian assignment over the admissible pairs: matches, unmatched tracks, unmatched
    detections."""
    if not track_indices or not detection_indices:
        return [], list(track_indices), list(detection_indices)
    cost = cost_function(track_indices, detection_indices)
    admissible = np.isfinite(cost)
    if not admissible.any():
        return [], list(track_indices), list(detection_indices)
    rows, cols = linear_sum_assignment(np.where(admissible, cost, _FORBIDDEN_COST))
    matches = [
        (track_indices[r], detection_indices[c])
        for r, c in zip(rows, cols, strict=True)
        if admissible[r, c]
    ]
    matched_tracks = {t for t, _ in matches}
    matched_detections = {d for _, d in matches}
    return (
        matches,
        [t for t in track_indices if t not in matched_tracks],
        [d for d in detection_indices if d not in matched_detections],
    )


def matching_cascade(
    cost_function: CostFunction,
    track_indices: list[int],
    detection_indices: list[int],
    time_since_update: Sequence[int],
    cascade_depth: int,
) -> tuple[list[Match], list[int], list[int]]:
    """Match tracks level by level, those updated most recently first (Algorithm 2, lines 5-13).

    time_since_update is indexed by track index; level n takes tracks with value n (1 = matched
    last frame). A track missed for longer can only take a detection nobody fresher wanted.
    """
    unmatched_detections = list(detection_indices)
    matches: list[Match] = []
    by_level: dict[int, list[int]] = {}
    for track in track_indices:
        by_level.setdefault(time_since_update[track], []).append(track)
    for level in sorted(n for n in by_level if 1 <= n <= cascade_depth):
        if not unmatched_detections:
            break
        level_matches, _, unmatched_detections = min_cost_matching(
            cost_function, by_level[level], unmatched_detections
        )
        matches += level_matches
    matched_tracks = {t for t, _ in matches}
    return matches, [t for t in track_indices if t not in matched_tracks], unmatched_detections
