"""Detector service: newest frame per camera in, DetectionSet out on
fleetsight/<camera>/detections."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from fleetsight.common.frames import decode_pixels
from fleetsight.common.ingress import Ingress
from fleetsight.common.runtime import InboundSample, ServiceRuntime
from fleetsight.common.settings import IngressSettings
from fleetsight.proto import keys
from fleetsight.proto.messages import Detection, DetectionSet

from .colour_blob import ColourBlobDetector
from .settings import ColourBlobSettings, DetectorSettings, NetworkDetectorSettings

SERVICE = "detector"


@dataclass(frozen=True)
class FrameDetector:
    """name: what DetectionSet.detector says; detect: (H, W, 3) uint8 BGR -> detections."""

    name: str
    detect: Callable[[np.ndarray], list[Detection]]


def make_detector(settings: ColourBlobSettings | NetworkDetectorSettings) -> FrameDetector:
    """The detector the model settings name; a missing or mismatched model file fails here, at
    start. Only the serving modules load: backends/loading.py imports torch only for a torch
    backend or refiner."""
    if isinstance(settings, ColourBlobSettings):
        return FrameDetector("colour_blob", ColourBlobDetector(settings).detect)
    from .backends.loading import detector_from_settings

    network = detector_from_settings(settings)
    return FrameDetector(
        f"network:{network.backend.weights_path.name}", lambda image: network.detect([image])[0]
    )


class DetectorService:
    def __init__(
        self,
        runtime: ServiceRuntime,
        settings: DetectorSettings,
        ingress: IngressSettings | None = None,
    ) -> None:
        self.runtime = runtime
        self.settings = settings
        self.ingress = Ingress(ingress if ingress is not None else IngressSettings())
        self.detector = make_detector(settings.model)

    def run(self) -> None:
        cameras = self.settings.cameras
        for camera in [cameras] if isinstance(cameras, str) else cameras:
            self.runtime.subscribe_topic("frame", camera)
        self.runtime.run_worker(self.handle)

    def handle(self, sample: InboundSample) -> None:
        start_ns = time.time_ns()
        # Header, key, stamp and size first: no pixel is decoded for a frame refused on those.
        header = self.ingress.frame_header(sample)
        limits = self.ingress.settings
        image = decode_pixels(
            sample.payload, header, limits.max_image_width, limits.max_image_height
        )
        detections = self.detector.detect(image)
        message = DetectionSet(
            camera_id=header.camera_id,
            seq=header.seq,
            capture_ns=header.capture_ns,
            stages=header.stages,
            image_width=header.width,
            image_height=header.height,
            detector=self.detector.name,
            detections=detections,
        )
        stamped = message.with_stage(SERVICE, start_ns, time.time_ns())
        self.runtime.publish_message(keys.data_key(header.camera_id, "detections"), stamped)
        self.runtime.record_output(stamped, start_ns)
