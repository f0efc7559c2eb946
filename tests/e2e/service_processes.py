"""`fleetsight run <service>` processes of one config (tests of several hosts, several detectors
and the secure set-up): started in a folder, logs kept, all killed at the end."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

from support import clean_environment


def wait_until(predicate, timeout_s: float, what: str, log=lambda: "") -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}\n{log()}")


class ServiceProcesses:
    def __init__(self, folder: Path, config: str = "fleetsight.yaml") -> None:
        self.folder, self.config = folder, config
        self.running: list[tuple[str, subprocess.Popen[bytes], Path]] = []

    def start(
        self,
        service: str,
        *args: str,
        name: str | None = None,
        port: int | None = None,
        env: dict[str, str] | None = None,
    ) -> None:
        """Start ``fleetsight run service``; with ``port``, wait until it accepts TCP there."""
        name = name or service
        log = self.folder / f"{name}.log"
        process = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "fleetsight.cli",
                "run",
                service,
                "--config",
                self.config,
                *args,
            ],
            cwd=self.folder,
            stdout=log.open("wb"),
            stderr=subprocess.STDOUT,
            env=dict(clean_environment(), **(env or {})),
            start_new_session=True,
        )
        self.running.append((name, process, log))
        if port is not None:
            wait_until(lambda: _accepts(port) or process.poll() is not None, 20, f"{name} up")
            assert process.poll() is None, f"{name} exited:\n{self.logs()}"

    def logs(self) -> str:
        return "\n".join(
            f"--- {n}\n{log.read_text(errors='replace')[-3000:]}" for n, _, log in self.running
        )

    def close(self) -> None:
        for _, process, _ in reversed(self.running):
            if process.poll() is None:
                os.killpg(process.pid, signal.SIGTERM)
        for _, process, _ in self.running:
            try:
                process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                os.killpg(process.pid, signal.SIGKILL)
                process.wait()


def _accepts(port: int) -> bool:
    with socket.socket() as probe:
        probe.settimeout(0.2)
        return probe.connect_ex(("127.0.0.1", port)) == 0


def synthetic_frame(camera_id: str, seq: int) -> tuple[bytes, str, bytes]:
    """(payload, encoding, attachment) of one synthetic-camera frame, as a camera publishes it."""
    from fleetsight.camera.sources.settings import SyntheticSourceSettings
    from fleetsight.camera.sources.synthetic import SyntheticSource
    from fleetsight.common.calibration import CameraCalibration
    from fleetsight.common.frames import encode_frame
    from fleetsight.common.simple_robot import SimpleRobotModel
    from fleetsight.proto.messages import FrameHeader

    source = SyntheticSource(
        SyntheticSourceSettings(seed=seq), CameraCalibration(), SimpleRobotModel()
    )
    header = FrameHeader(
        camera_id=camera_id,
        seq=seq,
        capture_ns=time.time_ns(),
        width=640,
        height=480,
        encoding="bgr8",
    )
    return encode_frame(source.read().image, header)
