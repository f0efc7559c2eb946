"""The robot classes a ``class`` filter may name: an unknown one is a bad parameter (400 / close
1008), like an unknown frame, never an empty answer.

The classes come from what the configured detector can publish: the colour-blob detector's one
class, or the robot registry's for our own network (its model files must match the registry, a
check the detector makes at load). A model trained elsewhere (backend ultralytics_onnx) names its
classes inside the model file, which the gateway does not open: there the classes are the ones seen
so far in tracks and poses. Classes seen in the data always count, so a gateway started with
another config than the detector's still answers for what the pipeline sends.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING

from fleetsight.settings import FleetSightSettings

from .errors import BadParameter

if TYPE_CHECKING:
    from fleetsight.robots.registry import RobotRegistry


def configured_classes(
    settings: FleetSightSettings, registry: RobotRegistry | None = None
) -> dict[int, str] | None:
    """class id -> name the configured detector publishes; None when only its model file knows.
    ``registry``: the packaged one (what our model files were trained on) when None."""
    model = settings.detector.model
    if model.type == "colour_blob":
        return {model.class_id: model.class_name}
    if model.backend == "ultralytics_onnx":
        return None
    return registry_classes(registry)


def registry_classes(registry: RobotRegistry | None = None) -> dict[int, str]:
    """The robot registry's class ids and names (fleetsight.robots.registry: pydantic models and
    their YAML file; the gateway contract lets the gateway read the registry and nothing else of
    the robots package)."""
    from fleetsight.robots.registry import load_registry

    return {robot.class_id: robot.name for robot in (registry or load_registry()).robot_types}


class RobotClasses:
    """Checks a parsed ``class`` value (an id or a name) against the known classes."""

    def __init__(self, configured: Mapping[int, str] | None) -> None:
        self.configured = dict(configured) if configured is not None else None

    def check(self, value: int | str | None, seen: Mapping[int, str]) -> int | str | None:
        """``value`` when it names a known class (``seen``: the classes in the data so far)."""
        if value is None:
            return None
        known = {**(self.configured or {}), **seen}
        if isinstance(value, int):
            if value in known:
                return value
            what = f"{value} is not a robot class id"
        else:
            if value in known.values():
                return value
            what = f"{value!r} is not a robot class"
        choices = ", ".join(f"{i} {name}" for i, name in sorted(known.items())) or "none yet"
        if self.configured is None:
            raise BadParameter(
                "class",
                f"{what} seen in any track or pose (the detector's model names its own classes); "
                f"seen so far: {choices}",
            )
        raise BadParameter("class", f"{what}; classes: {choices}")
