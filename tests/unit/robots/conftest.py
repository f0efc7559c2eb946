"""Fixtures for the robot-registry tests."""

import pytest

from fleetsight.robots import load_registry


@pytest.fixture(scope="session")
def registry():
    return load_registry()
