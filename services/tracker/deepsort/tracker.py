"""The adapted DeepSORT of the YolPnP-FT paper (section 3.2.3, Algorithm 2).

Per frame:

1. predict every track with the constant-velocity Kalman filter;
2. matching cascade over confirmed tracks, most recently updated first, on the combined cost
   c = lambda * d1 + (1 - lambda) * d2, admitted only where both gates pass (b = b1 * b2):
   d1 the squared Mahalanobis distance in units of its chi-square gate, d2 the smallest cosine
   distance to the track's gallery of its last L embeddings; in image space the boxes must also
   overlap (image.cascade_min_iou);
   2b. (our adaptation for low frame rates, setting tentative_motion_matching) tentative tracks
   on the same gated cost: at 3 fps a new track's box rarely overlaps its next detection;
3. proximity matching (1 - IoU for boxes, floor distance for poses) for tentative tracks still
   free and for confirmed tracks matched in the previous frame but not in this one's cascade (in
   image space also those matched at most image.proximity_max_lost_s seconds ago);
   3b. (world space) a track still free takes a pose of another class lying within
   reclassify_distance_m of it: no other robot can stand there, the detector misread the type;
4. Kalman update of the matched tracks, each voting for its pose's class; 5. misses: a tentative
   track dies at once, a confirmed one after max_age (world space: world.max_age_s seconds);
   6. a tentative track for every unmatched detection, except (world space) one sitting on a
   track matched this frame.

With adaptive noise (settings.AdaptiveNoiseSettings; off by default, on in
docs/tracker_pace.yaml) step 1 scales each track's process noise by its own factor, grown by
surprising measurements and shrunk back by calm ones, and step 4 first adds the noise of a likely
manoeuvre (kalman.with_manoeuvre_noise), so the velocity follows a reversal at once (issue 13);
with activation measured_pace (as in docs/tracker_pace.yaml) only once the camera's measured pace
(pace.PaceMeter) says its scene moves faster than the fixed noise expects.

In world space two poses closer than duplicate_distance_m are one robot seen twice: before step
1 the lower-scored one is dropped (counted as note `duplicate_suppressed`).

Where a detection or a track has no embedding (MOT detection files carry none), d2 is unknown:
the pair is gated on motion alone and scored on motion + proximity, c = lambda * d1 / t1 +
(1 - lambda) * (1 - IoU) (documented in docs/tracker.md).
A track's class is the score-weighted vote of the observations it took; classes must match in
every stage but 3b. One instance serves one camera stream.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from fleetsight.proto.messages import Track

from ..kalman import MEASUREMENT_DIM, STATE_DIM, adapt_noise_scales
from .bookkeeping import FrameClock, FrameRejected, InputCounters, TrackIdAllocator
from .frame_costs import FrameCostModel, FrameCosts
from .gallery import AppearanceGallery
from .matching import Match, matching_cascade, min_cost_matching, sliced
from .observation import Observation
from .pace import PaceMeter
from .settings import DeepSortSettings
from .spaces import StateSpace, make_space, observation_stds
from .track import Life, TrackRecord

# However often a track has surprised its filter, a constant velocity stays as likely as not.
_MAX_MANOEUVRE_PRIOR = 0.5


@dataclass
class TrackerState:
    """Everything that must survive a restart for IDs to stay stable (see state_io.py)."""

    tracks: list[TrackRecord] = field(default_factory=list)
    ids: TrackIdAllocator = field(default_factory=TrackIdAllocator)
    clock: FrameClock = field(default_factory=FrameClock)
    # The last frame's common image motion (2,) px, where one was measured: the next search starts
    # there. Not saved: after a restart the search starts from no motion.
    camera_shift: np.ndarray | None = None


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
        self._costs = FrameCostModel(self.space, settings)
        self._known_classes = (
            None if settings.known_class_ids is None else set(settings.known_class_ids)
        )
        # The camera's measured pace switches the adaptive noise (activation measured_pace).
        self._pace = PaceMeter(self.space.adaptive_noise)
        # update() calls so far (a restored tracker starts again at 0, but with its tracks).
        self._updates = 0
        # World space: how long a confirmed track outlives its last pose, in seconds (a robot out
        # of the camera's view for a few seconds comes back; docs/tracker.md, "Arena fast").
        self._max_age_s = settings.world.max_age_s if settings.state_space == "world" else None
        # Image space: how long ago a confirmed track may have been matched to join the IoU stage.
        self._proximity_max_lost_s = (
            settings.image.proximity_max_lost_s if settings.state_space == "image" else 0.0
        )

    @property
    def adapting(self) -> bool:
        """True while the adaptive motion model acts (enabled, and on by the measured pace)."""
        return self.space.adaptive_noise.enabled and self._pace.active

    @property
    def tracks(self) -> list[TrackRecord]:
        return self.state.tracks

    def step(
        self, seq: int, time_s: float, observations: list[Observation], messages: bool = True
    ) -> StepResult:
        """The stream entry point: checks frame order and classes, counts refusals, then updates.

        messages False: StepResult.tracks stays empty (callers that read `tracks` records directly,
        like the benchmark harness, skip building and validating one proto Track per track)."""
        try:
            dt_s, notes = self.state.clock.advance(seq, time_s, self.settings.max_frame_interval_s)
        except FrameRejected as refusal:
            self.counters.frames_rejected[refusal.reason] += 1
            return StepResult(
                tracks=self._as_messages() if messages else [], frame_rejected=refusal.reason
            )
        admitted, rejected = self._admit(observations)
        self.counters.frames_processed += 1
        self.counters.observations_accepted += len(admitted)
        self.counters.observations_rejected.update(rejected)
        self.counters.notes.update(notes)
        return StepResult(self.update(admitted, dt_s, messages), None, dict(rejected), tuple(notes))

    def update(
        self, observations: list[Observation], dt_s: float, messages: bool = True
    ) -> list[Track]:
        """Algorithm 2 for one frame, dt_s seconds after the previous one."""
        self._updates += 1
        measurements = np.array([o.measurement for o in observations]).reshape(-1, MEASUREMENT_DIM)
        observations, measurements = self._distinct(observations, measurements)
        means, covariances = self._predict(dt_s)
        means = self._follow_the_camera(means, measurements)
        costs = self._costs.measure(self.tracks, means, covariances, observations, measurements)
        cascade_matches, unmatched_tracks, unmatched_detections = self._match_cascade(
            costs, len(observations)
        )
        tentative_matches, unmatched_detections = self._match_tentative_by_motion(
            costs, unmatched_detections
        )
        proximity_matches, unmatched_tracks, unmatched_detections = self._match_proximity(
            costs, tentative_matches, unmatched_tracks, unmatched_detections
        )
        reclassified, unmatched_tracks, unmatched_detections = self._match_reclassified(
            costs, unmatched_tracks, unmatched_detections
        )
        matches = cascade_matches + tentative_matches + proximity_matches + reclassified
        self._update_matched(matches, observations, measurements, means, covariances, dt_s)
        self._mark_missed(unmatched_tracks)
        self._start_tracks(observations, measurements, unmatched_detections)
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

    def _distinct(
        self, observations: list[Observation], measurements: np.ndarray
    ) -> tuple[list[Observation], np.ndarray]:
        """The observations (and their measurements (N, 4)) left when one object seen twice counts
        once."""
        if len(observations) < 2 or not self.space.suppresses_duplicates:
            return observations, measurements
        keep = self.space.distinct_observations(
            measurements, np.array([o.score for o in observations])
        )
        if keep.all():
            return observations, measurements
        self.counters.notes["duplicate_suppressed"] += int((~keep).sum())
        return [o for o, kept in zip(observations, keep, strict=True) if kept], measurements[keep]

    def _predict(self, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Every track moved on by dt_s; returns the predicted means (T, 8) and covariances
        (T, 8, 8)."""
        if not self.tracks:
            return np.zeros((0, STATE_DIM)), np.zeros((0, STATE_DIM, STATE_DIM))
        means = np.stack([t.mean for t in self.tracks])
        covariances = np.stack([t.covariance for t in self.tracks])
        acceleration_std = self.space.acceleration_std(means)
        sustained_std = self.space.sustained_acceleration_std(means)
        if self.adapting:
            # The scale is of the track's acceleration variance, white and sustained alike.
            scale = np.sqrt(np.stack([t.noise_scale for t in self.tracks]))
            acceleration_std *= scale
            if sustained_std is not None:
                sustained_std *= scale
        means, covariances = self.space.kalman.predict_many(
            means, covariances, acceleration_std, dt_s, sustained_std
        )
        for track, mean, covariance in zip(self.tracks, means, covariances, strict=True):
            # Views of the stacked arrays: _follow_the_camera shifts them in place.
            track.mean, track.covariance = mean, covariance
            track.age += 1
            track.time_since_update += 1
            track.lost_s += dt_s
        return means, covariances

    def _follow_the_camera(self, means: np.ndarray, measurements: np.ndarray) -> np.ndarray:
        """Every prediction moved by the frame's common motion, measured on the tracks matched
        last frame."""
        fresh = [
            i for i, t in enumerate(self.tracks) if t.is_confirmed and t.time_since_update == 1
        ]
        # While the measured pace holds the adaptive model off, the search starts from no motion
        # as well: on MOT17 at its own pace the prior cost up to 3.6 HOTA (MOT17-11, training
        # half) with the fixed noise, and nothing with the adaptive one (docs/tracker.md, "Pace").
        adaptive = self.space.adaptive_noise
        prior = self.state.camera_shift if self.adapting or not adaptive.enabled else None
        shift = self.space.camera_shift(means[fresh], measurements, prior) if fresh else None
        self.state.camera_shift = shift
        if shift is not None:
            # In place: each track's mean is a row of this array since _predict.
            means[:, :2] += shift
        return means

    def _match_cascade(
        self, costs: FrameCosts, detections: int
    ) -> tuple[list[Match], list[int], list[int]]:
        confirmed = [i for i, t in enumerate(self.tracks) if t.is_confirmed]
        return matching_cascade(
            sliced(costs.cascade),
            confirmed,
            list(range(detections)),
            [t.time_since_update for t in self.tracks],
            # With an age in seconds every live track has its level (the deletion bounds them).
            self.settings.max_age
            if self._max_age_s is None
            else max((t.time_since_update for t in self.tracks), default=0),
        )

    def _match_tentative_by_motion(
        self, costs: FrameCosts, unmatched_detections: list[int]
    ) -> tuple[list[Match], list[int]]:
        """The adaptation for low frame rates: tentative tracks on the same gated cost."""
        if not self.settings.tentative_motion_matching:
            return [], unmatched_detections
        tentative = [i for i, t in enumerate(self.tracks) if not t.is_confirmed]
        matches, _, unmatched_detections = min_cost_matching(
            sliced(costs.combined), tentative, unmatched_detections
        )
        return matches, unmatched_detections

    def _match_proximity(
        self,
        costs: FrameCosts,
        matched: list[Match],
        unmatched_tracks: list[int],
        unmatched_detections: list[int],
    ) -> tuple[list[Match], list[int], list[int]]:
        """Stage 2: tentative tracks still free, and confirmed ones matched last frame."""
        already = {i for i, _ in matched}
        # The frame intervals summed in lost_s may round just past a whole number of frames.
        recent_s = self._proximity_max_lost_s + 1e-9
        recent = [
            i
            for i in unmatched_tracks
            if self.tracks[i].time_since_update == 1 or self.tracks[i].lost_s <= recent_s
        ]
        candidates = [
            i for i, t in enumerate(self.tracks) if not t.is_confirmed and i not in already
        ] + recent
        chosen = set(recent)
        left_out = [i for i in unmatched_tracks if i not in chosen]
        matches, unmatched, unmatched_detections = min_cost_matching(
            sliced(costs.proximity), candidates, unmatched_detections
        )
        return matches, left_out + unmatched, unmatched_detections

    def _match_reclassified(
        self, costs: FrameCosts, unmatched_tracks: list[int], unmatched_detections: list[int]
    ) -> tuple[list[Match], list[int], list[int]]:
        """Stage 3b: confirmed tracks still free, and poses of another class standing on them."""
        confirmed = [i for i in unmatched_tracks if self.tracks[i].is_confirmed]
        tentative = [i for i in unmatched_tracks if not self.tracks[i].is_confirmed]
        matches, still_free, unmatched_detections = min_cost_matching(
            sliced(costs.reclassify), confirmed, unmatched_detections
        )
        if matches:
            self.counters.notes["reclassified"] += len(matches)
        return matches, still_free + tentative, unmatched_detections

    def _update_matched(
        self,
        matches: list[Match],
        observations: list[Observation],
        measurements: np.ndarray,
        means: np.ndarray,
        covariances: np.ndarray,
        dt_s: float,
    ) -> None:
        """Kalman update of the matched tracks from their predictions means (T, 8), covariances
        (T, 8, 8), dt_s after the last frame; with adaptive noise, a surprising measurement first
        adds the process noise of a manoeuvre that explains it (``_adapt``)."""
        if not matches:
            return
        rows, columns = [i for i, _ in matches], [j for _, j in matches]
        matched = [observations[j] for j in columns]
        stds = observation_stds(self.space, matched, measurements[columns])
        means, covariances = means[rows], covariances[rows]
        adaptive = self.adapting
        if self.space.adaptive_noise.enabled:
            innovations = self._innovations(means, covariances, measurements[columns], stds)
            # Confirmed and matched the frame before too (before mark_hit below resets it): a
            # track found again after misses has a long-range prediction, not the scene's pace.
            fresh = [
                k
                for k, i in enumerate(rows)
                if self.tracks[i].is_confirmed and self.tracks[i].time_since_update == 1
            ]
            if adaptive:
                covariances, scales = self._adapt(
                    rows, means, covariances, measurements[columns], stds, innovations, dt_s
                )
        means, covariances = self.space.kalman.update_many(
            means, covariances, measurements[columns], stds
        )
        for k, (track_index, observation) in enumerate(zip(rows, matched, strict=True)):
            track = self.tracks[track_index]
            track.mean, track.covariance = means[k], covariances[k]
            if adaptive:
                track.noise_scale, track.last_innovation = scales[k], innovations[k]
            track.gallery.add(observation.embedding)
            track.last_box_xyxy = observation.box_xyxy
            track.vote_class(observation.class_id, observation.class_name, observation.score)
            track.mark_hit(self.settings.n_init)
        if self.space.adaptive_noise.enabled:
            self._measure_pace(innovations[fresh])

    def _innovations(
        self, means: np.ndarray, covariances: np.ndarray, measurements: np.ndarray, stds: np.ndarray
    ) -> np.ndarray:
        """The residuals (K, 4) of measurements (K, 4) with stds (K, 4) from predictions (K, 8),
        (K, 8, 8), in units of their predicted std (the innovation covariance's diagonal)."""
        residuals = self.space.kalman.residuals(measurements, means[:, :MEASUREMENT_DIM])
        variances = np.diagonal(covariances, axis1=1, axis2=2)[:, :MEASUREMENT_DIM] + stds**2
        innovations: np.ndarray = residuals / np.sqrt(variances)
        return innovations

    def _measure_pace(self, innovations: np.ndarray) -> None:
        """Feed the pace meter the planar surprises of matched tracks' residuals in stds (K, 4);
        where the meter turns the adaptive model off, every track goes back to the default
        noise."""
        was_active = self._pace.active
        planar = 0.5 * (innovations[:, 0] ** 2 + innovations[:, 1] ** 2)
        self._pace.add(planar)
        if was_active and not self._pace.active:
            for track in self.tracks:
                track.noise_scale = np.ones(MEASUREMENT_DIM)
                track.last_innovation = np.zeros(MEASUREMENT_DIM)

    def _adapt(
        self,
        rows: list[int],
        means: np.ndarray,
        covariances: np.ndarray,
        measurements: np.ndarray,
        stds: np.ndarray,
        innovations: np.ndarray,
        dt_s: float,
    ) -> tuple[np.ndarray, np.ndarray]:
        """The adaptive noise of the matched tracks (rows), from their predictions (K, 8),
        (K, 8, 8), measurements (K, 4) with stds (K, 4) and residuals in stds (K, 4): the
        covariances with the noise of a likely manoeuvre added (kalman.with_manoeuvre_noise) and
        the new noise scales (K, 4) (kalman.adapt_noise_scales)."""
        settings = self.space.adaptive_noise
        kalman = self.space.kalman
        residuals = kalman.residuals(measurements, means[:, :MEASUREMENT_DIM])
        variances = np.diagonal(covariances, axis1=1, axis2=2)[:, :MEASUREMENT_DIM] + stds**2
        current = np.stack([self.tracks[i].noise_scale for i in rows])
        if settings.manoeuvre_prior > 0 and dt_s > 0:
            # A track that has surprised its filter before (noise scale > 1) is likelier to
            # manoeuvre again: its prior grows with its planar scale.
            prior: float | np.ndarray = settings.manoeuvre_prior
            if settings.manoeuvre_prior_follows_scale:
                prior = np.minimum(prior * current[:, 0], _MAX_MANOEUVRE_PRIOR)
            eligible = None
            if settings.manoeuvre_needs_persistence:
                last = np.stack([self.tracks[i].last_innovation for i in rows])
                eligible = (last * innovations > 0) & (np.abs(last) >= 1.0)
            covariances = kalman.with_manoeuvre_noise(
                covariances,
                residuals,
                variances,
                dt_s,
                prior,
                self.space.manoeuvre_components,
                eligible,
            )
        scales = adapt_noise_scales(
            current, innovations**2, settings.rate, settings.max_surprise, settings.max_scale
        )
        return covariances, scales

    def _mark_missed(self, unmatched_tracks: list[int]) -> None:
        for track_index in unmatched_tracks:
            self.tracks[track_index].mark_missed(self.settings.max_age, self._max_age_s)

    def _start_tracks(
        self,
        observations: list[Observation],
        measurements: np.ndarray,
        unmatched_detections: list[int],
    ) -> None:
        unmatched_detections = self._without_duplicates(measurements, unmatched_detections)
        if not unmatched_detections:
            return
        newcomers = [observations[j] for j in unmatched_detections]
        stds = observation_stds(self.space, newcomers, measurements[unmatched_detections])
        newborn_scale = self._newborn_noise_scale()
        # ByteTrack's rule: what a stream's first frame shows has no track to be confused with.
        first_frame = (
            self.settings.state_space == "image"
            and self.settings.image.confirm_first_frame
            and self._updates == 1
            and not self.tracks
        )
        for observation, measurement_std in zip(newcomers, stds, strict=True):
            mean, covariance = self.space.kalman.initiate(
                observation.measurement,
                measurement_std,
                self.space.initial_velocity_std(observation.measurement),
            )
            gallery = AppearanceGallery(self.settings.gallery_size)
            gallery.add(observation.embedding)
            life = Life.CONFIRMED if self.settings.n_init <= 1 or first_frame else Life.TENTATIVE
            track = TrackRecord(
                track_id=self.state.ids(),
                class_id=observation.class_id,
                class_name=observation.class_name,
                mean=mean,
                covariance=covariance,
                gallery=gallery,
                life=life,
                last_box_xyxy=observation.box_xyxy,
                noise_scale=newborn_scale.copy(),
            )
            track.vote_class(observation.class_id, observation.class_name, observation.score)
            self.tracks.append(track)

    def _newborn_noise_scale(self) -> np.ndarray:
        """(4,) the process-noise scale a new track starts with (AdaptiveNoiseSettings)."""
        adaptive = self.space.adaptive_noise
        if not self.adapting or adaptive.newborn_scale == "default":
            return np.ones(MEASUREMENT_DIM)
        confirmed = [t.noise_scale for t in self.tracks if t.is_confirmed]
        if not confirmed:
            return np.ones(MEASUREMENT_DIM)
        # The (upper) median by a sort: np.median's machinery costs more at tracker sizes.
        ordered: np.ndarray = np.sort(np.stack(confirmed), axis=0)[len(confirmed) // 2]
        return ordered

    def _without_duplicates(
        self, measurements: np.ndarray, detection_indices: list[int]
    ) -> list[int]:
        """Drop (and count) detections that sit on a track matched this frame, whatever its
        class."""
        if not self.space.suppresses_duplicates or not detection_indices:
            return detection_indices
        fresh = [t for t in self.tracks if t.time_since_update == 0]
        if not fresh:
            return detection_indices
        duplicate = self.space.duplicates(
            np.stack([t.mean for t in fresh]), measurements[detection_indices]
        )
        self.counters.notes["duplicate_not_started"] += int(duplicate.sum())
        return [
            j
            for j, is_duplicate in zip(detection_indices, duplicate, strict=True)
            if not is_duplicate
        ]

    def _remove_deleted(self) -> None:
        self.state.tracks = [t for t in self.tracks if t.life is not Life.DELETED]

    def _as_messages(self) -> list[Track]:
        if not self.tracks:
            return []
        fields = self.space.track_fields(np.stack([t.mean for t in self.tracks]))
        return [
            Track(
                track_id=t.track_id,
                class_id=t.class_id,
                class_name=t.class_name,
                state=t.wire_state,
                covariance=t.covariance.tolist(),
                age=t.age,
                hits=t.hits,
                time_since_update=t.time_since_update,
                **extra,
            )
            for t, extra in zip(self.tracks, fields, strict=True)
        ]
