"""Shared fixtures of the export tests: one small map built with the real API."""

from __future__ import annotations

import numpy as np
import pytest

from imac import IMacMap, MapConfig, Scan


@pytest.fixture(scope="session")
def small_map() -> IMacMap:
    """A map of a robot driving inside a 3 m circle, with a door-like blinking arc."""
    m = IMacMap(MapConfig(resolution=0.1, max_range=8.0))
    ang = np.linspace(-np.pi, np.pi, 360, endpoint=False)
    for k in range(150):
        r = np.full(360, 3.0)
        if k % 2:  # a dynamic sector: the wall is at 2 m every other scan
            r[40:80] = 2.0
        m.integrate(Scan(time=k * 0.1, pose=(0.3 + 0.01 * k, -0.2, 0.1), angles=ang, ranges=r))
    return m
