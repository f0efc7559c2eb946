"""The detector's weights file: fp16 tensors plus the metadata needed to use them safely (torch).

One `torch.save` archive (loaded with weights_only=True, so it cannot run code) holding
{"format": FORMAT, "metadata": ModelMetadata as a dict, "state_dict": {name: fp16 tensor}}.
`load_model_file` refuses, with a ModelError naming the file and the problem, a file that is
missing, not such an archive (corrupt or truncated), of another format version, whose class or
keypoint names differ from the robot registry, or whose tensors do not fit the network spec.
The metadata itself (model_metadata.py) needs no torch.
"""

from __future__ import annotations

import pickle
import warnings
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pydantic
import torch

from fleetsight.common.errors import ModelError
from fleetsight.common.settings import StrictModel
from fleetsight.robots.registry import RobotRegistry

from .model_metadata import FORMAT, FORMAT_VERSION, FileMetadata, ModelMetadata, check_registry
from .network.model import KeypointNet


def save_model_file(
    path: str | Path, network: torch.nn.Module, metadata: StrictModel, file_format: str = FORMAT
) -> Path:
    """Write fp16 weights and metadata to `path` (parent folders created); returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    state = {
        name: (t.half() if t.is_floating_point() else t).detach().cpu().clone()
        for name, t in network.state_dict().items()
    }
    temporary = path.with_suffix(path.suffix + ".partial")
    torch.save(
        {"format": file_format, "metadata": metadata.model_dump(mode="json"), "state_dict": state},
        temporary,
    )
    temporary.replace(path)  # atomic: a reader never sees half a file
    return path


def read_archive(
    path: Path,
    expected_format: str = FORMAT,
    what: str = "detector weights",
    writer: str = "fleetsight train detector",
) -> dict[str, Any]:
    """The torch archive at `path` if of `expected_format`, else a ModelError saying why not.

    `writer`: the command that writes such files, named in the refusal of an unreadable one."""
    if not path.is_file():
        raise ModelError(f"{what} {path}: file not found")
    try:
        with warnings.catch_warnings():
            # torch warns on stderr about a foreign pickle protocol before refusing the file.
            warnings.simplefilter("ignore")
            archive = torch.load(path, map_location="cpu", weights_only=True)
    except (
        RuntimeError,
        EOFError,
        OSError,
        zipfile.BadZipFile,
        ValueError,
        pickle.UnpicklingError,
    ) as error:
        raise ModelError(
            f"{what} {path}: not a FleetSight {what} file, or corrupt or truncated (expected a "
            f"torch archive of format {expected_format!r}, as `{writer}` writes; "
            f"{unreadable_reason(error)})"
        ) from error
    if not isinstance(archive, dict) or archive.get("format") != expected_format:
        found = archive.get("format") if isinstance(archive, dict) else type(archive).__name__
        raise ModelError(f"{what} {path}: format {found!r}, expected {expected_format!r}")
    return archive


def unreadable_reason(error: BaseException) -> str:
    """One line on why torch could not read a file, without torch's advice to load it with
    weights_only=False: that would let the file run code, and a weights file is only tensors."""
    if isinstance(error, EOFError):
        return "the file is empty or ends early"
    text = str(error)
    if isinstance(error, pickle.UnpicklingError):
        # torch's own detail follows this marker ("Unsupported operand 201", "Unsupported global:
        # GLOBAL module.Name was not an allowed global by default"); everything around its first
        # sentence is advice to loosen the loader.
        detail = text.split("WeightsUnpickler error:", 1)[1] if "WeightsUnpickler" in text else ""
        line = next((ln.strip() for ln in detail.splitlines() if ln.strip()), "").split(". ")[0]
        content = f": {line}" if line and "weights_only" not in line else ""
        return f"torch's tensors-only loader refused it{content}"
    first = " ".join(text.split(". ")[0].split())
    return first if first and "weights_only" not in first else type(error).__name__


@dataclass(frozen=True)
class WeightsKind:
    """One kind of weights archive: how errors name it, the command that writes it, its format tag
    and version, its metadata
    model (with `format_version`, `class_names`, `keypoint_names` and a `network` spec), and the
    network a spec builds."""

    what: str
    writer: str
    file_format: str
    format_version: int
    metadata_type: type[FileMetadata]
    build: Callable[[Any], torch.nn.Module]


def load_weights(path: str | Path, kind: WeightsKind, registry: RobotRegistry) -> tuple[Any, Any]:
    """Read, check, build: (network in eval mode, float32, metadata); ModelError naming the file."""
    path = Path(path)
    archive = read_archive(path, kind.file_format, kind.what, kind.writer)
    try:
        # Any: each kind's metadata model has its own `network` spec.
        metadata: Any = kind.metadata_type.model_validate(archive.get("metadata"))
    except pydantic.ValidationError as error:
        raise ModelError(f"{kind.what} {path}: invalid metadata: {error}") from error
    if metadata.format_version != kind.format_version:
        raise ModelError(
            f"{kind.what} {path}: format version {metadata.format_version}, this code reads "
            f"{kind.format_version}"
        )
    check_registry(path, metadata, registry, kind.what)
    network = kind.build(metadata.network)
    state = archive.get("state_dict")
    if not isinstance(state, dict):
        raise ModelError(f"{kind.what} {path}: no state_dict in the archive")
    try:
        network.load_state_dict(
            {k: v.float() if v.is_floating_point() else v for k, v in state.items()}
        )
    except (RuntimeError, AttributeError) as error:
        raise ModelError(
            f"{kind.what} {path}: tensors do not match the network spec "
            f"{metadata.network.model_dump()}: {error}"
        ) from error
    return network.eval(), metadata


KEYPOINTNET_WEIGHTS = WeightsKind(
    "detector weights",
    "fleetsight train detector",
    FORMAT,
    FORMAT_VERSION,
    ModelMetadata,
    KeypointNet,
)


def load_model_file(path: str | Path, registry: RobotRegistry) -> tuple[KeypointNet, ModelMetadata]:
    """Read, check and build: (network in eval mode, float32, its metadata)."""
    return load_weights(path, KEYPOINTNET_WEIGHTS, registry)
