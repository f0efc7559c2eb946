"""Where the ONNX export of the shipped weights lives when the package does not hold one.

The shipped weights are `.pt` files only; `backend: onnx` (the `fast` profile) reads their ONNX
export. `fleetsight export detector --onnx` writes it beside the weights; where that folder is
not writable (an installed package) or the export was never run, the export goes into a cache
folder named by the SHA-256 of the two shipped weights files, so new weights get a new export
and a stale one is never read: ``$FLEETSIGHT_ONNX_CACHE`` or ~/.cache/fleetsight/onnx. The
runner writes it once, before a detector that needs it starts (export_onnx.py,
`export_shipped_to_cache`). This module imports neither torch nor onnx: the serving path reads it.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

from fleetsight.common.settings import ONNX_CACHE_ENV

from .model_metadata import DEFAULT_WEIGHTS_PATH
from .refiner.metadata import DEFAULT_REFINER_PATH

CACHE_ENV = ONNX_CACHE_ENV
DETECTOR_ONNX_NAME = DEFAULT_WEIGHTS_PATH.with_suffix(".onnx").name
REFINER_ONNX_NAME = "keypoint_refiner.onnx"
"""refiner/onnx_refiner.py's ONNX_REFINER_NAME (written out: that module imports onnxruntime)."""
REFINER_INT8_ONNX_NAME = "keypoint_refiner_int8.onnx"
"""The refiner's INT8 twin (train/quantize.py), beside its float export: `refiner_precision:
int8`, the `fast` profile."""
REFINER_INT8_RECIPE = "qdq-s8w-per-channel-u8a-minmax-v1"
"""How train/quantize.py quantises the refiner (QDQ, per-channel int8 weights, uint8 activations,
min-max calibration); written into the quantised file's metadata."""
EXPORT_RECIPE = f"fleetsight-onnx-export-v2:refiner-int8={REFINER_INT8_RECIPE}"
"""What the export writes (v2: the refiner's INT8 twin may sit beside the float files;
train/quantize.py's recipe). Part of the cache key: change it whenever the exported or quantised
graphs change, so a cache folder never holds graphs of an older recipe."""


def cache_root() -> Path:
    return Path(os.environ.get(CACHE_ENV) or Path.home() / ".cache" / "fleetsight" / "onnx")


def shipped_fingerprint(
    weights: Path = DEFAULT_WEIGHTS_PATH, refiner: Path = DEFAULT_REFINER_PATH
) -> str:
    """The first 16 hex digits of the SHA-256 over both weights files' bytes and EXPORT_RECIPE."""
    digest = hashlib.sha256(EXPORT_RECIPE.encode())
    for path in (weights, refiner):
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def cached_export_dir() -> Path:
    """The cache folder of the shipped weights' export (it may not exist yet)."""
    return cache_root() / shipped_fingerprint()


EXPORT_FILES = (DETECTOR_ONNX_NAME, REFINER_ONNX_NAME)
"""What a complete export folder holds (export_onnx.py::export_shipped_to_cache writes them; the
INT8 twin only where asked for)."""


def shipped_onnx_path(int8: bool = False) -> Path | None:
    """The shipped weights' ONNX export: beside the weights, else in the cache; None if neither
    holds all of EXPORT_FILES (and, with int8, the refiner's INT8 twin)."""
    names = (*EXPORT_FILES, REFINER_INT8_ONNX_NAME) if int8 else EXPORT_FILES
    for folder in (DEFAULT_WEIGHTS_PATH.parent, cached_export_dir()):
        if all((folder / name).is_file() for name in names):
            return folder / DETECTOR_ONNX_NAME
    return None
