"""GlomotTracker: one camera stream's online GNN tracking (the paper's Figure 3).

Per keyframe: expire the pool's old nodes; source nodes = the tracks matched at the last keyframe
plus the pool's virtual nodes (advanced by the node motion status update); prune the bipartite
graph to the new detections (same class only); SMPNet scores every kept edge; the Hungarian
assignment over the scores, keeping pairs at match_threshold or more, matches one to one. A
matched track takes the detection (velocity over velocity_baseline_s, embedding averaged);
an unmatched confirmed track enters the pool, an unmatched tentative one dies; an unmatched
detection scored new_track_min_score or more starts a tentative track, confirmed after n_init
hits. One instance serves one stream; IDs come from a TrackIdAllocator that may be shared.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linear_sum_assignment

from fleetsight.common.geometry import quaternion_from_yaw
from fleetsight.proto.messages import Track, Transform, Velocity

from ..deepsort.bookkeeping import FrameClock, FrameRejected, InputCounters, TrackIdAllocator
from ..deepsort.observation import Observation
from .buffer import GlomotTrack, NodeBufferPool, source_nodes
from .features import DetectionNodes, camera_shift, prune, pseudo_depth
from .network import SMPNet, edge_graph, load_weights
from .settings import GlomotSettings
from .smoothing import BoxSmoother, smoothed_box


@dataclass
class GlomotState:
    """What must survive a restart for IDs to stay stable (state.py writes it)."""

    active: list[GlomotTrack] = field(default_factory=list)
    pool: list[GlomotTrack] = field(default_factory=list)
    ids: TrackIdAllocator = field(default_factory=TrackIdAllocator)
    clock: FrameClock = field(default_factory=FrameClock)
    now_s: float = 0.0
    image_height: float = 0.0


@dataclass(frozen=True)
class GlomotStep:
    tracks: list[Track]
    frame_rejected: str | None = None
    observations_rejected: dict[str, int] = field(default_factory=dict)
    notes: tuple[str, ...] = ()


class GlomotTracker:
    """step(seq, time_s, observations) for streams; update(observations, dt_s) is the algorithm."""

    def __init__(
        self,
        settings: GlomotSettings,
        state: GlomotState | None = None,
        model: SMPNet | None = None,
    ) -> None:
        self.settings = settings
        self.model = model if model is not None else load_weights(settings.weights)
        self.state = state if state is not None else GlomotState()
        self.pool = NodeBufferPool(settings.max_age_s)
        self.pool.nodes = self.state.pool
        self.counters = InputCounters()
        self._known = None if settings.known_class_ids is None else set(settings.known_class_ids)
        self._smooths = settings.state_space == "image" and settings.reported_box == "smoothed"
        self._smoother = BoxSmoother()

    @property
    def tracks(self) -> list[GlomotTrack]:
        """Every live track: matched at the last keyframe, then the pool's."""
        return self.state.active + self.pool.nodes

    def step(
        self,
        seq: int,
        time_s: float,
        observations: list[Observation],
        image_height: float | None = None,
        messages: bool = True,
    ) -> GlomotStep:
        """The stream entry point: frame order and classes checked, refusals counted."""
        try:
            dt_s, notes = self.state.clock.advance(seq, time_s, self.settings.max_frame_interval_s)
        except FrameRejected as refusal:
            self.counters.frames_rejected[refusal.reason] += 1
            return GlomotStep(self._as_messages() if messages else [], refusal.reason)
        rejected: Counter[str] = Counter()
        admitted = []
        for observation in observations:
            if self._known is not None and observation.class_id not in self._known:
                rejected["unknown_class"] += 1
            else:
                admitted.append(observation)
        self.counters.frames_processed += 1
        self.counters.observations_accepted += len(admitted)
        self.counters.observations_rejected.update(rejected)
        self.counters.notes.update(notes)
        tracks = self.update(admitted, dt_s, image_height, messages)
        return GlomotStep(tracks, None, dict(rejected), tuple(notes))

    def update(
        self,
        observations: list[Observation],
        dt_s: float,
        image_height: float | None = None,
        messages: bool = True,
    ) -> list[Track]:
        """One keyframe dt_s seconds after the previous one."""
        state = self.state
        state.now_s += dt_s
        self.pool.expire(state.now_s)
        detections = self._detection_nodes(observations, image_height)
        sources = self.tracks
        for track in sources:
            track.age += 1
            track.time_since_update += 1
        matches = self._associate(sources, observations, detections)
        matched_sources = {i for i, _ in matches}
        self._smooth([(sources[i], j) for i, j in matches], detections)
        for i, j in matches:
            self._take(sources[i], observations[j], detections, j)
        active = [sources[i] for i, _ in sorted(matches)]
        for index, track in enumerate(sources):
            if index in matched_sources:
                self.pool.release(track)
            elif track.confirmed and not self.pool.holds(track):
                self.pool.cache(track)
        matched_detections = {j for _, j in matches}
        world = self.settings.state_space == "world"
        birth = (self.settings.world if world else self.settings).new_track_min_score
        for j, observation in enumerate(observations):
            if j not in matched_detections and observation.score >= birth:
                active.append(self._new_track(observation, detections, j))
        state.active = active
        return self._as_messages() if messages else []

    def scores(
        self, observations: list[Observation], image_height: float | None = None
    ) -> np.ndarray:
        """(S, D) edge scores of the live tracks against observations at the current time (0 on
        pruned edges); for inspection and tests."""
        detections = self._detection_nodes(observations, image_height)
        return self._edge_scores(self.tracks, observations, detections)

    # -- association ------------------------------------------------------------------------

    def _associate(
        self,
        sources: list[GlomotTrack],
        observations: list[Observation],
        detections: DetectionNodes,
    ) -> list[tuple[int, int]]:
        if not sources or not observations:
            return []
        scores = self._edge_scores(sources, observations, detections)
        world = self.settings.state_space == "world"
        threshold = self.settings.world.match_threshold if world else self.settings.match_threshold
        return assign(scores, threshold)

    def _edge_scores(
        self,
        sources: list[GlomotTrack],
        observations: list[Observation],
        detections: DetectionNodes,
    ) -> np.ndarray:
        s = self.settings
        if not sources or not observations:
            return np.zeros((len(sources), len(observations)))
        dim = None if detections.embedding is None else detections.embedding.shape[1]
        nodes = source_nodes(sources, self.state.now_s, s.velocity_decay_s, dim)
        if s.camera_motion and s.state_space == "image":
            fresh = np.array([t.time_since_update == 1 for t in sources], dtype=bool)
            nodes.shift = camera_shift(nodes.predicted_box(s.motion_update)[fresh], detections.box)
        mask = prune(
            nodes,
            detections,
            s.pruning.mode,
            s.pruning.max_distance,
            s.pruning.distance_per_second,
            s.pruning.k,
            s.motion_update,
            s.world.covariance_sigmas if s.state_space == "world" else 0.0,
        )
        classes = np.array([t.class_id for t in sources])
        mask &= classes[:, None] == np.array([o.class_id for o in observations])[None, :]
        if s.state_space == "world" and s.world.heading_gate_deg is not None:
            mask &= _heading_gate(sources, observations, np.deg2rad(s.world.heading_gate_deg))
        graph = edge_graph(nodes, detections, mask, s.motion_update)
        scores = np.zeros(mask.shape)
        scores[graph.source, graph.detection] = self.model.edge_scores(graph)
        return scores

    # -- nodes ------------------------------------------------------------------------------

    def _detection_nodes(
        self, observations: list[Observation], image_height: float | None
    ) -> DetectionNodes:
        boxes = np.array([self._box(o) for o in observations], dtype=float).reshape(-1, 4)
        if self.settings.state_space == "world" or not len(boxes):
            depth = np.zeros(len(boxes))
        else:
            # Without the image's height (a caller that does not know it) the lowest box bottom
            # seen so far stands in for it.
            bottom = float((boxes[:, 1] + boxes[:, 3] / 2).max())
            self.state.image_height = max(self.state.image_height, bottom)
            height = image_height if image_height else self.state.image_height
            depth = pseudo_depth(boxes, height, self.settings.pseudo_depth)
        has = np.array([o.embedding is not None for o in observations], dtype=bool)
        embedding = None
        if has.any():
            dim = len(next(o.embedding for o in observations if o.embedding is not None))
            embedding = np.zeros((len(observations), dim))
            for row, o in enumerate(observations):
                if o.embedding is not None and len(o.embedding) == dim:
                    embedding[row] = o.embedding
                else:
                    has[row] = False
        return DetectionNodes(boxes, depth, embedding, has)

    def _box(self, observation: Observation) -> list[float]:
        m = observation.measurement
        if self.settings.state_space == "world":
            size = self.settings.world.object_size_m
            return [m[0], m[1], size, size]
        return [m[0], m[1], m[2] * m[3], m[3]]

    def _std(self, observation: Observation) -> float:
        if self.settings.state_space != "world" or observation.measurement_std is None:
            return 0.0
        return float(np.max(observation.measurement_std[:2])) / self.settings.world.object_size_m

    def _take(
        self, track: GlomotTrack, observation: Observation, detections: DetectionNodes, j: int
    ) -> None:
        box = detections.box[j]
        now = self.state.now_s
        if now > track.time_s:
            track.history.append((track.time_s, track.box[:2].copy()))
            baseline = self.settings.velocity_baseline_s
            old_enough = [k for k, (t, _) in enumerate(track.history) if now - t >= baseline]
            # The newest observation at least the baseline back (the oldest when none is); older
            # ones are no longer needed.
            reference = old_enough[-1] if old_enough else 0
            del track.history[:reference]
            ref_time, ref_centre = track.history[0]
            track.velocity = (box[:2] - ref_centre) / (now - ref_time)
            track.has_velocity = True
        track.box, track.time_s, track.depth = (
            box.copy(),
            self.state.now_s,
            float(detections.depth[j]),
        )
        track.box_xyxy = observation.box_xyxy
        track.std = self._std(observation)
        if _yaw_trusted(observation):  # a pose read back to front keeps the track's heading
            track.yaw = float(observation.measurement[2])
        track.z = float(observation.measurement[3])
        if observation.embedding is not None:
            if track.embedding is None or len(track.embedding) != len(observation.embedding):
                track.embedding = observation.embedding
            else:
                mixed = (
                    self.settings.embedding_momentum * track.embedding
                    + (1 - self.settings.embedding_momentum) * observation.embedding
                )
                track.embedding = mixed / max(float(np.linalg.norm(mixed)), 1e-12)
        track.hits += 1
        track.time_since_update = 0
        if track.hits >= self.settings.n_init:
            track.confirmed = True

    def _smooth(self, pairs: list[tuple[GlomotTrack, int]], detections: DetectionNodes) -> None:
        """reported_box "smoothed": the matched tracks' box filters take their detections; a
        filter last updated more than smoothing_max_gap_s ago restarts at its detection (across
        such gaps the velocity is too unsure for the filter to improve on the box), as does a
        track without one (restored from a state saved before the filter existed)."""
        if not self._smooths:
            return
        now = self.state.now_s
        recent: list[tuple[GlomotTrack, int]] = []
        restarted: list[tuple[GlomotTrack, int]] = []
        for track, j in pairs:
            fresh = now - track.time_s <= self.settings.smoothing_max_gap_s
            fresh = fresh and track.smoothed is not None
            (recent if fresh else restarted).append((track, j))
        for track, j in restarted:
            track.smoothed = self._smoother.start(detections.box[j])
        states = self._smoother.update_many(
            [t.smoothed for t, _ in recent if t.smoothed is not None],
            detections.box[[j for _, j in recent]].reshape(-1, 4),
            np.array([max(now - t.time_s, 1e-6) for t, _ in recent]),
        )
        for (track, _), state in zip(recent, states, strict=True):
            track.smoothed = state

    def _new_track(
        self, observation: Observation, detections: DetectionNodes, j: int
    ) -> GlomotTrack:
        track = GlomotTrack(
            track_id=self.state.ids(),
            class_id=observation.class_id,
            class_name=observation.class_name,
            box=detections.box[j].copy(),
            time_s=self.state.now_s,
            depth=float(detections.depth[j]),
            embedding=observation.embedding,
            confirmed=self.settings.n_init <= 1,
            std=self._std(observation),
            box_xyxy=observation.box_xyxy,
            yaw=float(observation.measurement[2]),
            z=float(observation.measurement[3]),
        )
        if self._smooths:
            track.smoothed = self._smoother.start(track.box)
        return track

    # -- output -----------------------------------------------------------------------------

    def _as_messages(self) -> list[Track]:
        out = []
        for track in self.tracks:
            state = (
                "tentative" if not track.confirmed else ("lost" if track.in_pool else "confirmed")
            )
            vx, vy = (float(v) for v in track.velocity)
            fields: dict[str, object] = {
                "velocity": Velocity(linear_mps=[vx, vy, 0.0], angular_radps=[0.0, 0.0, 0.0])
            }
            if self.settings.state_space == "world":
                fields["pose"] = Transform(
                    translation_m=[float(track.box[0]), float(track.box[1]), track.z],
                    rotation_xyzw=quaternion_from_yaw(track.yaw),
                )
            else:
                fields["box_xyxy"] = reported_xyxy(track).tolist()
            out.append(
                Track(
                    track_id=track.track_id,
                    class_id=track.class_id,
                    class_name=track.class_name,
                    state=state,
                    age=track.age,
                    hits=track.hits,
                    time_since_update=track.time_since_update,
                    **fields,
                )
            )
        return out


def _heading_gate(
    sources: list[GlomotTrack], observations: list[Observation], gate_rad: float
) -> np.ndarray:
    """(S, D) bool: edges whose headings differ by at most gate_rad; a pose whose yaw is not to
    be trusted (flagged unreliable: its yaw std is UNRELIABLE_YAW_STD_RAD) passes every gate."""
    track_yaw = np.array([t.yaw for t in sources], dtype=float)
    pose_yaw = np.array([o.measurement[2] for o in observations], dtype=float)
    trusted = np.array([_yaw_trusted(o) for o in observations], dtype=bool)
    turn = np.abs((pose_yaw[None, :] - track_yaw[:, None] + np.pi) % (2 * np.pi) - np.pi)
    gate: np.ndarray = (turn <= gate_rad) | ~trusted[None, :]
    return gate


def _yaw_trusted(observation: Observation) -> bool:
    """False for a pose flagged unreliable (its yaw std is UNRELIABLE_YAW_STD_RAD)."""
    std = observation.measurement_std
    return std is None or bool(std[2] < 1.0)


def assign(scores: np.ndarray, threshold: float) -> list[tuple[int, int]]:
    """One-to-one matches (source, detection) maximising the summed score over pairs scored at
    threshold or more (the Hungarian algorithm; lower pairs are never chosen)."""
    if not scores.size:
        return []
    allowed = scores >= threshold
    if not allowed.any():
        return []
    cost = np.where(allowed, -scores, 1e6)
    rows, columns = linear_sum_assignment(cost)
    return [(int(i), int(j)) for i, j in zip(rows, columns, strict=True) if allowed[i, j]]


def reported_xyxy(track: GlomotTrack) -> np.ndarray:
    """(4,) [x1, y1, x2, y2] the box an image-space track reports: its smoothed box where it has
    a filter (reported_box smoothed), else its last detection's."""
    box = track.box if track.smoothed is None else smoothed_box(track.smoothed[0])
    cx, cy, w, h = (float(v) for v in box)
    return np.array([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2])
