"""Fixtures of the robustness tests."""

from __future__ import annotations

from pathlib import Path

import pytest
from _robust import LASER_DATA


@pytest.fixture
def laser_data() -> Path:
    """``../shared/data/laser`` beside the repository; skips the test when absent."""
    if not LASER_DATA.is_dir():
        pytest.skip("../shared/data/laser is not present")
    return LASER_DATA
