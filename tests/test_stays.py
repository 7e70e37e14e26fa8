"""The event record's observation counts and the cells' longest stays (imac.structure)."""

from __future__ import annotations

import numpy as np
import pytest

from imac import IMacMap, MapConfig
from imac.structure import longest_stays


@pytest.fixture(scope="module")
def tiny_sim():
    from imac.sim import simulate

    return simulate("tiny", 0, n_scans=300, laser_n_beams=91)


def _lattice(m: IMacMap, a: np.ndarray) -> dict[tuple[int, int], int]:
    i0, j0 = m.origin_cell
    r, c = np.nonzero(a)
    return {(int(cc + i0), int(rr + j0)): int(a[rr, cc]) for rr, cc in zip(r, c, strict=True)}


@pytest.fixture(scope="module")
def by_scan(tiny_sim):
    """One scan at a time, the plain definitions: the events ``(i, j, scan, observations of
    the cell after that scan)`` and every cell's sequence of observed states."""
    m = IMacMap(MapConfig.robust(record_events=False))
    events: list[tuple[int, int, int, int]] = []
    seq: dict[tuple[int, int], list[int]] = {}
    scan = 0
    for poses, offsets, angles, ranges, rmin, rmax in tiny_sim.batches(300):
        for k in range(poses.shape[0]):
            if m.n_scans:
                org0, obs0 = m.origin_cell, m.state.observations.copy()
                last0 = m.state.last_state.copy()
            a, b = offsets[k], offsets[k + 1]
            m.integrate_arrays(poses[k:k + 1], np.array([0, b - a], np.int64), angles[a:b],
                               ranges[a:b], rmin[k:k + 1], rmax[k:k + 1])
            i0, j0 = m.origin_cell
            ob = np.zeros(m.shape, np.int64)
            lb = np.full(m.shape, -1, np.int64)
            if scan:  # the window grows and never moves a cell: place the old one in it
                r0, c0 = org0[1] - j0, org0[0] - i0
                ob[r0:r0 + obs0.shape[0], c0:c0 + obs0.shape[1]] = obs0
                lb[r0:r0 + obs0.shape[0], c0:c0 + obs0.shape[1]] = last0
            after_o = m.state.observations.astype(np.int64)
            after_s = m.state.last_state.astype(np.int64)
            for rr, cc in zip(*np.nonzero(after_o != ob), strict=True):
                key = (int(cc + i0), int(rr + j0))
                st, p = int(after_s[rr, cc]), int(lb[rr, cc])
                seq.setdefault(key, []).append(st)
                if p >= 0 and p != st:
                    events.append((key[0], key[1], scan, int(after_o[rr, cc])))
            scan += 1
    return m, np.array(events, np.int64), seq


def test_the_record_counts_the_observations_at_each_change(tiny_sim, by_scan) -> None:
    _, ref, _ = by_scan
    m = IMacMap(MapConfig.robust())
    for b in tiny_sim.batches(120):  # batches that defer (>= 16 scans) and one that does not
        m.integrate_arrays(*b)
    ev, eo = m.events(), m.event_observations()
    assert eo is not None and eo.dtype == np.uint32 and eo.shape == (ev.shape[0],)
    got = np.column_stack([ev.astype(np.int64), eo.astype(np.int64)])
    key = (3, 2, 1, 0)
    got = got[np.lexsort(got.T[list(key)])]
    ref = ref[np.lexsort(ref.T[list(key)])]
    assert ref.shape[0] > 500
    assert np.array_equal(got, ref)


def test_longest_stays_are_the_longest_runs_of_the_observed_states(tiny_sim, by_scan) -> None:
    _, _, seq = by_scan
    m = IMacMap(MapConfig.robust())
    tiny_sim.integrate_into(m, batch=100)
    ev = m.events()
    i0, j0 = m.origin_cell
    h, w = m.shape
    cells = (ev[:, 1].astype(np.int64) - j0) * w + (ev[:, 0] - i0)
    st = m.state
    free, occ = longest_stays(cells, m.event_observations(), st.observations, st.last_state)
    want_free = np.zeros((h, w), np.int64)
    want_occ = np.zeros((h, w), np.int64)
    for (i, j), states in seq.items():
        best = [0, 0]
        run = 0
        for t, s in enumerate(states):
            run = run + 1 if t and s == states[t - 1] else 1
            best[s] = max(best[s], run)
        want_free[j - j0, i - i0], want_occ[j - j0, i - i0] = best
    assert (want_free > 20).any() and (want_occ > 20).any()
    assert np.array_equal(free, want_free)
    assert np.array_equal(occ, want_occ)


def test_longest_stays_by_hand() -> None:
    # cell 0: free x3, occupied x5, free x2 (now free); cell 1 never changed (occupied x4);
    # cell 2 unobserved; cell 3: occupied x1, free x7 (now free)
    obs = np.array([10, 4, 0, 8], np.uint32)
    last = np.array([0, 1, -1, 0], np.int8)
    cells = np.array([0, 3, 0])
    n = np.array([9, 2, 4], np.uint32)  # any order
    free, occ = longest_stays(cells, n, obs, last)
    assert free.tolist() == [3, 0, 0, 7]
    assert occ.tolist() == [5, 4, 0, 1]
    f0, o0 = longest_stays(np.zeros(0, np.int64), np.zeros(0, np.uint32), obs, last)
    assert f0.tolist() == [10, 0, 0, 8] and o0.tolist() == [0, 4, 0, 0]


def test_event_observations_survive_files_and_old_files_load(tiny_sim, tmp_path) -> None:
    from imac.errors import MapFileError

    m = IMacMap(MapConfig.robust())
    tiny_sim.integrate_into(m, batch=300)
    m.save(tmp_path / "m.npz")
    back = IMacMap.load(tmp_path / "m.npz")
    assert np.array_equal(back.event_observations(), m.event_observations())
    assert np.array_equal(back.layer("static_map"), m.layer("static_map"))
    crop = m.cropped()
    assert np.array_equal(crop.event_observations(), m.event_observations())
    with np.load(tmp_path / "m.npz") as z:
        arrays = {k: z[k] for k in z.files}
    old = {k: v for k, v in arrays.items() if k != "event_observations"}
    np.savez(tmp_path / "old.npz", **old)
    o = IMacMap.load(tmp_path / "old.npz")
    assert o.has_events and o.event_observations() is None
    o.layer("static_map")  # the stays are not known: the map still answers
    np.savez(tmp_path / "bad.npz", **{**arrays, "event_observations":
                                      arrays["event_observations"][:-1]})
    with pytest.raises(MapFileError, match="event_observations"):
        IMacMap.load(tmp_path / "bad.npz")
    np.savez(tmp_path / "bad2.npz", **{**arrays, "event_observations":
                                       arrays["event_observations"].astype(np.int64)})
    with pytest.raises(MapFileError, match="event_observations"):
        IMacMap.load(tmp_path / "bad2.npz")


# ------------------------------------------------------------------ the classes layer


def _box_map(noise: float = 0.03, away: tuple[int, int] = (500, 1000)) -> IMacMap:
    from test_structure import _box_in_front_of_a_wall

    return _box_in_front_of_a_wall(MapConfig.robust(max_range=8.0), noise, away)


def _objects_of(m: IMacMap, pallet: np.ndarray):
    from imac.objects import ObjectClass, Objects

    return Objects(pallet.astype(np.int32), np.where(pallet, ObjectClass.PALLET, 0).astype(
        np.uint8), np.zeros(m.shape, bool), [])


def test_a_cell_seen_away_is_semi_static_in_the_classes(monkeypatch) -> None:
    from imac.classes import CellClass
    from imac.layers import seen_away

    # the box's face under 5 cm of range noise, away for 300 scans near the end
    m = _box_map(0.05, (1000, 1300))
    # the seen-away rule alone: robust's structure fringe (noise_band, imac.objects.refine_noise)
    # reads a dynamic cell a few centimetres off structure as that structure's noise
    m.config = m.config.replace(noise_band=0.0)
    away = seen_away(m)
    assert away is not None and away.sum() >= 10
    # without the objects' refinement (no object found), Table I calls some of the box's
    # cells sensor noise (or static occupied); seen away, they are semi-static
    none = np.zeros(m.shape, bool)
    monkeypatch.setattr(m, "grouped_objects", lambda: _objects_of(m, none))
    cls, table = m.layer("classes"), m.layer("table_one")
    noise = away & np.isin(table, [CellClass.STATIC_OCCUPIED, CellClass.SENSOR_NOISE])
    assert noise.sum() >= 5
    assert (cls[noise] == CellClass.SEMI_STATIC).all()
    # the other cells seen away keep their class (dynamic, door-like: what people and doors
    # are too)
    assert np.array_equal(cls[away & ~noise], table[away & ~noise])
    m.config = m.config.replace(away_free=0.0)
    assert not (m.layer("classes")[noise] == CellClass.SEMI_STATIC).any()


def test_pallet_cells_that_never_stayed_occupied_keep_table_one(monkeypatch) -> None:
    from imac.classes import CellClass
    from imac.layers import _stays

    m = _box_map()
    _, held = _stays(m)
    rb, cb = m.row_col(2.52, 0.0)
    pallet = np.zeros(m.shape, bool)
    pallet[rb - 12:rb + 13, cb - 12:cb + 2] = True  # the box's face and the floor before it
    monkeypatch.setattr(m, "grouped_objects", lambda: _objects_of(m, pallet))
    floor = pallet & (held < 5) & (m.state.observations >= 100)
    stood = pallet & (held >= 5) & (m.state.observations >= 100)
    assert floor.sum() >= 50 and stood.sum() >= 10
    cls, table = m.layer("classes"), m.layer("table_one")
    assert np.array_equal(cls[floor], table[floor])
    assert (table[floor] != CellClass.SEMI_STATIC).all()
    assert (cls[stood] == CellClass.SEMI_STATIC).all()
    m.config = m.config.replace(semi_min_stay=0.0)
    assert (m.layer("classes")[floor] == CellClass.SEMI_STATIC).all()
