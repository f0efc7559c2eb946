"""Supervisor configuration: which services `fleetsight up` runs and how it restarts them."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, field_validator

from fleetsight.common.settings import (
    AccessControlSettings,
    StrictModel,
    TlsSettings,
    UserPasswordSettings,
    ZenohSettings,
)
from fleetsight.proto.messages import CameraId

ServiceName = Literal["camera", "detector", "pose", "tracker", "gateway"]
PIPELINE_ORDER: tuple[ServiceName, ...] = ("camera", "detector", "pose", "tracker", "gateway")


class RouterSettings(StrictModel):
    """The Zenoh router `fleetsight up` (or `fleetsight run router`) starts; docker-compose runs
    the official image with the config `fleetsight config zenoh-router` writes from this."""

    enabled: bool = Field(True, description="run a Zenoh router as the first child")
    listen: list[str] = Field(default_factory=lambda: ["tcp/127.0.0.1:7447"])
    connect: list[str] = Field(
        default_factory=list,
        description="other routers to peer with (several hosts: one router each, one network)",
    )
    tls: TlsSettings = Field(
        default_factory=TlsSettings, description="certificate and key for tls/ listen endpoints"
    )
    auth: UserPasswordSettings = Field(
        default_factory=UserPasswordSettings,
        description="dictionary_file: the clients it accepts; user/password: to peer routers",
    )
    access_control: AccessControlSettings = Field(default_factory=AccessControlSettings)

    def zenoh_settings(self, base: ZenohSettings) -> ZenohSettings:
        """The session settings of this router: ``base``'s scouting and raw entries, the rest
        from here."""
        return base.model_copy(
            update={
                "mode": "router",
                "listen": self.listen,
                "connect": self.connect,
                "tls": self.tls,
                "auth": self.auth,
                "access_control": self.access_control,
            }
        )


class RestartPolicy(StrictModel):
    max_restarts: int = Field(5, ge=0, description="restarts allowed per child within window_s")
    window_s: float = Field(60.0, gt=0)
    backoff_initial_s: float = Field(0.5, ge=0, description="wait before the first restart")
    backoff_max_s: float = Field(10.0, ge=0)
    healthy_after_s: float = Field(
        10.0, gt=0, description="a child that ran this long restarts with the initial backoff"
    )
    stop_timeout_s: float = Field(5.0, gt=0, description="SIGTERM to SIGKILL on shutdown")


# An instance name is a Zenoh key chunk (fleetsight/@status/detector/<instance>); the camera id
# pattern is a safe one, and `detector-<instance>` names its child in the log.
DetectorInstanceName = Annotated[str, Field(pattern=r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$")]


class DetectorInstance(StrictModel):
    """One detector process `fleetsight up` runs: its instance name and the cameras it takes.
    Every other detector setting is the `detector` section's."""

    instance: DetectorInstanceName = Field(description="its instance name on Zenoh")
    cameras: list[CameraId] | Literal["*"] = Field(
        description='the `cameras` ids it subscribes to; "*": every camera'
    )


class SupervisorSettings(StrictModel):
    services: list[ServiceName] = Field(default_factory=lambda: list(PIPELINE_ORDER))
    detectors: list[DetectorInstance] | None = Field(
        None,
        min_length=1,
        description="several detector processes, each taking its own cameras (each camera "
        "exactly one's); None: one detector, instance `detector`, taking `detector.cameras`",
    )
    restart: RestartPolicy = Field(default_factory=RestartPolicy)

    @field_validator("detectors")
    @classmethod
    def _unique_instances(
        cls, detectors: list[DetectorInstance] | None
    ) -> list[DetectorInstance] | None:
        names = [detector.instance for detector in detectors or []]
        repeated = sorted({name for name in names if names.count(name) > 1})
        if repeated:
            raise ValueError(f"detector instance names must be unique; repeated: {repeated}")
        return detectors

    def detector_instance(self, instance: str | None) -> DetectorInstance | None:
        """The `detectors` entry of this instance name; None without one."""
        return next((d for d in self.detectors or [] if d.instance == instance), None)
