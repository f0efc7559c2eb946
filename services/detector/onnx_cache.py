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


def cache_root() -> Path:
    return Path(os.environ.get(CACHE_ENV) or Path.home() / ".cache" / "fleetsight" / "onnx")


def shipped_fingerprint(
    weights: Path = DEFAULT_WEIGHTS_PATH, refiner: Path = DEFAULT_REFINER_PATH
) -> str:
    """The first 16 hex digits of the SHA-256 over both weights files' bytes."""
    digest = hashlib.sha256()
    for path in (weights, refiner):
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def cached_export_dir() -> Path:
    """The cache folder of the shipped weights' export (it may not exist yet)."""
    return cache_root() / shipped_fingerprint()


def shipped_onnx_path() -> Path | None:
    """The shipped weights' ONNX export: beside the weights, else in the cache; None if neither
    holds both the detector's and the refiner's export."""
    for folder in (DEFAULT_WEIGHTS_PATH.parent, cached_export_dir()):
        if (folder / DETECTOR_ONNX_NAME).is_file() and (folder / REFINER_ONNX_NAME).is_file():
            return folder / DETECTOR_ONNX_NAME
    return None
