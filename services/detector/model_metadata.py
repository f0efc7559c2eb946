"""What a detector model file says about itself, without torch: format tags, metadata, checks.

The torch weights file (model_file.py) and the ONNX export (export_onnx.py, read by
backends/onnx_backend.py) carry the same ModelMetadata, so reading an ONNX file's metadata and
checking it against the robot registry needs neither torch nor the .pt file.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from pydantic import Field

from fleetsight.common.errors import ModelError
from fleetsight.common.settings import StrictModel
from fleetsight.robots.registry import RobotRegistry

from .network.spec import NetworkSpec

FORMAT = "fleetsight.detector.keypointnet"
FORMAT_VERSION = 1
DEFAULT_WEIGHTS_PATH = Path(__file__).with_name("weights") / "keypointnet_small.pt"


class TrainingRecord(StrictModel):
    command: str = ""
    seed: int = 0
    steps: int = 0
    wall_s: float = 0.0
    final_losses: dict[str, float] = Field(default_factory=dict)


class FileMetadata(StrictModel):
    """What the metadata of every model file begins with: the version of its format."""

    format_version: int


class ModelMetadata(FileMetadata):
    format_version: int = FORMAT_VERSION
    class_names: list[str] = Field(min_length=1, description="robot type names indexed by class id")
    keypoint_names: list[list[str]] = Field(
        description="per class, the registry's keypoint names in order"
    )
    input_height: int = Field(gt=0)
    input_width: int = Field(gt=0)
    network: NetworkSpec
    training: TrainingRecord = Field(default_factory=TrainingRecord)


def metadata_for_registry(
    registry: RobotRegistry,
    input_height: int,
    input_width: int,
    spec: NetworkSpec,
    training: TrainingRecord | None = None,
) -> ModelMetadata:
    return ModelMetadata(
        class_names=registry.class_names,
        keypoint_names=[r.keypoint_names for r in registry.robot_types],
        input_height=input_height,
        input_width=input_width,
        network=spec,
        training=training or TrainingRecord(),
    )


def check_registry(
    path: Path, metadata: Any, registry: RobotRegistry, what: str = "detector weights"
) -> None:
    """Refuse a file whose class or keypoint names (metadata.class_names, .keypoint_names) differ
    from the registry's."""
    if metadata.class_names != registry.class_names:
        raise ModelError(
            f"{what} {path}: trained for robot classes {metadata.class_names}, but the "
            f"registry has {registry.class_names}"
        )
    # Equal class names give equal lengths here; a shorter keypoint list is left to the spec check.
    for robot, names in zip(registry.robot_types, metadata.keypoint_names, strict=False):
        if names != robot.keypoint_names:
            first = next(
                i
                for i, (a, b) in enumerate(zip(names + [""], robot.keypoint_names, strict=False))
                if a != b
            )
            raise ModelError(
                f"{what} {path}: keypoint names of {robot.name!r} differ from the "
                f"registry's (first difference at index {first})"
            )
