"""The refiner under ONNX Runtime: the runtime reading its export (no torch).

The export (export_onnx.py::export_refiner_onnx) maps crops (B, 3, S, S) to four outputs named as
RawRefinerOutput's fields; the RefinerMetadata JSON sits in the ONNX metadata_props, so the file
alone says what it was trained for.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from fleetsight.common.errors import ModelError
from fleetsight.robots.registry import RobotRegistry

from ..backends.onnx_backend import FORMAT_KEY, metadata_from_properties, open_onnx_session
from ..model_metadata import check_registry
from .metadata import REFINER_FORMAT, REFINER_FORMAT_VERSION, RefinerMetadata
from .spec import RawRefinerOutput

if TYPE_CHECKING:
    from onnxruntime import InferenceSession

METADATA_KEY = "fleetsight.refiner_metadata"
ONNX_REFINER_NAME = "keypoint_refiner.onnx"
"""Its file name beside the detector's ONNX export, where the onnx backend looks for it."""
OUTPUT_NAMES = ("heatmaps", "offsets", "class_logits", "visibility_logits")
REFINER_ONNX_FILES = (
    f"the keypoint refiner's ONNX export ({ONNX_REFINER_NAME}, which `fleetsight export detector "
    "--onnx` writes beside the detector's)"
)


class OnnxRefinerRuntime:
    """threads > 1: a batch of several crops is split across that many threads, each running whole
    crops on one core. The crops are independent, and ONNX Runtime's intra-op threads share each
    small convolution less efficiently than whole crops share the cores (docs/detector.md, "Speed").
    A single crop still uses the intra-op threads."""

    def __init__(self, path: Path, registry: RobotRegistry, threads: int | None = None) -> None:
        self.path = path
        self.session = open_onnx_session(
            path, threads, what="refiner model", expected=REFINER_ONNX_FILES
        )
        properties = self.session.get_modelmeta().custom_metadata_map
        if properties.get(FORMAT_KEY) != REFINER_FORMAT:
            raise ModelError(
                f"refiner model {path}: not a FleetSight refiner export (metadata {FORMAT_KEY!r} "
                f"is {properties.get(FORMAT_KEY)!r})"
            )
        self.metadata: RefinerMetadata = metadata_from_properties(
            path, properties, METADATA_KEY, RefinerMetadata, REFINER_FORMAT_VERSION, "refiner model"
        )
        check_registry(path, self.metadata, registry, "refiner model")
        self._workers = max(int(threads or 1), 1)
        if self._workers > 1:
            self._crop_session = open_onnx_session(
                path, 1, what="refiner model", expected=REFINER_ONNX_FILES
            )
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
