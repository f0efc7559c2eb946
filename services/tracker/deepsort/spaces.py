"""The two state spaces the tracker runs in: image boxes and the world ground plane.

A space supplies what differs between them: the noise figures, the stage-2 proximity cost
(1 - IoU for boxes, floor distance for poses) and how a state becomes a wire Track's fields.
State layout: image (cx, cy, aspect, h, vcx, vcy, vaspect, vh) in pixels and pixels per second;
world (x, y, yaw, z, vx, vy, yaw_rate, vz) in metres, radians and per second.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from fleetsight.common.geometry import quaternion_from_yaw
from fleetsight.proto.messages import Transform, Velocity

from ..kalman import ConstantVelocityKalman, wrap_angles
from .observation import Observation
from .settings import AdaptiveNoiseSettings, ImageSpaceSettings, WorldSpaceSettings

_MIN_HEIGHT_PX = 1.0


class StateSpace(Protocol):
    frame_id: str
    # False: duplicates() and distinct_observations() never drop anything.
    suppresses_duplicates: bool
    # The cascade admits pairs with proximity cost <= this; None: any.
    cascade_max_proximity: float | None
    kalman: ConstantVelocityKalman
    proximity_threshold: float
    adaptive_noise: AdaptiveNoiseSettings
    # Measurement components whose jumps can be manoeuvres (kalman.with_manoeuvre_noise).
    manoeuvre_components: tuple[int, ...]

    def measurement_std(self, measurements: np.ndarray) -> np.ndarray:
        """Default measurement std (N, 4) at measurements or predicted measurements (N, 4)."""

    def acceleration_std(self, means: np.ndarray) -> np.ndarray:
        """Process noise std (N, 4) at states (N, 8)."""

    def sustained_acceleration_std(self, means: np.ndarray) -> np.ndarray | None:
        """Std (N, 4) of an acceleration held over a frame interval at states (N, 8)
        (kalman.ConstantVelocityKalman.predict_many); None: none."""

    def initial_velocity_std(self, measurement: np.ndarray) -> np.ndarray:
        """Std (4,) of a new track's unknown rates."""

    def proximity_cost(self, means: np.ndarray, measurements: np.ndarray) -> np.ndarray:
        """Stage-2 cost (N, M); pairs below proximity_threshold are admissible."""

    def track_fields(self, means: np.ndarray) -> list[dict[str, object]]:
        """pose / box_xyxy / velocity of wire Tracks for states (N, 8)."""

    def duplicates(self, means: np.ndarray, measurements: np.ndarray) -> np.ndarray:
        """(M,) bool: which measurements (M, 4) sit on top of a track state (N, 8) just updated."""

    def distinct_observations(self, measurements: np.ndarray, scores: np.ndarray) -> np.ndarray:
        """(M,) bool: the measurements (M, 4) to keep when some are one object seen twice."""

    def same_object(self, means: np.ndarray, measurements: np.ndarray) -> np.ndarray | None:
        """(N, M) bool: pairs so close that the measurement can only be that track's object,
        whatever class the detector gave it; None: the space has no such test (no pair)."""

    def own_std_floor(self, measurements: np.ndarray) -> np.ndarray:
        """(M, 4): the smallest std an observation's own noise estimate may claim."""

    def camera_shift(
        self, means: np.ndarray, measurements: np.ndarray, prior: np.ndarray | None = None
    ) -> np.ndarray | None:
        """(2,) the frame's common motion of the measurements (M, 4) from the tracks (N, 8) matched
        last frame, to add to every prediction; None when there is none to measure (or nothing
        moves). prior (2,): the last frame's shift, searched around first (a camera's motion is
        smooth; a fast pan moves everyone further than the search radius)."""


class ImageSpace:
    """Boxes in pixels; the noise scales with the box height as in DeepSORT."""

    frame_id = "image"
    suppresses_duplicates = False

    def __init__(self, settings: ImageSpaceSettings) -> None:
        self.settings = settings
        self.kalman = ConstantVelocityKalman()
        self.adaptive_noise = settings.adaptive_noise
        # The centre moves; a box's size and shape jump with occlusion and the detector, not with
        # motion.
        self.manoeuvre_components: tuple[int, ...] = (0, 1)
        self.proximity_threshold = settings.max_iou_distance
        self.cascade_max_proximity = (
            1.0 - settings.cascade_min_iou if settings.cascade_min_iou else None
        )

    def measurement_std(self, measurements: np.ndarray) -> np.ndarray:
        return _height_relative(
            measurements[:, 3],
            self.settings.measurement_std_per_height,
            self.settings.aspect_measurement_std,
        )

    def acceleration_std(self, means: np.ndarray) -> np.ndarray:
        return _height_relative(
            means[:, 3],
            self.settings.acceleration_std_per_height,
            self.settings.aspect_acceleration_std,
        )

    def sustained_acceleration_std(self, means: np.ndarray) -> np.ndarray | None:
        per_height = self.settings.sustained_acceleration_std_per_height
        if not per_height:
            return None
        # The aspect keeps its white noise only: a box's shape jumps, it does not accelerate.
        return _height_relative(means[:, 3], per_height, 0.0)

    def initial_velocity_std(self, measurement: np.ndarray) -> np.ndarray:
        relative = self.settings.initial_velocity_std_per_height * max(
            measurement[3], _MIN_HEIGHT_PX
        )
        return np.array([relative, relative, self.settings.aspect_measurement_std, relative])

    def proximity_cost(self, means: np.ndarray, measurements: np.ndarray) -> np.ndarray:
        return 1.0 - box_iou(boxes_xyxy(means[:, :4]), boxes_xyxy(measurements))

    def own_std_floor(self, measurements: np.ndarray) -> np.ndarray:
        return np.zeros((len(measurements), 4))

    def camera_shift(
        self, means: np.ndarray, measurements: np.ndarray, prior: np.ndarray | None = None
    ) -> np.ndarray | None:
        s = self.settings
        if (
            not s.camera_motion_compensation
            or min(len(means), len(measurements)) < s.camera_motion_min_matches
        ):
            return None
        if prior is not None and s.camera_motion_prior:
            shift = self._residual_shift(means, measurements, prior)
            if shift is not None:
                return shift
        return self._residual_shift(means, measurements, np.zeros(2))

    def _residual_shift(
        self, means: np.ndarray, measurements: np.ndarray, guess: np.ndarray
    ) -> np.ndarray | None:
        """guess (2,) plus the median offset of the tracks' (N, 8) nearest measurements (M, 4)
        around means + guess; None when too few lie within camera_motion_max_offset."""
        s = self.settings
        dx = measurements[None, :, 0] - (means[:, 0, None] + guess[0])  # (N, M) px
        dy = measurements[None, :, 1] - (means[:, 1, None] + guess[1])
        squared = dx * dx + dy * dy
        rows = np.arange(len(means))
        # Each track's nearest detection; the median shrugs off a shared one.
        nearest = squared.argmin(axis=1)
        close = squared[rows, nearest] < (s.camera_motion_max_offset * means[:, 3]) ** 2
        if np.count_nonzero(close) < s.camera_motion_min_matches:
            return None
        # The median: pedestrians walking their own ways are outliers to the camera's motion.
        rows, nearest = rows[close], nearest[close]
        return guess + np.array([_median(dx[rows, nearest]), _median(dy[rows, nearest])])

    def duplicates(self, means: np.ndarray, measurements: np.ndarray) -> np.ndarray:
        # Image boxes may overlap legitimately (people in crowds, robots seen at an angle): no
        # suppression.
        return np.zeros(len(measurements), dtype=bool)

    def distinct_observations(self, measurements: np.ndarray, scores: np.ndarray) -> np.ndarray:
        return np.ones(len(measurements), dtype=bool)

    def same_object(self, means: np.ndarray, measurements: np.ndarray) -> np.ndarray | None:
        return None  # boxes may overlap legitimately: no pair is one object by position alone

    def track_fields(self, means: np.ndarray) -> list[dict[str, object]]:
        boxes = boxes_xyxy(means[:, :4]).tolist()
        rates = means[:, 4:6].tolist()
        # Image velocities are pixels per second of the box centre (proto Velocity: the set's
        # frame_id "image" tells a reader these are pixels).
        return [
            {
                "box_xyxy": box,
                "velocity": Velocity(linear_mps=[vx, vy, 0.0], angular_radps=[0.0, 0.0, 0.0]),
            }
            for box, (vx, vy) in zip(boxes, rates, strict=True)
        ]


class WorldSpace:
    """Poses on the floor in metres; gates and noise are metric, independent of the camera."""

    frame_id = "world"
    suppresses_duplicates = True

    def __init__(self, settings: WorldSpaceSettings) -> None:
        self.settings = settings
        self.kalman = ConstantVelocityKalman(angular=(2,))
        self.adaptive_noise = settings.adaptive_noise
        # x, y and the heading (a turn); not the height.
        self.manoeuvre_components: tuple[int, ...] = (0, 1, 2)
        self.proximity_threshold = 1.0
        self.cascade_max_proximity: float | None = None

    def measurement_std(self, measurements: np.ndarray) -> np.ndarray:
        s = self.settings
        return np.tile(
            [s.position_std_m, s.position_std_m, s.yaw_std_rad, s.height_std_m],
            (len(measurements), 1),
        )

    def acceleration_std(self, means: np.ndarray) -> np.ndarray:
        s = self.settings
        row = [
            s.acceleration_std_mps2,
            s.acceleration_std_mps2,
            s.yaw_acceleration_std,
            s.height_acceleration_std,
        ]
        return np.tile(row, (len(means), 1))

    def sustained_acceleration_std(self, means: np.ndarray) -> np.ndarray | None:
        return None  # robots' motion is tuned on the floor with the white noise alone

    def initial_velocity_std(self, measurement: np.ndarray) -> np.ndarray:
        s = self.settings
        return np.array(
            [s.initial_velocity_std_mps, s.initial_velocity_std_mps, s.initial_yaw_rate_std, 0.1]
        )

    def proximity_cost(self, means: np.ndarray, measurements: np.ndarray) -> np.ndarray:
        cost = _floor_distances(means, measurements) / self.settings.proximity_gate_m
        # A pose facing another way is another robot, or a bad solve that would fling the track's
        # velocity: close on the floor is not enough.
        turn = np.abs(wrap_angles(measurements[None, :, 2] - means[:, None, 2]))
        return np.where(turn <= self.settings.proximity_yaw_gate_rad, cost, np.inf)

    def own_std_floor(self, measurements: np.ndarray) -> np.ndarray:
        # A pose's covariance comes from its Jacobian and residuals: it misses the model's own
        # errors (keypoint bias, a wrong class), so alone it can be overconfident and starve the
        # gate (docs/tracker.md, "Configuration": pose_std_floor_fraction).
        return self.settings.pose_std_floor_fraction * self.measurement_std(measurements)

    def camera_shift(
        self, means: np.ndarray, measurements: np.ndarray, prior: np.ndarray | None = None
    ) -> np.ndarray | None:
        return None  # the world frame does not move with the camera

    def duplicates(self, means: np.ndarray, measurements: np.ndarray) -> np.ndarray:
        # Two robots cannot stand closer than their own size: a second pose this close to a track
        # matched this frame is the same robot seen twice (a duplicate detection Soft-NMS kept).
        if not len(means) or not len(measurements):
            return np.zeros(len(measurements), dtype=bool)
        nearest_m = _floor_distances(measurements, means).min(axis=1)
        duplicate: np.ndarray = nearest_m < self.settings.duplicate_distance_m
        return duplicate

    def distinct_observations(self, measurements: np.ndarray, scores: np.ndarray) -> np.ndarray:
        # Greedy non-maximum suppression on the floor, best score first, whatever the class: the
        # detector keeps decayed duplicates (Soft-NMS) and sometimes two readings of one robot's
        # type.
        keep = np.ones(len(measurements), dtype=bool)
        if len(measurements) < 2 or self.settings.duplicate_distance_m == 0:
            return keep
        distance = _floor_distances(measurements, measurements)
        for index in np.argsort(-scores, kind="stable"):
            if keep[index]:
                too_close = distance[index] < self.settings.duplicate_distance_m
                too_close[index] = False
                keep &= ~too_close
        return keep

    def same_object(self, means: np.ndarray, measurements: np.ndarray) -> np.ndarray:
        return _floor_distances(means, measurements) < self.settings.reclassify_distance_m

    def track_fields(self, means: np.ndarray) -> list[dict[str, object]]:
        return [
            {
                "pose": Transform(translation_m=[x, y, z], rotation_xyzw=quaternion_from_yaw(yaw)),
                "velocity": Velocity(linear_mps=[vx, vy, vz], angular_radps=[0.0, 0.0, yaw_rate]),
            }
            for x, y, yaw, z, vx, vy, yaw_rate, vz in means.tolist()
        ]


def make_space(
    state_space: str, image: ImageSpaceSettings, world: WorldSpaceSettings
) -> StateSpace:
    if state_space == "image":
        return ImageSpace(image)
    if state_space == "world":
        return WorldSpace(world)
    raise ValueError(f"unknown state space {state_space!r}: expected 'image' or 'world'")


def observation_stds(
    space: StateSpace, observations: list[Observation], measurements: np.ndarray
) -> np.ndarray:
    """Measurement std (K, 4) of K observations with measurements (K, 4): an observation's own noise
    where it carries one (floored by the space), else the default."""
    stds = space.measurement_std(measurements)
    own = [
        row
        for row, observation in enumerate(observations)
        if observation.measurement_std is not None
    ]
    if own:
        floor = space.own_std_floor(measurements[own])
        stds[own] = np.maximum(np.stack([observations[row].measurement_std for row in own]), floor)  # type: ignore[misc]
    return stds


def boxes_xyxy(measurements: np.ndarray) -> np.ndarray:
    """(N, 4) (cx, cy, aspect, h) -> (N, 4) [x1, y1, x2, y2]."""
    half = np.empty((len(measurements), 2))
    half[:, 1] = measurements[:, 3] / 2
    half[:, 0] = measurements[:, 2] * half[:, 1]
    boxes = np.empty((len(measurements), 4))
    boxes[:, :2] = measurements[:, :2] - half
    boxes[:, 2:] = measurements[:, :2] + half
    return boxes


def _floor_distances(first: np.ndarray, second: np.ndarray) -> np.ndarray:
    """(N, M) metres on the floor between states or measurements (N, >=2) and (M, >=2), x and y
    first."""
    distances: np.ndarray = np.linalg.norm(first[:, None, :2] - second[None, :, :2], axis=2)
    return distances


def _median(values: np.ndarray) -> float:
    """The median of (K,) values (np.median's machinery costs more than the sort at tracker
    sizes)."""
    ordered = np.sort(values)
    middle = len(ordered) // 2
    return float(
        ordered[middle] if len(ordered) % 2 else (ordered[middle - 1] + ordered[middle]) / 2
    )


def _height_relative(heights: np.ndarray, per_height: float, aspect: float) -> np.ndarray:
    """(N, 4) std of (cx, cy, aspect, h): per_height x the box height (at least 1 px), and
    aspect."""
    relative = per_height * np.maximum(heights, _MIN_HEIGHT_PX)
    stds = np.empty((len(heights), 4))
    stds[:, 0] = relative
    stds[:, 1] = relative
    stds[:, 2] = aspect
    stds[:, 3] = relative
    return stds


def box_iou(first: np.ndarray, second: np.ndarray) -> np.ndarray:
    """IoU (N, M) of boxes (N, 4) and (M, 4), [x1, y1, x2, y2]."""
    overlap_width = np.minimum(first[:, None, 2], second[None, :, 2]) - np.maximum(
        first[:, None, 0], second[None, :, 0]
    )
    overlap_height = np.minimum(first[:, None, 3], second[None, :, 3]) - np.maximum(
        first[:, None, 1], second[None, :, 1]
    )
    # np.maximum rather than np.clip: the same here, and a plain ufunc call (np.clip's wrapper costs
    # more than the arithmetic at tracker sizes).
    intersection = np.maximum(overlap_width, 0.0) * np.maximum(overlap_height, 0.0)
    area_first = np.maximum(first[:, 2] - first[:, 0], 0.0) * np.maximum(
        first[:, 3] - first[:, 1], 0.0
    )
    area_second = np.maximum(second[:, 2] - second[:, 0], 0.0) * np.maximum(
        second[:, 3] - second[:, 1], 0.0
    )
    union = area_first[:, None] + area_second[None, :] - intersection
    return np.where(union > 0, intersection / np.maximum(union, 1e-12), 0.0)
