"""One torch thread for the model tests: their tensors are tiny, and on the shared 2-core machine two
OpenMP threads spin against other processes (10-100x slower steps)."""

from __future__ import annotations

import pytest
import torch


@pytest.fixture(autouse=True)
def _one_torch_thread():
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)
