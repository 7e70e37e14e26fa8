"""Occlusion: a wall cell hidden behind a passer-by did not change (imac.objects, issue #20).

A fixed laser sees a wall; a person walks to and fro in front of it. The wall's cells are hit
by some beams and passed by others, so when the person blocks the beams that end in a cell,
a grazing beam observes it free, and it is occupied again when the person has gone: Table I
reads those changes as a door that opens often. The events of those scans are occlusions,
not changes of the wall.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from imac import IMacMap, MapConfig
from imac.checkpoint import load_checkpoint, save_checkpoint
from imac.classes import CellClass, ClassThresholds, classify
from imac.errors import MapFileError
from imac.objects import (
    ObjectClass,
    Objects,
    discount_occlusions,
    event_directions,
    occluded_events,
    refine_classes,
)

WALL_X = 4.08  # beams travel 8 cm inside the wall's cell column: some end in a cell, some
# pass it and end in the next one (a wall cell hit by some beams and grazed by others)
RES = 0.1
K = 800


def _disc(ang: np.ndarray, cx: float, cy: float, r: float) -> np.ndarray:
    c, s = np.cos(ang), np.sin(ang)
    b = cx * c + cy * s
    d = b * b - (cx * cx + cy * cy - r * r)
    t = b - np.sqrt(np.where(d >= 0, d, np.nan))
    return np.where((d >= 0) & (b > 0), t, np.inf)


def _log(person_x: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
    """Ranges ``(K, n)`` and angles of a fixed laser at the origin: the wall and a person
    (a 0.2 m disc) walking y = -2.5 .. 2.5 and back at ``person_x``, 100 scans a way."""
    ang = np.linspace(-math.radians(60), math.radians(60), 241)
    wall = WALL_X / np.cos(ang)
    rows = []
    for k in range(K):
        ph = (k % 200) / 100.0
        y = -2.5 + 5.0 * (ph if ph <= 1 else 2 - ph)
        rows.append(np.minimum(wall, _disc(ang, person_x, y, 0.2)))
    return np.array(rows), ang


def _build(ranges: np.ndarray, ang: np.ndarray) -> IMacMap:
    k = ranges.shape[0]
    m = IMacMap(MapConfig.preset("robust", resolution=RES))
    m.integrate_arrays(np.zeros((k, 3)), np.arange(k + 1) * ang.size, np.tile(ang, k),
                       ranges.ravel(), np.zeros(k), np.full(k, 6.0))
    return m


@pytest.fixture(scope="module")
def walked() -> IMacMap:
    return _build(*_log())


def _wall(m: IMacMap) -> tuple[np.ndarray, np.ndarray]:
    """Rows and column of the wall's cells (column x = 4.0..4.1 m, in the static map)."""
    col = round(WALL_X // RES) - m.origin_cell[0]
    rows = np.flatnonzero(m.layer("static_map")[:, col] == 100)
    assert rows.size > 60
    return rows, np.full(rows.size, col)


def test_a_wall_behind_a_passer_by_is_static_occupied(walked: IMacMap) -> None:
    m = walked
    rows, cols = _wall(m)
    # Table I alone reads the wall's changes as a door opened often (the bug)
    assert (m.layer("table_one")[rows, cols] == CellClass.SEMI_STATIC_OCCUPIED).sum() >= 20
    occ, _ = m.occlusions()
    ev = m.events()
    on_wall = ev[:, 0] == round(WALL_X // RES)
    assert occ[on_wall].mean() > 0.9  # nearly every change of the wall is the person's
    assert not occ[~on_wall & (ev[:, 0] < 30)].any()  # the person's own cells: never tested
    # Table I on the counters without the occlusions: the wall is static occupied
    ae, be, ax, bx = m.class_counters()
    t = classify(ae, be, ax, bx, m.state.observations, ClassThresholds.from_config(m.config))
    assert np.all(t[rows, cols] == CellClass.STATIC_OCCUPIED)
    assert np.all(m.layer("classes")[rows, cols] == CellClass.STATIC_OCCUPIED)


def test_occlusions_leave_the_person_and_the_map_alone(walked: IMacMap) -> None:
    m = walked
    with_occ = m.layer("classes")
    static = m.layer("static_map")
    m.object_params = dataclasses.replace(m.object_params, occlusion_margin=0.0)
    try:
        assert m.occlusions() is None
        without = m.layer("classes")
    finally:
        m.object_params = dataclasses.replace(m.object_params, occlusion_margin=0.3)
    person = m.layer("stationary_occupied") < 0.5
    person &= with_occ == CellClass.DYNAMIC
    assert person.sum() > 50
    assert np.array_equal(with_occ[person], without[person])
    assert np.array_equal(m.layer("static_map"), static)


def test_occluded_events_geometry() -> None:
    """A wall cell (row 20, col 10) leaves and re-enters while a floor cell in front of it
    (row 10, col 10) is occupied; the sensor below at (10.5, 0.5)."""
    shape = (30, 30)
    wall, front, side, behind = 20 * 30 + 10, 10 * 30 + 10, 10 * 30 + 20, 25 * 30 + 10
    floor = np.zeros(shape, bool)
    floor.reshape(-1)[[front, side, behind]] = True
    last = np.full(shape, -1, np.int8)
    last.reshape(-1)[[wall, front, side, behind]] = [1, 0, 0, 0]
    origins = np.tile([10.5, 0.5], (20, 1))

    def occ(occluder: int, origin: tuple[float, float] = (10.5, 0.5),
            margin: float = 0.3, structure: np.ndarray | None = None) -> list[bool]:
        cells = np.array([occluder, wall, occluder, wall])
        scans = np.array([5, 5, 9, 9])
        o = origins.copy()
        o[:] = origin
        return occluded_events(cells, scans, shape, 0.1, o, last, floor, margin,
                               structure)[0].tolist()

    # the floor cell never is tested; the wall's exit (scan 5, the occluder entered) and its
    # return (scan 9: the occluder was occupied in the scan before) are occlusions
    assert occ(front) == [False, True, False, True]
    assert occ(side) == [False, False, False, False]  # beside the ray
    assert occ(behind) == [False, False, False, False]  # behind the wall cell
    assert occ(front, origin=(28.5, 20.5)) == [False, False, False, False]  # seen from aside
    assert occ(front, margin=1.5) == [False, False, False, False]  # closer than the margin
    assert occ(front, margin=0.0) == [False, False, False, False]  # the test off
    # a floor cell beside static structure (a face's range noise) is no occluder
    beside = np.zeros(shape, bool)
    beside[10, 11] = True
    assert occ(front, structure=beside) == [False, False, False, False]
    assert occ(front, structure=~beside & False) == [False, True, False, True]
    # a sensor that moved since the scan before: its own motion changes what it grazes
    cells = np.array([front, wall, front, wall])
    moving = np.tile([10.5, 0.5], (20, 1))
    moving[5] = [10.5, 1.5]
    moving[9] = [10.5, 0.9]
    got = occluded_events(cells, np.array([5, 5, 9, 9]), shape, 0.1, moving, last, floor)[0]
    assert got.tolist() == [False, False, False, False]
    with pytest.raises(ValueError, match="sensor position"):
        occluded_events(np.array([wall]), np.array([25]), shape, 0.1, origins, last, floor)


def test_event_directions_alternate_into_the_last_state() -> None:
    cells = np.array([3, 7, 3, 3, 7])
    scans = np.array([1, 2, 4, 6, 9])
    last = np.array([-1, -1, -1, 1, -1, -1, -1, 0])
    d = event_directions(cells, scans, last)
    assert d.tolist() == [1, 1, 0, 1, 0]


def test_discount_takes_the_occluded_share_out() -> None:
    ae = np.array([5.0, 3.0, 1.0])
    ax = np.array([9.0, 2.0, 1.0])
    cells = np.array([0, 0, 0, 0, 1, 1])
    dest = np.array([0, 1, 0, 1, 0, 1])
    occ = np.array([True, True, False, False, False, True])
    e, x = discount_occlusions(ae, ax, cells, dest, occ)
    # cell 0: one of two entries and one of two exits hidden; cell 1: its one entry
    np.testing.assert_allclose(e, [3.0, 1.0, 1.0])
    np.testing.assert_allclose(x, [5.0, 2.0, 1.0])


def test_a_door_like_cell_whose_changes_have_no_partner_is_static_occupied() -> None:
    classes = np.full((4, 5), CellClass.SEMI_STATIC_OCCUPIED, np.uint8)
    classes[0, 4] = CellClass.STATIC_OCCUPIED  # a wall beside row 0's last cells
    oc = np.zeros((4, 5), np.uint8)
    oc[0, :] = ObjectClass.NOISE
    oc[1, :] = ObjectClass.DOOR
    oc[3, :] = ObjectClass.NOISE  # no static occupied neighbour: a door-like cell alone
    objs = Objects(np.zeros((4, 5), np.int32), oc, np.zeros((4, 5), bool), [])
    out = refine_classes(classes, objs)
    assert out[0, 3] == CellClass.STATIC_OCCUPIED  # a dropout now and then, beside a wall
    assert np.all(out[0, :3] == CellClass.SEMI_STATIC_OCCUPIED)  # not beside one
    assert np.all(out[1:] == CellClass.SEMI_STATIC_OCCUPIED)  # a leaf, no object, alone


def test_scan_origins_survive_files_and_checkpoints(walked: IMacMap, tmp_path) -> None:
    m = walked
    assert m.scan_origins().shape == (m.n_scans, 2)
    m.save(tmp_path / "m.npz")
    back = IMacMap.load(tmp_path / "m.npz")
    assert np.array_equal(back.scan_origins(), m.scan_origins())
    assert np.array_equal(back.layer("classes"), m.layer("classes"))
    save_checkpoint(tmp_path / "c.npz", m, {"inputs": [], "options": {}, "scan_hash": ""})
    cp, _ = load_checkpoint(tmp_path / "c.npz")
    assert np.array_equal(cp.scan_origins(), m.scan_origins())
    assert np.array_equal(m.cropped().scan_origins(), m.scan_origins())
    m.save(tmp_path / "m.zarr")
    store = IMacMap.load(tmp_path / "m.zarr")
    assert np.array_equal(store.scan_origins(), m.scan_origins())
    sc = store.layer("classes")  # the store holds the observed box
    di, dj = store.origin_cell[0] - m.origin_cell[0], store.origin_cell[1] - m.origin_cell[1]
    assert np.array_equal(sc, m.layer("classes")[dj:dj + sc.shape[0], di:di + sc.shape[1]])
    with np.load(tmp_path / "m.npz") as z:
        arrays = {k: z[k] for k in z.files}
    # a version-2 file (written before they were kept) loads; its objects skip the test
    assert int(arrays["format_version"]) == 3
    np.savez(tmp_path / "old.npz", **{**{k: v for k, v in arrays.items()
                                         if k != "scan_origins"},
                                      "format_version": np.int64(2)})
    old = IMacMap.load(tmp_path / "old.npz")
    assert old.scan_origins() is None and old.occlusions() is None
    assert np.array_equal(old.events(), m.events())
    # a reader of version 2 (that does not know the key) says the file is newer, not "not
    # a map file" (readers from this version on; main at 479682f checked members first)
    import imac.mapfile as mf

    saved = mf.READABLE_VERSIONS, mf.FORMAT_VERSION, mf._KNOWN_KEYS
    mf.READABLE_VERSIONS, mf.FORMAT_VERSION = (1, 2), 2
    mf._KNOWN_KEYS = tuple(k for k in mf._KNOWN_KEYS if k != "scan_origins")
    try:
        with pytest.raises(MapFileError, match=r"version 3 \(written by a newer imac\)"):
            IMacMap.load(tmp_path / "m.npz")
    finally:
        mf.READABLE_VERSIONS, mf.FORMAT_VERSION, mf._KNOWN_KEYS = saved
    for bad in (arrays["scan_origins"][:-1], arrays["scan_origins"].astype(np.float32),
                np.full_like(arrays["scan_origins"], np.nan)):
        np.savez(tmp_path / "bad.npz", **{**arrays, "scan_origins": bad})
        with pytest.raises(MapFileError, match="scan_origins"):
            IMacMap.load(tmp_path / "bad.npz")


def test_leg_tracker_walls_are_static_occupied(laser_data) -> None:
    """The real bag (a fixed laser, people walking past; docs/REAL_DATA.md) at 0.1 m: the
    wall cells the laser observed 100 times or more (the reference of
    benchmarks/leg_tracker_eval.py) are static occupied (66 % before the occlusion test,
    people's legs in front of the walls read as a door opened often), and the cells people
    walked through stay dynamic."""
    import importlib.util
    import sys
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "benchmarks" / "leg_tracker_eval.py"
    spec = importlib.util.spec_from_file_location("leg_tracker_eval", path)
    assert spec is not None and spec.loader is not None
    lte = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("leg_tracker_eval", lte)
    spec.loader.exec_module(lte)
    ranges, ang, rmax = lte.load_scans(str(laser_data / "leg_tracker_stationary_people.scans.npz"))
    ref = lte.reference(ranges, ang, rmax, RES)
    k = ranges.shape[0]
    m = IMacMap(MapConfig.preset("robust", resolution=RES))
    m.integrate_arrays(np.zeros((k, 3)), np.arange(k + 1) * ang.size, np.tile(ang, k),
                       ranges.ravel(), np.zeros(k), np.full(k, rmax))
    s = lte.score(m.layer("classes"), m.layer("static_map"), m.origin_cell, ref,
                  m.config.min_observations)
    assert s["walls_gated_static_occupied"] >= 0.9
    assert s["walked_dynamic"] >= 0.9


def test_imac_build_keeps_scan_origins_in_files_and_stores(tmp_path) -> None:
    from imac.cli import main

    assert main(["simulate", "tiny", "-o", str(tmp_path), "--scans", "300"]) == 0
    log = tmp_path / "tiny.log.gz"
    assert main(["build", str(log), "-o", str(tmp_path / "m.npz"), "-q"]) == 0
    assert main(["build", str(log), "-o", str(tmp_path / "m.zarr"), "-q"]) == 0
    a = IMacMap.load(tmp_path / "m.npz").scan_origins()
    b = IMacMap.load(tmp_path / "m.zarr").scan_origins()
    assert a is not None and a.shape == (300, 2) and np.array_equal(a, b)
