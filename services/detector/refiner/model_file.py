"""The refiner's weights file (torch): the detector weights' archive layout with its own format and
metadata (metadata.py).

A missing, corrupt, foreign, newer or registry-mismatched file is refused with a ModelError, as
for the detector weights (model_file.py::load_weights reads both).
"""

from __future__ import annotations

from pathlib import Path

from fleetsight.robots.registry import RobotRegistry

from ..model_file import WeightsKind, load_weights, save_model_file
from .metadata import REFINER_FORMAT, REFINER_FORMAT_VERSION, RefinerMetadata
from .network import RefinerNet


def save_refiner_file(path: str | Path, network: RefinerNet, metadata: RefinerMetadata) -> Path:
    return save_model_file(path, network, metadata, file_format=REFINER_FORMAT)


REFINER_WEIGHTS = WeightsKind(
    "refiner weights",
    "fleetsight train refiner",
    REFINER_FORMAT,
    REFINER_FORMAT_VERSION,
    RefinerMetadata,
    RefinerNet,
)


def load_refiner_file(
    path: str | Path, registry: RobotRegistry
) -> tuple[RefinerNet, RefinerMetadata]:
    """Read, check and build: (refiner in eval mode, float32, its metadata)."""
    return load_weights(path, REFINER_WEIGHTS, registry)
