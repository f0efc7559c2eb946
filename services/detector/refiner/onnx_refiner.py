"""The refiner under ONNX Runtime: export from the .pt weights, and the runtime reading the export.

The export's graph maps crops (B, 3, S, S) to four outputs named as RawRefinerOutput's fields; the
RefinerMetadata JSON sits in the ONNX metadata_props, so the file alone says what it was trained for.
"""

from __future__ import annotations

import json
import warnings
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch

from fleetsight.common.errors import ModelError
from fleetsight.robots.registry import RobotRegistry, load_registry

from ..backends.onnx_backend import FORMAT_KEY, metadata_from_properties, open_onnx_session
from ..export_onnx import OPSET, set_metadata
from ..model_file import check_registry
from .model_file import REFINER_FORMAT, REFINER_FORMAT_VERSION, RefinerMetadata, load_refiner_file
from .network import RefinerNet
from .refine import RawRefinerOutput

if TYPE_CHECKING:
    from onnxruntime import InferenceSession

METADATA_KEY = "fleetsight.refiner_metadata"
ONNX_REFINER_NAME = (
    "keypoint_refiner.onnx"  # beside the detector's ONNX export, where the onnx backend looks
)
OUTPUT_NAMES = ("heatmaps", "offsets", "class_logits", "visibility_logits")


class _TupleOutputs(torch.nn.Module):
    def __init__(self, network: RefinerNet) -> None:
        super().__init__()
        self.network = network

    def forward(self, crops: torch.Tensor) -> tuple[torch.Tensor, ...]:
        output = self.network(crops)
        return output.heatmaps, output.offsets, output.class_logits, output.visibility_logits


def export_refiner_onnx(
    weights_path: Path, out_path: Path, registry: RobotRegistry | None = None
) -> float:
    """Write the ONNX twin of a refiner weights file; returns max |ONNX − torch| on a random batch."""
    import onnx

    registry = registry or load_registry()
    network, metadata = load_refiner_file(weights_path, registry)
    size = metadata.network.crop_size
    example = torch.rand(2, 3, size, size, generator=torch.Generator().manual_seed(0))
    with torch.inference_mode():
        expected = network(example).heatmaps.numpy()
    out_path.parent.mkdir(parents=True, exist_ok=True)
    temporary = out_path.with_suffix(out_path.suffix + ".partial")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the TorchScript exporter's deprecation notice
        # eval(): the exporter restores the wrapper's mode afterwards, and a new Module starts in train mode.
        torch.onnx.export(
            _TupleOutputs(network).eval(),
            (example,),
            str(temporary),
            dynamo=False,
            opset_version=OPSET,
            input_names=["crops"],
            output_names=list(OUTPUT_NAMES),
            dynamic_axes={name: {0: "batch"} for name in ("crops", *OUTPUT_NAMES)},
        )
    model = onnx.load(str(temporary))
    set_metadata(
        model,
        {FORMAT_KEY: REFINER_FORMAT, METADATA_KEY: json.dumps(metadata.model_dump(mode="json"))},
    )
    onnx.save(model, str(temporary))
    temporary.replace(out_path)
    actual = OnnxRefinerRuntime(out_path, registry).forward(example.numpy()).heatmaps
    return float(np.abs(actual - expected).max())


class OnnxRefinerRuntime:
    """threads > 1: a batch of several crops is split across that many threads, each running whole
    crops on one core. The crops are independent, and ONNX Runtime's intra-op threads share each
    small convolution only ~80 % efficiently: measured here, 6 crops 8.9 ms on 2 intra-op threads,
    7.2 ms as two 3-crop runs side by side (docs/detector.md). A single crop still uses the
    intra-op threads."""

    def __init__(self, path: Path, registry: RobotRegistry, threads: int | None = None) -> None:
        self.path = path
        self.session = open_onnx_session(path, threads)
        properties = self.session.get_modelmeta().custom_metadata_map
        if properties.get(FORMAT_KEY) != REFINER_FORMAT:
            raise ModelError(
                f"refiner model {path}: not a FleetSight refiner export (metadata {FORMAT_KEY!r} is "
                f"{properties.get(FORMAT_KEY)!r})"
            )
        self.metadata = metadata_from_properties(
            path, properties, METADATA_KEY, RefinerMetadata, REFINER_FORMAT_VERSION, "refiner model"
        )
        check_registry(path, self.metadata, registry, "refiner model")
        self._workers = max(int(threads or 1), 1)
        if self._workers > 1:
            self._crop_session = open_onnx_session(path, 1)
            self._pool = ThreadPoolExecutor(self._workers - 1, thread_name_prefix="refiner")

    def forward(self, crops: np.ndarray) -> RawRefinerOutput:
        """crops (B, 3, S, S) float32 -> the four raw outputs, in crop order."""
        crops = np.ascontiguousarray(crops, dtype=np.float32)
        if self._workers == 1 or len(crops) < 2:
            return self._run(self.session, crops)
        first, *rest = np.array_split(crops, min(self._workers, len(crops)))
        others = [self._pool.submit(self._run, self._crop_session, chunk) for chunk in rest]
        parts = [self._run(self._crop_session, first)] + [future.result() for future in others]
        return RawRefinerOutput(
            *(np.concatenate([getattr(part, name) for part in parts]) for name in OUTPUT_NAMES)
        )  # the outputs are named as its fields

    @staticmethod
    def _run(session: InferenceSession, crops: np.ndarray) -> RawRefinerOutput:
        outputs = session.run(list(OUTPUT_NAMES), {"crops": crops})
        return RawRefinerOutput(*(np.asarray(o, dtype=np.float32) for o in outputs))
