"""The gateway's view of the system: latest tracks and poses per camera, service health.

Written by the Zenoh bridge's worker thread, read by request handlers on the event loop; one lock
guards it, and readers get immutable pydantic objects.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass

from fleetsight.common.errors import MessageRejected
from fleetsight.common.ingress import CameraTable
from fleetsight.common.settings import IngressSettings
from fleetsight.proto.messages import PoseSet, ServiceStatus, TrackSet

from .history import TrackHistory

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


@dataclass(frozen=True)
class Freshness:
    """How recent a camera's newest data is: ``age_ms`` from its capture time, ``silent_s``
    since the gateway last received anything for it (what makes it stale)."""

    capture_ns: int
    age_ms: float
    silent_s: float
    stale: bool


class LiveState:
    def __init__(
        self,
        history: TrackHistory | None = None,
        observe: Callable[[str, TrackSet | PoseSet, int], None] | None = None,
        ingress: IngressSettings | None = None,
    ) -> None:
        """observe(topic, message, receipt time ns): called for every message put (metrics)."""
        self.history = history or TrackHistory()
        self.observe = observe
        self._lock = threading.Lock()
        # Bounded per camera; a camera silent for the idle timeout is forgotten (ingress.py).
        limits = ingress if ingress is not None else IngressSettings()
        self._received: CameraTable[tuple[int, float]] = CameraTable.from_settings(limits)
        """camera id -> (newest capture_ns, monotonic receipt time) over tracks and poses."""
        self._tracks: CameraTable[TrackSet] = CameraTable.from_settings(limits)
        self._poses: CameraTable[PoseSet] = CameraTable.from_settings(limits)
        self._statuses: dict[tuple[str, str], tuple[ServiceStatus, float]] = {}
        self._alive: set[tuple[str, str]] = set()
        # Every class id -> name in a track or pose so far: the class filter's choices where the
        # config cannot name them (gateway/classes.py).
        self._classes_seen: dict[int, str] = {}

    def put_tracks(self, tracks: TrackSet) -> None:
        with self._lock:
            # First: the table of every camera heard refuses one too many before anything is kept.
            self._receive(tracks.camera_id, tracks.capture_ns)
            self._tracks.put(tracks.camera_id, tracks)
            self._see_classes((t.class_id, t.class_name) for t in tracks.tracks)
        now_ns = time.time_ns()
        self.history.put(tracks, now_ns)
        if self.observe is not None:
            self.observe("tracks", tracks, now_ns)

    def put_poses(self, poses: PoseSet) -> None:
        with self._lock:
            self._receive(poses.camera_id, poses.capture_ns)
            self._poses.put(poses.camera_id, poses)
            self._see_classes((p.class_id, p.class_name) for p in poses.poses)
        if self.observe is not None:
            self.observe("poses", poses, time.time_ns())

    def _receive(self, camera_id: str, capture_ns: int) -> None:
        newest = max(capture_ns, (self._received.get(camera_id) or (0, 0.0))[0])
        self._received.put(camera_id, (newest, time.monotonic()))

    def latest_capture_ns(self) -> dict[str, int]:
        with self._lock:
            return {camera: capture for camera, (capture, _) in self._received.snapshot().items()}

    def freshness(self, stale_after_s: float) -> dict[str, Freshness]:
        """Every camera that sent tracks or poses: its newest capture's age and whether it has
        been silent for longer than ``stale_after_s``."""
        now_ns, now = time.time_ns(), time.monotonic()
        with self._lock:
            received = self._received.snapshot()
        return {
            camera: Freshness(
                capture_ns=capture,
                age_ms=(now_ns - capture) / 1e6,
                silent_s=now - at,
                stale=now - at > stale_after_s,
            )
            for camera, (capture, at) in received.items()
        }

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
