"""The bridge's configuration (YAML or JSON): where tracks come from, where CoppeliaSim listens,
where FleetSight's world sits in the scene, and which scene object each robot moves."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class GatewaySource(Strict):
    url: str = "http://127.0.0.1:8000"
    token: str | None = Field(None, description="bearer token, where the gateway requires one")
    camera: str | None = Field(None, description="only this camera's tracks (None: every camera)")
    max_rate_hz: float | None = Field(None, gt=0, description="None: the gateway's limit")


class ZenohSource(Strict):
    """Tracks from the Zenoh bus (``fleetsight/<camera>/tracks``) instead of the gateway; needs
    the optional extra ``fleetsight-coppeliasim[zenoh]``."""

    connect: list[str] = Field(
        default_factory=lambda: ["tcp/127.0.0.1:7447"],
        min_length=1,
        description="Zenoh endpoints (the FleetSight router's), e.g. tcp/10.0.0.5:7447",
    )
    mode: Literal["client", "peer"] = "client"
    camera: str | None = Field(
        None,
        pattern=r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$",
        description="only this camera's tracks (None: every camera)",
    )


class CoppeliaSimEndpoint(Strict):
    host: str = "127.0.0.1"
    port: int = Field(23000, gt=0, lt=65536, description="the ZMQ Remote API add-on's port")
    stepping: bool = Field(
        False,
        description="stepping mode: the simulation advances one step (sim.step) after each "
        "TrackSet is applied, so the scene moves in lock-step with the tracks",
    )
    start_simulation: bool = Field(False, description="call sim.startSimulation on connect")
    timeout_s: float = Field(
        5.0, gt=0, description="an answer slower than this is an error (CoppeliaSim gone or hung)"
    )


class WorldPlacement(Strict):
    """FleetSight's world origin in CoppeliaSim (frames.py): identity by default."""

    parent: str | None = Field(
        None, description="scene object the placement is relative to (None: the scene's world)"
    )
    position_m: list[float] = Field(
        default_factory=lambda: [0.0, 0.0, 0.0], min_length=3, max_length=3
    )
    rotation_xyzw: list[float] = Field(
        default_factory=lambda: [0.0, 0.0, 0.0, 1.0], min_length=4, max_length=4
    )


class ObjectMapping(Strict):
    """One robot (by track id) or one type of robot (by class name: its tracks take the listed
    objects in order of appearance, and free one when their track ends) to scene objects."""

    track_id: int | None = Field(None, ge=0)
    class_name: str | None = Field(None, min_length=1)
    objects: list[str] = Field(min_length=1, description="scene paths, e.g. /Robot0")
    body_rotation_xyzw: list[float] = Field(
        default_factory=lambda: [0.0, 0.0, 0.0, 1.0],
        min_length=4,
        max_length=4,
        description="rotation from FleetSight's body frame (FLU) to the model's own frame",
    )

    @model_validator(mode="after")
    def _one_key(self) -> ObjectMapping:
        if (self.track_id is None) == (self.class_name is None):
            raise ValueError("a mapping names exactly one of track_id or class_name")
        if self.track_id is not None and len(self.objects) != 1:
            raise ValueError(f"track {self.track_id} maps to one object, got {self.objects}")
        return self


class BridgeSettings(Strict):
    source: Literal["gateway", "zenoh"] = Field(
        "gateway", description="where tracks come from: the gateway's WebSocket or the Zenoh bus"
    )
    gateway: GatewaySource = Field(default_factory=GatewaySource)
    zenoh: ZenohSource = Field(default_factory=ZenohSource)
    coppeliasim: CoppeliaSimEndpoint = Field(default_factory=CoppeliaSimEndpoint)
    world: WorldPlacement = Field(default_factory=WorldPlacement)
    states: list[str] = Field(
        default_factory=lambda: ["confirmed"], description="track states that move an object"
    )
    mappings: list[ObjectMapping] = Field(min_length=1)

    @field_validator("mappings")
    @classmethod
    def _objects_used_once(cls, mappings: list[ObjectMapping]) -> list[ObjectMapping]:
        paths = [path for mapping in mappings for path in mapping.objects]
        repeated = sorted({p for p in paths if paths.count(p) > 1})
        if repeated:
            raise ValueError(f"each scene object is moved by one mapping; repeated: {repeated}")
        ids = [m.track_id for m in mappings if m.track_id is not None]
        if len(ids) != len(set(ids)):
            raise ValueError("a track id is mapped twice")
        return mappings


def load_settings(path: str | Path) -> BridgeSettings:
    """A YAML or JSON file; pydantic's ValidationError names every bad key."""
    text = Path(path).read_text(encoding="utf-8")
    data: Any = json.loads(text) if str(path).endswith(".json") else yaml.safe_load(text)
    return BridgeSettings.model_validate(data or {})
