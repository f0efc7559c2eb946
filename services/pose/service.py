"""Pose service: DetectionSet in, PoseSet out on fleetsight/<camera>/poses.

It also listens to the tracker's output on the same cameras: each robot's last tracked pose is the
prior of PnP-FT's geometric consistency test (the seed's Algorithm 1). Calibrations come from the
config, or from per-camera files reloaded when they change.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from fleetsight.common.calibration import CameraCalibration
from fleetsight.common.errors import MessageRejected
from fleetsight.common.geometry import rotation_from_quaternion, transform
from fleetsight.common.ingress import CameraTable, Ingress
from fleetsight.common.projection import project
from fleetsight.common.runtime import InboundSample, ServiceRuntime
from fleetsight.common.settings import IngressSettings
from fleetsight.common.simple_robot import SimpleRobotModel
from fleetsight.proto import keys
from fleetsight.proto.messages import (
    Detection,
    DetectionSet,
    Pose,
    PoseFailure,
    PoseSet,
    TrackSet,
    Transform,
)

from .planar import PlanarSolvers
from .settings import PlanarSolverSettings, PoseSettings

if TYPE_CHECKING:
    from .pnp_ft import PnPFT

SERVICE = "pose"
_PRIOR_MAX_FRAMES_MISSED = 1


class PoseService:
    def __init__(
        self,
        runtime: ServiceRuntime,
        settings: PoseSettings,
        calibrations: Mapping[str, CameraCalibration | None],
        robot: SimpleRobotModel,
        ingress: IngressSettings | None = None,
    ) -> None:
        self.runtime = runtime
        self.settings = settings
        self.ingress = Ingress(ingress if ingress is not None else IngressSettings())
        self._calibrations = calibrations
        self._directory = None
        if settings.calibration_dir is not None:
            from .calibration.watcher import CalibrationDirectory

            self._directory = CalibrationDirectory(settings.calibration_dir)
        self._registry = None
        if settings.registry_file is not None:
            from .registry_watcher import RegistryWatcher

            self._registry = RegistryWatcher(settings.registry_file)
        # The planar solver for the synthetic box robots, else PnP-FT (imported only then).
        self._solver: PlanarSolvers | PnPFT
        if isinstance(settings.solver, PlanarSolverSettings):
            self._solver = PlanarSolvers(settings.solver, robot)
        else:
            from .pnp_ft import PnPFT

            self._solver = PnPFT(settings.solver)
        # Per camera served: its newest TrackSet (None before one arrives), bounded and evicted.
        self._cameras: CameraTable[TrackSet | None] = CameraTable.from_settings(
            self.ingress.settings, on_evict=self._forget
        )

    def run(self) -> None:
        if self.settings.track_priors and not isinstance(self._solver, PlanarSolvers):
            self.runtime.subscribe_topic("tracks", self.settings.cameras)
        self.runtime.consume("detections", self.settings.cameras, self.handle)

    def handle(self, sample: InboundSample) -> None:
        if sample.key.endswith("/tracks"):
            tracks = self.ingress.message(sample, TrackSet)
            # Priors only for cameras whose detections this service solves: tracks of other
            # cameras take no room.
            if tracks.camera_id in self._cameras:
                self._cameras.put(tracks.camera_id, tracks)
            return
        start_ns = time.time_ns()
        detections = self.ingress.message(sample, DetectionSet)
        if self._directory is not None:  # any id makes a watcher: admit the camera first
            self._cameras.use(detections.camera_id, lambda: None)
        calibration = self._calibration(detections.camera_id)
        self._cameras.use(detections.camera_id, lambda: None)
        _require_the_frames_size(calibration, detections)
        poses: list[Pose] = []
        failures: list[PoseFailure] = []
        candidates = self._prior_candidates(detections.camera_id, calibration)
        solved = self._solve_frame(
            detections.camera_id, detections.detections, calibration, candidates
        )
        for result in solved:
            if isinstance(result, Pose):
                poses.append(result)
            else:
                failures.append(result)
        message = PoseSet(
            camera_id=detections.camera_id,
            seq=detections.seq,
            capture_ns=detections.capture_ns,
            stages=detections.stages,
            solver=self.settings.solver.type,
            poses=poses,
            failures=failures,
        ).with_stage(SERVICE, start_ns, time.time_ns())
        self.runtime.publish_message(keys.data_key(detections.camera_id, "poses"), message)
        self.runtime.record_output(message, start_ns)

    def _forget(self, camera_id: str) -> None:
        if self._directory is not None:
            self._directory.forget(camera_id)

    def _calibration(self, camera_id: str) -> CameraCalibration:
        if self._directory is not None:
            calibration = self._directory.current(camera_id)
            if calibration is None:
                reason = self._directory.watcher(camera_id).error or "no calibration file"
                raise MessageRejected(reason, reason="no_calibration")
            return calibration
        if camera_id not in self._calibrations:
            raise MessageRejected(
                f"no calibration for camera {camera_id!r}", reason="unknown_camera"
            )
        calibration = self._calibrations[camera_id]
        if calibration is None:  # the config allows it only with a calibration_dir
            raise MessageRejected(
                f"camera {camera_id!r} has no calibration in the config", reason="no_calibration"
            )
        return calibration

    def _solve_frame(
        self,
        camera_id: str,
        detections: list[Detection],
        calibration: CameraCalibration,
        candidates: _PriorCandidates | None = None,
    ) -> list[Pose | PoseFailure]:
        """Every detection's Pose or PoseFailure, in order: PnP-FT solves the frame's robots
        together (`PnPFT.estimate_frame`: their refinements and covariances batched)."""
        if isinstance(self._solver, PlanarSolvers):
            return [
                self._solver.solve(index, detection, camera_id, calibration)
                for index, detection in enumerate(detections)
            ]
        if self._registry is not None:  # an edited registry file applies from the next frame
            self._solver.registry = self._registry.current()
        priors = [
            _prior(detection, candidates) if candidates is not None else None
            for detection in detections
        ]
        return self._solver.estimate_frame(detections, calibration, priors)

    def _prior_candidates(
        self, camera_id: str, calibration: CameraCalibration
    ) -> _PriorCandidates | None:
        """The camera's fresh confirmed tracks that can be a prior, their floor points projected
        once for the whole frame (one projection call, not one per track and detection); None
        without track priors or a world-frame TrackSet."""
        if not self.settings.track_priors or isinstance(self._solver, PlanarSolvers):
            return None
        tracks = self._cameras.get(camera_id)
        if tracks is None or tracks.frame_id != "world":
            return None
        eligible = [
            (track.class_id, track.pose)
            for track in tracks.tracks
            if track.pose is not None
            and track.state == "confirmed"
            and track.time_since_update <= _PRIOR_MAX_FRAMES_MISSED
        ]
        if not eligible:
            return _PriorCandidates([], [], np.empty((0, 2)))
        classes, poses = [c for c, _ in eligible], [p for _, p in eligible]
        pixels = project(calibration, np.asarray([p.translation_m for p in poses]))
        return _PriorCandidates(classes, poses, pixels)


@dataclass(frozen=True)
class _PriorCandidates:
    """A frame's prior tracks: class ids, world poses and (N, 2) floor-point pixels, in the
    TrackSet's order."""

    class_ids: list[int]
    poses: list[Transform]
    pixels: np.ndarray


def _prior(detection: Detection, candidates: _PriorCandidates) -> np.ndarray | None:
    """T_world_robot (4, 4) of the candidate of the detection's class whose floor point projects
    inside the detection's box nearest its centre; None when no candidate qualifies."""
    x1, y1, x2, y2 = detection.box_xyxy
    centre = np.array([(x1 + x2) / 2, (y1 + y2) / 2])
    best: Transform | None = None
    best_distance = np.inf
    for class_id, pose, pixel in zip(
        candidates.class_ids, candidates.poses, candidates.pixels, strict=True
    ):
        if class_id != detection.class_id:
            continue
        inside = x1 <= pixel[0] <= x2 and y1 <= pixel[1] <= y2
        distance = float(np.linalg.norm(pixel - centre))
        if inside and distance < best_distance:
            best, best_distance = pose, distance
    if best is None:
        return None
    return transform(rotation_from_quaternion(best.rotation_xyzw), best.translation_m)


def _require_the_frames_size(calibration: CameraCalibration, detections: DetectionSet) -> None:
    """A calibration made at another image size gives every pose through the wrong camera: no
    pose, the reason counted (a reloaded calibration file can fix it without a restart)."""
    frame = (detections.image_width, detections.image_height)
    if frame != (calibration.width, calibration.height):
        raise MessageRejected(
            f"camera {detections.camera_id!r}: frames are {frame[0]}x{frame[1]} but its "
            f"calibration is {calibration.width}x{calibration.height}",
            reason="calibration_size",
        )
