"""Shared test fixtures: random scenes and the location of the real recordings."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from hypothesis import settings

from _scenes import static_room_scans

# CI runs the property tests derandomised, so that a red run is reproducible on any machine;
# developers get fresh examples (and hypothesis' database) on every run
settings.register_profile("ci", derandomize=True, deadline=None, print_blob=True)
settings.load_profile("ci" if os.environ.get("CI") else "default")

LASER_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "laser"


@pytest.fixture
def laser_data() -> Path:
    """``../shared/data/laser`` beside the repository (the real recordings; every test
    directory uses this one fixture); skips the test when absent."""
    if not LASER_DATA.is_dir():
        pytest.skip("../shared/data/laser is not present")
    return LASER_DATA


@pytest.fixture(scope="session")
def room_map():
    """A map of a static square room, 400 scans at 0.1 m."""
    from imac import IMacMap, MapConfig

    m = IMacMap(MapConfig(resolution=0.1, max_range=8.0))
    m.integrate_many(static_room_scans(400))
    return m
