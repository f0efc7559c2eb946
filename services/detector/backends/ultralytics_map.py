"""The optional map file of an Ultralytics pose ONNX model, and the layout of its output tensor.

A map file is a small JSON document, e.g.

    {"class_names": ["mecanum_arm"], "keypoint_names": ["hub_fl", ...],
     "class_scores": "score", "keypoint_confidence": "auto",
     "input_height": 640, "input_width": 640}

Every key is optional except that names, when given, fix the class and keypoint counts. Where a
key is missing the layout comes from Ultralytics' own metadata_props in the ONNX file (`names`,
`kpt_shape`, `imgsz`, written by every Ultralytics export), and failing that from the output
shape alone (`infer_layout`).
"""

from __future__ import annotations

import ast
import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import pydantic
from pydantic import Field

from fleetsight.common.errors import ModelError
from fleetsight.common.settings import StrictModel

ScoreKind = Literal["score", "logit"]


class UltralyticsPoseMap(StrictModel):
    """class_scores: Ultralytics exports apply the sigmoid inside the graph ("score"); a graph cut
    before it outputs logits. keypoint_confidence "auto" reads each image's visibility channel as
    logits when any value lies outside [0, 1] (background anchors of a logit head are negative)."""

    class_names: list[str] | None = Field(None, min_length=1)
    keypoint_names: list[str] | None = Field(None, min_length=1)
    keypoint_dims: Literal[2, 3] | None = Field(
        None, description="3: x, y, visibility; 2: x, y only"
    )
    class_scores: ScoreKind = "score"
    keypoint_confidence: Literal["auto", "score", "logit"] = "auto"
    input_height: int | None = Field(None, gt=0)
    input_width: int | None = Field(None, gt=0)


def load_pose_map(path: str | Path) -> UltralyticsPoseMap:
    path = Path(path)
    if not path.is_file():
        raise ModelError(f"model map {path}: file not found")
    try:
        return UltralyticsPoseMap.model_validate(json.loads(path.read_text(encoding="utf-8")))
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise ModelError(f"model map {path}: not a JSON document: {error}") from error
    except pydantic.ValidationError as error:
        raise ModelError(f"model map {path}: invalid map: {error}") from error


@dataclass(frozen=True)
class PoseLayout:
    """Rows of the [4 + C + K·dims, N] output: cx, cy, w, h, C class scores, K × (x, y[, vis])."""

    class_names: tuple[str, ...]
    keypoint_names: tuple[str, ...]
    keypoint_dims: int

    @property
    def num_classes(self) -> int:
        return len(self.class_names)

    @property
    def num_keypoints(self) -> int:
        return len(self.keypoint_names)

    @property
    def channels(self) -> int:
        return 4 + self.num_classes + self.num_keypoints * self.keypoint_dims


def generic_names(prefix: str, count: int) -> tuple[str, ...]:
    return tuple(f"{prefix}{i}" for i in range(count))


def infer_layout(channels: int) -> PoseLayout:
    """From the channel count alone: one class (Ultralytics pose models are single-class by
    default, e.g. person or hand) and K = (channels - 5) / 3 keypoints with visibility; other
    readings of the same count (C = 4, K = 16, ...) are possible, so anything else needs a map."""
    keypoint_rows = channels - 5
    if keypoint_rows < 3 or keypoint_rows % 3:
        raise ModelError(
            f"output has {channels} channels, which is not 4 + 1 class + 3K; give a map file "
            "naming the classes and keypoints"
        )
    return PoseLayout(("class0",), generic_names("keypoint", keypoint_rows // 3), 3)


def ultralytics_properties(properties: dict[str, str]) -> dict[str, object]:
    """Ultralytics' metadata_props (Python literals) -> names, kpt_shape, imgsz where readable."""
    parsed: dict[str, object] = {}
    for key in ("names", "kpt_shape", "imgsz"):
        try:
            parsed[key] = ast.literal_eval(properties[key])
        except (KeyError, ValueError, SyntaxError):
            continue
    return parsed


def resolve_layout(
    channels: int, pose_map: UltralyticsPoseMap, properties: dict[str, object]
) -> PoseLayout:
    """The layout from the map file, Ultralytics metadata or the shape; it must fit `channels`."""
    class_names: Sequence[str] | None = pose_map.class_names or _names_from_properties(properties)
    kpt_shape = properties.get("kpt_shape")
    dims = pose_map.keypoint_dims or (
        int(kpt_shape[1]) if isinstance(kpt_shape, (list, tuple)) else 3
    )
    keypoint_count = (
        len(pose_map.keypoint_names)
        if pose_map.keypoint_names
        else (int(kpt_shape[0]) if isinstance(kpt_shape, (list, tuple)) else None)
    )
    if class_names is None and keypoint_count is None:
        layout = infer_layout(channels)
    else:  # one of the two is known: the channels give the other
        if keypoint_count is None:
            keypoint_count = (channels - 4 - len(class_names or ())) // dims
        if class_names is None:
            class_names = generic_names("class", channels - 4 - keypoint_count * dims)
        keypoint_names = pose_map.keypoint_names or generic_names("keypoint", keypoint_count)
        layout = PoseLayout(tuple(class_names), tuple(keypoint_names), dims)
    if layout.num_classes < 1 or layout.num_keypoints < 1 or layout.channels != channels:
        raise ModelError(
            f"{layout.num_classes} classes and {layout.num_keypoints} keypoints × "
            f"{layout.keypoint_dims} give {layout.channels} channels, but the output has {channels}"
        )
    return layout


def _names_from_properties(properties: dict[str, object]) -> list[str] | None:
    names = properties.get("names")
    if isinstance(names, dict) and names:
        return [str(names[k]) for k in sorted(names)]
    return None
