"""Every (track, detection) cost of one frame, computed once: the matching stages only slice it.

Tracks do not move between the stages of one frame, so d1, d2, proximity and the class and
same-object tests are matrices over all tracks and all detections; each stage's cost is one of
the stage matrices below restricted to its candidates (+inf = the pair may never match):

* ``combined``: c = lambda * d1 / t1 + (1 - lambda) * d2 where b1 * b2 = 1 and classes match
  (the tentative stage). Where d2 is unknown (no embedding on one side) the pair passes b2 and d2
  is replaced by the proximity cost clipped to [0, 1], or with missing_appearance = "motion"
  c = d1 / t1 alone;
* ``cascade``: the same, in image space only where the predicted box and the detection overlap at
  least ``image.cascade_min_iou`` (confirmed tracks know their velocity; a new track's prediction
  stands still, so its next box may not overlap at low frame rates: a track confirmed with one hit,
  on a stream's first frame, is spared the test);
* ``proximity``: the space's proximity cost where it passes the space's threshold and classes match;
* ``reclassify``: the proximity cost where the detection, of another class, stands on the track
  (the space's same-object test) and its appearance, where known, passes the gate.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.stats import chi2

from ..kalman import MEASUREMENT_DIM
from .observation import UNRELIABLE_YAW_STD_RAD, Observation
from .settings import DeepSortSettings
from .spaces import StateSpace
from .track import TrackRecord


@dataclass(frozen=True)
class FrameCosts:
    """Stage cost matrices (tracks, detections), +inf where a pair is inadmissible."""

    cascade: np.ndarray
    combined: np.ndarray
    proximity: np.ndarray
    reclassify: np.ndarray

    @classmethod
    def empty(cls, tracks: int, detections: int) -> FrameCosts:
        blocked = np.full((tracks, detections), np.inf)
        return cls(blocked, blocked, blocked, blocked)


class FrameCostModel:
    """The cost matrices of every frame of one tracker: its state space and settings, and t1,
    the chi-square gate of d1."""

    def __init__(self, space: StateSpace, settings: DeepSortSettings) -> None:
        self.space = space
        self.settings = settings
        self.mahalanobis_gate = float(
            chi2.ppf(settings.mahalanobis_gate_probability, MEASUREMENT_DIM)
        )

    def measure(
        self,
        tracks: list[TrackRecord],
        means: np.ndarray,
        covariances: np.ndarray,
        observations: list[Observation],
        measurements: np.ndarray,
    ) -> FrameCosts:
        """The frame's costs; means (T, 8) and covariances (T, 8, 8) are the tracks' predictions,
        measurements (D, 4) the observations'."""
        if not tracks or not observations:
            return FrameCosts.empty(len(tracks), len(observations))
        space, settings, gate = self.space, self.settings, self.mahalanobis_gate
        projected, innovation = space.kalman.project_many(
            means, covariances, space.measurement_std(means[:, :MEASUREMENT_DIM])
        )
        d1 = space.kalman.gating_distances(projected, innovation, measurements)
        raw_proximity = space.proximity_cost(means, measurements)
        _ignore_unknown_yaw(space, observations, means, projected, innovation, d1, raw_proximity)
        near = raw_proximity < space.proximity_threshold
        proximity = np.minimum(np.maximum(raw_proximity, 0.0), 1.0)
        same_class = (
            np.array([t.class_id for t in tracks])[:, None]
            == np.array([o.class_id for o in observations])[None, :]
        )
        d2 = appearance_distances(tracks, observations)
        if d2 is None:  # no embeddings this frame (MOT files, poses): b2 passes on motion alone
            appearance_known, appearance_passes = None, True
        else:
            appearance_known = ~np.isnan(d2)
            appearance_passes = ~appearance_known | (d2 <= settings.appearance_gate)

        combined = _combined_cost(d1 / gate, d2, appearance_known, proximity, settings)
        combined_admissible = (d1 <= gate) & appearance_passes & same_class
        cascade_admissible = combined_admissible
        if space.cascade_max_proximity is not None:
            overlapping = raw_proximity <= space.cascade_max_proximity
            if settings.image.confirm_first_frame:
                # A track with one hit (confirmed on a stream's first frame) does not know its
                # velocity yet: like a tentative one, it is not asked to overlap its next box.
                overlapping |= np.array([t.hits <= 1 for t in tracks])[:, None]
            cascade_admissible = combined_admissible & overlapping
        same_object = space.same_object(means, measurements)
        if same_object is None:
            reclassify = np.full(d1.shape, np.inf)
        else:
            reclassify = np.where(
                same_object & near & ~same_class & appearance_passes, proximity, np.inf
            )
        return FrameCosts(
            cascade=np.where(cascade_admissible, combined, np.inf),
            combined=np.where(combined_admissible, combined, np.inf),
            proximity=np.where(near & same_class, proximity, np.inf),
            reclassify=reclassify,
        )


def appearance_distances(
    tracks: list[TrackRecord], observations: list[Observation]
) -> np.ndarray | None:
    """d2 (tracks, detections): the smallest cosine distance to each track's gallery; NaN where
    either side has no embedding; None when no observation has one."""
    with_embedding = [j for j, o in enumerate(observations) if o.embedding is not None]
    if not with_embedding:
        return None
    d2 = np.full((len(tracks), len(observations)), np.nan)
    embeddings = np.stack([observations[j].embedding for j in with_embedding])  # type: ignore[misc]
    for row, track in enumerate(tracks):
        d2[row, with_embedding] = track.gallery.cosine_distances(embeddings)
    return d2


def _combined_cost(
    motion: np.ndarray,
    d2: np.ndarray | None,
    appearance_known: np.ndarray | None,
    proximity: np.ndarray,
    settings: DeepSortSettings,
) -> np.ndarray:
    """c = lambda * motion + (1 - lambda) * d2, with d2's substitute where it is unknown (None:
    everywhere)."""
    weight = settings.motion_weight
    substitute = (
        weight * motion + (1 - weight) * proximity
        if settings.missing_appearance == "proximity"
        else motion
    )
    # No appearance known anywhere: MOT files and poses, the common case.
    if d2 is None or appearance_known is None or not appearance_known.any():
        return substitute
    return np.where(
        appearance_known,
        weight * motion + (1 - weight) * np.where(appearance_known, d2, 0.0),
        substitute,
    )


def _ignore_unknown_yaw(
    space: StateSpace,
    observations: list[Observation],
    means: np.ndarray,
    projected: np.ndarray,
    innovation: np.ndarray,
    d1: np.ndarray,
    raw_proximity: np.ndarray,
) -> None:
    """Gate a pose flagged unreliable (its yaw std UNRELIABLE_YAW_STD_RAD: a flipped or turned
    solve) on where it is, not on which way it faces: its columns of d1 and raw_proximity (T, D)
    are recomputed, in place, with each track's own predicted yaw in place of the pose's. Without
    this a robot read back to front fails both gates and starts a new track. Rare (a few poses a
    minute), so one small product per pair."""
    for column, observation in enumerate(observations):
        std = observation.measurement_std
        if std is None or std[2] < UNRELIABLE_YAW_STD_RAD:
            continue
        for row in range(len(means)):
            measurement = observation.measurement.copy()
            measurement[2] = projected[row, 2]
            d1[row, column] = space.kalman.gating_distances(
                projected[row : row + 1], innovation[row : row + 1], measurement[None]
            )[0, 0]
            raw_proximity[row, column] = space.proximity_cost(
                means[row : row + 1], measurement[None]
            )[0, 0]
