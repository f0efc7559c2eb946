"""ONNX Runtime backend: runs a KeypointNet exported by `fleetsight export detector --onnx`.

The exported file describes itself: its ONNX metadata_props carry the same ModelMetadata as the
torch weights file (export_onnx.py writes it), so the backend checks class and keypoint names
against the robot registry and reads the input size without the .pt file. `open_onnx_session`
is shared with the Ultralytics backend: it is the one point where onnxruntime's errors become
ModelError.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import TYPE_CHECKING, TypeVar

import numpy as np
import pydantic

from fleetsight.common.errors import ModelError
from fleetsight.robots.registry import RobotRegistry, load_registry

from ..model_metadata import FORMAT_VERSION, FileMetadata, ModelMetadata, check_registry
from .base import Backend

M = TypeVar("M", bound=FileMetadata)

if TYPE_CHECKING:
    from onnxruntime import InferenceSession

ONNX_FORMAT = "fleetsight.detector.keypointnet.onnx"
OUTPUT_NAME = "raw"
LEAN_OUTPUT_NAME = "raw_without_keypoints"
"""export_onnx.py: the head's keypoint channels zero, their branch absent."""
FORMAT_KEY = "fleetsight.format"
METADATA_KEY = "fleetsight.metadata"


DETECTOR_ONNX_FILES = (
    "an ONNX model: FleetSight's export (`fleetsight export detector --onnx`) or an Ultralytics "
    "pose export"
)


def open_onnx_session(
    path: Path,
    threads: int | None,
    thread_spinning: bool = False,
    graph: bytes | None = None,
    what: str = "detector model",
    expected: str = DETECTOR_ONNX_FILES,
) -> InferenceSession:
    """An onnxruntime CPU session for `path` (or for `graph`, a serialized model derived from it);
    missing or unreadable files raise ModelError naming it as `what`, and saying what was
    `expected` there.

    thread_spinning False (the default): the intra-op threads sleep when a run ends instead of
    spinning for the next one. Spinning helps a lone session a little, but a spinning pool steals
    the cores from the next session in the pipeline (the refiner after the detector) and from the
    other services on the host (docs/detector.md, "Speed")."""
    import onnxruntime
    from onnxruntime.capi import onnxruntime_pybind11_state as runtime_errors

    # onnxruntime's own exception types derive from Exception directly, not from RuntimeError.
    loading_errors = (
        runtime_errors.Fail,
        runtime_errors.InvalidProtobuf,
        runtime_errors.InvalidGraph,
        runtime_errors.NoSuchFile,
        runtime_errors.InvalidArgument,
        runtime_errors.NotImplemented,
        runtime_errors.RuntimeException,
        RuntimeError,
        OSError,
    )
    if not path.is_file():
        raise ModelError(f"{what} {path}: file not found")
    options = onnxruntime.SessionOptions()
    if threads is not None:
        options.intra_op_num_threads = int(threads)
    # One graph, one request at a time: inter-op parallelism would only compete for the 2 cores.
    options.inter_op_num_threads = 1
    if not thread_spinning:
        options.add_session_config_entry("session.intra_op.allow_spinning", "0")
    options.log_severity_level = 3
    try:
        return onnxruntime.InferenceSession(
            graph if graph is not None else str(path),
            sess_options=options,
            providers=["CPUExecutionProvider"],
        )
    except loading_errors as error:
        raise ModelError(
            f"{what} {path}: not an ONNX model FleetSight can load, or corrupt or truncated "
            f"(expected {expected}; ONNX Runtime: {_runtime_reason(error)})"
        ) from error


def _runtime_reason(error: Exception) -> str:
    """ONNX Runtime's reason without its frame ("[ONNXRuntimeError] : 7 : INVALID_PROTOBUF : Load
    model from PATH failed:"), which repeats the path: "Protobuf parsing failed"."""
    text = " ".join(str(error).split())
    text = re.sub(r"^\[ONNXRuntimeError\] : \d+ : \w+ : ", "", text)
    text = re.sub(r"^Load model from .*? failed:", "", text).strip().rstrip(".")
    return text or type(error).__name__


def single_output_graph(path: Path, output_name: str) -> bytes:
    """The model at `path` cut down to the nodes `output_name` needs (ONNX Runtime runs every node
    of a graph whichever outputs are fetched), metadata kept; serialized."""
    import onnx
    from onnx.utils import Extractor

    model = onnx.load(str(path))
    inputs = [i.name for i in model.graph.input]
    pruned = Extractor(model).extract_model(inputs, [output_name])
    pruned.metadata_props.extend(model.metadata_props)
    pruned.ir_version = model.ir_version
    serialized: bytes = pruned.SerializeToString()
    return serialized


def session_input_shape(path: Path, session: InferenceSession) -> list[int | str | None]:
    """The single input's declared shape; a model with several inputs is refused."""
    inputs = session.get_inputs()
    if len(inputs) != 1:
        raise ModelError(f"detector model {path}: expected one image input, found {len(inputs)}")
    shape = list(inputs[0].shape)
    if len(shape) != 4 or shape[1] != 3:
        raise ModelError(
            f"detector model {path}: input shape {shape} is not (batch, 3, height, width)"
        )
    return shape


def run_session(
    session: InferenceSession, batch: np.ndarray, input_size: tuple[int, int]
) -> np.ndarray:
    """batch (B, 3, H, W) float32 -> the model's first output, float32."""
    expected = (3, *input_size)
    if batch.ndim != 4 or tuple(batch.shape[1:]) != expected:
        raise ValueError(
            f"batch shape {batch.shape} does not match "
            f"(B, {expected[0]}, {expected[1]}, {expected[2]})"
        )
    name = session.get_inputs()[0].name
    return np.asarray(
        session.run(None, {name: np.ascontiguousarray(batch, dtype=np.float32)})[0],
        dtype=np.float32,
    )


def read_fleetsight_metadata(path: Path, session: InferenceSession) -> ModelMetadata:
    """The ModelMetadata an export wrote into metadata_props; ModelError when absent or invalid."""
    properties = session.get_modelmeta().custom_metadata_map
    if properties.get(FORMAT_KEY) != ONNX_FORMAT:
        raise ModelError(
            f"detector model {path}: not a FleetSight ONNX export (metadata {FORMAT_KEY!r} is "
            f"{properties.get(FORMAT_KEY)!r}, expected {ONNX_FORMAT!r}); for an Ultralytics pose "
            "export use the ultralytics_onnx backend"
        )
    return metadata_from_properties(
        path, properties, METADATA_KEY, ModelMetadata, FORMAT_VERSION, "detector model"
    )


def metadata_from_properties(
    path: Path,
    properties: dict[str, str],
    key: str,
    metadata_type: type[M],
    format_version: int,
    what: str,
) -> M:
    """The metadata JSON an export wrote in metadata_props[key], validated, of `format_version`."""
    try:
        metadata = metadata_type.model_validate(json.loads(properties.get(key, "")))
    except (json.JSONDecodeError, pydantic.ValidationError) as error:
        raise ModelError(f"{what} {path}: invalid {key!r} metadata: {error}") from error
    if metadata.format_version != format_version:
        raise ModelError(
            f"{what} {path}: format version {metadata.format_version}, this code reads "
            f"{format_version}"
        )
    return metadata


class OnnxBackend(Backend):
    """Our KeypointNet under ONNX Runtime (CPU). `threads`: intra-op threads of this session only;
    thread_spinning: see open_onnx_session (on only where no refiner session follows)."""

    name = "onnx"

    def __init__(
        self,
        model_path: str | Path,
        registry: RobotRegistry | None = None,
        threads: int | None = None,
        thread_spinning: bool = False,
    ) -> None:
        self.weights_path = Path(model_path)
        self._session_options = (threads, thread_spinning)
        self.session = open_onnx_session(self.weights_path, threads, thread_spinning)
        self.metadata = read_fleetsight_metadata(self.weights_path, self.session)
        check_registry(self.weights_path, self.metadata, registry or load_registry())
        self._check_input(session_input_shape(self.weights_path, self.session))
        self._output_names = [output.name for output in self.session.get_outputs()]
        self._open_for(OUTPUT_NAME)

    def set_head_keypoints(self, needed: bool) -> bool:
        if LEAN_OUTPUT_NAME not in self._output_names:
            # An export without the lean output (written before 2026-12-13) always computes them.
            return True
        if needed != self.head_keypoints:
            self._open_for(OUTPUT_NAME if needed else LEAN_OUTPUT_NAME)
            self.head_keypoints = needed
        return needed

    def _open_for(self, output_name: str) -> None:
        if self._output_names == [output_name]:
            return
        graph = single_output_graph(self.weights_path, output_name)
        self.session = open_onnx_session(self.weights_path, *self._session_options, graph=graph)

    def _check_input(self, shape: list[int | str | None]) -> None:
        height, width = shape[2], shape[3]
        if (isinstance(height, int) and height != self.metadata.input_height) or (
            isinstance(width, int) and width != self.metadata.input_width
        ):
            raise ModelError(
                f"detector model {self.weights_path}: graph input {height}x{width} differs from "
                f"the metadata's {self.metadata.input_height}x{self.metadata.input_width}"
            )

    def forward(self, batch: np.ndarray) -> np.ndarray:
        raw = run_session(self.session, batch, self.input_size)
        channels = self.metadata.network.layout.channels
        if raw.ndim != 3 or raw.shape[2] != channels:
            raise ModelError(
                f"detector model {self.weights_path}: output shape {raw.shape}, expected "
                f"(B, N, {channels})"
            )
        return raw
