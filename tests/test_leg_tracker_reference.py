"""The leg_tracker reference rule (benchmarks/leg_tracker_eval.py) on a synthetic fixed-laser log
whose walls and walked cells are known from its geometry."""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

import numpy as np
import pytest

_PATH = Path(__file__).resolve().parents[1] / "benchmarks" / "leg_tracker_eval.py"
_spec = importlib.util.spec_from_file_location("leg_tracker_eval", _PATH)
assert _spec is not None and _spec.loader is not None
lte = importlib.util.module_from_spec(_spec)
sys.modules.setdefault("leg_tracker_eval", lte)  # dataclasses look their module up there
_spec.loader.exec_module(lte)

RES = 0.05
RMAX = 5.6
WALL_X = 4.0213


def _disc_range(ang: np.ndarray, cx: float, cy: float, r: float) -> np.ndarray:
    c, s = np.cos(ang), np.sin(ang)
    b = cx * c + cy * s
    disc = b * b - (cx * cx + cy * cy - r * r)
    t = b - np.sqrt(np.where(disc >= 0, disc, np.nan))
    return np.where((disc >= 0) & (b > 0), t, np.inf)


def _log(seed: int = 0):
    """A wall at x = WALL_X, a person walking across at 0.5 m/s (10 Hz), another standing 4 s.

    Returns the ranges, the angles and, per reading, which shape it hit (0 none, 1 wall, 2 the
    walker, 3 the one standing)."""
    rng = np.random.default_rng(seed)
    ang = np.linspace(-math.radians(60), math.radians(60), 241)
    k_all = 160
    ranges = np.full((k_all, ang.size), np.inf)
    who = np.zeros((k_all, ang.size), np.int8)
    with np.errstate(divide="ignore", invalid="ignore"):
        wall = np.where(np.cos(ang) > 0, WALL_X / np.cos(ang), np.inf)
    wall = np.where(wall < RMAX, wall, np.inf)
    for k in range(k_all):
        cand = [wall, np.full(ang.size, np.inf), np.full(ang.size, np.inf)]
        cand[1] = _disc_range(ang, 2.03, -2.0 + 0.05 * k, 0.2)  # walks y -2 .. 6
        if 40 <= k < 80:
            cand[2] = _disc_range(ang, 3.1, -1.2, 0.18)  # stands 4 s
        stack = np.stack(cand)
        best = np.argmin(stack, axis=0)
        rk = stack[best, np.arange(ang.size)]
        ranges[k] = rk
        who[k] = np.where(np.isfinite(rk), best + 1, 0)
    drop = rng.random(ranges.shape) < 0.01
    ranges[drop] = np.nan
    who[drop] = -1
    return ranges, ang, who


def _cells(ranges, ang, mask):
    k, b = np.nonzero(mask)
    r = ranges[k, b]
    return {(math.floor(x / RES), math.floor(y / RES))
            for x, y in zip(r * np.cos(ang[b]), r * np.sin(ang[b]), strict=True)}


def test_reference_recovers_the_walls_and_the_walked_cells():
    ranges, ang, who = _log()
    ref = lte.reference(ranges, ang, RMAX, RES)
    walls = {tuple(c) for c in ref.walls.tolist()}
    walked = {tuple(c) for c in ref.walked.tolist()}
    stood = {tuple(c) for c in ref.stood.tolist()}
    assert walls == _cells(ranges, ang, who == 1)
    assert all(i == math.floor(WALL_X / RES) for i, _ in walls)
    assert walked == _cells(ranges, ang, who == 2) - walls
    assert stood == _cells(ranges, ang, who == 3)
    assert len(walked) > 40 and len(stood) >= 3
    # the background is the wall where a beam reaches it, no return elsewhere
    with np.errstate(divide="ignore"):
        wall = WALL_X / np.cos(ang)
    expect = np.where(wall < RMAX, wall, np.inf)
    np.testing.assert_allclose(ref.background, expect, rtol=1e-12)


def test_a_wall_seen_free_in_most_scans_is_not_a_wall():
    ranges, ang, _ = _log()
    # a sheet at x = 3.5 across beams 100..140 in a quarter of the scans only
    sheet = np.where(np.arange(ranges.shape[0]) % 4 == 0)[0]
    for k in sheet:
        ranges[k, 100:141] = np.minimum(ranges[k, 100:141], 3.5 / np.cos(ang[100:141]))
    ref = lte.reference(ranges, ang, RMAX, RES)
    xs = {i for i, _ in ref.walls.tolist()}
    assert math.floor(3.5 / RES) not in xs
    # ... and it counts as foreground, walked (never 20 scans in a row)
    assert math.floor(3.5 / RES) in {i for i, _ in ref.walked.tolist()}


def test_score_reads_the_layers_at_the_reference_cells():
    ranges, ang, _ = _log()
    ref = lte.reference(ranges, ang, RMAX, RES)
    i0, j0 = -10, -130
    h, w = 260, 130
    classes = np.full((h, w), 1, np.uint8)
    static_map = np.zeros((h, w), np.int8)
    walked = ref.walked
    for n, (i, j) in enumerate(walked.tolist()):
        classes[j - j0, i - i0] = 3 if n % 4 else 1  # three in four dynamic
    for n, (i, j) in enumerate(ref.walls.tolist()):
        if n % 2 == 0:  # half exactly, the other half one cell behind
            classes[j - j0, i - i0] = 2
            static_map[j - j0, i - i0] = 100
        else:
            classes[j - j0, i + 1 - i0] = 2
    s = lte.score(classes, static_map, (i0, j0), ref)
    n_walk = walked.shape[0]
    assert s["walked_dynamic"] == pytest.approx(round(sum(1 for n in range(n_walk) if n % 4)
                                                      / n_walk, 4))
    n_wall = ref.walls.shape[0]
    assert s["walls_static_occupied"] == pytest.approx(round(math.ceil(n_wall / 2) / n_wall, 4))
    assert s["walls_static_occupied_tol1"] == 1.0
    assert s["walls_in_static_map"] == pytest.approx(round(math.ceil(n_wall / 2) / n_wall, 4))
