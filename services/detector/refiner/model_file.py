"""The refiner's weights file: the detector weights' archive layout with its own format and metadata.

A missing, corrupt, foreign, newer or registry-mismatched file is refused with a ModelError, as
for the detector weights (model_file.py::load_weights reads both).
"""

from __future__ import annotations

from pathlib import Path

from pydantic import Field

from fleetsight.common.settings import StrictModel
from fleetsight.robots.registry import RobotRegistry

from ..model_file import TrainingRecord, WeightsKind, load_weights, save_model_file
from .network import RefinerNet, RefinerSpec

REFINER_FORMAT = "fleetsight.detector.refiner"
REFINER_FORMAT_VERSION = 1
DEFAULT_REFINER_PATH = Path(__file__).parent.parent / "weights" / "keypoint_refiner.pt"


class RefinerMetadata(StrictModel):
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


def save_refiner_file(path: str | Path, network: RefinerNet, metadata: RefinerMetadata) -> Path:
    return save_model_file(path, network, metadata, file_format=REFINER_FORMAT)


REFINER_WEIGHTS = WeightsKind(
    "refiner weights", REFINER_FORMAT, REFINER_FORMAT_VERSION, RefinerMetadata, RefinerNet
)


def load_refiner_file(
    path: str | Path, registry: RobotRegistry
) -> tuple[RefinerNet, RefinerMetadata]:
    """Read, check and build: (refiner in eval mode, float32, its metadata)."""
    return load_weights(path, REFINER_WEIGHTS, registry)
