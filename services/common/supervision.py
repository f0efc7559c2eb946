"""What `fleetsight up` knows of its children, as a file the gateway's /v1/health reads.

The supervisor is the only one who sees a child that is not on Zenoh: one still loading, one
waiting to be restarted, one it gave up on, and the error line that child printed last. It keeps
that here (rewritten whole on every change, atomically) and names the file in each child's
environment (SUPERVISOR_REPORT_ENV). A file and not a Zenoh message: the supervisor runs no Zenoh
session (it starts the router), and the gateway it reports to is its own child, on the same host.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Literal

from pydantic import Field, ValidationError

from .settings import SUPERVISOR_REPORT_ENV, StrictModel

ChildState = Literal["not_started", "running", "restarting", "given_up", "stopped"]


class ChildReport(StrictModel):
    name: str = Field(description="the child's name in the log, e.g. camera-cam0")
    service: str = Field(description="the service it runs: router, camera, detector, ...")
    instance: str | None = Field(
        None, description="its instance name on Zenoh where the supervisor sets it"
    )
    state: ChildState
    pid: int | None = Field(None, description="while running")
    restarts: int = Field(0, ge=0, description="restarts so far")
    exit_code: int | None = Field(None, description="how it last exited (negative: a signal)")
    last_error: str | None = Field(None, description="the last error line it printed")
    reason: str | None = Field(
        None, description="why it is not running, one line (restarting, given up)"
    )


class SupervisorReport(StrictModel):
    pid: int = Field(description="the supervisor's pid")
    children: list[ChildReport] = Field(default_factory=list)


def write_report(report: SupervisorReport, path: Path) -> None:
    """Replace the file in one step: a reader never sees half of it."""
    partial = path.with_name(f".{path.name}.partial")
    partial.write_text(report.model_dump_json(indent=1), encoding="utf-8")
    os.replace(partial, path)


def read_report(path: Path) -> SupervisorReport | None:
    """The report at ``path``; None if it is absent or unreadable (the supervisor has gone)."""
    try:
        return SupervisorReport.model_validate_json(path.read_bytes())
    except (OSError, ValidationError):
        return None


def report_path_from_environment() -> Path | None:
    """Where this process's supervisor keeps its report; None outside `fleetsight up`."""
    value = os.environ.get(SUPERVISOR_REPORT_ENV)
    return Path(value) if value else None
