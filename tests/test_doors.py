"""Doors among the solids (imac.objects, issue #20): a leaf fills a gap in its wall line, opens
and shuts as one, and is quieter than the wall it sits in; a strip of floor along a wall that
changes in bursts is the wall's face, not a leaf."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from imac.objects import ObjectClass, ObjectParams, group_objects

H, W = 60, 80
RES = 0.05


def _jitter(row: int, cols: range, seed: int) -> tuple[list[int], list[int]]:
    """A wall face jittering a few cells at a time (no bursts)."""
    rng = np.random.default_rng(seed)
    cells: list[int] = []
    scans: list[int] = []
    for s in range(0, 3000, 3):
        for c in np.flatnonzero(rng.random(len(cols)) < 0.1):
            cells.append(row * W + cols[int(c)])
            scans.append(s)
    return cells, scans


def _leaf_in_a_wall(leaf_entry: float) -> tuple[np.ndarray, ...]:
    """A wall along row 50 (static structure, cols 0..79) whose cols 10..29 are a leaf that
    opens and shuts as one three times (mostly shut: in the static map too); the rest of the
    face jitters. Rates: the wall enters at 0.8 per observation, the leaf at ``leaf_entry``."""
    cells, scans = _jitter(50, range(30, 80), 3)
    c2, s2 = _jitter(50, range(0, 10), 4)
    cells += c2
    scans += s2
    for t0 in (100, 1100, 2100):
        for c in range(10, 30):
            cells += [50 * W + c, 50 * W + c]
            scans += [t0, t0 + 200]
    le = np.full((H, W), np.nan)
    lx = np.full((H, W), np.nan)
    le[50, :], lx[50, :] = 0.8, 0.05
    le[50, 10:30] = leaf_entry
    structure = np.zeros((H, W), bool)
    structure[50, :] = True
    return np.asarray(cells), np.asarray(scans), le, lx, structure


def _objects(cells, scans, le, lx, structure, params=None):
    return group_objects(cells, scans, (H, W), RES, params, floor=np.zeros((H, W), bool),
                         rates=(le, lx), structure=structure)


def test_a_leaf_quieter_than_its_wall_is_a_door() -> None:
    # the leaf enters at 0.4 per observation: above a solid's 0.3 (its shut state flickers
    # as a wall face does), but half the wall's 0.8 around it
    cells, scans, le, lx, structure = _leaf_in_a_wall(0.4)
    objs = _objects(cells, scans, le, lx, structure)
    assert np.all(objs.classes[50, 10:30] == ObjectClass.DOOR)
    assert not (objs.classes[50, 30:80] == ObjectClass.DOOR).any()
    # without the contrast with the wall, the rates alone do not make it a solid
    off = dataclasses.replace(ObjectParams(), leaf_contrast=0.0)
    objs = _objects(cells, scans, le, lx, structure, off)
    assert not (objs.classes[50, 10:30] == ObjectClass.DOOR).any()
    # a stretch as noisy as the wall around it is no leaf, and never a pallet
    cells, scans, le, lx, structure = _leaf_in_a_wall(0.75)
    objs = _objects(cells, scans, le, lx, structure)
    assert not np.isin(objs.classes[50, 10:30], (ObjectClass.DOOR, ObjectClass.PALLET)).any()


def test_a_strip_along_a_wall_is_not_a_door() -> None:
    """The floor row in front of a wall (row 49, cols 10..49, 2 m) changes 40 cells at a time
    (the face's range noise as the robot passes at a grazing angle), with the slow rates of
    a solid; the wall (row 50) runs along all of it and beyond both its ends."""
    cells: list[int] = []
    scans: list[int] = []
    for t0 in (300, 900, 1500, 2100):
        for c in range(10, 50):
            cells += [49 * W + c, 49 * W + c]
            scans += [t0, t0 + 40]
    le = np.full((H, W), np.nan)
    lx = np.full((H, W), np.nan)
    le[49, 10:50], lx[49, 10:50] = 0.1, 0.05
    structure = np.zeros((H, W), bool)
    structure[50, :] = True
    objs = _objects(np.asarray(cells), np.asarray(scans), le, lx, structure)
    assert not np.isin(objs.classes[49, 10:50], (ObjectClass.DOOR, ObjectClass.PALLET)).any()
    # the same strip with no wall beside it, across a gap in a wall line: a leaf
    gap = np.zeros((H, W), bool)
    gap[49, :10] = True
    gap[49, 50:] = True
    objs = _objects(np.asarray(cells), np.asarray(scans), le, lx, gap)
    assert np.all(objs.classes[49, 10:50] == ObjectClass.DOOR)


@pytest.mark.parametrize("preset", ["robust", "default"])
def test_door_archetypes_keep_their_class_in_the_classes_layer(preset: str) -> None:
    """A door-like cell alone (one beam, no partner) is not made static occupied by the
    noise-object rule: that rule needs a static occupied neighbour (finding F3)."""
    from imac import IMacMap, MapConfig
    from imac.sim.archetypes import ARCHETYPE_LENGTHS, ARCHETYPES, archetype_pattern

    config = MapConfig.preset(preset) if preset != "default" else MapConfig()
    res = config.resolution
    x0 = y = 0.5 * res
    x = x0 + 20 * res
    far = min(config.max_range, 40 * res)
    for a in ARCHETYPES:
        if not a.kind.startswith("door"):
            continue
        for n in ARCHETYPE_LENGTHS:
            occ = archetype_pattern(a.kind, n)
            m = IMacMap(config)
            m.integrate_arrays(np.tile([x0, y, 0.0], (n, 1)), np.arange(n + 1, dtype=np.int64),
                               np.zeros(n), np.where(occ, x - x0, np.inf), np.zeros(n),
                               np.full(n, far))
            r, c = m.row_col(x, y)
            assert int(m.layer("classes")[r, c]) in a.expected, (a.name, n)
