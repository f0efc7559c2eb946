"""The detector's weights file: fp16 tensors plus the metadata needed to use them safely.

One `torch.save` archive (loaded with weights_only=True, so it cannot run code) holding
{"format": FORMAT, "metadata": ModelMetadata as a dict, "state_dict": {name: fp16 tensor}}.
`load_model_file` refuses, with a ModelError naming the file and the problem, a file that is
missing, not such an archive (corrupt or truncated), of another format version, whose class or
keypoint names differ from the robot registry, or whose tensors do not fit the network spec.
"""

from __future__ import annotations

import pickle
import zipfile
from pathlib import Path
from typing import Any

import pydantic
import torch
from pydantic import Field

from fleetsight.common.errors import ModelError
from fleetsight.common.settings import StrictModel
from fleetsight.robots.registry import RobotRegistry

from .network.model import KeypointNet, NetworkSpec

FORMAT = "fleetsight.detector.keypointnet"
FORMAT_VERSION = 1
DEFAULT_WEIGHTS_PATH = Path(__file__).with_name("weights") / "keypointnet_small.pt"


class TrainingRecord(StrictModel):
    command: str = ""
    seed: int = 0
    steps: int = 0
    wall_s: float = 0.0
    final_losses: dict[str, float] = Field(default_factory=dict)


class ModelMetadata(StrictModel):
    format_version: int = FORMAT_VERSION
    class_names: list[str] = Field(min_length=1, description="robot type names indexed by class id")
    keypoint_names: list[list[str]] = Field(description="per class, the registry's keypoint names in order")
    input_height: int = Field(gt=0)
    input_width: int = Field(gt=0)
    network: NetworkSpec
    training: TrainingRecord = Field(default_factory=TrainingRecord)


def metadata_for_registry(registry: RobotRegistry, input_height: int, input_width: int, spec: NetworkSpec,
                          training: TrainingRecord | None = None) -> ModelMetadata:
    return ModelMetadata(class_names=registry.class_names,
                         keypoint_names=[r.keypoint_names for r in registry.robot_types],
                         input_height=input_height, input_width=input_width, network=spec,
                         training=training or TrainingRecord())


def save_model_file(path: str | Path, network: torch.nn.Module, metadata: StrictModel,
                    file_format: str = FORMAT) -> Path:
    """Write fp16 weights and metadata to `path` (parent folders created); returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    state = {name: (t.half() if t.is_floating_point() else t).detach().cpu().clone()
             for name, t in network.state_dict().items()}
    temporary = path.with_suffix(path.suffix + ".partial")
    torch.save({"format": file_format, "metadata": metadata.model_dump(mode="json"), "state_dict": state}, temporary)
    temporary.replace(path)  # atomic: a reader never sees half a file
    return path


def read_archive(path: Path, expected_format: str = FORMAT) -> dict[str, Any]:
    """The torch archive at `path` if it is of `expected_format`, else a ModelError saying why not."""
    if not path.is_file():
        raise ModelError(f"detector weights {path}: file not found")
    try:
        archive = torch.load(path, map_location="cpu", weights_only=True)
    except (RuntimeError, EOFError, OSError, zipfile.BadZipFile, ValueError, pickle.UnpicklingError) as error:
        raise ModelError(f"detector weights {path}: not a readable weights archive (corrupt or truncated?): "
                         f"{error}") from error
    if not isinstance(archive, dict) or archive.get("format") != expected_format:
        found = archive.get("format") if isinstance(archive, dict) else type(archive).__name__
        raise ModelError(f"detector weights {path}: format {found!r}, expected {expected_format!r}")
    return archive


def check_registry(path: Path, metadata: "ModelMetadata | Any", registry: RobotRegistry) -> None:
    """Refuse a file whose class or keypoint names differ from the registry's."""
    if metadata.class_names != registry.class_names:
        raise ModelError(f"detector weights {path}: trained for robot classes {metadata.class_names}, but the "
                         f"registry has {registry.class_names}")
    for robot, names in zip(registry.robot_types, metadata.keypoint_names):
        if names != robot.keypoint_names:
            first = next(i for i, (a, b) in enumerate(zip(names + [""], robot.keypoint_names)) if a != b)
            raise ModelError(f"detector weights {path}: keypoint names of {robot.name!r} differ from the "
                             f"registry's (first difference at index {first})")


def load_model_file(path: str | Path, registry: RobotRegistry) -> tuple[KeypointNet, ModelMetadata]:
    """Read, check and build: (network in eval mode, float32, its metadata)."""
    path = Path(path)
    archive = read_archive(path)
    try:
        metadata = ModelMetadata.model_validate(archive.get("metadata"))
    except pydantic.ValidationError as error:
        raise ModelError(f"detector weights {path}: invalid metadata: {error}") from error
    if metadata.format_version != FORMAT_VERSION:
        raise ModelError(f"detector weights {path}: format version {metadata.format_version}, this code reads "
                         f"{FORMAT_VERSION}")
    check_registry(path, metadata, registry)
    network = KeypointNet(metadata.network)
    state = archive.get("state_dict")
    if not isinstance(state, dict):
        raise ModelError(f"detector weights {path}: no state_dict in the archive")
    try:
        network.load_state_dict({k: v.float() if v.is_floating_point() else v for k, v in state.items()})
    except (RuntimeError, AttributeError) as error:
        raise ModelError(f"detector weights {path}: tensors do not match the network spec "
                         f"{metadata.network.model_dump()}: {error}") from error
    return network.eval(), metadata
