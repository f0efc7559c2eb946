"""`fleetsight config check FILE`: the config validated, and the files it names found, without
starting anything.

Validation is the one every process runs at start (load_settings: the file plus FLEETSIGHT_*
variables). The files are found by walking the validated settings: a string field named `path`,
`weights`, `model_map`, `calibration`, the TLS `certificate`, `private_key` and
`root_ca_certificate`, `*_weights`, `*_path`, `*_file` names a file, `*_dir` a
folder (an `images` source's `path` too); a file a service writes (`tracker.state_file`) needs
only its folder. So a field added later with one of these names is checked without a change here.
"""

from __future__ import annotations

import os
import types
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, Union, get_args, get_origin

from pydantic import BaseModel

from fleetsight.common.errors import ConfigError
from fleetsight.common.settings import PROCESS_VARIABLES

if TYPE_CHECKING:
    from fleetsight.camera.settings import CameraSettings
    from fleetsight.settings import FleetSightSettings

PathKind = Literal["file", "folder", "parent"]
_FILE_NAMES = frozenset(
    {"path", "weights", "model_map", "calibration", "root_ca_certificate", "certificate"}
    | {"private_key"}  # TLS files (zenoh.tls, router.tls)
)
_FILE_SUFFIXES = ("_weights", "_path", "_file")
_WRITTEN = frozenset({"state_file"})
"""Files a service writes, not reads: their folder must exist, the file need not."""
_FOLDER_MODELS = frozenset({"ImagesSourceSettings"})
"""Models whose `path` is a folder."""


@dataclass(frozen=True)
class NamedPath:
    key: str
    """Dotted config key, e.g. cameras.0.source.path."""
    path: Path
    kind: PathKind
    implicit: bool = False
    """Not written in the config: the file a service reads when the key is left out."""


def check_config(path: str) -> str:
    """The summary of a valid config whose files exist; ConfigError with every problem
    otherwise."""
    from fleetsight.common.settings import load_settings
    from fleetsight.settings import FleetSightSettings

    settings = load_settings(FleetSightSettings, path)
    settings.require_calibrations()
    missing = [describe_missing(named) for named in missing_paths(settings)]
    if missing:
        raise ConfigError(
            f"config file {path} names files that do not exist:\n" + "\n".join(missing)
        )
    return summary(settings, path)


def named_paths(model: BaseModel, prefix: str = "") -> list[NamedPath]:
    """Every file or folder the settings name (see the module's docstring for how)."""
    found: list[NamedPath] = []
    for name, field in type(model).model_fields.items():
        value = getattr(model, name)
        if isinstance(value, str) and not _takes_any_string(field.annotation):
            continue  # a Literal choice (`leader_path: figure_eight`), not a path
        found += _paths_in(value, f"{prefix}{name}", name, type(model).__name__)
    return found


def _takes_any_string(annotation: Any) -> bool:
    if annotation is str:
        return True
    return get_origin(annotation) in (Union, types.UnionType) and str in get_args(annotation)


def _paths_in(value: Any, key: str, name: str, owner: str) -> list[NamedPath]:
    if isinstance(value, BaseModel):
        return named_paths(value, f"{key}.")
    if isinstance(value, list | tuple):
        found: list[NamedPath] = []
        for index, item in enumerate(value):
            if isinstance(item, BaseModel):
                found += named_paths(item, f"{key}.{index}.")
        return found
    if not isinstance(value, str | os.PathLike) or not str(value):
        return []
    if name in _WRITTEN:
        return [NamedPath(key, Path(value), "parent")]
    if name.endswith("_dir") or (name == "path" and owner in _FOLDER_MODELS):
        return [NamedPath(key, Path(value), "folder")]
    if name in _FILE_NAMES or name.endswith(_FILE_SUFFIXES):
        return [NamedPath(key, Path(value), "file")]
    return []


def missing_paths(settings: FleetSightSettings) -> list[NamedPath]:
    """The named files and folders that are not there, and the detector's implicit ones."""
    missing = [named for named in _expanded(settings) if not _exists(named)]
    return missing + _missing_implicit_models(settings)


def _expanded(settings: FleetSightSettings) -> list[NamedPath]:
    """The named paths with `{service}` (zenoh.auth, zenoh.tls) made each service's name."""
    from fleetsight.common.settings import SERVICE_PLACEHOLDER

    found: list[NamedPath] = []
    for named in named_paths(settings):
        if SERVICE_PLACEHOLDER not in str(named.path):
            found.append(named)
            continue
        for service in settings.expected_services():
            path = Path(str(named.path).replace(SERVICE_PLACEHOLDER, service))
            found.append(NamedPath(f"{named.key} ({service})", path, named.kind))
    return found


def _exists(named: NamedPath) -> bool:
    if named.kind == "folder":
        return named.path.is_dir()
    if named.kind == "parent":
        return named.path.parent.is_dir()
    return named.path.is_file()


def _missing_implicit_models(settings: FleetSightSettings) -> list[NamedPath]:
    """`backend: onnx` with `weights` reads the refiner's export beside them: a file only
    `fleetsight export detector --onnx` writes. Without `weights` it reads the shipped model's
    export, which the runner writes when it is missing."""
    from fleetsight.detector.settings import NetworkDetectorSettings

    model = settings.detector.model
    if not isinstance(model, NetworkDetectorSettings) or model.backend != "onnx":
        return []
    if model.weights is None:
        # The shipped weights' export: `up` and `run detector` write it (into the cache) when
        # it is missing, before the detector starts (fleetsight.detector.onnx_cache).
        return []
    from fleetsight.detector.refiner.onnx_refiner import ONNX_REFINER_NAME

    weights = Path(model.weights)
    missing: list[NamedPath] = []
    refiner = weights.parent / ONNX_REFINER_NAME
    if model.refiner is not False and model.refiner_weights is None and not refiner.is_file():
        missing.append(NamedPath("detector.model.refiner_weights", refiner, "file", True))
    return missing


def describe_missing(named: NamedPath) -> str:
    where = "" if named.path.is_absolute() else f" (relative to {Path.cwd()})"
    if named.kind == "parent":
        what = f"no folder {named.path.parent} to write {named.path.name} in"
    elif named.implicit:
        what = f"not set, so the detector reads {named.path}, which does not exist"
    else:
        what = f"no such {named.kind} {named.path}"
    line = f"  {named.key}: {what}{where}"
    if named.path.suffix == ".onnx" and named.key.startswith("detector.model."):
        line += "; `fleetsight export detector --onnx` writes it"
    return line


def summary(settings: FleetSightSettings, path: str) -> str:
    """One paragraph: what runs, on what, where to look."""
    overrides = sorted(
        name[len("FLEETSIGHT_") :]
        for name in os.environ
        if name.upper().startswith("FLEETSIGHT_") and name.upper() not in PROCESS_VARIABLES
    )
    source = f"config file {path}" + (
        f" with FLEETSIGHT_ overrides {', '.join(overrides)}" if overrides else ""
    )
    cameras = "; ".join(_describe_camera(camera) for camera in settings.cameras)
    count = len(settings.cameras)
    gateway = settings.gateway
    services = ", ".join(settings.supervisor.services) or "nothing"
    router = (
        f"a Zenoh router on {', '.join(settings.router.listen)}, then "
        if settings.router.enabled
        else ""
    )
    sentences = [
        f"{source} is valid" + (f" (profile {settings.profile})." if settings.profile else "."),
        f"{count} camera{'s' if count != 1 else ''}: {cameras}.",
        f"Detector: {_describe_detector(settings)}{_describe_instances(settings)}.",
        f"Pose solver: {settings.pose.solver.type}{_calibrations(settings)}.",
        f"Tracker: {settings.tracker.algorithm.type} on {settings.tracker.input}.",
        f"Gateway: http://{gateway.host}:{gateway.port}.",
        f"`fleetsight up` runs {router}{services}; log level {settings.log_level}.",
    ]
    notes = [
        f"Note: {service} is not in supervisor.services but is needed ({why}): `fleetsight up` "
        "will not start it, so it must run elsewhere."
        for service, why in settings.expected_services().items()
        if why is not None
    ]
    note = idle_cameras_note(settings)
    notes += [note] if note else []
    if settings.router.enabled:
        from fleetsight.common.zenoh_session import exposure_warning

        warning = exposure_warning(settings.router.zenoh_settings(settings.zenoh))
        notes += [warning] if warning else []
    return " ".join(sentences + notes)


def idle_cameras_note(settings: FleetSightSettings) -> str | None:
    """The warning for cameras no `supervisor.detectors` entry takes; None when each has one."""
    idle = settings.cameras_without_a_detector()
    if not idle:
        return None
    return (
        f"Warning: no entry of supervisor.detectors takes camera{'s' if len(idle) > 1 else ''} "
        f"{', '.join(idle)}: its frames reach no detector, so it gives no tracks (add it to a "
        "detector's cameras, unless it only records)."
    )


def _describe_instances(settings: FleetSightSettings) -> str:
    if settings.supervisor.detectors is None:
        return ""
    each = "; ".join(
        f"{d.instance} on {'every camera' if d.cameras == '*' else ', '.join(d.cameras)}"
        for d in settings.supervisor.detectors
    )
    count = len(settings.supervisor.detectors)
    return f", {count} instance{'s' if count != 1 else ''} ({each})"


def _calibrations(settings: FleetSightSettings) -> str:
    folder = settings.pose.calibration_dir
    return f", calibrations from {folder}" if folder else ""


def _describe_camera(camera: CameraSettings) -> str:
    from fleetsight.camera.sources.settings import (
        DeviceSourceSettings,
        ImagesSourceSettings,
        RealSenseSourceSettings,
        VideoSourceSettings,
    )

    source = camera.source
    if isinstance(source, VideoSourceSettings | ImagesSourceSettings):
        what = f"{source.type} {source.path}"
        what += f" at {source.fps:g} fps" if source.fps is not None else " at the file's fps"
    elif isinstance(source, DeviceSourceSettings):
        what = f"device {source.device} at {source.fps:g} fps"
    elif isinstance(source, RealSenseSourceSettings):
        what = f"realsense {source.serial or '(the first found)'} {source.width}x{source.height}"
    else:
        what = f"{source.type} at {source.fps:g} fps"
    return f"{camera.id} ({what})"


def _describe_detector(settings: FleetSightSettings) -> str:
    from fleetsight.detector.settings import NetworkDetectorSettings

    model = settings.detector.model
    if not isinstance(model, NetworkDetectorSettings):
        return model.type
    weights = model.weights or "the shipped weights"
    refiner = model.refiner if model.refiner is not None else model.backend != "ultralytics_onnx"
    return (
        f"network, {model.backend} backend, {weights} on {model.device}, "
        f"refiner {'on' if refiner else 'off'}"
    )
