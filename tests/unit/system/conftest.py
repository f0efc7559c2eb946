"""Fixtures for the system-level unit tests (settings, runner, process imports)."""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest
from support import REPO, clean_environment


@pytest.fixture(scope="session")
def shipped_onnx(tmp_path_factory) -> Callable[[], Path]:
    """The shipped detector and refiner exported to ONNX once per session, by the command a user
    runs (`fleetsight export detector --onnx`), on first call: the factory costs nothing to tests
    that do not call it."""
    exported: list[Path] = []

    def export() -> Path:
        if not exported:
            path = tmp_path_factory.mktemp("onnx") / "keypointnet_small.onnx"
            command = ["export", "detector", "--onnx", "--out", str(path)]
            result = subprocess.run(
                [sys.executable, "-m", "fleetsight.cli", *command],
                capture_output=True,
                text=True,
                cwd=REPO,
                env=clean_environment(),
                timeout=600,
            )
            assert result.returncode == 0, f"fleetsight {' '.join(command)}:\n{result.stderr}"
            exported.append(path)
        return exported[0]

    return export
