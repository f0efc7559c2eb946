"""The refiner's weights file: the detector weights' archive layout with its own format and metadata.

A missing, corrupt, foreign, newer or registry-mismatched file is refused with a ModelError, as
for the detector weights (model_file.py, whose reader this shares).
"""

from __future__ import annotations

from pathlib import Path

import pydantic
from pydantic import Field

from fleetsight.common.errors import ModelError
from fleetsight.common.settings import StrictModel
from fleetsight.robots.registry import RobotRegistry

from ..model_file import TrainingRecord, check_registry, read_archive, save_model_file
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


def refiner_metadata(registry: RobotRegistry, spec: RefinerSpec,
                     training: TrainingRecord | None = None) -> RefinerMetadata:
    return RefinerMetadata(class_names=registry.class_names,
                           keypoint_names=[r.keypoint_names for r in registry.robot_types], network=spec,
                           training=training or TrainingRecord())


def save_refiner_file(path: str | Path, network: RefinerNet, metadata: RefinerMetadata) -> Path:
    return save_model_file(path, network, metadata, file_format=REFINER_FORMAT)


def load_refiner_file(path: str | Path, registry: RobotRegistry) -> tuple[RefinerNet, RefinerMetadata]:
    """Read, check and build: (refiner in eval mode, float32, its metadata)."""
    path = Path(path)
    archive = read_archive(path, REFINER_FORMAT)
    try:
        metadata = RefinerMetadata.model_validate(archive.get("metadata"))
    except pydantic.ValidationError as error:
        raise ModelError(f"refiner weights {path}: invalid metadata: {error}") from error
    if metadata.format_version != REFINER_FORMAT_VERSION:
        raise ModelError(f"refiner weights {path}: format version {metadata.format_version}, this code reads "
                         f"{REFINER_FORMAT_VERSION}")
    check_registry(path, metadata, registry)
    network = RefinerNet(metadata.network)
    state = archive.get("state_dict")
    if not isinstance(state, dict):
        raise ModelError(f"refiner weights {path}: no state_dict in the archive")
    try:
        network.load_state_dict({k: v.float() if v.is_floating_point() else v for k, v in state.items()})
    except (RuntimeError, AttributeError) as error:
        raise ModelError(f"refiner weights {path}: tensors do not match the spec {metadata.network.model_dump()}: "
                         f"{error}") from error
    return network.eval(), metadata
