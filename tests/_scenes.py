"""Scene generators shared by the tests (importable as ``_scenes``)."""

from __future__ import annotations

import math

import numpy as np

from imac import Scan


def random_scans(rng: np.random.Generator, n_scans: int, n_beams: int, *, res: float,
                 spread: float = 3.0, max_range: float = 4.0) -> list[Scan]:
    """Random scans exercising every beam rule and the awkward geometric cases.

    Sensors sometimes sit exactly on grid lines or cell corners, beams run along grid lines
    and diagonals, ranges include NaN, +-inf, negatives, zeros, values below range_min and at
    or beyond the maximum range, and some scans jump far away (the window must grow).
    """
    scans = []
    for k in range(n_scans):
        x, y = rng.uniform(-spread, spread, 2)
        if rng.random() < 0.3:  # on a cell corner
            x, y = round(x / res) * res, round(y / res) * res
        if rng.random() < 0.1:  # far away: forces growth in any direction
            x += rng.choice([-1, 1]) * rng.uniform(5, 12)
            y += rng.choice([-1, 1]) * rng.uniform(5, 12)
        theta = float(rng.choice([0.0, math.pi / 2, math.pi / 4, rng.uniform(-math.pi, math.pi)]))
        angles = rng.uniform(-math.pi, math.pi, n_beams)
        special = rng.random(n_beams)
        angles[special < 0.15] = 0.0
        angles[(special >= 0.15) & (special < 0.25)] = math.pi / 2
        angles[(special >= 0.25) & (special < 0.3)] = -3 * math.pi / 4
        ranges = rng.uniform(0.0, max_range * 1.3, n_beams)
        pick = rng.random(n_beams)
        ranges[pick < 0.05] = np.nan
        ranges[(pick >= 0.05) & (pick < 0.1)] = np.inf
        ranges[(pick >= 0.1) & (pick < 0.12)] = -np.inf
        ranges[(pick >= 0.12) & (pick < 0.14)] = -0.5
        ranges[(pick >= 0.14) & (pick < 0.17)] = 0.0
        ranges[(pick >= 0.17) & (pick < 0.2)] = max_range
        ranges[(pick >= 0.2) & (pick < 0.25)] = np.round(ranges[(pick >= 0.2) & (pick < 0.25)]
                                                         / res) * res
        range_min = float(rng.choice([0.0, 0.0, 0.1]))
        range_max = float(rng.choice([math.inf, math.inf, max_range * 0.8]))
        scans.append(Scan(time=float(k), pose=(x, y, theta), angles=angles, ranges=ranges,
                          range_min=range_min, range_max=range_max))
    return scans


def static_room_scans(n_scans: int, *, res: float = 0.1, n_beams: int = 180,
                      half: float = 3.0, door: bool = False, seed: int = 0) -> list[Scan]:
    """A square room of half-width ``half`` m seen from near its centre (analytic ranges)."""
    rng = np.random.default_rng(seed)
    angles = np.linspace(-math.pi, math.pi, n_beams, endpoint=False)
    scans = []
    for k in range(n_scans):
        x, y = rng.uniform(-0.3, 0.3, 2)
        c, s = np.cos(angles), np.sin(angles)
        with np.errstate(divide="ignore"):
            tx = np.where(c > 0, (half - x) / c, np.where(c < 0, (-half - x) / c, np.inf))
            ty = np.where(s > 0, (half - y) / s, np.where(s < 0, (-half - y) / s, np.inf))
        r = np.minimum(tx, ty)
        if door and (k // 50) % 4 == 0:  # a door in the east wall, open a quarter of the time
            hy = y + r * s
            east = (c > 0) & (tx <= ty) & (np.abs(hy) < 0.5)
            r = np.where(east, np.inf, r)
        scans.append(Scan(time=float(k), pose=(float(x), float(y), 0.0), angles=angles,
                          ranges=r))
    return scans
