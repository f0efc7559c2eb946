"""Model files and settings -> a loaded Backend and Detector: the serving side's door to the models.

`.pt`: a KeypointNet weights file (torch); `.onnx`: our export when its metadata_props say so
(ONNX Runtime), otherwise an Ultralytics-format pose export. Anything else is refused. The torch
implementations (torch_backend.py here, the refiner's through refiner/runtime.py) are imported
only when a file or the settings ask for them: a detector served by ONNX Runtime never loads torch.
`detector_from_settings` is what the detector service runs; evaluation and the bench call
`load_backend` and `detector_for`, so they measure the detector the service builds.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

from fleetsight.common.errors import ModelError

from .. import onnx_cache
from ..model_metadata import DEFAULT_WEIGHTS_PATH
from ..settings import BackendName, NetworkDetectorSettings, RefinerPrecision
from .base import Backend
from .detector import Detector, DetectorParams

_DEFAULTS = NetworkDetectorSettings()  # the settings write each default once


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
    from .onnx_backend import FORMAT_KEY, ONNX_FORMAT, open_onnx_session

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
    thread_spinning: ONNX Runtime's threads spin between runs (open_onnx_session; only worth it for
    a model that runs alone, without the refiner)."""
    path = Path(path)
    chosen = backend or backend_for_file(path)
    if map_path is not None and chosen != "ultralytics_onnx":
        raise ModelError(
            f"--model-map {map_path} applies to Ultralytics pose ONNX models only; {path} is read "
            f"by the {chosen} backend"
        )
    if chosen == "torch":
        from .torch_backend import TorchBackend

        return TorchBackend(path, threads=threads)
    if chosen == "onnx":
        from .onnx_backend import OnnxBackend

        return OnnxBackend(path, threads=threads, thread_spinning=thread_spinning)
    if chosen == "ultralytics_onnx":
        from .ultralytics_onnx import UltralyticsOnnxBackend

        return UltralyticsOnnxBackend(
            path, map_path, threads=threads, thread_spinning=thread_spinning
        )
    raise ModelError(
        f"detector model {path}: unknown backend {chosen!r}; use torch, onnx or ultralytics_onnx"
    )


@dataclass(frozen=True)
class RefinerOption:
    """Whether and which keypoint refiner runs behind a backend.

    enabled None: on behind our own models (torch, onnx), off behind Ultralytics exports, whose
    classes are a lab's own; path None: the shipped refiner, its ONNX export beside the model file
    behind the onnx backend (`fleetsight export detector --onnx` writes both); flip_test: the
    refiner also reads each crop mirrored (KeypointRefiner); precision int8 (onnx backend, path
    None): the refiner's INT8 twin beside the model file (train/quantize.py)."""

    enabled: bool | None = None
    path: Path | None = None
    flip_test: bool = True
    precision: RefinerPrecision = "float32"

    @classmethod
    def from_settings(cls, settings: NetworkDetectorSettings) -> RefinerOption:
        path = Path(settings.refiner_weights) if settings.refiner_weights is not None else None
        return cls(
            settings.refiner,
            path,
            settings.refiner_flip_test is not False,
            settings.refiner_precision,
        )


def detector_for(
    backend: Backend,
    params: DetectorParams | None = None,
    refiner: RefinerOption | None = None,
    device: str = _DEFAULTS.device,
    threads: int | None = _DEFAULTS.threads,
) -> Detector:
    """A Detector over `backend` (params None: the settings' defaults), with the refiner `refiner`
    says (None: RefinerOption()) on `device` with `threads`; embeddings are switched off for
    models that have none."""
    params = params or DetectorParams()
    refiner = refiner or RefinerOption()
    if getattr(backend, "embedding_dim", None) == 0 and params.embeddings:
        params = dataclasses.replace(params, embeddings=False)
    enabled = refiner.enabled if refiner.enabled is not None else backend.name in ("torch", "onnx")
    if not enabled:
        return Detector(backend, params)
    from ..refiner.refine import KeypointRefiner

    path = refiner.path if refiner.path is not None else _refiner_beside(backend, refiner)
    keypoint_refiner = KeypointRefiner.from_file(
        path, device=device, threads=threads, flip_test=refiner.flip_test
    )
    return Detector(backend, params, keypoint_refiner)


def _refiner_beside(backend: Backend, refiner: RefinerOption) -> Path | None:
    """The refiner export beside an onnx backend's model file (the float one, or its INT8 twin);
    None (the shipped .pt) behind torch. A missing file is refused naming the command."""
    if refiner.precision == "int8" and backend.name != "onnx":
        raise ModelError(
            f"refiner precision int8 runs under ONNX Runtime only (backend onnx), not behind the "
            f"{backend.name} backend"
        )
    if backend.name != "onnx":
        return None
    int8 = refiner.precision == "int8"
    name = onnx_cache.REFINER_INT8_ONNX_NAME if int8 else onnx_cache.REFINER_ONNX_NAME
    path = Path(backend.weights_path).parent / name
    if not path.is_file():
        command = "fleetsight export detector --onnx" + (" --int8" if int8 else "")
        raise ModelError(
            f"keypoint refiner {path}: file not found; `{command}` writes it beside the "
            "detector's ONNX file (or run without the refiner)"
        )
    return path


def _onnx_weights(settings: NetworkDetectorSettings) -> Path:
    """The ONNX file an onnx / ultralytics_onnx backend reads: the settings' weights, else the
    shipped weights' export (beside them or in the cache, onnx_cache.py)."""
    if settings.weights is not None:
        weights = Path(settings.weights)
    elif settings.backend == "onnx":
        weights = onnx_cache.shipped_onnx_path(settings.refiner_precision == "int8") or (
            onnx_cache.cached_export_dir() / onnx_cache.DETECTOR_ONNX_NAME
        )
    else:
        weights = DEFAULT_WEIGHTS_PATH.with_suffix(".onnx")
    if settings.backend == "onnx" and not weights.is_file():
        # The shipped weights are .pt only: backend onnx needs an export first.
        export = "fleetsight export detector --onnx"
        if settings.weights is None:
            what = "the ONNX export of the shipped weights, which `fleetsight up` and `run` write"
            command = f"{export} --out {weights}"
        else:
            what, command = "an ONNX export", f"{export} --out {weights}"
        raise ModelError(
            f"detector model {weights}: file not found; backend onnx reads {what}: run "
            f"`{command}` (it writes this file and {onnx_cache.REFINER_ONNX_NAME} beside it)"
        )
    return weights


def detector_from_settings(settings: NetworkDetectorSettings) -> Detector:
    """The detector the detector service runs; a missing or mismatched model file fails here."""
    if settings.backend == "torch":
        from .torch_backend import TorchBackend

        backend: Backend = TorchBackend(
            settings.weights, device=settings.device, threads=settings.threads
        )
    else:
        weights = _onnx_weights(settings)
        backend = load_backend(weights, settings.backend, settings.model_map, settings.threads)
    return detector_for(
        backend,
        DetectorParams.from_settings(settings),
        RefinerOption.from_settings(settings),
        settings.device,
        settings.threads,
    )
