"""The system configuration: one file describes every service, `fleetsight up` and `run` alike.

Every section has defaults, so an empty file (or none) is the built-in demo: one simulated arena
camera, the keypoint network, PnP-FT and DeepSORT, every service on loopback. See
deploy/fleetsight.yaml for an annotated example.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field, field_validator, model_validator

from fleetsight.camera.settings import CameraSettings, require_calibrations
from fleetsight.common.settings import IngressSettings, RootSettings, ZenohSettings
from fleetsight.common.simple_robot import SimpleRobotModel
from fleetsight.detector.settings import PROFILE_MODELS, DetectorSettings
from fleetsight.gateway.settings import GatewaySettings
from fleetsight.pose.settings import PoseSettings
from fleetsight.supervisor.settings import (
    PIPELINE_ORDER,
    RouterSettings,
    ServiceName,
    SupervisorSettings,
)
from fleetsight.tracker.settings import TrackerSettings

ProfileName = Literal["accurate", "fast"]

PROFILES: dict[str, dict[str, Any]] = {
    # The detector's share of each profile is written beside its settings (PROFILE_MODELS).
    "accurate": {"detector": {"model": PROFILE_MODELS["accurate"]}},
    "fast": {"detector": {"model": PROFILE_MODELS["fast"]}},
}
"""What each `profile` sets, as config sections; README, *Performance*, has what each measured.
A profile only fills keys the file and the FLEETSIGHT_* variables leave unset."""


def apply_profile(data: dict[str, Any], profile: str) -> dict[str, Any]:
    """``data`` (a config mapping) with the profile's values under it: a key the data sets wins.
    The detector model's keys apply to the keypoint network only (a colour_blob model, or a
    model with its own `weights` or `backend`, keeps its own)."""
    if profile not in PROFILES:
        raise ValueError(f"unknown profile {profile!r}; the profiles are {', '.join(PROFILES)}")
    values = PROFILES[profile]
    model = _section(_section(data, "detector"), "model")
    if model.get("type", "network") != "network" or {"weights", "backend"} & set(model):
        values = {**values, "detector": {}}
    return _under(values, data)


def _section(data: Any, key: str) -> dict[str, Any]:
    value = data.get(key) if isinstance(data, dict) else None
    return value if isinstance(value, dict) else {}


def _under(defaults: dict[str, Any], data: dict[str, Any]) -> dict[str, Any]:
    """A deep merge where ``data`` wins; a section that is not a mapping in ``data`` (a model
    object, a bad value for validation to name) stays as it is."""
    merged = dict(data)
    for key, value in defaults.items():
        if key not in merged:
            merged[key] = value
        elif isinstance(value, dict) and isinstance(merged[key], dict):
            merged[key] = _under(value, merged[key])
    return merged


class FleetSightSettings(RootSettings):
    profile: ProfileName | None = Field(
        None,
        description="a named set of defaults under the file's own values: accurate (the "
        "defaults: torch) or fast (ONNX Runtime, the same weights; see README, Performance)",
    )
    zenoh: ZenohSettings = Field(default_factory=ZenohSettings)
    router: RouterSettings = Field(default_factory=RouterSettings)
    robot: SimpleRobotModel = Field(default_factory=SimpleRobotModel)
    cameras: list[CameraSettings] = Field(default_factory=lambda: [CameraSettings()])
    detector: DetectorSettings = Field(default_factory=DetectorSettings)
    pose: PoseSettings = Field(default_factory=PoseSettings)
    tracker: TrackerSettings = Field(default_factory=TrackerSettings)
    gateway: GatewaySettings = Field(default_factory=GatewaySettings)
    ingress: IngressSettings = Field(
        default_factory=IngressSettings,
        description="bounds on every service's input: bytes per key, frame size, clock skew, "
        "cameras kept",
    )
    supervisor: SupervisorSettings = Field(default_factory=SupervisorSettings)
    status_period_s: float = Field(1.0, gt=0, description="how often services publish status")
    log_level: Literal["debug", "info", "warning", "error"] = "info"

    @model_validator(mode="before")
    @classmethod
    def _profile_defaults(cls, data: Any) -> Any:
        """The profile's values under what the file and the environment set."""
        if not isinstance(data, dict) or data.get("profile") is None:
            return data
        profile = data["profile"]
        if profile not in PROFILES:  # the field's own check names the choices
            return data
        return apply_profile(data, str(profile))

    @field_validator("cameras")
    @classmethod
    def _unique_camera_ids(cls, cameras: list[CameraSettings]) -> list[CameraSettings]:
        ids = [camera.id for camera in cameras]
        duplicates = sorted({i for i in ids if ids.count(i) > 1})
        if duplicates:
            raise ValueError(f"camera ids must be unique; repeated: {', '.join(duplicates)}")
        return cameras

    @model_validator(mode="after")
    def _detectors_take_known_cameras_once(self) -> FleetSightSettings:
        """`supervisor.detectors`: run by `up` (so `detector` is in `services`), each camera
        a known one and taken by one detector at most (two would detect, so track, it twice)."""
        detectors = self.supervisor.detectors
        if detectors is None:
            return self
        if "detector" not in self.supervisor.services:
            raise ValueError(
                "supervisor.detectors lists detector instances but supervisor.services does not "
                "list detector: add it there, or remove supervisor.detectors"
            )
        known = [camera.id for camera in self.cameras]
        taken: dict[str, str] = {}
        for detector in detectors:
            takes = known if detector.cameras == "*" else detector.cameras
            unknown = [camera for camera in takes if camera not in known]
            if unknown:
                raise ValueError(
                    f"supervisor.detectors: {detector.instance} takes {', '.join(unknown)}, not "
                    f"in `cameras` (cameras: {', '.join(known)})"
                )
            for camera in takes:
                if camera in taken:
                    raise ValueError(
                        f"supervisor.detectors: camera {camera} is taken by both "
                        f"{taken[camera]} and {detector.instance}; each camera needs exactly one "
                        "detector (two would detect, so track, every robot twice)"
                    )
                taken[camera] = detector.instance
        return self

    def cameras_without_a_detector(self) -> list[str]:
        """Cameras no `supervisor.detectors` entry takes: their frames reach no detector, so
        they give no tracks (fine for a camera only recording). Empty without that list."""
        if self.supervisor.detectors is None:
            return []
        taken: set[str] = set()
        for detector in self.supervisor.detectors:
            if detector.cameras == "*":
                return []
            taken.update(detector.cameras)
        return [camera.id for camera in self.cameras if camera.id not in taken]

    def require_calibrations(self) -> None:
        """ConfigError naming the first real camera without a calibration, where this config
        solves poses (a pose service expected). Checked by the processes that need them (`run
        pose`, `up`, `config check`), not on every load: a camera alone, recording frames for
        fine-tuning, needs none."""
        if "pose" in self.expected_services():
            require_calibrations(self.cameras, self.pose.calibration_dir)

    def camera(self, camera_id: str | None) -> CameraSettings:
        """The camera entry with this id (the first one when None)."""
        if not self.cameras:
            raise ValueError("the config lists no cameras")
        if camera_id is None:
            return self.cameras[0]
        for camera in self.cameras:
            if camera.id == camera_id:
                return camera
        known = ", ".join(c.id for c in self.cameras)
        raise ValueError(f"no camera {camera_id!r} in the config (cameras: {known})")

    def frame_stages(self) -> list[ServiceName]:
        """The services a camera's frames pass through on their way to tracks, in order."""
        if self.tracker.input == "poses":
            return ["detector", "pose", "tracker"]
        return ["detector", "tracker"]

    def expected_services(self) -> dict[ServiceName, str | None]:
        """Every service this config needs running, in pipeline order: each one
        `supervisor.services` lists (None), and each stage a listed one reads from that it does
        not list (why it is needed): a tracker on poses needs a pose service, and so on up."""
        expected: dict[ServiceName, str | None] = dict.fromkeys(self.supervisor.services)
        tracker_source: ServiceName = "pose" if self.tracker.input == "poses" else "detector"
        reads_from: dict[ServiceName, tuple[ServiceName, str]] = {
            "tracker": (tracker_source, f"the tracker's input is {self.tracker.input}"),
            "pose": ("detector", "the pose service solves the detector's detections"),
            "detector": ("camera", "the detector reads the cameras' frames"),
        }
        # Stages read only from earlier ones: one pass from the end of the pipeline closes it.
        for service in reversed(PIPELINE_ORDER):
            if service in expected and service in reads_from:
                source, why = reads_from[service]
                expected.setdefault(source, why)
        return {service: expected[service] for service in PIPELINE_ORDER if service in expected}
