"""CPU and memory of a `fleetsight up` process tree, read from /proc (Linux).

psutil is not a dependency: /proc/<pid>/stat gives the CPU ticks, /proc/<pid>/status the
resident set (VmRSS) and its peak (VmHWM). Children are named as the supervisor names them
(router, camera-cam0, detector, ...), from their command lines (`fleetsight.cli run <service>`).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

_TICKS_PER_S = os.sysconf("SC_CLK_TCK")


@dataclass(frozen=True)
class ProcessSample:
    name: str
    pid: int
    cpu_s: float
    """user + system CPU seconds since the process started."""
    rss_mb: float
    peak_rss_mb: float


def _children_by_parent() -> dict[int, list[int]]:
    children: dict[int, list[int]] = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            parent = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
        except (OSError, IndexError, ValueError):
            continue
        children.setdefault(parent, []).append(int(entry.name))
    return children


def descendants(pid: int) -> list[int]:
    """Every living process below ``pid``."""
    tree, found, frontier = _children_by_parent(), [], [pid]
    while frontier:
        for child in tree.get(frontier.pop(), []):
            found.append(child)
            frontier.append(child)
    return found


def service_name(pid: int) -> str | None:
    """`detector`, `camera-cam0`, ... for a `fleetsight.cli run` process; None otherwise."""
    try:
        argv = Path(f"/proc/{pid}/cmdline").read_bytes().decode(errors="replace").split("\0")
    except OSError:
        return None
    if "run" not in argv or "fleetsight.cli" not in argv:
        return None
    service = argv[argv.index("run") + 1] if argv.index("run") + 1 < len(argv) else None
    if service == "camera" and "--camera" in argv:
        return f"camera-{argv[argv.index('--camera') + 1]}"
    return service


def sample(pid: int, name: str) -> ProcessSample | None:
    """One reading of a process; None once it has gone."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return None
    memory = {}
    for line in status.splitlines():
        key, _, value = line.partition(":")
        if key in ("VmRSS", "VmHWM"):
            memory[key] = float(value.split()[0]) / 1024.0  # kB -> MiB
    cpu_s = (int(fields[11]) + int(fields[12])) / _TICKS_PER_S  # utime, stime
    return ProcessSample(name, pid, cpu_s, memory.get("VmRSS", 0.0), memory.get("VmHWM", 0.0))


def sample_services(supervisor_pid: int) -> dict[str, ProcessSample]:
    """The readings of every service process under a supervisor, by service name."""
    found: dict[str, ProcessSample] = {}
    for pid in descendants(supervisor_pid):
        name = service_name(pid)
        if name is not None and (reading := sample(pid, name)) is not None:
            found[name] = reading
    return found
