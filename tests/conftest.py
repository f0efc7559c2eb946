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
