"""Any supported model file -> a Backend, chosen by what the file is.

`.pt`: a KeypointNet weights file (torch); `.onnx`: our export when its metadata_props say
so (ONNX Runtime), otherwise an Ultralytics-format pose export. Anything else is refused.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from fleetsight.common.errors import ModelError

from ..backends.base import Backend
from ..backends.detector import Detector, DetectorParams

BackendName = Literal["torch", "onnx", "ultralytics_onnx"]


def backend_for_file(path: Path) -> BackendName:
    """Which backend reads `path` (its suffix, and for .onnx its metadata)."""
    if not path.is_file():
        raise ModelError(f"detector model {path}: file not found")
    if path.suffix == ".pt":
        return "torch"
    if path.suffix != ".onnx":
        raise ModelError(
            f"detector model {path}: unknown backend for suffix {path.suffix!r}; supported: .pt "
            "(torch weights), .onnx (FleetSight export or Ultralytics pose export)"
        )
    from ..backends.onnx_backend import FORMAT_KEY, ONNX_FORMAT, open_onnx_session

    properties = open_onnx_session(path, threads=1).get_modelmeta().custom_metadata_map
    return "onnx" if properties.get(FORMAT_KEY) == ONNX_FORMAT else "ultralytics_onnx"


def load_backend(
    path: str | Path,
    backend: BackendName | None = None,
    map_path: str | Path | None = None,
    threads: int | None = 2,
    thread_spinning: bool = False,
) -> Backend:
    """The backend `backend` names (None: the one `backend_for_file` picks) loaded from `path`;
    thread_spinning: ONNX Runtime's threads spin between runs (open_onnx_session; only worth it for a
    model that runs alone, without the refiner)."""
    path = Path(path)
    chosen = backend or backend_for_file(path)
    if map_path is not None and chosen != "ultralytics_onnx":
        raise ModelError(
            f"--model-map {map_path} applies to Ultralytics pose ONNX models only; {path} is read by "
            f"the {chosen} backend"
        )
    if chosen == "torch":
        from ..backends.torch_backend import TorchBackend

        return TorchBackend(path, threads=threads)
    if chosen == "onnx":
        from ..backends.onnx_backend import OnnxBackend

        return OnnxBackend(path, threads=threads, thread_spinning=thread_spinning)
    if chosen == "ultralytics_onnx":
        from ..backends.ultralytics_onnx import UltralyticsOnnxBackend

        return UltralyticsOnnxBackend(
            path, map_path, threads=threads, thread_spinning=thread_spinning
        )
    raise ModelError(
        f"detector model {path}: unknown backend {chosen!r}; use torch, onnx or ultralytics_onnx"
    )


@dataclass(frozen=True)
class RefinerOption:
    """enabled None: on behind our own models (torch, onnx), off behind Ultralytics exports; path None: shipped."""

    enabled: bool | None = None
    path: Path | None = None
    flip_test: bool = True


def detector_for(
    backend: Backend,
    params: DetectorParams | None = None,
    refiner: bool | None = None,
    refiner_path: str | Path | None = None,
    device: str = "cpu",
    threads: int | None = 1,
    refiner_flip_test: bool = True,
) -> Detector:
    """A Detector over `backend`; embeddings are switched off for models that have none.

    refiner None: the keypoint refiner runs behind our own models (torch, onnx) and not behind an
    Ultralytics export, whose classes are a lab's own. refiner_path None: the shipped refiner, its
    ONNX export beside the model file behind the onnx backend (`fleetsight export detector --onnx`
    writes both). refiner_flip_test: the refiner also reads each crop mirrored (KeypointRefiner)."""
    params = params or DetectorParams()
    if getattr(backend, "embedding_dim", None) == 0 and params.embeddings:
        params = dataclasses.replace(params, embeddings=False)
    if refiner is None:
        refiner = backend.name in ("torch", "onnx")
    if not refiner:
        return Detector(backend, params)
    from ..refiner.onnx_refiner import ONNX_REFINER_NAME
    from ..refiner.refine import KeypointRefiner

    if refiner_path is None and backend.name == "onnx":
        refiner_path = Path(backend.weights_path).parent / ONNX_REFINER_NAME
        if not refiner_path.is_file():
            raise ModelError(
                f"keypoint refiner {refiner_path}: file not found; `fleetsight export detector --onnx` "
                "writes it beside the detector's ONNX file (or run without the refiner)"
            )
    return Detector(
        backend,
        params,
        KeypointRefiner(refiner_path, device=device, threads=threads, flip_test=refiner_flip_test),
    )
