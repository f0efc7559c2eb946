"""The gateway's view of the system: latest tracks and poses per camera, service health.

Written by the Zenoh bridge's worker thread, read by request handlers on the event loop; one lock
guards it, and readers get immutable pydantic objects.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterable
from dataclasses import dataclass

from fleetsight.common.errors import MessageRejected
from fleetsight.common.ingress import CameraTable
from fleetsight.common.settings import IngressSettings
from fleetsight.proto.messages import PoseSet, ServiceStatus, TrackSet

MAX_CLASSES_SEEN = 256
MAX_INSTANCES = 1024
"""Service instances whose status is kept: a publisher inventing instances is refused past it."""


@dataclass(frozen=True)
class InstanceHealth:
    service: str
    instance: str
    alive: bool
    status: ServiceStatus | None
    status_age_s: float | None


class LiveState:
    def __init__(self, ingress: IngressSettings | None = None) -> None:
        self._lock = threading.Lock()
        # Bounded per camera; a camera silent for the idle timeout is forgotten (ingress.py).
        limits = ingress if ingress is not None else IngressSettings()
        self._tracks: CameraTable[TrackSet] = CameraTable.from_settings(limits)
        self._poses: CameraTable[PoseSet] = CameraTable.from_settings(limits)
        self._statuses: dict[tuple[str, str], tuple[ServiceStatus, float]] = {}
        self._alive: set[tuple[str, str]] = set()
        # Every class id -> name in a track or pose so far: the class filter's choices where the
        # config cannot name them (gateway/classes.py).
        self._classes_seen: dict[int, str] = {}

    def put_tracks(self, tracks: TrackSet) -> None:
        with self._lock:
            self._tracks.put(tracks.camera_id, tracks)
            self._see_classes((t.class_id, t.class_name) for t in tracks.tracks)

    def put_poses(self, poses: PoseSet) -> None:
        with self._lock:
            self._poses.put(poses.camera_id, poses)
            self._see_classes((p.class_id, p.class_name) for p in poses.poses)

    def put_status(self, status: ServiceStatus) -> None:
        with self._lock:
            name = (status.service, status.instance)
            if name not in self._statuses and len(self._statuses) >= MAX_INSTANCES:
                self._make_room_for(name)
            self._statuses[name] = (status, time.monotonic())

    def _make_room_for(self, name: tuple[str, str]) -> None:
        """Forget the instance that reported longest ago without a liveliness token; refuse the
        new one when every instance is alive. Found by `bench fuzz`: statuses of invented
        instances would otherwise lock out every instance that starts later."""
        silent = [
            (received, key)
            for key, (_, received) in self._statuses.items()
            if key not in self._alive
        ]
        if not silent:
            raise MessageRejected(
                f"status of {name[0]}/{name[1]} refused: {MAX_INSTANCES} instances alive",
                reason="too_many_instances",
            )
        del self._statuses[min(silent)[1]]

    def set_alive(self, service: str, instance: str, alive: bool) -> None:
        with self._lock:
            if alive:
                self._alive.add((service, instance))
            else:
                self._alive.discard((service, instance))

    def _see_classes(self, classes: Iterable[tuple[int, str]]) -> None:
        for class_id, name in classes:
            # Bounded: a publisher inventing classes cannot grow the gateway without limit.
            if class_id in self._classes_seen or len(self._classes_seen) < MAX_CLASSES_SEEN:
                self._classes_seen[class_id] = name

    def classes_seen(self) -> dict[int, str]:
        with self._lock:
            return dict(self._classes_seen)

    def tracks(self) -> dict[str, TrackSet]:
        with self._lock:
            return self._tracks.snapshot()

    def poses(self) -> dict[str, PoseSet]:
        with self._lock:
            return self._poses.snapshot()

    def health(self) -> list[InstanceHealth]:
        """Every instance seen alive or reporting, sorted by service then instance."""
        now = time.monotonic()
        with self._lock:
            names = self._alive | set(self._statuses)
            rows = []
            for service, instance in sorted(names):
                status, received = self._statuses.get((service, instance), (None, None))
                rows.append(
                    InstanceHealth(
                        service=service,
                        instance=instance,
                        alive=(service, instance) in self._alive,
                        status=status,
                        status_age_s=None if received is None else now - received,
                    )
                )
            return rows
