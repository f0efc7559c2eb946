"""Test helpers shared by every level: free ports, config files, a real `fleetsight up` system.

(Named `support`, not `conftest`, so test modules can import it unambiguously.)
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import yaml

REPO = Path(__file__).resolve().parent.parent


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


SIMPLE_PIPELINE = {
    "cameras": [{"id": "cam0", "source": {"type": "synthetic"}}],
    "detector": {"model": {"type": "colour_blob"}},
    "pose": {"solver": {"type": "planar"}},
}
"""The foundation's simple stages: exact and fast, so system tests of the plumbing are
deterministic whatever the demo's default models are."""

FULL_PIPELINE = {
    "cameras": [{"id": "cam0", "source": {"type": "sim"}}],
    "detector": {"model": {"type": "network"}},
    "pose": {"solver": {"type": "pnp_ft"}},
}
"""The demo's default stages, named: the arena camera, the keypoint network, PnP-FT (DeepSORT is
the tracker's default)."""


@contextlib.contextmanager
def loopback_zenoh(clients: int = 2) -> Iterator[list]:
    """A Zenoh router on a free loopback port (no scouting) and `clients` client sessions
    connected to it; all closed afterwards."""
    from fleetsight.common.settings import ZenohSettings
    from fleetsight.common.zenoh_session import open_session

    port = free_port()
    router = open_session(
        ZenohSettings(mode="router", listen=[f"tcp/127.0.0.1:{port}"], connect=[])
    )
    sessions = [
        open_session(ZenohSettings(connect=[f"tcp/127.0.0.1:{port}"])) for _ in range(clients)
    ]
    try:
        yield sessions
    finally:
        for session in sessions + [router]:
            session.close()


def service_status(
    service: str,
    instance: str,
    *,
    camera: str = "*",
    state: str = "running",
    detail: str = "",
    fps: float = 10.0,
):
    """A ServiceStatus as a service publishes it, with this state."""
    from fleetsight.proto.messages import ServiceStatus

    return ServiceStatus(
        camera_id=camera,
        seq=1,
        capture_ns=time.time_ns(),
        service=service,
        instance=instance,
        pid=1,
        host="h",
        started_ns=1,
        fps=fps,
        state=state,
        detail=detail,
    )


def write_config(directory: Path, router_port: int, gateway_port: int, **sections) -> Path:
    """A system config on private loopback ports running the simple pipeline, with `sections`
    merged over it (one level deep)."""
    config = {
        "router": {"listen": [f"tcp/127.0.0.1:{router_port}"]},
        "zenoh": {"connect": [f"tcp/127.0.0.1:{router_port}"]},
        "gateway": {"port": gateway_port},
        "status_period_s": 0.25,
        "supervisor": {"restart": {"backoff_initial_s": 0.2, "max_restarts": 5}},
        **SIMPLE_PIPELINE,
    }
    for key, value in sections.items():
        if isinstance(value, dict) and isinstance(config.get(key), dict):
            config[key] = {**config[key], **value}
        else:
            config[key] = value
    path = directory / "fleetsight.yaml"
    path.write_text(yaml.safe_dump(config))
    return path


def clean_environment() -> dict[str, str]:
    return {k: v for k, v in os.environ.items() if not k.startswith("FLEETSIGHT_")}


def descendants(pid: int) -> set[int]:
    """Pids of every living process below ``pid`` (from /proc)."""
    children: dict[int, list[int]] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                parent = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            children.setdefault(parent, []).append(int(entry.name))
    found, frontier = set(), [pid]
    while frontier:
        for child in children.get(frontier.pop(), []):
            if child not in found:
                found.add(child)
                frontier.append(child)
    return found


def alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


class RunningSystem:
    """`fleetsight up --config PATH` as a real process tree, its output in a log file."""

    def __init__(
        self,
        config: Path,
        log_path: Path,
        gateway_port: int,
        router_port: int,
        extra_env: dict[str, str] | None = None,
    ) -> None:
        self.config = config
        self.log_path = log_path
        self.url = f"http://127.0.0.1:{gateway_port}"
        self.router_endpoint = f"tcp/127.0.0.1:{router_port}"
        self._log = open(log_path, "wb")
        self.process = subprocess.Popen(
            [sys.executable, "-m", "fleetsight.cli", "up", "--config", str(config)],
            stdout=self._log,
            stderr=subprocess.STDOUT,
            env=dict(clean_environment(), **(extra_env or {})),
            cwd=REPO,
        )
        self.started = time.monotonic()

    def log(self) -> str:
        return self.log_path.read_text(errors="replace")

    def wait_for(self, predicate, timeout_s: float, what: str):
        deadline = time.monotonic() + timeout_s
        last_error = None
        while time.monotonic() < deadline:
            assert self.process.poll() is None, (
                f"supervisor exited while waiting for {what}:\n{self.log()}"
            )
            try:
                result = predicate()
                if result:
                    return result
            except (httpx.HTTPError, KeyError, ValueError) as error:
                last_error = error
            time.sleep(0.1)
        raise AssertionError(
            f"timed out waiting for {what} ({last_error!r}):\n{self.log()[-6000:]}"
        )

    def get(self, path: str, **params):
        return httpx.get(self.url + path, params=params, timeout=5).json()

    def tracks(self) -> list[dict]:
        return [t for s in self.get("/v1/tracks")["sets"] for t in s["tracks"]]

    def health_pids(self) -> dict[str, int]:
        rows = self.get("/v1/health")["services"]
        return {r["service"]: r["status"]["pid"] for r in rows if r["alive"] and r["status"]}

    def stop(self, signum: int = signal.SIGINT, timeout_s: float = 20) -> int:
        if self.process.poll() is None:
            self.process.send_signal(signum)
        try:
            return self.process.wait(timeout=timeout_s)
        finally:
            self._log.close()


class SystemFactory:
    """Starts systems in ``directory`` and makes sure none outlives the test."""

    def __init__(self, directory: Path) -> None:
        self.directory = directory
        self.systems: list[RunningSystem] = []

    def start(self, extra_env: dict[str, str] | None = None, **sections) -> RunningSystem:
        """A system with `sections` over the simple pipeline's config; ``extra_env``: variables
        added to the supervisor's (so its children's) environment."""
        router_port, gateway_port = free_port(), free_port()
        folder = self.directory / f"system-{len(self.systems)}"
        folder.mkdir()
        config = write_config(folder, router_port, gateway_port, **sections)
        system = RunningSystem(config, folder / "up.log", gateway_port, router_port, extra_env)
        self.systems.append(system)
        return system

    def close(self) -> None:
        for system in self.systems:
            pids = descendants(system.process.pid)
            system.stop()
            for pid in pids:
                if alive(pid):
                    os.kill(pid, signal.SIGKILL)
