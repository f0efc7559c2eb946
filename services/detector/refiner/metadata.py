"""What a refiner model file says about itself, without torch: format tag, metadata, default path.

The weights file (model_file.py) and the ONNX export (onnx_refiner.py) carry the same
RefinerMetadata.
"""

from __future__ import annotations

from pathlib import Path

from pydantic import Field

from fleetsight.robots.registry import RobotRegistry

from ..model_metadata import FileMetadata, TrainingRecord
from .spec import RefinerSpec

REFINER_FORMAT = "fleetsight.detector.refiner"
REFINER_FORMAT_VERSION = 1
DEFAULT_REFINER_PATH = Path(__file__).parent.parent / "weights" / "keypoint_refiner.pt"


class RefinerMetadata(FileMetadata):
    format_version: int = REFINER_FORMAT_VERSION
    class_names: list[str] = Field(min_length=1)
    keypoint_names: list[list[str]]
    network: RefinerSpec
    training: TrainingRecord = Field(default_factory=TrainingRecord)


def refiner_metadata(
    registry: RobotRegistry, spec: RefinerSpec, training: TrainingRecord | None = None
) -> RefinerMetadata:
    return RefinerMetadata(
        class_names=registry.class_names,
        keypoint_names=[r.keypoint_names for r in registry.robot_types],
        network=spec,
        training=training or TrainingRecord(),
    )
