"""Shared test fixtures: random scenes and the location of the real recordings."""

from __future__ import annotations

from pathlib import Path

import pytest

from _scenes import static_room_scans

SHARED_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "laser"


@pytest.fixture
def shared_data() -> Path:
    """``../shared/data/laser`` beside the repository; skips the test when absent."""
    if not SHARED_DATA.is_dir():
        pytest.skip("../shared/data/laser is not present")
    return SHARED_DATA


@pytest.fixture(scope="session")
def room_map():
    """A map of a static square room, 400 scans at 0.1 m."""
    from imac import IMacMap, MapConfig

    m = IMacMap(MapConfig(resolution=0.1, max_range=8.0))
    m.integrate_many(static_room_scans(400))
    return m
