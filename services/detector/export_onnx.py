"""Export the detector's weights files to ONNX, with their metadata inside the ONNX files (torch).

KeypointNet: the graph maps images (B, 3, H, W) float32 RGB [0, 1] to the raw head tensor (B, N, D)
exactly as the torch network does (batch dimension dynamic, input size fixed by the weights'
metadata), so `OnnxBackend` shares `Backend.decode` with the torch backend. It has two outputs over
one backbone and neck: `raw`, and `raw_without_keypoints` (the keypoint channels zero, as
`KeypointNet(images, head_keypoints=False)` gives them); the backend keeps the subgraph of the one
it needs (behind the keypoint refiner the lean one). The ModelMetadata JSON goes into the ONNX
metadata_props (keys in onnx_backend.py): the file alone says which robots, keypoints and input
size it was trained for.

The keypoint refiner: crops (B, 3, S, S) to the four outputs named as RawRefinerOutput's fields,
its RefinerMetadata in the metadata_props (keys in refiner/onnx_refiner.py); beside it, where
asked for, its INT8 twin (train/quantize.py, `refiner_precision: int8`).
"""

from __future__ import annotations

import json
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch

from fleetsight.robots.registry import RobotRegistry, load_registry

from .backends.onnx_backend import (
    FORMAT_KEY,
    LEAN_OUTPUT_NAME,
    METADATA_KEY,
    ONNX_FORMAT,
    OUTPUT_NAME,
)
from .model_file import load_model_file
from .model_metadata import DEFAULT_WEIGHTS_PATH
from .network.model import KeypointNet
from .refiner.metadata import REFINER_FORMAT
from .refiner.model_file import load_refiner_file
from .refiner.network import RefinerNet
from .refiner.onnx_refiner import METADATA_KEY as REFINER_METADATA_KEY
from .refiner.onnx_refiner import OUTPUT_NAMES as REFINER_OUTPUT_NAMES
from .refiner.onnx_refiner import OnnxRefinerRuntime

if TYPE_CHECKING:
    import onnx

OPSET = 17
INPUT_NAME = "images"


class _BothOutputs(torch.nn.Module):
    """The network's raw output with and without the head's keypoints, over one backbone + neck."""

    def __init__(self, network: KeypointNet) -> None:
        super().__init__()
        self.network = network

    def forward(self, images: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        levels = self.network.neck(*self.network.backbone(images))
        return self.network.head(levels), self.network.head(levels, keypoints=False)


class _TupleOutputs(torch.nn.Module):
    """The refiner's RefinerOutput as a tuple, which the exporter can name."""

    def __init__(self, network: RefinerNet) -> None:
        super().__init__()
        self.network = network

    def forward(self, crops: torch.Tensor) -> tuple[torch.Tensor, ...]:
        output = self.network(crops)
        return output.heatmaps, output.offsets, output.class_logits, output.visibility_logits


@dataclass(frozen=True)
class ExportReport:
    """Where the export went and how far ONNX Runtime's output is from torch's on a random batch."""

    path: Path
    max_abs_difference: float
    size_bytes: int


@dataclass(frozen=True)
class _Graph:
    """One export: the module, an example input, the graph's input and output names."""

    module: torch.nn.Module
    example: torch.Tensor
    input_name: str
    output_names: tuple[str, ...]


def default_onnx_path(weights_path: Path) -> Path:
    return weights_path.with_suffix(".onnx")


def export_onnx(
    weights_path: str | Path | None = None,
    out_path: str | Path | None = None,
    registry: RobotRegistry | None = None,
) -> ExportReport:
    """Write the ONNX twin of a weights file and check it against torch; returns the report."""
    source = Path(weights_path) if weights_path is not None else DEFAULT_WEIGHTS_PATH
    target = Path(out_path) if out_path is not None else default_onnx_path(source)
    network, metadata = load_model_file(source, registry or load_registry())
    size = (metadata.input_height, metadata.input_width)
    example = torch.rand(1, 3, *size, generator=torch.Generator().manual_seed(0))
    graph = _Graph(_BothOutputs(network), example, INPUT_NAME, (OUTPUT_NAME, LEAN_OUTPUT_NAME))
    properties = {
        FORMAT_KEY: ONNX_FORMAT,
        METADATA_KEY: json.dumps(metadata.model_dump(mode="json")),
        "fleetsight.source_weights": source.name,
    }
    _write(graph, target, properties)
    return ExportReport(
        target, _max_difference(network, example, target, registry), target.stat().st_size
    )


def export_refiner_onnx(
    weights_path: Path, out_path: Path, registry: RobotRegistry | None = None
) -> float:
    """Write the ONNX twin of a refiner weights file; returns max |ONNX − torch| on random crops."""
    registry = registry or load_registry()
    network, metadata = load_refiner_file(weights_path, registry)
    size = metadata.network.crop_size
    example = torch.rand(2, 3, size, size, generator=torch.Generator().manual_seed(0))
    with torch.inference_mode():
        expected = network(example).heatmaps.numpy()
    properties = {
        FORMAT_KEY: REFINER_FORMAT,
        REFINER_METADATA_KEY: json.dumps(metadata.model_dump(mode="json")),
    }
    _write(
        _Graph(_TupleOutputs(network), example, "crops", REFINER_OUTPUT_NAMES), out_path, properties
    )
    actual = OnnxRefinerRuntime(out_path, registry).forward(example.numpy()).heatmaps
    return float(np.abs(actual - expected).max())


def _write(graph: _Graph, target: Path, properties: dict[str, str]) -> None:
    """Export `graph` (batch dimension dynamic) with `properties` in its metadata_props to
    `target`, atomically: a reader never sees half a file."""
    import onnx

    target.parent.mkdir(parents=True, exist_ok=True)
    temporary = target.with_suffix(target.suffix + ".partial")
    names = (graph.input_name, *graph.output_names)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the TorchScript exporter's deprecation notice
        # eval(): the exporter restores the wrapper's mode afterwards, and a new Module starts in
        # train mode.
        torch.onnx.export(
            graph.module.eval(),
            (graph.example,),
            str(temporary),
            dynamo=False,
            opset_version=OPSET,
            input_names=[graph.input_name],
            output_names=list(graph.output_names),
            dynamic_axes={name: {0: "batch"} for name in names},
        )
    model = onnx.load(str(temporary))
    set_metadata(model, properties)
    onnx.save(model, str(temporary))
    temporary.replace(target)


def set_metadata(model: onnx.ModelProto, properties: dict[str, str]) -> None:
    kept = [p for p in model.metadata_props if p.key not in properties]
    del model.metadata_props[:]
    model.metadata_props.extend(kept)
    for key, value in properties.items():
        entry = model.metadata_props.add()
        entry.key, entry.value = key, value


def _max_difference(
    network: KeypointNet, example: torch.Tensor, onnx_path: Path, registry: RobotRegistry | None
) -> float:
    from .backends.onnx_backend import OnnxBackend

    backend = OnnxBackend(onnx_path, registry)
    differences = []
    for head_keypoints in (True, False):
        with torch.inference_mode():
            expected = network(example, head_keypoints=head_keypoints).numpy()
        backend.set_head_keypoints(head_keypoints)
        differences.append(float(np.abs(backend.forward(example.numpy()) - expected).max()))
    return max(differences)


def export_shipped_to_cache(int8: bool = False) -> Path:
    """The shipped weights' ONNX export (detector and refiner; with int8 also the refiner's INT8
    twin, which `refiner_precision: int8` reads: train/quantize.py), written into the cache
    folder (onnx_cache.py) if neither that folder nor the weights' own holds it; its path.
    Written to a scratch folder first and renamed (the twin to a partial file, then renamed), so
    detectors starting together never read half a file."""
    import shutil
    import tempfile

    from .onnx_cache import (
        DETECTOR_ONNX_NAME,
        EXPORT_FILES,
        REFINER_INT8_ONNX_NAME,
        REFINER_ONNX_NAME,
        cached_export_dir,
        shipped_onnx_path,
    )
    from .refiner.metadata import DEFAULT_REFINER_PATH
    from .train.quantize import quantize_refiner

    found = shipped_onnx_path(int8)
    if found is not None:
        return found
    target = cached_export_dir()
    if all((target / name).is_file() for name in EXPORT_FILES):
        # The cache holds the float export; only its INT8 twin is missing (the weights' own
        # folder may not be writable, so the twin goes beside the cache's copy).
        detector = target / DETECTOR_ONNX_NAME
        quantize_refiner(target / REFINER_ONNX_NAME, detector, target / REFINER_INT8_ONNX_NAME)
        return detector
    target.parent.mkdir(parents=True, exist_ok=True)
    scratch = Path(tempfile.mkdtemp(prefix=f".{target.name}-", dir=target.parent))
    try:
        export_onnx(DEFAULT_WEIGHTS_PATH, scratch / DETECTOR_ONNX_NAME)
        export_refiner_onnx(DEFAULT_REFINER_PATH, scratch / REFINER_ONNX_NAME)
        if int8:
            quantize_refiner(
                scratch / REFINER_ONNX_NAME,
                scratch / DETECTOR_ONNX_NAME,
                scratch / REFINER_INT8_ONNX_NAME,
            )
        try:
            scratch.rename(target)
        except OSError:  # another detector finished first: its export is the same
            if shipped_onnx_path() is None:
                raise
            if int8 and shipped_onnx_path(int8) is None:
                partial = target / f"{REFINER_INT8_ONNX_NAME}.partial"
                shutil.copy(scratch / REFINER_INT8_ONNX_NAME, partial)
                partial.replace(target / REFINER_INT8_ONNX_NAME)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    return target / DETECTOR_ONNX_NAME
