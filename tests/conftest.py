"""Shared fixtures of the core test suite."""

from __future__ import annotations

import pytest
import torch

from l2o import registry


@pytest.fixture(autouse=True)
def _isolate_state():
    """Every test starts from a clean registry cache and torch's default settings."""
    registry.clear_cache()
    threads = torch.get_num_threads()
    yield
    registry.clear_cache()
    torch.set_num_threads(threads)
