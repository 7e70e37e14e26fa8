"""Objects from cells that change together (imac.objects): synthetic event logs whose objects
are not in doubt, the linking against a brute-force reference, and the class refinement."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from imac import CellClass, IMacMap, MapConfig
from imac.objects import (
    ObjectClass,
    ObjectParams,
    episodes,
    group_objects,
    record_events_by_scan,
    refine_classes,
)

H, W = 60, 80
RES = 0.05


def _scene() -> tuple[np.ndarray, np.ndarray]:
    """A door (a 1 m segment, 3 openings), a pallet (1.0 x 1.2 m, placed and removed), a person
    (a 0.45 m disc walking 4 m along a row, a cell a scan) and one stray hit."""
    cells: list[int] = []
    scans: list[int] = []

    def ev(r: int, c: int, s: int) -> None:
        cells.append(r * W + c)
        scans.append(s)

    for t0 in (100, 400, 700):
        for c in range(10, 30):
            ev(50, c, t0)
            ev(50, c, t0 + 30)
    for s in (200, 900):
        for r in range(10, 30):
            for c in range(50, 74):
                ev(r, c, s)
    for k in range(80):
        for r in range(36, 45):
            for c in (k - 4, k + 4):
                if 0 <= c < W:
                    ev(r, c, 300 + k)
    ev(5, 5, 50)
    ev(5, 5, 51)
    return np.asarray(cells), np.asarray(scans)


def test_the_scene_has_its_four_objects() -> None:
    cells, scans = _scene()
    objs = group_objects(cells, scans, (H, W), RES)
    by_class = {ObjectClass(o.object_class): o for o in objs.table}
    assert sorted(by_class) == [ObjectClass.DOOR, ObjectClass.PALLET, ObjectClass.MOVING,
                                ObjectClass.NOISE]
    door = by_class[ObjectClass.DOOR]
    assert door.cells == 20 and door.bbox == (50, 10, 50, 29) and door.changes == 6
    assert (door.first_scan, door.last_scan) == (100, 730)
    pallet = by_class[ObjectClass.PALLET]
    assert pallet.cells == 480 and pallet.changes == 2 and pallet.bbox == (10, 50, 29, 73)
    person = by_class[ObjectClass.MOVING]
    assert person.bbox[0] == 36 and person.bbox[2] == 44
    assert (person.first_scan, person.last_scan) == (300, 379)
    assert by_class[ObjectClass.NOISE].cells == 1
    # the layers agree with the table
    for o in objs.table:
        sel = objs.labels == o.id
        assert int(sel.sum()) == o.cells
        assert np.all(objs.classes[sel] == o.object_class)
    assert np.all((objs.labels == 0) == (objs.classes == 0))


def test_a_wall_face_under_pose_noise_is_flicker_not_a_door() -> None:
    # a 2 m wall face (one row) whose cells flip a random third at a time, every few scans
    rng = np.random.default_rng(3)
    cells, scans = [], []
    state = np.ones(40, bool)
    for s in range(0, 3000, 3):
        flip = rng.random(40) < 0.15
        state ^= flip
        for c in np.flatnonzero(flip):
            cells.append(20 * W + 10 + int(c))
            scans.append(s)
    objs = group_objects(np.asarray(cells), np.asarray(scans), (H, W), RES)
    kinds = {o.object_class for o in objs.table}
    assert ObjectClass.DOOR not in kinds and ObjectClass.PALLET not in kinds
    assert ObjectClass.FLICKER in kinds


def test_refinement() -> None:
    cells, scans = _scene()
    # and a flickering wall face: row 20, cols 10..49, a few cells at a time
    rng = np.random.default_rng(1)
    fc, fs = [], []
    for s in range(0, 3000, 3):
        for c in np.flatnonzero(rng.random(40) < 0.15):
            fc.append(20 * W + 10 + int(c))
            fs.append(s)
    objs = group_objects(np.concatenate([cells, fc]), np.concatenate([scans, fs]), (H, W), RES)
    assert np.all(objs.classes[20, 10:50] == ObjectClass.FLICKER)
    table = np.full((H, W), CellClass.STATIC_FREE, np.uint8)
    table[20, 10:50] = CellClass.SENSOR_NOISE  # Table I: both rates high
    table[50, 10:30] = CellClass.STATIC_OCCUPIED
    table[0, 0] = CellClass.UNKNOWN
    surface = table.copy()
    surface[20, 10:50] = CellClass.STATIC_OCCUPIED  # what the surface thresholds say
    surface[0:4, 30:40] = CellClass.SEMI_STATIC  # not in a flicker object: not taken
    out = refine_classes(table, objs, surface)
    assert np.all(out[20, 10:50] == CellClass.STATIC_OCCUPIED)
    assert np.array_equal(out[0:4, 30:40], table[0:4, 30:40])
    # crossed once by a person: dynamic although Table I says static free
    crossed = objs.crossed.copy()
    assert crossed[40, 10:70].all()
    assert np.all(out[crossed] == CellClass.DYNAMIC)
    # door objects are door-like, pallet objects semi-static; noise keeps Table I's class,
    # unknown stays unknown
    assert np.all(out[50, 10:30] == CellClass.SEMI_STATIC_OCCUPIED)
    assert np.all(out[10:30, 50:74] == CellClass.SEMI_STATIC)
    assert out[5, 5] == CellClass.STATIC_FREE and out[0, 0] == CellClass.UNKNOWN
    untouched = (objs.labels == 0) & ~crossed
    assert np.array_equal(out[untouched], table[untouched])
    # without surface classes, flicker cells keep Table I's
    assert np.all(refine_classes(table, objs)[20, 10:50] == CellClass.SENSOR_NOISE)


def _solid_scene() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A wall along row 50 with a 1 m leaf (cols 10..29) that opens and shuts as one, a
    jittering wall face beside it (cols 40..69, a few cells at a time) and a 1 m pallet face
    (row 20, cols 40..59) put down and taken away twice, alone on the floor. Returns
    ``cells, scans, lambda_entry, lambda_exit, structure``."""
    rng = np.random.default_rng(5)
    cells: list[int] = []
    scans: list[int] = []
    for t0 in (100, 600, 1100):
        for c in range(10, 30):
            cells += [50 * W + c, 50 * W + c]
            scans += [t0, t0 + 200]
    for s in range(0, 3000, 3):
        for c in np.flatnonzero(rng.random(30) < 0.15):
            cells.append(50 * W + 40 + int(c))
            scans.append(s)
    for t0 in (300, 2000):
        for c in range(40, 60):
            cells += [20 * W + c, 20 * W + c]
            scans += [t0, t0 + 800]
    le = np.full((H, W), np.nan)
    lx = np.full((H, W), np.nan)
    le[50, :], lx[50, :] = 0.6, 0.12  # the wall face jitters: both rates a surface's
    le[50, 10:30], lx[50, 10:30] = 0.15, 0.05  # the leaf: slower, mostly shut
    le[20, 40:60], lx[20, 40:60] = 0.02, 0.01  # the pallet: slow, mostly there
    structure = np.zeros((H, W), bool)
    structure[50:53, :] = True
    structure[50:53, 10:30] = False
    return np.asarray(cells), np.asarray(scans), le, lx, structure


def test_a_leaf_in_a_wall_is_a_door_and_a_face_on_the_floor_a_pallet() -> None:
    cells, scans, le, lx, structure = _solid_scene()
    floor = np.zeros((H, W), bool)
    objs = group_objects(cells, scans, (H, W), RES, floor=floor, rates=(le, lx),
                         structure=structure)
    assert np.all(objs.classes[50, 10:30] == ObjectClass.DOOR)
    assert np.all(objs.classes[20, 40:60] == ObjectClass.PALLET)
    assert not np.isin(objs.classes[50, 40:70], (ObjectClass.DOOR, ObjectClass.PALLET)).any()
    door = [o for o in objs.table if o.object_class == ObjectClass.DOOR]
    assert len(door) == 1 and door[0].bbox[1] == 10 and door[0].bbox[3] == 29
    assert door[0].changes == 6 and (door[0].first_scan, door[0].last_scan) == (100, 1300)
    # without the wall line the leaf is a pallet; with a wall on one side only, too
    objs = group_objects(cells, scans, (H, W), RES, floor=floor, rates=(le, lx),
                         structure=np.zeros((H, W), bool))
    assert np.all(objs.classes[50, 10:30] == ObjectClass.PALLET)
    half = structure.copy()
    half[:, :10] = False
    objs = group_objects(cells, scans, (H, W), RES, floor=floor, rates=(le, lx),
                         structure=half)
    assert np.all(objs.classes[50, 10:30] == ObjectClass.PALLET)
    # a leaf that jitters as fast as the wall is no solid: rates decide, not the bursts
    fast = le.copy()
    fast[50, 10:30] = 0.6
    objs = group_objects(cells, scans, (H, W), RES, floor=floor, rates=(fast, lx),
                         structure=structure)
    assert not (objs.classes[50, 10:30] == ObjectClass.DOOR).any()
    # the refinement: door-like and semi-static
    table = np.full((H, W), CellClass.STATIC_OCCUPIED, np.uint8)
    out = refine_classes(table, group_objects(cells, scans, (H, W), RES, floor=floor,
                                              rates=(le, lx), structure=structure))
    assert np.all(out[50, 10:30] == CellClass.SEMI_STATIC_OCCUPIED)
    assert np.all(out[20, 40:60] == CellClass.SEMI_STATIC)


def test_a_person_crossing_once_is_crossed_a_stray_hit_and_a_wall_foot_not() -> None:
    # a person far from the laser: one cell a scan, 2 cells apart scan to scan (not
    # 8-neighbours), walking along row 30 once; a stray hit at (5, 5); hits on the floor
    # cell in front of a wall (row 49, the wall in rows 50..52) from range noise
    cells: list[int] = []
    scans: list[int] = []
    for k in range(30):
        c = 5 + 2 * k
        cells += [30 * W + c, 30 * W + c]
        scans += [1000 + k, 1001 + k]
    cells += [5 * W + 5, 5 * W + 5]
    scans += [50, 51]
    for s in range(0, 600, 40):
        cells += [49 * W + 20, 49 * W + 21, 49 * W + 20, 49 * W + 21]
        scans += [s, s, s + 1, s + 1]
    structure = np.zeros((H, W), bool)
    structure[50:53, :] = True
    floor = ~structure
    objs = group_objects(np.asarray(cells), np.asarray(scans), (H, W), RES, floor=floor,
                         structure=structure)
    path = np.zeros((H, W), bool)
    path[30, 5:65:2] = True
    assert objs.crossed[path].all()
    assert not objs.crossed[5, 5] and not objs.crossed[49, 20:22].any()
    # with 8-neighbour links alone (crossing_link one cell) the far person is not crossed
    near = group_objects(np.asarray(cells), np.asarray(scans), (H, W), RES,
                         ObjectParams(crossing_link=RES), floor=floor, structure=structure)
    assert not near.crossed[path].any()


def test_a_pallet_put_on_the_floor_is_a_pallet_not_a_crossing() -> None:
    # 1.2 m of floor cells (row 10, cols 20..43) become occupied in one scan and free again
    # 900 scans later; the map saw the pallet too rarely to reveal its exit rate (prior 1)
    cells = np.concatenate([10 * W + np.arange(20, 44)] * 2)
    scans = np.repeat([400, 1300], 24)
    le = np.full((H, W), 0.001)
    lx = np.ones((H, W))
    objs = group_objects(cells, scans, (H, W), RES, floor=np.ones((H, W), bool),
                         rates=(le, lx), structure=np.zeros((H, W), bool))
    assert not objs.crossed.any()
    assert np.all(objs.classes[10, 20:44] == ObjectClass.PALLET)
    # a burst shorter than placement_length is a crossing group (a person's face)
    short = group_objects(cells, scans, (H, W), RES, ObjectParams(placement_length=2.0),
                          floor=np.ones((H, W), bool), rates=(le, lx),
                          structure=np.zeros((H, W), bool))
    assert short.crossed[10, 20:44].all()


def _episodes_brute(cells: np.ndarray, scans: np.ndarray, width: int, gap: int) -> np.ndarray:
    n = cells.size
    parent = list(range(n))

    def find(i: int) -> int:
        while parent[i] != i:
            i = parent[i]
        return i

    for a in range(n):
        for b in range(a + 1, n):
            ra, ca = divmod(int(cells[a]), width)
            rb, cb = divmod(int(cells[b]), width)
            if abs(ra - rb) <= 1 and abs(ca - cb) <= 1 and abs(int(scans[a] - scans[b])) <= gap:
                parent[find(a)] = find(b)
    return np.array([find(i) for i in range(n)])


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 6), st.integers(0, 7), st.integers(0, 30)),
                min_size=1, max_size=60, unique=True), st.integers(0, 3))
def test_episodes_equal_brute_force(events: list[tuple[int, int, int]], gap: int) -> None:
    r, c, s = (np.array(v) for v in zip(*events, strict=True))
    cells = r * 8 + c
    got = episodes(cells, s, (7, 8), gap)
    ref = _episodes_brute(cells, s, 8, gap)
    # the same partition (labels may differ)
    assert np.array_equal(got[:, None] == got[None, :], ref[:, None] == ref[None, :])
    # labels are 0..E-1 in order of first event (scan, then cell)
    order = np.lexsort((cells, s))
    first = [int(got[i]) for i in order]
    seen: list[int] = []
    for v in first:
        if v not in seen:
            seen.append(v)
    assert seen == list(range(len(seen)))


def test_recorded_events_are_the_state_changes() -> None:
    # one beam through a cell that is hit, then passed, then hit (a door closing, opening)
    cfg = MapConfig()
    m = IMacMap(cfg)
    n = 12
    occ = np.array([1, 1, 0, 0, 1, 1, 1, 0, 1, 0, 0, 1], bool)
    ranges = np.where(occ, 1.0, np.inf)
    ev = record_events_by_scan(m, np.tile([0.025, 0.025, 0.0], (n, 1)),
                               np.arange(n + 1, dtype=np.int64), np.zeros(n), ranges,
                               np.zeros(n), np.full(n, 2.0))
    i, j = m.origin_cell
    row, col = m.row_col(1.025, 0.025)
    at_cell = ev[(ev[:, 0] == col + i) & (ev[:, 1] == row + j)]
    expected = np.flatnonzero(occ[1:] != occ[:-1]) + 1
    assert at_cell[:, 2].tolist() == expected.tolist()


def test_empty_log() -> None:
    objs = group_objects(np.zeros(0, np.int64), np.zeros(0, np.int64), (4, 5), RES)
    assert objs.table == [] and not objs.labels.any() and objs.labels.shape == (4, 5)
    assert ObjectParams().max_gap >= 1


# ------------------------------------------------------------------ the map's event record


@pytest.fixture(scope="module")
def tiny_sim():
    from imac.sim import simulate

    return simulate("tiny", 0, n_scans=400, laser_n_beams=91)


def _sorted(ev: np.ndarray) -> np.ndarray:
    return ev[np.lexsort((ev[:, 1], ev[:, 0], ev[:, 2]))].astype(np.int64)


def test_the_kernel_records_what_the_definition_says(tiny_sim) -> None:
    m = IMacMap(MapConfig.robust())
    for b in tiny_sim.batches(150):  # batches that defer (>= 16 scans) and one that does not
        m.integrate_arrays(*b)
    ref_map = IMacMap(MapConfig.robust(record_events=False))
    ref = np.concatenate([record_events_by_scan(ref_map, *b) for b in tiny_sim.batches(150)])
    assert ref.shape[0] > 1000
    assert np.array_equal(_sorted(m.events()), _sorted(ref))
    # recording changes no cell
    for name in ("alpha_entry", "beta_exit", "observations", "last_state"):
        assert np.array_equal(m.cropped().layer(name), ref_map.cropped().layer(name))
    assert not ref_map.has_events and ref_map.objects() == []
    assert np.array_equal(ref_map.layer("classes"), ref_map.layer("table_one"))


def test_a_small_record_fills_and_the_batch_goes_on(tiny_sim, monkeypatch) -> None:
    import imac.map as map_module

    whole = IMacMap(MapConfig.robust())
    tiny_sim.integrate_into(whole, batch=400)
    monkeypatch.setattr(map_module, "_EVENT_CHUNK", 1)  # the record holds one scan
    monkeypatch.setattr(map_module, "_EVENT_SCANS", 1)
    small = IMacMap(MapConfig.robust())
    tiny_sim.integrate_into(small, batch=400)
    assert small._ev_cell.size < whole.events().shape[0]
    assert np.array_equal(small.events(), whole.events())
    assert np.array_equal(small.layer("alpha_exit"), whole.layer("alpha_exit"))


def test_events_survive_save_and_load(tiny_sim, tmp_path) -> None:
    m = IMacMap(MapConfig.robust())
    tiny_sim.integrate_into(m, batch=200)
    m.save(tmp_path / "m.npz")
    back = IMacMap.load(tmp_path / "m.npz")
    assert back.has_events and np.array_equal(back.events(), m.events())
    assert np.array_equal(back.layer("objects"), m.layer("objects"))
    assert np.array_equal(back.layer("classes"), m.layer("classes"))
    objs = back.objects()
    assert objs and all(o.bbox_m is not None for o in objs)
    ids = back.layer("objects")
    assert sorted({int(v) for v in np.unique(ids) if v}) == [o.id for o in objs]
    # a version-1 file (no events) still loads, as a map without a record
    from imac.mapfile import save_map

    save_map(tmp_path / "v1.npz", m.state, m.config, m.n_scans)
    with np.load(tmp_path / "v1.npz") as z:
        arrays = {k: z[k] for k in z.files}
    arrays["format_version"] = np.int64(1)
    np.savez(tmp_path / "v1.npz", **arrays)
    old = IMacMap.load(tmp_path / "v1.npz")
    assert not old.has_events and old.objects() == []
    assert np.array_equal(old.layer("classes"), m.layer("table_one"))


def test_bad_events_in_a_file_are_refused(tiny_sim, tmp_path) -> None:
    from imac.errors import MapFileError

    m = IMacMap(MapConfig.robust())
    tiny_sim.integrate_into(m, batch=200)
    m.save(tmp_path / "m.npz")
    with np.load(tmp_path / "m.npz") as z:
        arrays = {k: z[k] for k in z.files}
    bad = arrays["events"].copy()
    bad[0, 2] = m.n_scans + 5
    np.savez(tmp_path / "bad.npz", **{**arrays, "events": bad})
    with pytest.raises(MapFileError, match="scans outside"):
        IMacMap.load(tmp_path / "bad.npz")
    np.savez(tmp_path / "bad2.npz", **{**arrays, "events": bad.astype(np.int64)})
    with pytest.raises(MapFileError, match="int32"):
        IMacMap.load(tmp_path / "bad2.npz")
