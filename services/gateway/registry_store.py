"""The robot registry as the gateway serves and edits it.

The pose service solves with the file named by ``pose.registry_file`` when it exists (reloading it
when it changes: fleetsight.pose.registry_watcher), else with the packaged robots.yaml. A PUT
validates the new robot type and the whole registry it makes, then replaces the file atomically
(write beside it, rename over it), so the pose service never reads half a file. Without
``pose.registry_file`` the registry cannot be edited: the packaged file is part of the install.
"""

from __future__ import annotations

import json
import os
import tempfile
import threading
from functools import cached_property
from pathlib import Path

from pydantic import ValidationError

from fleetsight.common.errors import FleetSightError
from fleetsight.robots.registry import RobotRegistry, RobotType, load_registry


class RegistryNotEditable(FleetSightError):
    """PUT without a registry file configured (HTTP 409)."""


class RegistryConflict(FleetSightError):
    """A robot type that would break the registry or the detector's class ids (HTTP 400)."""


class RegistryStore:
    def __init__(self, path: str | Path | None) -> None:
        self.path = Path(path) if path is not None else None
        self._lock = threading.Lock()
        self._cached: tuple[tuple[int, int], RobotRegistry] | None = None
        """The file's (mtime_ns, size) and what it held: YAML parsing is slow, files rarely
        change."""

    @cached_property
    def packaged(self) -> RobotRegistry:
        """The registry installed with FleetSight: the types our detector's model files hold
        (read on first use: an app that never serves /v1/robots never parses it)."""
        return load_registry()

    def current(self) -> RobotRegistry:
        """What the pose service solves with now; a file that does not load (the pose service
        keeps its last good registry then) raises ValidationError or OSError."""
        if self.path is None:
            return self.packaged
        try:
            status = self.path.stat()
        except FileNotFoundError:
            return self.packaged
        signature = (status.st_mtime_ns, status.st_size)
        if self._cached is None or self._cached[0] != signature:
            self._cached = (signature, load_registry(self.path))
        return self._cached[1]

    def put(self, robot: RobotType) -> tuple[RobotRegistry, bool]:
        """The registry with ``robot`` added or replaced, written to the file; whether it was
        new. Class ids stay those the detector outputs: an existing type keeps its id, a new
        one takes the next free id."""
        if self.path is None:
            raise RegistryNotEditable(
                "the robot registry is not editable: set pose.registry_file in the config (the "
                "pose service then solves with that file and reloads it when it changes)"
            )
        with self._lock:
            registry = self.current()
            names = {r.name: r for r in registry.robots}
            existing = names.get(robot.name)
            if existing is not None and existing.class_id != robot.class_id:
                raise RegistryConflict(
                    f"{robot.name} has class_id {existing.class_id}; a type's class id is what "
                    "the detector outputs and cannot change"
                )
            if existing is None and robot.class_id != len(registry.robots):
                raise RegistryConflict(
                    f"a new robot type takes the next class id, {len(registry.robots)}, "
                    f"not {robot.class_id}"
                )
            others = [r for r in registry.robots if r.name != robot.name]
            data = registry.model_dump(mode="json")
            data["robots"] = [
                r.model_dump(mode="json")
                for r in sorted([*others, robot], key=lambda r: r.class_id)
            ]
            try:
                updated = RobotRegistry.model_validate(data)
            except ValidationError as error:
                raise RegistryConflict(f"the registry would not validate: {error}") from None
            _write_atomically(self.path, json.dumps(data, indent=1))
            return updated, existing is None


def _write_atomically(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(handle, "w", encoding="utf-8") as file:
            file.write(text)
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise
