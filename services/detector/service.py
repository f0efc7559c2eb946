"""Detector service: newest frame per camera in, DetectionSet out on fleetsight/<camera>/detections."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from fleetsight.common.frames import decode_frame
from fleetsight.common.runtime import InboundSample, ServiceRuntime
from fleetsight.proto import keys
from fleetsight.proto.messages import Detection, DetectionSet

from .colour_blob import ColourBlobDetector, ColourBlobSettings
from .settings import DetectorSettings, NetworkDetectorSettings

SERVICE = "detector"


@dataclass(frozen=True)
class FrameDetector:
    """name: what DetectionSet.detector says; detect: (H, W, 3) uint8 BGR -> detections."""

    name: str
    detect: Callable[[np.ndarray], list[Detection]]


def make_detector(settings: ColourBlobSettings | NetworkDetectorSettings) -> FrameDetector:
    """The detector the model settings name; a missing or mismatched model file fails here, at start."""
    if isinstance(settings, ColourBlobSettings):
        return FrameDetector("colour_blob", ColourBlobDetector(settings).detect)
    from .backends.detector import DetectorParams
    from .evaluation.model_loading import detector_for, load_backend
    from .model_file import DEFAULT_WEIGHTS_PATH
    from .softnms import SoftNmsParams

    if settings.backend == "torch":
        from .backends.torch_backend import TorchBackend

        backend = TorchBackend(settings.weights, device=settings.device, threads=settings.threads)
    else:
        weights = settings.weights or str(DEFAULT_WEIGHTS_PATH.with_suffix(".onnx"))
        backend = load_backend(weights, settings.backend, settings.model_map, settings.threads)
    params = DetectorParams(
        candidate_score_threshold=settings.candidate_score_threshold,
        max_candidates=settings.max_candidates,
        soft_nms=SoftNmsParams(
            method=settings.soft_nms_method,
            sigma=settings.soft_nms_sigma,
            iou_threshold=settings.soft_nms_iou_threshold,
            score_threshold=settings.score_threshold,
        ),
        embeddings=settings.embeddings,
        refined_duplicate_iou=settings.refined_duplicate_iou,
        keypoint_rescoring=settings.keypoint_rescoring,
    )
    network = detector_for(
        backend,
        params,
        refiner=settings.refiner,
        refiner_path=settings.refiner_weights,
        device=settings.device,
        threads=settings.threads,
        refiner_flip_test=settings.refiner_flip_test is not False,
    )
    return FrameDetector(
        f"network:{backend.weights_path.name}", lambda image: network.detect([image])[0]
    )


class DetectorService:
    def __init__(self, runtime: ServiceRuntime, settings: DetectorSettings) -> None:
        self.runtime = runtime
        self.settings = settings
        self.detector = make_detector(settings.model)

    def run(self) -> None:
        self.runtime.consume("frame", self.settings.cameras, self.handle)

    def handle(self, sample: InboundSample) -> None:
        start_ns = time.time_ns()
        image, header = decode_frame(sample.payload, sample.attachment)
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
        message = message.with_stage(SERVICE, start_ns, time.time_ns())
        self.runtime.publish_message(keys.data_key(header.camera_id, "detections"), message)
        self.runtime.record_output(message, start_ns)
