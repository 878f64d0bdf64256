"""Shared fixtures of the core test suite."""

from __future__ import annotations

import pytest

from l2o import registry


@pytest.fixture(autouse=True)
def _fresh_registry():
    """Every test lists plugins afresh (tests that fake distributions must not leak them)."""
    registry.clear_cache()
    yield
    registry.clear_cache()
