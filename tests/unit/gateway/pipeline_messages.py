"""The default pipeline's real messages, made in process: arena truth keypoints (1 px noise) ->
PnP-FT poses -> DeepSORT tracks, as the pose and tracker services would publish them.

The gateway's convention tests feed these rather than hand-made tracks: DeepSORT's 8x8 state
covariance (x, y, yaw, z and rates in world space; pixels in image space) is what broke the
conversions (issue 19). Built once per test session (a second or two).
"""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass

from fleetsight.arena.scene import Arena
from fleetsight.common.calibration_file import calibration_from_dict
from fleetsight.pose.evaluation.sources import TrueKeypointSource
from fleetsight.pose.pnp_ft import PnPFT
from fleetsight.proto.messages import Pose, PoseSet, Track, TrackSet
from fleetsight.tracker.deepsort.observation import Observation, build_observations
from fleetsight.tracker.deepsort.settings import DeepSortSettings
from fleetsight.tracker.deepsort.tracker import DeepSortTracker

CAMERA = "cam0"
FRAMES = 24
ARENA = {
    "seed": 7,
    "camera": {"height_m": 1.5},
    "motion": {"mode": "formation", "robots": 4, "formation": {"leader_path": "circle"}},
}


@dataclass(frozen=True)
class PipelineMessages:
    poses: PoseSet
    """The last frame's PnP-FT poses (world transforms and 6x6 covariances)."""
    world_tracks: TrackSet
    """DeepSORT on those poses (the default pipeline): frame_id world, 8x8 covariances."""
    image_tracks: TrackSet
    """DeepSORT on the detections' boxes (tracker.input: detections): frame_id image."""


@functools.cache
def pipeline_messages() -> PipelineMessages:
    arena = Arena.from_config(ARENA)
    calibration = calibration_from_dict(arena.camera.to_dict())
    source, estimator = TrueKeypointSource(1.0, seed=3), PnPFT()
    world = DeepSortTracker(DeepSortSettings().model_copy(update={"state_space": "world"}))
    image = DeepSortTracker(DeepSortSettings().model_copy(update={"state_space": "image"}))
    start_ns = time.time_ns()
    for frame in range(FRAMES):
        truth = arena.truth(frame)
        capture_ns = start_ns + round(truth.time_s * 1e9)
        detections = [s.detection for s in source.detections(None, truth) if s.detection]
        poses = [
            result
            for index, detection in enumerate(detections)
            if isinstance(
                result := estimator.estimate(detection, calibration, detection_index=index), Pose
            )
        ]
        pose_set = PoseSet(
            camera_id=CAMERA, seq=frame, capture_ns=capture_ns, solver="pnp_ft", poses=poses
        )
        observed, _ = build_observations(poses, Observation.from_pose)
        world_result = world.step(frame, truth.time_s, observed)
        boxes, _ = build_observations(detections, Observation.from_detection)
        image_result = image.step(frame, truth.time_s, boxes)
    return PipelineMessages(
        poses=pose_set,
        world_tracks=_track_set(world_result.tracks, "world", pose_set),
        image_tracks=_track_set(image_result.tracks, "image", pose_set),
    )


def _track_set(tracks: list[Track], frame_id: str, pose_set: PoseSet) -> TrackSet:
    return TrackSet(
        camera_id=CAMERA,
        seq=pose_set.seq,
        capture_ns=pose_set.capture_ns,
        tracker="deepsort",
        frame_id=frame_id,
        tracks=tracks,
    )
