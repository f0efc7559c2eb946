"""Pose service: DetectionSet in, PoseSet out on fleetsight/<camera>/poses."""

from __future__ import annotations

import time

from fleetsight.common.calibration import CameraCalibration
from fleetsight.common.codec import decode_message
from fleetsight.common.errors import MessageRejected
from fleetsight.common.runtime import InboundSample, ServiceRuntime
from fleetsight.common.simple_robot import SimpleRobotModel
from fleetsight.proto import keys
from fleetsight.proto.messages import DetectionSet, Pose, PoseSet

from .config import PoseSettings
from .planar import NAME, PlanarSolver

SERVICE = "pose"


class PoseService:
    def __init__(
        self,
        runtime: ServiceRuntime,
        settings: PoseSettings,
        calibrations: dict[str, CameraCalibration],
        robot: SimpleRobotModel,
    ) -> None:
        self.runtime = runtime
        self.settings = settings
        self._solvers = {
            camera_id: PlanarSolver(settings.solver, calibration, robot)
            for camera_id, calibration in calibrations.items()
        }

    def run(self) -> None:
        self.runtime.consume("detections", self.settings.cameras, self.handle)

    def handle(self, sample: InboundSample) -> None:
        start_ns = time.time_ns()
        detections = decode_message(sample.payload, DetectionSet)
        solver = self._solvers.get(detections.camera_id)
        if solver is None:
            raise MessageRejected(
                f"no calibration for camera {detections.camera_id!r}", reason="unknown_camera"
            )
        poses, failures = [], []
        for index, detection in enumerate(detections.detections):
            result = solver.solve(index, detection)
            (poses if isinstance(result, Pose) else failures).append(result)
        message = PoseSet(
            camera_id=detections.camera_id, seq=detections.seq, capture_ns=detections.capture_ns,
            stages=detections.stages, solver=NAME, poses=poses, failures=failures,
        ).with_stage(SERVICE, start_ns, time.time_ns())
        self.runtime.publish_message(keys.data_key(detections.camera_id, "poses"), message)
        self.runtime.record_output(message, start_ns)
