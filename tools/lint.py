"""`make lint`: ruff, the import contracts (import-linter) and mypy, as CI runs them.

The `fleetsight` import package is assembled from two folders (services/ is `fleetsight`, proto/ is
`fleetsight.proto`; see setup.py). Python finds both through the editable install's import hook, but
import-linter's graph builder (grimp) and mypy walk folders and see only one. So this script first
mirrors the package as it is imported, one symlink per source file, under .lint/fleetsight/, points
both tools at that mirror, and prints their findings with the real paths.

The clients (clients/) are scripts, not part of the package: a second mypy run checks them, strict,
as files; they import nothing of FleetSight's (tests/unit/system/test_process_imports.py checks it).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
MIRROR = ROOT / ".lint"
PACKAGE_FOLDERS = {"services": "fleetsight", "proto": "fleetsight/proto"}
RUFF_PATHS = ["services", "proto", "clients", "tests", "tools", "setup.py"]
CLIENT_PATHS = ["clients"]


def build_mirror() -> dict[str, str]:
    """Mirror the import package under .lint/; returns mirror path -> real path (both relative)."""
    shutil.rmtree(MIRROR, ignore_errors=True)
    real_of: dict[str, str] = {}
    for folder, package in PACKAGE_FOLDERS.items():
        for directory, subdirectories, files in os.walk(ROOT / folder):
            subdirectories[:] = [name for name in subdirectories if name != "__pycache__"]
            relative = Path(directory).relative_to(ROOT / folder)
            target = MIRROR / package / relative
            target.mkdir(parents=True, exist_ok=True)
            for name in files:
                if name.endswith((".py", ".pyi")):
                    (target / name).symlink_to(Path(directory) / name)
                    real_of[str((target / name).relative_to(ROOT))] = str(
                        (Path(directory) / name).relative_to(ROOT)
                    )
    return real_of


def run(step: str, command: list[str], real_of: dict[str, str], env: dict[str, str]) -> bool:
    print(f"-- {step}: {' '.join(command)}", flush=True)
    result = subprocess.run(command, cwd=ROOT, env=env, capture_output=True, text=True)
    output = result.stdout + result.stderr
    for mirrored, real in real_of.items():
        output = output.replace(mirrored, real)
    if result.returncode != 0 or step.startswith("mypy"):
        print(output.rstrip())
    return result.returncode == 0


def main() -> int:
    binaries = Path(sys.executable).parent
    real_of = build_mirror()
    env = {**os.environ, "PYTHONPATH": str(MIRROR), "MYPYPATH": str(MIRROR)}
    steps = [
        ("ruff check", [str(binaries / "ruff"), "check", *RUFF_PATHS]),
        ("ruff format", [str(binaries / "ruff"), "format", "--check", *RUFF_PATHS]),
        ("import contracts", [str(binaries / "lint-imports"), "--no-cache"]),
        ("mypy", [str(binaries / "mypy"), "-p", "fleetsight", "-p", "tools"]),
        ("mypy clients", [str(binaries / "mypy"), "--strict", *CLIENT_PATHS]),
    ]
    failed = [step for step, command in steps if not run(step, command, real_of, env)]
    if failed:
        print(f"lint failed: {', '.join(failed)}", file=sys.stderr)
        return 1
    print("lint: ruff, import contracts and mypy are clean")
    return 0


if __name__ == "__main__":
    sys.exit(main())
