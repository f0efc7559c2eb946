"""FleetSight tracks to CoppeliaSim object poses, through the ZMQ Remote API.

Tracks come from the gateway's WebSocket (fleetsight_client's reconnecting stream) or, with
``source: zenoh``, from the Zenoh bus directly (zenoh_source.py). Each TrackSet
in the world frame moves the mapped scene objects with ``sim.setObjectPose(handle, pose,
relativeTo)`` (CoppeliaSim 4.6 and later: pose ``[x y z qx qy qz qw]``, see frames.py); in stepping
mode one ``sim.step()`` follows each set. Every call to CoppeliaSim runs on one worker thread (the
Remote API client's ZMQ socket is not thread-safe, and a blocking call must not stall the stream's
keep-alive on the event loop).
"""

from __future__ import annotations

import asyncio
import logging
import math
from collections import Counter
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import zmq
from coppeliasim_zmqremoteapi_client import RemoteAPIClient
from fleetsight_client import AsyncFleetSightClient, Convention, Track, TrackSet

from fleetsight_coppeliasim.frames import scene_pose
from fleetsight_coppeliasim.settings import BridgeSettings, ObjectMapping

log = logging.getLogger("fleetsight_coppeliasim")


class BridgeError(Exception):
    """The scene or the configuration cannot be bridged (e.g. a mapped object is not in it)."""


@dataclass(frozen=True)
class Placement:
    path: str
    mapping: ObjectMapping
    track: Track


class ObjectAssigner:
    """Which scene object each track moves: a track id's own object, else a free object of its
    class (kept while the track lasts, freed when it leaves the camera's sets)."""

    def __init__(self, mappings: list[ObjectMapping]) -> None:
        self._by_id = {m.track_id: m for m in mappings if m.track_id is not None}
        self._by_class = {m.class_name: m for m in mappings if m.class_name is not None}
        self._held: dict[tuple[str, int], str] = {}
        """(camera, track id) -> the class object it holds."""

    def assign(self, track_set: TrackSet, tracks: list[Track]) -> list[Placement]:
        present = {(track_set.camera_id, t.track_id) for t in tracks}
        for key in [k for k in self._held if k[0] == track_set.camera_id and k not in present]:
            del self._held[key]
        placements = []
        for track in tracks:
            own = self._by_id.get(track.track_id)
            if own is not None:
                placements.append(Placement(own.objects[0], own, track))
                continue
            shared = self._by_class.get(track.class_name)
            path = self._class_object(track_set.camera_id, track, shared) if shared else None
            if shared is not None and path is not None:
                placements.append(Placement(path, shared, track))
        return placements

    def _class_object(self, camera: str, track: Track, mapping: ObjectMapping) -> str | None:
        key = (camera, track.track_id)
        if key not in self._held:
            taken = set(self._held.values())
            free = [path for path in mapping.objects if path not in taken]
            if not free:
                return None
            self._held[key] = free[0]
        return self._held[key]


class CoppeliaSimBridge:
    def __init__(self, settings: BridgeSettings) -> None:
        self.settings = settings
        self.counts: Counter[str] = Counter()
        """poses_set, sets_applied, steps, and what was skipped: not_world_frame, no_pose,
        state_<state>, unmapped, bad_pose, refused_by_coppeliasim; from Zenoh also
        undecodable and replaced (zenoh_source.py)."""
        self._assigner = ObjectAssigner(settings.mappings)
        self._worker = ThreadPoolExecutor(max_workers=1, thread_name_prefix="coppeliasim")
        self._client: Any = None
        self._sim: Any = None
        self._handles: dict[str, int] = {}
        self._relative_to = -1

    # -- CoppeliaSim side (worker thread) --------------------------------------------------

    def connect(self) -> None:
        """Connect, find every mapped object (BridgeError naming a missing one), set stepping."""
        endpoint = self.settings.coppeliasim
        self._client = RemoteAPIClient(endpoint.host, endpoint.port)
        # The library waits for ever; a bound turns a gone or hung CoppeliaSim into an error.
        self._client.socket.setsockopt(zmq.RCVTIMEO, int(endpoint.timeout_s * 1000))
        self._client.socket.setsockopt(zmq.LINGER, 0)
        try:
            self._sim = self._client.require("sim")
        except zmq.Again:
            raise BridgeError(self._no_answer()) from None
        paths = [path for mapping in self.settings.mappings for path in mapping.objects]
        parent = self.settings.world.parent
        for path in paths + ([parent] if parent else []):
            try:
                self._handles[path] = int(self._sim.getObject(path))
            except zmq.Again:
                raise BridgeError(self._no_answer()) from None
            except Exception as error:  # the client raises bare Exception with the server's text
                raise BridgeError(f"scene object {path!r}: {error}") from error
        self._relative_to = self._handles[parent] if parent else int(self._sim.handle_world)
        if endpoint.stepping:
            self._sim.setStepping(True)
        if endpoint.start_simulation:
            self._sim.startSimulation()

    def apply(self, track_set: TrackSet) -> int:
        """Move the objects of one TrackSet; returns how many poses were set."""
        if track_set.frame_id != "world":
            self.counts["not_world_frame"] += 1
            return 0
        tracks = []
        for track in track_set.tracks:
            if track.state not in self.settings.states:
                self.counts[f"state_{track.state}"] += 1
            elif track.pose is None:
                self.counts["no_pose"] += 1
            else:
                tracks.append(track)
        placements = self._assigner.assign(track_set, tracks)
        self.counts["unmapped"] += len(tracks) - len(placements)
        world = self.settings.world
        applied = 0
        for placement in placements:
            pose = placement.track.pose
            assert pose is not None
            try:
                target = scene_pose(
                    world.position_m,
                    world.rotation_xyzw,
                    pose.translation_metres,
                    pose.quaternion_xyzw,
                    placement.mapping.body_rotation_xyzw,
                )
            except ValueError as error:
                self._skip("bad_pose", f"track {placement.track.track_id}: {error}")
                continue
            if not all(math.isfinite(v) for v in target):
                self._skip("bad_pose", f"track {placement.track.track_id}: non-finite {target}")
                continue
            if self._call(
                "setObjectPose", self._handles[placement.path], target, self._relative_to
            ):
                applied += 1
        self.counts["poses_set"] += applied
        self.counts["sets_applied"] += 1
        if self.settings.coppeliasim.stepping and self._call("step"):
            self.counts["steps"] += 1
        return applied

    def _call(self, function: str, *args: Any) -> bool:
        """One sim call; False (counted, logged) if CoppeliaSim refused it; BridgeError if it
        did not answer."""
        try:
            getattr(self._sim, function)(*args)
        except zmq.Again:
            raise BridgeError(self._no_answer()) from None
        except Exception as error:  # the client raises bare Exception with CoppeliaSim's text
            self._skip("refused_by_coppeliasim", f"sim.{function}: {error}")
            return False
        return True

    def _skip(self, reason: str, detail: str) -> None:
        if self.counts[reason] == 0:  # once per reason: a scene that refuses does so each frame
            log.warning("%s: %s (counted under %s from now on)", reason, detail, reason)
        self.counts[reason] += 1

    def _no_answer(self) -> str:
        endpoint = self.settings.coppeliasim
        return (
            f"CoppeliaSim at {endpoint.host}:{endpoint.port} did not answer within "
            f"{endpoint.timeout_s:g} s (is it running, with the ZMQ Remote API add-on?)"
        )

    # -- FleetSight side (event loop) ------------------------------------------------------

    async def run(self, count: int | None = None) -> None:
        """Connect to CoppeliaSim, then apply tracks as they stream (``count`` sets, or for
        ever); the gateway's stream reconnects through gateway restarts by itself, and a Zenoh
        client session reconnects to its router by itself."""
        loop = asyncio.get_running_loop()
        await loop.run_in_executor(self._worker, self.connect)
        if self.settings.source == "zenoh":
            await self._run_zenoh(loop, count)
        else:
            await self._run_gateway(loop, count)
        log.info("bridge stopped: %s", dict(self.counts))

    async def _run_zenoh(self, loop: asyncio.AbstractEventLoop, count: int | None) -> None:
        from fleetsight_coppeliasim.zenoh_source import ZenohTracks

        async with ZenohTracks(self.settings.zenoh, self.counts) as tracks:
            async for track_set in tracks:
                await loop.run_in_executor(self._worker, self.apply, track_set)
                if count is not None and self.counts["sets_applied"] >= count:
                    break

    async def _run_gateway(self, loop: asyncio.AbstractEventLoop, count: int | None) -> None:
        source = self.settings.gateway
        async with AsyncFleetSightClient(
            source.url, token=source.token, convention=Convention()
        ) as client:
            stream = client.stream_tracks(camera=source.camera, max_rate_hz=source.max_rate_hz)
            async with stream:
                async for message in stream:
                    await loop.run_in_executor(self._worker, self.apply, message.data)
                    if count is not None and self.counts["sets_applied"] >= count:
                        break

    def close(self) -> None:
        self._worker.shutdown(wait=True)
