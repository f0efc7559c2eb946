"""`fleetsight up`: a Zenoh router and every configured service as child processes.

* Children start in pipeline order, the router first (its TCP port must accept before the others
  start); each child's output is copied line by line, prefixed with its name.
* A child that exits unasked is restarted after an exponential backoff, within a restart budget
  (max_restarts per window_s); past the budget it stays down, and the supervisor gives up on the
  whole system only when the router is the one that keeps failing.
* A child that exits with code 2 cannot run as configured (fleetsight.cli: a config mistake, a
  missing model file): restarting it would only fail again, so it is given up at once, its error
  line printed.
* Each child's state (running, restarting, given up, with its last error line) is kept in a report
  file named in every child's environment: the gateway's /v1/health reads it
  (fleetsight.common.supervision).
* SIGINT or SIGTERM stops the children in reverse order: SIGTERM, then SIGKILL after
  stop_timeout_s. Each child also asks the kernel for SIGTERM should the supervisor die, so no
  child outlives it.
"""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, TYPE_CHECKING

from fleetsight.common.settings import SUPERVISOR_PID_ENV, SUPERVISOR_REPORT_ENV
from fleetsight.common.supervision import ChildReport, ChildState, SupervisorReport, write_report

from .settings import RestartPolicy

if TYPE_CHECKING:  # the caller loaded them (commands.load)
    from fleetsight.settings import FleetSightSettings

ROUTER = "router"
EXIT_CONFIG = 2
"""A child's exit code for "cannot run as configured": fleetsight.cli.EXIT_CONFIG, which the
layers contract keeps the supervisor from importing (a unit test holds the two equal)."""
_POLL_S = 0.1
_READY_TIMEOUT_S = 20.0
_OUTPUT_DRAIN_S = 2.0


@dataclass(frozen=True)
class ChildSpec:
    name: str
    argv: list[str]
    ready_endpoint: tuple[str, int] | None = None
    """(host, port) that must accept TCP connections before the next child starts."""
    service: str = ""
    """The service it runs (default: its name)."""
    instance: str | None = None
    """Its instance name on Zenoh, where the command line sets it."""


# The error lines of a child's output: the command line's "fleetsight: error: ..." (and the
# indented lines that continue it), a log record at ERROR or above in the format fleetsight.cli
# sets ("12:00:00 ERROR fleetsight.run: ..."), uvicorn's ("ERROR:    ..."), and the last line of
# a traceback (the exception and its message).
_CLI_ERROR = "fleetsight: error: "
_LOG_ERROR = re.compile(r"^\S+ (?:ERROR|CRITICAL) [\w.-]+: (?P<message>.+)$")
_UVICORN_ERROR = re.compile(r"^(?:ERROR|CRITICAL):\s+(?P<message>.+)$")
_TRACEBACK = "Traceback (most recent call last):"
_MAX_ERROR_CHARS = 400


class LastErrorLine:
    """The last error a child printed, read from its output line by line (one thread feeds it,
    others read ``line``)."""

    def __init__(self) -> None:
        self.line: str | None = None
        self._in_traceback = False
        self._continues = False

    def feed(self, raw: str) -> None:
        text = raw.rstrip()
        if self._continues and text.startswith("  ") and self.line is not None:
            self.line = _clip(f"{self.line} {text.strip()}")
            return
        self._continues = False
        if text.startswith(_TRACEBACK):
            self._in_traceback = True
        elif self._in_traceback:
            if text and not text[0].isspace():
                self.line, self._in_traceback = _clip(text), False
        elif text.startswith(_CLI_ERROR):
            self.line, self._continues = _clip(text[len(_CLI_ERROR) :]), True
        elif match := _LOG_ERROR.match(text) or _UVICORN_ERROR.match(text):
            self.line = _clip(match.group("message"))


def _clip(text: str) -> str:
    return text if len(text) <= _MAX_ERROR_CHARS else text[: _MAX_ERROR_CHARS - 3] + "..."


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
    state: ChildState = "not_started"
    exit_code: int | None = None
    reason: str | None = None
    errors: LastErrorLine = field(default_factory=LastErrorLine)
    log_thread: threading.Thread | None = field(default=None, repr=False)

    def report(self) -> ChildReport:
        return ChildReport(
            name=self.spec.name,
            service=self.spec.service or self.spec.name,
            instance=self.spec.instance,
            state=self.state,
            pid=self.process.pid if self.process is not None else None,
            restarts=self.restarts,
            exit_code=self.exit_code,
            last_error=self.errors.line,
            reason=self.reason,
        )


class Supervisor:
    def __init__(
        self,
        specs: list[ChildSpec],
        policy: RestartPolicy,
        *,
        out: IO[str] | None = None,
        banner: str | None = None,
        report_path: Path | None = None,
    ) -> None:
        self.policy = policy
        self.banner = banner
        self.report_path = report_path
        self._children = [_Child(spec, RestartBudget(policy)) for spec in specs]
        self._out = out or sys.stdout
        self._out_lock = threading.Lock()
        self._stop_signal: list[int] = []
        self._width = max((len(spec.name) for spec in specs), default=8)

    def run(self) -> int:
        """Run until a stop signal (exit 0) or until the router cannot be kept up, or every
        child was given up (exit 1)."""
        previous = {
            signum: signal.signal(signum, lambda signum, _frame: self._stop_signal.append(signum))
            for signum in (signal.SIGINT, signal.SIGTERM)
        }
        try:
            self._write_report()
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
            for signum, handler in previous.items():
                signal.signal(signum, handler)

    def say(self, text: str) -> None:
        self._write("fleetsight", text)

    def _watch(self) -> int:
        while not self._stop_signal:
            now = time.monotonic()
            for child in self._children:
                if child.given_up:
                    continue
                if child.process is not None and child.process.poll() is not None:
                    if not self._after_exit(child, now):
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

    def _after_exit(self, child: _Child, now: float) -> bool:
        """Schedule the restart of a child that exited; False when it is given up instead."""
        code = child.process.returncode if child.process else None
        child.process, child.exit_code = None, code
        if child.log_thread is not None:
            # Its last lines may still be in the pipe: read them, they hold the error.
            child.log_thread.join(timeout=_OUTPUT_DRAIN_S)
        error = child.errors.line or "no error line in its output"
        name = child.spec.name
        if code == EXIT_CONFIG:
            self._give_up(
                child,
                f"cannot run as configured (exit code {EXIT_CONFIG}), not restarted: {error}",
            )
            self.say(
                f"{name} cannot run as configured (exit code {EXIT_CONFIG}): {error}; not "
                "restarting it (fix the config, then start again)"
            )
            return False
        delay = child.budget.next_delay(now, now - child.started_at)
        if delay is None:
            self._give_up(child, f"gave up after {child.restarts} restarts: {error}")
            self.say(
                f"{name} exited ({_describe_exit(code)}); restart budget spent "
                f"({self.policy.max_restarts} in {self.policy.window_s:g} s), leaving it down; "
                f"its last error: {error}"
            )
            return False
        child.restart_at = now + delay
        child.state = "restarting"
        child.reason = f"exited ({_describe_exit(code)}), restarting in {delay:.1f} s: {error}"
        self._write_report()
        self.say(f"{name} exited ({_describe_exit(code)}); restarting in {delay:.1f} s")
        return True

    def _give_up(self, child: _Child, reason: str) -> None:
        child.given_up, child.state, child.reason = True, "given_up", reason
        self._write_report()

    def _write_report(self) -> None:
        if self.report_path is None:
            return
        report = SupervisorReport(pid=os.getpid(), children=[c.report() for c in self._children])
        try:
            write_report(report, self.report_path)
        except OSError as error:  # health loses detail; the children keep running
            self.say(f"cannot write the supervisor report {self.report_path}: {error}")

    def _start(self, child: _Child) -> None:
        environment = dict(
            os.environ, PYTHONUNBUFFERED="1", **{SUPERVISOR_PID_ENV: str(os.getpid())}
        )
        if self.report_path is not None:
            environment[SUPERVISOR_REPORT_ENV] = str(self.report_path)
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
        child.state, child.reason = "running", None
        child.errors = LastErrorLine()  # a reason quotes this run's error, not an earlier one
        child.log_thread = threading.Thread(
            target=self._copy_output, args=(child, child.process.stdout), daemon=True
        )
        child.log_thread.start()
        self._write_report()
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
            if not child.given_up:
                child.state, child.process = "stopped", None
        self._write_report()
        self.say("all services stopped")

    def _copy_output(self, child: _Child, stream: IO[bytes]) -> None:
        for raw in iter(stream.readline, b""):
            line = raw.decode(errors="replace").rstrip("\n")
            child.errors.feed(line)
            self._write(child.spec.name, line)
        stream.close()

    def _write(self, name: str, text: str) -> None:
        with self._out_lock:
            self._out.write(f"{name:<{self._width}} | {text}\n")
            self._out.flush()


def child_specs(settings: FleetSightSettings, config_path: str | None) -> list[ChildSpec]:
    """The router (if enabled) then each configured service; one camera child per camera, and
    one detector child per `supervisor.detectors` entry where that list is set."""
    base = [sys.executable, "-m", "fleetsight.cli", "run"]
    config = ["--config", str(config_path)] if config_path else []
    specs: list[ChildSpec] = []
    if settings.router.enabled:
        specs.append(
            ChildSpec(
                ROUTER,
                [*base, ROUTER, "--instance", ROUTER, *config],
                _tcp_endpoint(settings.router.listen),
                service=ROUTER,
                instance=ROUTER,
            )
        )
    for service in settings.supervisor.services:
        if service == "camera":
            for camera in settings.cameras:
                specs.append(
                    ChildSpec(
                        f"camera-{camera.id}",
                        [*base, "camera", "--camera", camera.id, *config],
                        service="camera",
                        instance=camera.id,  # a camera's instance is its id (fleetsight.runner)
                    )
                )
        elif service == "detector" and settings.supervisor.detectors is not None:
            # Each its own process and restart budget; `run detector --instance NAME` takes the
            # cameras of its entry (commands._run), so the command line names only the instance.
            for detector in settings.supervisor.detectors:
                specs.append(
                    ChildSpec(
                        f"detector-{detector.instance}",
                        [*base, "detector", "--instance", detector.instance, *config],
                        service="detector",
                        instance=detector.instance,
                    )
                )
        else:
            ready = (
                (_connectable(settings.gateway.host), settings.gateway.port)
                if service == "gateway"
                else None
            )
            specs.append(
                ChildSpec(
                    service,
                    [*base, service, "--instance", service, *config],
                    ready,
                    service=service,
                    instance=service,
                )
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
