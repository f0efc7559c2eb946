"""`fleetsight up`: a Zenoh router and every configured service as child processes.

* Children start in pipeline order, the router first (its TCP port must accept before the others
  start); each child's output is copied line by line, prefixed with its name.
* A child that exits unasked is restarted after an exponential backoff, within a restart budget
  (max_restarts per window_s); past the budget it stays down, and the supervisor gives up on the
  whole system only when the router is the one that keeps failing.
* SIGINT or SIGTERM stops the children in reverse order: SIGTERM, then SIGKILL after
  stop_timeout_s. Each child also asks the kernel for SIGTERM should the supervisor die, so no
  child outlives it.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import IO, TYPE_CHECKING

from fleetsight.common.settings import SUPERVISOR_PID_ENV

from .settings import RestartPolicy

if TYPE_CHECKING:  # the caller loaded them (commands.load)
    from fleetsight.settings import FleetSightSettings

ROUTER = "router"
_POLL_S = 0.1
_READY_TIMEOUT_S = 20.0


@dataclass(frozen=True)
class ChildSpec:
    name: str
    argv: list[str]
    ready_endpoint: tuple[str, int] | None = None
    """(host, port) that must accept TCP connections before the next child starts."""


class RestartBudget:
    """Decides whether, and after how long, a child that exited may be restarted."""

    def __init__(self, policy: RestartPolicy) -> None:
        self.policy = policy
        self._restarts: deque[float] = deque()
        self._consecutive_failures = 0

    def next_delay(self, now: float, ran_for_s: float) -> float | None:
        """Seconds to wait before restarting; None once the budget is spent."""
        window_start = now - self.policy.window_s
        while self._restarts and self._restarts[0] < window_start:
            self._restarts.popleft()
        if len(self._restarts) >= self.policy.max_restarts:
            return None
        self._restarts.append(now)
        if ran_for_s >= self.policy.healthy_after_s:
            self._consecutive_failures = 0
        self._consecutive_failures += 1
        delay = self.policy.backoff_initial_s * 2.0 ** (self._consecutive_failures - 1)
        return min(delay, self.policy.backoff_max_s)


@dataclass
class _Child:
    spec: ChildSpec
    budget: RestartBudget
    process: subprocess.Popen[bytes] | None = None
    started_at: float = 0.0
    restart_at: float | None = None
    given_up: bool = False
    restarts: int = 0
    log_thread: threading.Thread | None = field(default=None, repr=False)


class Supervisor:
    def __init__(
        self,
        specs: list[ChildSpec],
        policy: RestartPolicy,
        *,
        out: IO[str] | None = None,
        banner: str | None = None,
    ) -> None:
        self.policy = policy
        self.banner = banner
        self._children = [_Child(spec, RestartBudget(policy)) for spec in specs]
        self._out = out or sys.stdout
        self._out_lock = threading.Lock()
        self._stop_signal: list[int] = []
        self._width = max((len(spec.name) for spec in specs), default=8)

    def run(self) -> int:
        """Run until a stop signal (exit 0) or until the router cannot be kept up (exit 1)."""
        signal.signal(signal.SIGINT, lambda signum, _frame: self._stop_signal.append(signum))
        signal.signal(signal.SIGTERM, lambda signum, _frame: self._stop_signal.append(signum))
        try:
            for child in self._children:
                if self._stop_signal:
                    break
                self._start(child)
                if not self._wait_ready(child) and child.spec.name == ROUTER:
                    self.say("the Zenoh router did not start; stopping")
                    return 1
            if self.banner and not self._stop_signal:
                self.say(self.banner)
            return self._watch()
        finally:
            self._stop_all()

    def say(self, text: str) -> None:
        self._write("fleetsight", text)

    def _watch(self) -> int:
        while not self._stop_signal:
            now = time.monotonic()
            for child in self._children:
                if child.given_up:
                    continue
                if child.process is not None and child.process.poll() is not None:
                    if not self._schedule_restart(child, now):
                        if child.spec.name == ROUTER:
                            self.say("the Zenoh router keeps failing; stopping everything")
                            return 1
                elif (
                    child.process is None
                    and child.restart_at is not None
                    and now >= child.restart_at
                ):
                    child.restarts += 1
                    self._start(child)
            if all(child.given_up for child in self._children):
                return 1
            time.sleep(_POLL_S)
        return 0

    def _schedule_restart(self, child: _Child, now: float) -> bool:
        code = child.process.returncode if child.process else None
        child.process = None
        delay = child.budget.next_delay(now, now - child.started_at)
        if delay is None:
            child.given_up = True
            self.say(
                f"{child.spec.name} exited ({_describe_exit(code)}); restart budget spent "
                f"({self.policy.max_restarts} in {self.policy.window_s:g} s), leaving it down"
            )
            return False
        child.restart_at = now + delay
        self.say(f"{child.spec.name} exited ({_describe_exit(code)}); restarting in {delay:.1f} s")
        return True

    def _start(self, child: _Child) -> None:
        environment = dict(
            os.environ, PYTHONUNBUFFERED="1", **{SUPERVISOR_PID_ENV: str(os.getpid())}
        )
        child.process = subprocess.Popen(
            child.spec.argv,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            env=environment,
            start_new_session=True,
        )
        child.started_at = time.monotonic()
        child.restart_at = None
        child.log_thread = threading.Thread(
            target=self._copy_output, args=(child.spec.name, child.process.stdout), daemon=True
        )
        child.log_thread.start()
        self.say(f"started {child.spec.name} (pid {child.process.pid})")

    def _wait_ready(self, child: _Child) -> bool:
        if child.spec.ready_endpoint is None:
            return True
        deadline = time.monotonic() + _READY_TIMEOUT_S
        while time.monotonic() < deadline and not self._stop_signal:
            if child.process is None or child.process.poll() is not None:
                return False
            try:
                with socket.create_connection(child.spec.ready_endpoint, timeout=0.5):
                    return True
            except OSError:
                time.sleep(0.05)
        return bool(self._stop_signal)

    def _stop_all(self) -> None:
        running = [
            (child.spec.name, child.process)
            for child in reversed(self._children)
            if child.process is not None and child.process.poll() is None
        ]
        for _, process in running:
            _signal_group(process, signal.SIGTERM)
        deadline = time.monotonic() + self.policy.stop_timeout_s
        for name, process in running:
            try:
                process.wait(timeout=max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                timeout_s = self.policy.stop_timeout_s
                self.say(f"{name} ignored SIGTERM for {timeout_s:g} s; killing it")
                _signal_group(process, signal.SIGKILL)
                process.wait()
        for child in self._children:
            if child.log_thread is not None:
                child.log_thread.join(timeout=2)
        self.say("all services stopped")

    def _copy_output(self, name: str, stream: IO[bytes]) -> None:
        for raw in iter(stream.readline, b""):
            self._write(name, raw.decode(errors="replace").rstrip("\n"))
        stream.close()

    def _write(self, name: str, text: str) -> None:
        with self._out_lock:
            self._out.write(f"{name:<{self._width}} | {text}\n")
            self._out.flush()


def child_specs(settings: FleetSightSettings, config_path: str | None) -> list[ChildSpec]:
    """The router (if enabled) then each configured service; one camera child per camera."""
    base = [sys.executable, "-m", "fleetsight.cli", "run"]
    config = ["--config", str(config_path)] if config_path else []
    specs: list[ChildSpec] = []
    if settings.router.enabled:
        specs.append(
            ChildSpec(
                ROUTER,
                [*base, ROUTER, "--instance", ROUTER, *config],
                _tcp_endpoint(settings.router.listen),
            )
        )
    for service in settings.supervisor.services:
        if service == "camera":
            for camera in settings.cameras:
                specs.append(
                    ChildSpec(
                        f"camera-{camera.id}", [*base, "camera", "--camera", camera.id, *config]
                    )
                )
        else:
            ready = (
                (_connectable(settings.gateway.host), settings.gateway.port)
                if service == "gateway"
                else None
            )
            specs.append(
                ChildSpec(service, [*base, service, "--instance", service, *config], ready)
            )
    return specs


def _tcp_endpoint(endpoints: list[str]) -> tuple[str, int] | None:
    """(host, port) of the first tcp/HOST:PORT endpoint; None if there is none."""
    for endpoint in endpoints:
        if endpoint.startswith("tcp/"):
            host, _, port = endpoint[4:].rpartition(":")
            return _connectable(host.strip("[]")), int(port)
    return None


def _connectable(host: str) -> str:
    """An address to reach a server listening on ``host`` (wildcards mean this machine)."""
    return {"0.0.0.0": "127.0.0.1", "": "127.0.0.1", "::": "::1"}.get(host, host)


def _signal_group(process: subprocess.Popen[bytes], signum: int) -> None:
    try:
        os.killpg(process.pid, signum)
    except ProcessLookupError:
        pass


def _describe_exit(code: int | None) -> str:
    if code is None:
        return "unknown status"
    if code < 0:
        return f"killed by {signal.Signals(-code).name}"
    return f"exit code {code}"
