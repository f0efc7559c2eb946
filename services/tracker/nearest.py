"""The simple tracker: nearest-neighbour assignment on the floor with constant-velocity prediction.

This is the foundation's stand-in for the adapted DeepSORT. Each frame:

1. predict every track forward by its velocity;
2. assign poses to tracks of the same class by minimum total distance (Hungarian), gated;
3. update matched tracks (alpha-beta smoothing of position, velocity and heading);
4. age unmatched tracks: tentative ones die at once, others turn `lost` and die after max_age;
5. start a tentative track for every unmatched pose; confirm it after n_init hits.

IDs come from a counter owned by the tracker instance.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linear_sum_assignment

from fleetsight.common.geometry import quaternion_from_yaw, wrap_angle, yaw_from_quaternion
from fleetsight.proto.messages import Pose, Track, Transform, Velocity

from .settings import NearestNeighbourSettings

_UNASSIGNABLE = 1e9


@dataclass
class _TrackState:
    track_id: int
    class_id: int
    class_name: str
    position: np.ndarray  # (2,) metres
    yaw: float
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(2))  # (2,) metres per second
    yaw_rate: float = 0.0
    state: str = "tentative"
    age: int = 1
    hits: int = 1
    time_since_update: int = 0


@dataclass(frozen=True)
class Observation:
    """One pose on the floor: position (2,) metres, heading radians."""

    class_id: int
    class_name: str
    position: np.ndarray
    yaw: float

    @classmethod
    def from_pose(cls, pose: Pose, frame: str) -> Observation:
        transform = pose.world if frame == "world" and pose.world is not None else pose.camera
        return cls(
            class_id=pose.class_id,
            class_name=pose.class_name,
            position=np.asarray(transform.translation_m[:2], dtype=float),
            yaw=yaw_from_quaternion(transform.rotation_xyzw),
        )


class NearestNeighbourTracker:
    """update(observations, dt) -> tracks. One instance per camera stream."""

    def __init__(self, settings: NearestNeighbourSettings, next_id: Callable[[], int]) -> None:
        self.settings = settings
        self._next_id = next_id
        self._tracks: list[_TrackState] = []

    def update(self, observations: list[Observation], dt_s: float) -> list[Track]:
        self._predict(dt_s)
        matches, unmatched_tracks, unmatched_observations = self._associate(observations)
        for track_index, observation_index in matches:
            self._correct(self._tracks[track_index], observations[observation_index], dt_s)
        self._age(unmatched_tracks)
        for observation_index in unmatched_observations:
            self._start(observations[observation_index])
        return [self._as_message(track) for track in self._tracks]

    def _predict(self, dt_s: float) -> None:
        for track in self._tracks:
            track.position = track.position + track.velocity * dt_s
            track.yaw = wrap_angle(track.yaw + track.yaw_rate * dt_s)
            track.age += 1

    def _associate(
        self, observations: list[Observation]
    ) -> tuple[list[tuple[int, int]], list[int], list[int]]:
        if not self._tracks or not observations:
            return [], list(range(len(self._tracks))), list(range(len(observations)))
        track_positions = np.array([t.position for t in self._tracks])
        observed_positions = np.array([o.position for o in observations])
        cost = np.linalg.norm(track_positions[:, None, :] - observed_positions[None, :, :], axis=2)
        same_class = np.array(
            [[t.class_id == o.class_id for o in observations] for t in self._tracks]
        )
        cost[(cost > self.settings.gate_m) | ~same_class] = _UNASSIGNABLE
        rows, cols = linear_sum_assignment(cost)
        matches = [(r, c) for r, c in zip(rows, cols, strict=True) if cost[r, c] < _UNASSIGNABLE]
        matched_tracks = {r for r, _ in matches}
        matched_observations = {c for _, c in matches}
        return (
            matches,
            [i for i in range(len(self._tracks)) if i not in matched_tracks],
            [j for j in range(len(observations)) if j not in matched_observations],
        )

    def _correct(self, track: _TrackState, observation: Observation, dt_s: float) -> None:
        alpha, beta = self.settings.position_gain, self.settings.velocity_gain
        residual = observation.position - track.position
        track.position = track.position + alpha * residual
        track.velocity = track.velocity + beta * residual / max(dt_s, 1e-3)
        yaw_residual = wrap_angle(observation.yaw - track.yaw)
        track.yaw = wrap_angle(track.yaw + alpha * yaw_residual)
        track.yaw_rate += beta * yaw_residual / max(dt_s, 1e-3)
        track.hits += 1
        track.time_since_update = 0
        if track.state == "lost" or (
            track.state == "tentative" and track.hits >= self.settings.n_init
        ):
            track.state = "confirmed"

    def _age(self, unmatched: list[int]) -> None:
        survivors = []
        unmatched_set = set(unmatched)
        for index, track in enumerate(self._tracks):
            if index in unmatched_set:
                track.time_since_update += 1
                if track.state == "tentative" or track.time_since_update > self.settings.max_age:
                    continue
                track.state = "lost"
                # A lost robot is assumed to have stopped: coasting on old velocity drifts away.
                track.velocity = np.zeros(2)
                track.yaw_rate = 0.0
            survivors.append(track)
        self._tracks = survivors

    def _start(self, observation: Observation) -> None:
        track = _TrackState(
            track_id=self._next_id(),
            class_id=observation.class_id,
            class_name=observation.class_name,
            position=observation.position.copy(),
            yaw=observation.yaw,
        )
        if self.settings.n_init <= 1:
            track.state = "confirmed"
        self._tracks.append(track)

    @staticmethod
    def _as_message(track: _TrackState) -> Track:
        return Track(
            track_id=track.track_id,
            class_id=track.class_id,
            class_name=track.class_name,
            state=track.state,
            pose=Transform(
                translation_m=[float(track.position[0]), float(track.position[1]), 0.0],
                rotation_xyzw=quaternion_from_yaw(track.yaw),
            ),
            velocity=Velocity(
                linear_mps=[float(track.velocity[0]), float(track.velocity[1]), 0.0],
                angular_radps=[0.0, 0.0, float(track.yaw_rate)],
            ),
            age=track.age,
            hits=track.hits,
            time_since_update=track.time_since_update,
        )


def frame_interval_s(previous_capture_ns: int | None, capture_ns: int, fallback_s: float) -> float:
    """Seconds between two captures; the fallback for the first frame or a clock step back."""
    if previous_capture_ns is None or capture_ns <= previous_capture_ns:
        return fallback_s
    return min((capture_ns - previous_capture_ns) / 1e9, 10.0)
