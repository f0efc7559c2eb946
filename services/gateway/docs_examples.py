"""What the OpenAPI document says about answers: the error body every 4xx has, the error codes
each route may answer with, and examples of the larger answers (for /docs and the SDK)."""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict, Field


class Problem(BaseModel):
    model_config = ConfigDict(extra="forbid")
    parameter: str
    in_: str = Field(alias="in")
    message: str


class ErrorBody(BaseModel):
    """Every 4xx and 5xx answer: a machine-readable code and a sentence naming the problem."""

    model_config = ConfigDict(extra="forbid")
    error: str = Field(examples=["invalid_parameter"])
    message: str = Field(examples=["frame: 'xyz' is not one of enu, ned, unity"])
    problems: list[Problem] | None = None


def inline_refs(schema: dict[str, Any]) -> dict[str, Any]:
    """A pydantic JSON Schema with its ``$defs`` substituted where they are referenced: inside an
    OpenAPI document a local ``#/$defs/...`` would point at the document's root (none recurse)."""
    definitions = schema.get("$defs", {})

    def resolve(node: Any) -> Any:
        if isinstance(node, dict):
            reference = node.get("$ref")
            if isinstance(reference, str) and reference.startswith("#/$defs/"):
                return resolve(definitions[reference.removeprefix("#/$defs/")])
            return {k: resolve(v) for k, v in node.items() if k != "$defs"}
        if isinstance(node, list):
            return [resolve(v) for v in node]
        return node

    resolved: dict[str, Any] = resolve(schema)
    return resolved


def _error(description: str) -> dict[str, Any]:
    return {"model": ErrorBody, "description": description}


ERRORS: dict[int | str, dict[str, Any]] = {
    400: _error("a parameter that parsed but makes no sense (unknown class, bad id list, ...)"),
    404: _error("no such resource"),
    422: _error("a parameter or body that does not match its schema"),
    # With gateway tokens set (auth.py); never without.
    401: _error("a bearer token is required and was missing or unknown"),
    403: _error("the token lacks the scope this operation needs (admin for changes)"),
}


def example(value: Any) -> dict[str, Any]:
    """An OpenAPI response entry with one JSON example."""
    return {"content": {"application/json": {"example": value}}}


_POSE = {"translation_m": [1.2, -0.4, 0.0], "rotation_xyzw": [0.0, 0.0, 0.3827, 0.9239]}
TRACKS_EXAMPLE = {
    "count": 1,
    "sets": [
        {
            "schema": "fleetsight.trackset.v1",
            "camera_id": "cam0",
            "seq": 1812,
            "capture_ns": 1765950000250000000,
            "stages": [],
            "tracker": "deepsort",
            "frame_id": "world",
            "tracks": [
                {
                    "track_id": 3,
                    "class_id": 0,
                    "class_name": "mecanum_a",
                    "state": "confirmed",
                    "pose": _POSE,
                    "box_xyxy": [210.0, 120.0, 300.0, 190.0],
                    "velocity": None,
                    "covariance": None,
                    "age": 90,
                    "hits": 88,
                    "time_since_update": 0,
                }
            ],
        }
    ],
    "age_ms": {"cam0": 41.7},
    "stale": [
        {
            "camera_id": "cam1",
            "last_capture_ns": 1765949990000000000,
            "age_ms": 10250.0,
            "silent_s": 10.2,
        }
    ],
}
TRACK_HISTORY_EXAMPLE = {
    "track_id": 3,
    "since_ns": 1765949999000000000,
    "until_ns": 1765950000300000000,
    "history_s": 300.0,
    "count": 1,
    "samples": [
        {
            "capture_ns": 1765950000250000000,
            "camera_id": "cam0",
            "frame_id": "world",
            "class_id": 0,
            "class_name": "mecanum_a",
            "state": "confirmed",
            "pose": _POSE,
            "box_xyxy": [210.0, 120.0, 300.0, 190.0],
            "linear_mps": [0.3, 0.0, 0.0],
        }
    ],
}
POSES_AT_EXAMPLE = {
    "t_ns": 1765950000200000000,
    "count": 1,
    "robots": [
        {
            "camera_id": "cam0",
            "track_id": 3,
            "class_id": 0,
            "class_name": "mecanum_a",
            "frame_id": "world",
            "pose": _POSE,
            "interpolated": True,
            "before_ms": 16.7,
            "after_ms": 16.6,
            "age_ms": 120.4,
        }
    ],
}
CAMERA_EXAMPLE = {
    "camera_id": "cam0",
    "source": "sim",
    "width": 640,
    "height": 480,
    "intrinsics": {"fx": 615.0, "fy": 615.0, "cx": 320.0, "cy": 240.0},
    "K": [[615.0, 0.0, 320.0], [0.0, 615.0, 240.0], [0.0, 0.0, 1.0]],
    "distortion": [0.0, 0.0, 0.0, 0.0, 0.0],
    "world_pose": {"translation_m": [0.0, 0.0, 2.0], "rotation_xyzw": [1.0, 0.0, 0.0, 0.0]},
    "calibration_source": "computed from the arena camera (sim source)",
    "fps": 30.0,
    "camera_state": "running",
    "last_seq": 1812,
    "last_capture_ns": 1765950000250000000,
    "age_ms": 41.7,
    "stale": False,
}
