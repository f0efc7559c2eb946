"""A real `fleetsight up` system for the system benches, and what they read from it.

`BenchSystem` writes a config on private loopback ports, starts `fleetsight up` as its own process
tree, and watches it the way a user's client would, without touching the services:

* a Zenoh client session on the system's router, subscribed to every camera's detections, poses
  and tracks and to every service's status: the per-stage stamps (`stages`) and output rates;
* a WebSocket client on the gateway's /v1/stream/tracks: each TrackSet's age on receipt,
  ``time.time_ns() - capture_ns`` (capture to WebSocket send, plus loopback delivery);
* /proc readings of each service process (fleetsight.bench.processes).

Records are kept as plain tuples with their receipt time so that a bench can cut any window out
of them (warm-up excluded, per-minute trends in the soak).
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import httpx
import yaml

from fleetsight.common.errors import FleetSightError

from .processes import ProcessSample, descendants, sample_services

STAGE_TOPICS = ("detections", "poses", "tracks")
"""The keys whose messages carry the stages a frame went through so far."""


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port: int = probe.getsockname()[1]
        return port


def read_stamps(payload: bytes) -> tuple[int, int, tuple[tuple[str, int, int], ...]]:
    """(seq, capture_ns, stages) of a detection, pose or track message, stages as (name,
    start_ns, end_ns). The services write the envelope's fields first (pydantic keeps the
    models' field order), so only the head up to the end of ``stages`` is parsed: a 5-robot
    DetectionSet is 13 kB, and parsing all of it on the machine under test cost the bench
    ~0.26 ms a message. A message laid out otherwise is parsed whole. ValueError, KeyError or
    TypeError when it has no such fields."""
    body: Any = None
    start = payload.find(b'"stages":[')
    end = payload.find(b"]", start) if start >= 0 else -1
    if end >= 0:
        try:
            body = json.loads(payload[: end + 1] + b"}")
        except ValueError:  # a "]" inside a stage name: the head is cut short
            body = None
    if not isinstance(body, dict) or not {"seq", "capture_ns"} <= body.keys():
        body = json.loads(payload)
    stages = tuple((s["name"], int(s["start_ns"]), int(s["end_ns"])) for s in body["stages"])
    return int(body["seq"]), int(body["capture_ns"]), stages


@dataclass(frozen=True)
class StageRecord:
    """One message on a stage's output key."""

    received_s: float
    """time.monotonic() at receipt."""
    topic: str
    camera_id: str
    seq: int
    capture_ns: int
    stages: tuple[tuple[str, int, int], ...]
    """(name, start_ns, end_ns) of every stage so far, in order."""


@dataclass
class Observations:
    """Everything the watchers collected, appended from their threads."""

    messages: list[StageRecord] = field(default_factory=list)
    ages_ms: list[tuple[float, float]] = field(default_factory=list)
    """(time.monotonic() at receipt, capture to receipt in ms) per TrackSet on the WebSocket."""
    statuses: list[tuple[float, dict[str, Any]]] = field(default_factory=list)
    processes: list[tuple[float, dict[str, ProcessSample]]] = field(default_factory=list)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def forget_before(self, start_s: float) -> None:
        """Drop what was received before ``start_s`` (a long run keeps only what it needs)."""
        with self.lock:
            self.messages = [m for m in self.messages if m.received_s >= start_s]
            self.ages_ms = [a for a in self.ages_ms if a[0] >= start_s]
            self.statuses = [s for s in self.statuses if s[0] >= start_s]
            self.processes = [p for p in self.processes if p[0] >= start_s]


def system_config(router_port: int, gateway_port: int, **sections: Any) -> dict[str, Any]:
    """A system config on private loopback ports; ``sections`` replace the defaults' sections."""
    config: dict[str, Any] = {
        "router": {"listen": [f"tcp/127.0.0.1:{router_port}"]},
        "zenoh": {"connect": [f"tcp/127.0.0.1:{router_port}"]},
        "gateway": {"port": gateway_port},
        "log_level": "warning",
    }
    for key, value in sections.items():
        if isinstance(value, dict) and isinstance(config.get(key), dict):
            config[key] = {**config[key], **value}
        else:
            config[key] = value
    return config


class BenchSystem:
    """`fleetsight up` with a config, watched; use as a context manager (stops it on exit)."""

    def __init__(self, sections: dict[str, Any]) -> None:
        self.router_port, self.gateway_port = free_port(), free_port()
        self._own_folder = tempfile.TemporaryDirectory(prefix="fleetsight-bench-")
        self.folder = Path(self._own_folder.name)
        self.config_path = self.folder / "fleetsight.yaml"
        config = system_config(self.router_port, self.gateway_port, **sections)
        self.config_path.write_text(yaml.safe_dump(config))
        self.url = f"http://127.0.0.1:{self.gateway_port}"
        self.router_endpoint = f"tcp/127.0.0.1:{self.router_port}"
        self.log_path = self.folder / "up.log"
        self.observed = Observations()
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._session: Any = None
        self.process: subprocess.Popen[bytes] | None = None

    # -- life cycle --------------------------------------------------------------------------

    def __enter__(self) -> BenchSystem:
        environment = {k: v for k, v in os.environ.items() if not k.startswith("FLEETSIGHT_")}
        self._log = open(self.log_path, "wb")  # noqa: SIM115 (closed in __exit__)
        self.process = subprocess.Popen(
            [sys.executable, "-m", "fleetsight.cli", "up", "--config", str(self.config_path)],
            stdout=self._log,
            stderr=subprocess.STDOUT,
            env=environment,
            start_new_session=True,
        )
        return self

    def __exit__(self, *_: object) -> None:
        self._stop.set()
        for thread in self._threads:
            thread.join(timeout=5)
        if self._session is not None:
            self._session.close()
        if self.process is not None:
            pids = descendants(self.process.pid)
            if self.process.poll() is None:
                self.process.send_signal(signal.SIGINT)
            try:
                self.process.wait(timeout=30)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
            for pid in pids:  # nothing outlives the bench
                try:
                    os.kill(pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
        self._log.close()
        self._own_folder.cleanup()

    def log_tail(self, characters: int = 4000) -> str:
        return self.log_path.read_text(errors="replace")[-characters:]

    # -- waiting -----------------------------------------------------------------------------

    def wait_for(self, predicate: Callable[[], Any], timeout_s: float, what: str) -> Any:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.process is not None and self.process.poll() is not None:
                raise FleetSightError(f"fleetsight up exited while waiting for {what}")
            try:
                if result := predicate():
                    return result
            except (httpx.HTTPError, KeyError, ValueError, IndexError):
                pass
            time.sleep(0.1)
        raise FleetSightError(
            f"timed out after {timeout_s:g} s waiting for {what}; the system's log ends:\n"
            + self.log_tail()
        )

    def get(self, path: str) -> Any:
        return httpx.get(self.url + path, timeout=5).json()

    def tracks(self) -> list[dict[str, Any]]:
        return [t for s in self.get("/v1/tracks")["sets"] for t in s["tracks"]]

    def wait_for_tracks(self, count: int, timeout_s: float = 180) -> float:
        """Seconds from now until the gateway serves ``count`` tracks."""
        started = time.monotonic()
        self.wait_for(lambda: len(self.tracks()) >= count, timeout_s, f"{count} tracks")
        return time.monotonic() - started

    # -- watching ----------------------------------------------------------------------------

    def watch(self, process_period_s: float = 1.0) -> None:
        """Start the Zenoh, WebSocket and /proc watchers."""
        self._session = self._open_session()
        self._subscribe(self._session)
        for target, args in ((self._stream, ()), (self._sample_processes, (process_period_s,))):
            thread = threading.Thread(target=target, args=args, daemon=True)
            thread.start()
            self._threads.append(thread)

    def _open_session(self) -> Any:
        from fleetsight.common.errors import TransportError
        from fleetsight.common.settings import ZenohSettings
        from fleetsight.common.zenoh_session import open_session

        deadline = time.monotonic() + 30
        while True:
            try:
                return open_session(ZenohSettings(connect=[self.router_endpoint]))
            except TransportError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.2)

    def _subscribe(self, session: Any) -> None:
        from fleetsight.proto import keys

        observed = self.observed

        def on_stage(sample: Any) -> None:
            received = time.monotonic()
            try:
                camera_id, topic = keys.parse_data_key(str(sample.key_expr))
                seq, capture_ns, stages = read_stamps(sample.payload.to_bytes())
                record = StageRecord(received, topic, camera_id, seq, capture_ns, stages)
            except (ValueError, KeyError, TypeError):
                return  # not ours to judge: the services count bad input themselves
            with observed.lock:
                observed.messages.append(record)

        def on_status(sample: Any) -> None:
            try:
                body = json.loads(sample.payload.to_bytes())
            except ValueError:
                return
            with observed.lock:
                observed.statuses.append((time.monotonic(), body))

        for topic in STAGE_TOPICS:
            session.declare_subscriber(keys.all_cameras(topic), on_stage)  # type: ignore[arg-type]
        session.declare_subscriber(keys.ALL_STATUS, on_status)

    def _stream(self) -> None:
        """Ages of TrackSets on the WebSocket, reconnecting while the gateway restarts."""
        from websockets.exceptions import WebSocketException
        from websockets.sync.client import connect

        address = self.url.replace("http", "ws", 1) + "/v1/stream/tracks"
        while not self._stop.is_set():
            try:
                with connect(address, open_timeout=5) as stream:
                    while not self._stop.is_set():
                        try:
                            message = json.loads(stream.recv(timeout=1))
                        except TimeoutError:
                            continue
                        now_ns, received = time.time_ns(), time.monotonic()
                        age_ms = (now_ns - message["data"]["capture_ns"]) / 1e6
                        with self.observed.lock:
                            self.observed.ages_ms.append((received, age_ms))
            except (OSError, WebSocketException, ValueError, KeyError):
                self._stop.wait(0.2)

    def _sample_processes(self, period_s: float) -> None:
        assert self.process is not None
        while not self._stop.wait(period_s):
            readings = sample_services(self.process.pid)
            with self.observed.lock:
                self.observed.processes.append((time.monotonic(), readings))
