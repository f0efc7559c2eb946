"""Detector service: newest frame per camera in, DetectionSet out on fleetsight/<camera>/detections."""

from __future__ import annotations

import time

from fleetsight.common.frames import decode_frame
from fleetsight.common.runtime import InboundSample, ServiceRuntime
from fleetsight.proto import keys
from fleetsight.proto.messages import DetectionSet

from .colour_blob import NAME, ColourBlobDetector
from .config import DetectorSettings

SERVICE = "detector"


class DetectorService:
    def __init__(self, runtime: ServiceRuntime, settings: DetectorSettings) -> None:
        self.runtime = runtime
        self.settings = settings
        self.detector = ColourBlobDetector(settings.model)

    def run(self) -> None:
        self.runtime.consume("frame", self.settings.cameras, self.handle)

    def handle(self, sample: InboundSample) -> None:
        start_ns = time.time_ns()
        image, header = decode_frame(sample.payload, sample.attachment)
        detections = self.detector.detect(image)
        message = DetectionSet(
            camera_id=header.camera_id, seq=header.seq, capture_ns=header.capture_ns,
            stages=header.stages, image_width=header.width, image_height=header.height,
            detector=NAME, detections=detections,
        )
        message = message.with_stage(SERVICE, start_ns, time.time_ns())
        self.runtime.publish_message(keys.data_key(header.camera_id, "detections"), message)
        self.runtime.record_output(message, start_ns)
