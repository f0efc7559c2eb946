"""The gateway's view of the system: latest tracks and poses per camera, service health.

Written by the Zenoh bridge's worker thread, read by request handlers on the event loop; one lock
guards it, and readers get immutable pydantic objects.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

from fleetsight.proto.messages import PoseSet, ServiceStatus, TrackSet


@dataclass(frozen=True)
class InstanceHealth:
    service: str
    instance: str
    alive: bool
    status: ServiceStatus | None
    status_age_s: float | None


class LiveState:
    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._tracks: dict[str, TrackSet] = {}
        self._poses: dict[str, PoseSet] = {}
        self._statuses: dict[tuple[str, str], tuple[ServiceStatus, float]] = {}
        self._alive: set[tuple[str, str]] = set()

    def put_tracks(self, tracks: TrackSet) -> None:
        with self._lock:
            self._tracks[tracks.camera_id] = tracks

    def put_poses(self, poses: PoseSet) -> None:
        with self._lock:
            self._poses[poses.camera_id] = poses

    def put_status(self, status: ServiceStatus) -> None:
        with self._lock:
            self._statuses[(status.service, status.instance)] = (status, time.monotonic())

    def set_alive(self, service: str, instance: str, alive: bool) -> None:
        with self._lock:
            if alive:
                self._alive.add((service, instance))
            else:
                self._alive.discard((service, instance))

    def tracks(self) -> dict[str, TrackSet]:
        with self._lock:
            return dict(self._tracks)

    def poses(self) -> dict[str, PoseSet]:
        with self._lock:
            return dict(self._poses)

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
