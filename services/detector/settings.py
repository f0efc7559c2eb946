"""Detector service configuration: the one place each detector default is written.

Runtime parameter objects are built from these models (DetectorParams.from_settings,
SoftNmsParams.from_settings, backends/loading.py::detector_from_settings); evaluation and the
bench build theirs the same way. Measured reasons for the defaults: docs/detector.md.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Literal

from pydantic import Field, model_validator

from fleetsight.common.settings import StrictModel, choice_of

SoftNmsMethod = Literal["gaussian", "linear", "hard"]
BackendName = Literal["torch", "onnx", "ultralytics_onnx"]
RefinerPrecision = Literal["float32", "int8"]


class ColourBlobSettings(StrictModel):
    """The simple detector (colour_blob.py): thresholds in OpenCV's HSV, areas in pixels."""

    type: Literal["colour_blob"] = "colour_blob"
    hue_range: tuple[int, int] = Field((3, 25), description="OpenCV hue, 0..179")
    min_saturation: int = Field(110, ge=0, le=255)
    min_value: int = Field(90, ge=0, le=255)
    marker_max_saturation: int = Field(60, ge=0, le=255)
    marker_min_value: int = Field(200, ge=0, le=255)
    min_area_px: int = Field(300, ge=1, description="smaller blobs are noise")
    score_threshold: float = Field(0.5, ge=0, le=1)
    class_id: int = 0
    class_name: str = "robot"


class NetworkDetectorSettings(StrictModel):
    """The keypoint network (YOLOv8-pose family, trained here): 22 keypoints and an embedding."""

    type: Literal["network"] = "network"
    weights: str | None = Field(
        None,
        description="model file; None: the shipped weights (torch) or their ONNX export beside "
        "them (onnx)",
    )
    backend: BackendName = Field(
        "torch",
        description="torch: our .pt file; onnx: our ONNX export; ultralytics_onnx: a YOLOv8/YOLO11 "
        "pose ONNX trained elsewhere",
    )
    model_map: str | None = Field(
        None, description="ultralytics_onnx only: JSON file naming the classes and keypoints"
    )
    device: str = Field("cpu", description="cpu, or cuda / cuda:N")
    threads: int | None = Field(
        1,
        ge=1,
        description="torch intra-op threads (process-wide); 1 by default because on a 2-core "
        "machine shared with the camera and pose services two threads contend (docs/detector.md, "
        "'Network')",
    )
    candidate_score_threshold: float = Field(
        0.1, ge=0, le=1, description="decode keeps anchors above this"
    )
    max_candidates: int = Field(
        300, ge=1, description="best candidates handed to Soft-NMS (its cost is quadratic in them)"
    )
    soft_nms_method: SoftNmsMethod = "gaussian"
    soft_nms_sigma: float = Field(0.5, gt=0, description="Gaussian: s <- s * exp(-IoU^2 / sigma)")
    soft_nms_iou_threshold: float = Field(
        0.5, ge=0, le=1, description="linear and hard: overlap that decays"
    )
    score_threshold: float = Field(
        0.25, ge=0, le=1, description="detections scoring below this are dropped"
    )
    embeddings: bool = Field(True, description="publish the 64-d appearance embedding")
    refiner: bool | None = Field(
        None,
        description="run the top-down keypoint refiner on each detected box (precise keypoints "
        "and class); None: on behind our own models (torch, onnx), off behind ultralytics_onnx "
        "(a lab's own classes)",
    )
    refiner_weights: str | None = Field(
        None, description="refiner weights file; None: the shipped one"
    )
    refiner_precision: RefinerPrecision = Field(
        "float32",
        description="int8: backend onnx runs the refiner's INT8 twin (keypoint_refiner_int8.onnx "
        "beside the detector's ONNX export): 13 % less of the refiner's CPU on this AVX2 host "
        "(2-6 % of the detector's) for 0.006 keypoint AP at 1.5 m; off in every profile "
        "(docs/detector.md, 'The fast profile's CPU per frame')",
    )
    keypoint_rescoring: bool = Field(
        True,
        description="after the refiner, score = box score x mean confidence of the keypoints it "
        "sees (> 0.2): a robot whose keypoints are found ranks first (gain in docs/detector.md)",
    )
    refiner_flip_test: bool | None = Field(
        None,
        description="the refiner also reads each crop mirrored and averages the two, for twice "
        "the refiner's time (gain in docs/detector.md); None: on wherever the refiner runs",
    )
    refined_duplicate_iou: float = Field(
        0.7,
        gt=0,
        le=1,
        description="after the refiner, same-class boxes overlapping this much are one robot "
        "(1 keeps them all)",
    )
    close_range_zoom: float | None = Field(
        0.75,
        gt=0,
        lt=1,
        description="robots close to the camera: when a candidate box spans more than "
        "close_range_trigger of the frame's width or height, the network also reads the frame "
        "shrunk by this factor (grey around it) and both passes' candidates go to Soft-NMS; "
        "None: one pass (gain in docs/detector.md)",
    )
    close_range_trigger: float = Field(
        0.5,
        gt=0,
        le=1,
        description="fraction of the frame's width or height a candidate box must span to start "
        "the close-range pass",
    )
    close_range_containment: float = Field(
        0.9,
        gt=0,
        le=1,
        description="with the close-range pass: a detection this much (intersection / own area) "
        "inside a better-scoring same-class box spanning more than close_range_trigger of the "
        "frame is a part of that close robot (its wheel, arm, plate) and is dropped",
    )

    @model_validator(mode="after")
    def _backend_options_fit(self) -> NetworkDetectorSettings:
        if self.model_map is not None and self.backend != "ultralytics_onnx":
            raise ValueError("model_map is for backend ultralytics_onnx only")
        if self.refiner_weights is not None and self.refiner is False:
            raise ValueError("refiner_weights is set but refiner is false")
        if self.refiner_flip_test is True and self.refiner is False:
            raise ValueError("refiner_flip_test is set but refiner is false")
        if self.refiner_precision == "int8":
            if self.backend != "onnx":
                raise ValueError(
                    f"refiner_precision int8 runs under ONNX Runtime only (backend: onnx), not "
                    f"backend {self.backend}"
                )
            if self.refiner is False:
                raise ValueError("refiner_precision is int8 but refiner is false")
            if self.refiner_weights is not None:
                raise ValueError(
                    "refiner_precision int8 reads keypoint_refiner_int8.onnx beside the "
                    "detector's ONNX file; give refiner_weights (an .onnx file is run as it is) or "
                    "refiner_precision, not both"
                )
        if self.backend != "torch" and self.device != "cpu":
            raise ValueError(f"backend {self.backend} runs on the CPU only (device: cpu)")
        return self


if TYPE_CHECKING:  # what the validated field holds
    ModelSettings = NetworkDetectorSettings | ColourBlobSettings
else:  # chosen by its `type` key, "network" when absent
    ModelSettings = choice_of(NetworkDetectorSettings, ColourBlobSettings, default="network")


PROFILE_MODELS: dict[str, dict[str, object]] = {
    # The defaults, written out: torch serves the shipped weights on one thread.
    "accurate": {"backend": "torch", "threads": 1},
    # The same weights under ONNX Runtime: half the detector's CPU per frame for the same
    # keypoints (the export matches torch to 2e-5); two threads split the refiner's crops. Not
    # the INT8 refiner: 2-6 % of the detector's CPU here for 0.006 keypoint AP at 1.5 m
    # (docs/detector.md, "The `fast` profile's CPU per frame").
    "fast": {"backend": "onnx", "threads": 2},
}
"""The detector model keys of each config profile (fleetsight.settings.PROFILES holds the whole
profiles; `eval detector --profile` reads these)."""


class DetectorSettings(StrictModel):
    cameras: str | list[str] = Field(
        "*",
        description="camera id to serve, * for every camera, or a list of ids: several detector "
        "instances share the cameras, each subscribing to its own (fleetsight/<id>/frame)",
    )
    model: ModelSettings = Field(default_factory=NetworkDetectorSettings)
