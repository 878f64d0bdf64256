"""Shared fixtures of the core test suite."""

from __future__ import annotations

import pytest

from l2o import registry


@pytest.fixture
def fresh_registry():
    """Forget the listed plugins before and after a test that changes what is installed.

    Not autouse: listing entry points scans every installed distribution (a noticeable
    fraction of a second), so only tests that fake distributions pay for it.
    """
    registry.clear_cache()
    yield
    registry.clear_cache()
