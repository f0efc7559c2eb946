"""Fixtures shared by every test level (helpers live in support.py)."""

from __future__ import annotations

import pytest
from support import SystemFactory


@pytest.fixture
def system_factory(tmp_path):
    factory = SystemFactory(tmp_path)
    yield factory.start
    factory.close()


@pytest.fixture(scope="module")
def module_systems(tmp_path_factory):
    factory = SystemFactory(tmp_path_factory.mktemp("systems"))
    yield factory
    factory.close()


@pytest.fixture(autouse=True, scope="session")
def single_torch_thread():
    """One torch thread in the test process: OpenMP threads competing with the other processes of a
    test run spin at barriers (tests/README.md, "Conventions", has the figure)."""
    import torch

    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(previous)
