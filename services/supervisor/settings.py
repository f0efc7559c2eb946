"""Supervisor configuration: which services `fleetsight up` runs and how it restarts them."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from fleetsight.common.settings import StrictModel

ServiceName = Literal["camera", "detector", "pose", "tracker", "gateway"]
PIPELINE_ORDER: tuple[ServiceName, ...] = ("camera", "detector", "pose", "tracker", "gateway")


class RouterSettings(StrictModel):
    enabled: bool = Field(True, description="run a Zenoh router as the first child")
    listen: list[str] = Field(default_factory=lambda: ["tcp/127.0.0.1:7447"])


class RestartPolicy(StrictModel):
    max_restarts: int = Field(5, ge=0, description="restarts allowed per child within window_s")
    window_s: float = Field(60.0, gt=0)
    backoff_initial_s: float = Field(0.5, ge=0, description="wait before the first restart")
    backoff_max_s: float = Field(10.0, ge=0)
    healthy_after_s: float = Field(
        10.0, gt=0, description="a child that ran this long restarts with the initial backoff"
    )
    stop_timeout_s: float = Field(5.0, gt=0, description="SIGTERM to SIGKILL on shutdown")


class SupervisorSettings(StrictModel):
    services: list[ServiceName] = Field(default_factory=lambda: list(PIPELINE_ORDER))
    restart: RestartPolicy = Field(default_factory=RestartPolicy)
