"""One torch thread for these tests: on this shared 2-core machine, two OpenMP threads competing with
other processes' work run small convolutions 20-100x slower (spinning at barriers)."""

from __future__ import annotations

import pytest
import torch


@pytest.fixture(autouse=True, scope="module")
def single_torch_thread():
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(previous)
