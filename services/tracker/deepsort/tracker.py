"""The adapted DeepSORT of the YolPnP-FT paper (section 3.2.3, Algorithm 2).

Per frame:

1. predict every track with the constant-velocity Kalman filter;
2. matching cascade over confirmed tracks, most recently updated first, on the combined cost
   c = lambda * d1 + (1 - lambda) * d2, admitted only where both gates pass (b = b1 * b2):
   d1 the squared Mahalanobis distance in units of its chi-square gate, d2 the smallest cosine
   distance to the track's gallery of its last L embeddings;
   2b. (our adaptation for low frame rates, setting tentative_motion_matching) tentative tracks
   on the same gated cost: at 3 fps a new track's box rarely overlaps its next detection;
3. proximity matching (1 - IoU for boxes, floor distance for poses) for tentative tracks still
   free and for confirmed tracks matched in the previous frame but not in this one's cascade;
4. Kalman update of the matched tracks; 5. misses: a tentative track dies at once, a confirmed
   one after max_age; 6. a tentative track for every unmatched detection, except (world space)
   one sitting on a same-class track matched this frame: the same robot detected twice.

Where a detection or a track has no embedding (MOT detection files carry none), d2 is unknown:
the pair is gated on motion alone and scored on motion + proximity, c = lambda * d1 / t1 +
(1 - lambda) * (1 - IoU) (documented in docs/tracker.md).
Classes must match in every stage. One instance serves one camera stream.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import numpy as np
from scipy.stats import chi2

from fleetsight.proto.messages import Track

from ..kalman import MEASUREMENT_DIM, STATE_DIM
from .bookkeeping import FrameClock, FrameRejected, InputCounters, TrackIdAllocator
from .gallery import AppearanceGallery
from .matching import Match, matching_cascade, min_cost_matching
from .observation import Observation
from .settings import DeepSortSettings
from .spaces import StateSpace, make_space, observation_stds
from .track import Life, TrackRecord


@dataclass
class TrackerState:
    """Everything that must survive a restart for IDs to stay stable (see state_io.py)."""

    tracks: list[TrackRecord] = field(default_factory=list)
    ids: TrackIdAllocator = field(default_factory=TrackIdAllocator)
    clock: FrameClock = field(default_factory=FrameClock)


@dataclass(frozen=True)
class StepResult:
    """One frame's outcome: the tracks, and what of the input was refused and why."""

    tracks: list[Track]
    frame_rejected: str | None = None
    observations_rejected: dict[str, int] = field(default_factory=dict)
    notes: tuple[str, ...] = ()


class DeepSortTracker:
    """step(seq, time_s, observations) for streams; update(observations, dt_s) is the algorithm."""

    def __init__(self, settings: DeepSortSettings, state: TrackerState | None = None) -> None:
        self.settings = settings
        self.space: StateSpace = make_space(settings.state_space, settings.image, settings.world)
        self.state = state if state is not None else TrackerState()
        self.counters = InputCounters()
        self._mahalanobis_gate = float(chi2.ppf(settings.mahalanobis_gate_probability, MEASUREMENT_DIM))
        self._known_classes = None if settings.known_class_ids is None else set(settings.known_class_ids)
        self._frame_d1 = self._frame_proximity = np.zeros((0, 0))
        self._frame_same_class = np.zeros((0, 0), dtype=bool)

    @property
    def tracks(self) -> list[TrackRecord]:
        return self.state.tracks

    def step(self, seq: int, time_s: float, observations: list[Observation], messages: bool = True) -> StepResult:
        """The stream entry point: checks frame order and classes, counts refusals, then updates.

        messages False: StepResult.tracks stays empty (callers that read `tracks` records directly,
        like the benchmark harness, skip building and validating one proto Track per track)."""
        try:
            dt_s, notes = self.state.clock.advance(seq, time_s, self.settings.max_frame_interval_s)
        except FrameRejected as refusal:
            self.counters.frames_rejected[refusal.reason] += 1
            return StepResult(tracks=self._as_messages() if messages else [], frame_rejected=refusal.reason)
        admitted, rejected = self._admit(observations)
        self.counters.frames_processed += 1
        self.counters.observations_accepted += len(admitted)
        self.counters.observations_rejected.update(rejected)
        self.counters.notes.update(notes)
        return StepResult(self.update(admitted, dt_s, messages), None, dict(rejected), tuple(notes))

    def update(self, observations: list[Observation], dt_s: float, messages: bool = True) -> list[Track]:
        """Algorithm 2 for one frame, dt_s seconds after the previous one."""
        self._predict(dt_s)
        self._measure_frame(observations)
        cascade_matches, unmatched_tracks, unmatched_detections = self._match_cascade(observations)
        tentative_matches, unmatched_detections = self._match_tentative_by_motion(
            observations, unmatched_detections
        )
        proximity_matches, unmatched_tracks, unmatched_detections = self._match_proximity(
            observations, tentative_matches, unmatched_tracks, unmatched_detections
        )
        self._update_matched(cascade_matches + tentative_matches + proximity_matches, observations)
        self._mark_missed(unmatched_tracks)
        self._start_tracks(observations, unmatched_detections)
        self._remove_deleted()
        return self._as_messages() if messages else []

    def _admit(self, observations: list[Observation]) -> tuple[list[Observation], Counter[str]]:
        rejected: Counter[str] = Counter()
        admitted = []
        for observation in observations:
            if self._known_classes is not None and observation.class_id not in self._known_classes:
                rejected["unknown_class"] += 1
            else:
                admitted.append(observation)
        return admitted, rejected

    def _predict(self, dt_s: float) -> None:
        if not self.tracks:
            return
        means = np.stack([t.mean for t in self.tracks])
        covariances = np.stack([t.covariance for t in self.tracks])
        means, covariances = self.space.kalman.predict_many(
            means, covariances, self.space.acceleration_std(means), dt_s
        )
        for track, mean, covariance in zip(self.tracks, means, covariances):
            track.mean, track.covariance = mean, covariance
            track.age += 1
            track.time_since_update += 1

    def _measure_frame(self, observations: list[Observation]) -> None:
        """d1, proximity and class agreement for every (track, detection) pair, once per frame:
        the matching stages index into these (tracks do not move between the stages)."""
        shape = (len(self.tracks), len(observations))
        if not self.tracks or not observations:
            self._frame_d1, self._frame_proximity = np.zeros(shape), np.zeros(shape)
            self._frame_same_class = np.zeros(shape, dtype=bool)
            return
        means = np.stack([t.mean for t in self.tracks])
        covariances = np.stack([t.covariance for t in self.tracks])
        projected, innovation = self.space.kalman.project_many(
            means, covariances, self.space.measurement_std(means[:, :MEASUREMENT_DIM])
        )
        measurements = np.stack([o.measurement for o in observations])
        self._frame_d1 = self.space.kalman.gating_distances(projected, innovation, measurements)
        self._frame_proximity = np.clip(self.space.proximity_cost(means, measurements), 0.0, 1.0)
        track_classes = np.array([t.class_id for t in self.tracks])
        detection_classes = np.array([o.class_id for o in observations])
        self._frame_same_class = track_classes[:, None] == detection_classes[None, :]

    def _match_cascade(self, observations: list[Observation]) -> tuple[list[Match], list[int], list[int]]:
        confirmed = [i for i, t in enumerate(self.tracks) if t.is_confirmed]

        def combined_cost(track_indices: list[int], detection_indices: list[int]) -> np.ndarray:
            return self._combined_cost(observations, track_indices, detection_indices)

        return matching_cascade(
            combined_cost, confirmed, list(range(len(observations))),
            [t.time_since_update for t in self.tracks], self.settings.max_age,
        )

    def _combined_cost(
        self, observations: list[Observation], track_indices: list[int], detection_indices: list[int]
    ) -> np.ndarray:
        """c = lambda * d1 / t1 + (1 - lambda) * d2 where b1 * b2 = 1, +inf elsewhere.

        Where d2 is unknown (no embedding on one side) the pair passes b2, and d2 is replaced by
        the proximity cost clipped to [0, 1] (1 - IoU for boxes) or, with
        missing_appearance="motion", c = d1 / t1 alone.
        """
        d1 = self._frame_d1[np.ix_(track_indices, detection_indices)]
        motion = d1 / self._mahalanobis_gate
        d2 = self._appearance_distances(observations, track_indices, detection_indices)
        appearance_known = ~np.isnan(d2)
        if self.settings.missing_appearance == "proximity" and not appearance_known.all():
            d2 = np.where(appearance_known, d2, self._proximity(observations, track_indices, detection_indices))
            substitute_weight = self.settings.motion_weight
        else:
            d2 = np.where(appearance_known, d2, 0.0)
            substitute_weight = 1.0
        weight = np.where(appearance_known, self.settings.motion_weight, substitute_weight)
        cost = weight * motion + (1 - weight) * d2
        admissible = (d1 <= self._mahalanobis_gate) & (~appearance_known | (d2 <= self.settings.appearance_gate))
        admissible &= self._same_class(observations, track_indices, detection_indices)
        return np.where(admissible, cost, np.inf)

    def _proximity(
        self, observations: list[Observation], track_indices: list[int], detection_indices: list[int]
    ) -> np.ndarray:
        return self._frame_proximity[np.ix_(track_indices, detection_indices)]

    def _appearance_distances(
        self, observations: list[Observation], track_indices: list[int], detection_indices: list[int]
    ) -> np.ndarray:
        """d2 (tracks, detections); NaN where either side has no embedding."""
        d2 = np.full((len(track_indices), len(detection_indices)), np.nan)
        with_embedding = [k for k, j in enumerate(detection_indices) if observations[j].embedding is not None]
        if not with_embedding:
            return d2
        embeddings = np.stack([observations[detection_indices[k]].embedding for k in with_embedding])  # type: ignore[misc]
        for row, track_index in enumerate(track_indices):
            d2[row, with_embedding] = self.tracks[track_index].gallery.cosine_distances(embeddings)
        return d2

    def _match_tentative_by_motion(
        self, observations: list[Observation], unmatched_detections: list[int]
    ) -> tuple[list[Match], list[int]]:
        """The adaptation for low frame rates: tentative tracks on the same gated cost."""
        if not self.settings.tentative_motion_matching:
            return [], unmatched_detections
        tentative = [i for i, t in enumerate(self.tracks) if not t.is_confirmed]

        def combined_cost(track_indices: list[int], detection_indices: list[int]) -> np.ndarray:
            return self._combined_cost(observations, track_indices, detection_indices)

        matches, _, unmatched_detections = min_cost_matching(combined_cost, tentative, unmatched_detections)
        return matches, unmatched_detections

    def _match_proximity(
        self,
        observations: list[Observation],
        matched: list[Match],
        unmatched_tracks: list[int],
        unmatched_detections: list[int],
    ) -> tuple[list[Match], list[int], list[int]]:
        """Stage 2: tentative tracks still free, and confirmed ones matched last frame."""
        already = {i for i, _ in matched}
        candidates = [i for i, t in enumerate(self.tracks) if not t.is_confirmed and i not in already] + [
            i for i in unmatched_tracks if self.tracks[i].time_since_update == 1
        ]
        left_out = [i for i in unmatched_tracks if self.tracks[i].time_since_update != 1]

        def proximity_cost(track_indices: list[int], detection_indices: list[int]) -> np.ndarray:
            cost = self._proximity(observations, track_indices, detection_indices)
            admissible = (cost < self.space.proximity_threshold) & self._same_class(
                observations, track_indices, detection_indices
            )
            return np.where(admissible, cost, np.inf)

        matches, unmatched, unmatched_detections = min_cost_matching(
            proximity_cost, candidates, unmatched_detections
        )
        return matches, left_out + unmatched, unmatched_detections

    def _same_class(
        self, observations: list[Observation], track_indices: list[int], detection_indices: list[int]
    ) -> np.ndarray:
        return self._frame_same_class[np.ix_(track_indices, detection_indices)]

    def _update_matched(self, matches: list[Match], observations: list[Observation]) -> None:
        if not matches:
            return
        tracks = [self.tracks[i] for i, _ in matches]
        matched = [observations[j] for _, j in matches]
        means, covariances = self.space.kalman.update_many(
            np.stack([t.mean for t in tracks]),
            np.stack([t.covariance for t in tracks]),
            np.stack([o.measurement for o in matched]),
            observation_stds(self.space, matched),
        )
        for track, observation, mean, covariance in zip(tracks, matched, means, covariances):
            track.mean, track.covariance = mean, covariance
            track.gallery.add(observation.embedding)
            track.last_box_xyxy = observation.box_xyxy
            track.mark_hit(self.settings.n_init)

    def _mark_missed(self, unmatched_tracks: list[int]) -> None:
        for track_index in unmatched_tracks:
            self.tracks[track_index].mark_missed(self.settings.max_age)

    def _start_tracks(self, observations: list[Observation], unmatched_detections: list[int]) -> None:
        unmatched_detections = self._without_duplicates(observations, unmatched_detections)
        if not unmatched_detections:
            return
        newcomers = [observations[j] for j in unmatched_detections]
        for observation, measurement_std in zip(newcomers, observation_stds(self.space, newcomers)):
            mean, covariance = self.space.kalman.initiate(
                observation.measurement, measurement_std,
                self.space.initial_velocity_std(observation.measurement),
            )
            gallery = AppearanceGallery(self.settings.gallery_size)
            gallery.add(observation.embedding)
            life = Life.CONFIRMED if self.settings.n_init <= 1 else Life.TENTATIVE
            self.tracks.append(TrackRecord(
                track_id=self.state.ids(), class_id=observation.class_id,
                class_name=observation.class_name, mean=mean, covariance=covariance,
                gallery=gallery, life=life, last_box_xyxy=observation.box_xyxy,
            ))

    def _without_duplicates(self, observations: list[Observation], detection_indices: list[int]) -> list[int]:
        """Drop (and count) detections that sit on a same-class track matched this frame."""
        fresh = [t for t in self.tracks if t.time_since_update == 0]
        if not fresh or not detection_indices:
            return detection_indices
        kept = []
        for class_id in {observations[j].class_id for j in detection_indices}:
            means = np.array([t.mean for t in fresh if t.class_id == class_id]).reshape(-1, STATE_DIM)
            candidates = [j for j in detection_indices if observations[j].class_id == class_id]
            measurements = np.stack([observations[j].measurement for j in candidates])
            duplicate = self.space.duplicates(means, measurements)
            self.counters.notes["duplicate_not_started"] += int(duplicate.sum())
            kept += [j for j, is_duplicate in zip(candidates, duplicate) if not is_duplicate]
        return sorted(kept)

    def _remove_deleted(self) -> None:
        self.state.tracks = [t for t in self.tracks if t.life is not Life.DELETED]

    def _as_messages(self) -> list[Track]:
        if not self.tracks:
            return []
        fields = self.space.track_fields(np.stack([t.mean for t in self.tracks]))
        return [
            Track(
                track_id=t.track_id, class_id=t.class_id, class_name=t.class_name,
                state=t.wire_state, covariance=t.covariance.tolist(), age=t.age, hits=t.hits,
                time_since_update=t.time_since_update, **extra,
            )
            for t, extra in zip(self.tracks, fields)
        ]
