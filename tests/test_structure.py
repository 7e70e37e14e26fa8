"""The wall-line rule of the static map (imac.structure) against plain-Python references."""

from __future__ import annotations

import math
from collections import deque

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from imac import IMacMap, MapConfig
from imac.layers import seen_away
from imac.structure import component_extent, wall_line_occupied


def _extent_reference(cells: np.ndarray, bridge: int) -> np.ndarray:
    """Plain Python: grow by ``bridge`` (Chebyshev), flood-fill 8-connected, bbox diagonal of
    the original cells of each component."""
    h, w = cells.shape
    grown = np.zeros_like(cells)
    for r in range(h):
        for c in range(w):
            if cells[r, c]:
                grown[max(r - bridge, 0):r + bridge + 1, max(c - bridge, 0):c + bridge + 1] = True
    comp = -np.ones((h, w), int)
    n = 0
    for r in range(h):
        for c in range(w):
            if grown[r, c] and comp[r, c] < 0:
                comp[r, c] = n
                q = deque([(r, c)])
                while q:
                    a, b = q.popleft()
                    for da in (-1, 0, 1):
                        for db in (-1, 0, 1):
                            x, y = a + da, b + db
                            if 0 <= x < h and 0 <= y < w and grown[x, y] and comp[x, y] < 0:
                                comp[x, y] = n
                                q.append((x, y))
                n += 1
    out = np.zeros((h, w))
    for k in range(n):
        rr, cc = np.nonzero(cells & (comp == k))
        if rr.size:
            out[rr, cc] = math.hypot(rr.max() - rr.min() + 1, cc.max() - cc.min() + 1)
    return out


@settings(max_examples=60, deadline=None)
@given(arrays(bool, st.tuples(st.integers(1, 14), st.integers(1, 14))), st.integers(0, 2))
def test_component_extent_matches_reference(cells: np.ndarray, bridge: int) -> None:
    np.testing.assert_allclose(component_extent(cells, bridge), _extent_reference(cells, bridge))


def test_bridge_joins_gaps_up_to_twice_its_cells() -> None:
    row = np.zeros((3, 30), bool)
    row[1, 0:10] = True
    row[1, 14:24] = True  # a gap of 4 cells
    assert component_extent(row, 1)[1, 0] == math.hypot(1, 10)
    assert component_extent(row, 2)[1, 0] == math.hypot(1, 24)


def _rates(shape: tuple[int, int]) -> tuple[np.ndarray, ...]:
    """Floor everywhere: entry 1e-4, exit 1 (never occupied), 0 occupied observations."""
    le = np.full(shape, 1e-4)
    lx = np.ones(shape)
    occ = np.zeros(shape)
    return le, lx, occ


KW = dict(static_threshold=0.6, flicker_occupancy=0.6, flicker_exit=0.1, occupancy=0.55,
          exit_rate=0.01, min_occupied=5, support=0.3, bridge=0.1, length=2.0)


def test_a_flickering_wall_is_kept_and_a_flickering_pallet_is_not() -> None:
    le, lx, occ = _rates((60, 120))
    seen = np.ones(le.shape, bool)
    # a wall 4 m long (80 cells at 0.05 m) that flickers slowly: occupied 65 % of the time,
    # leaving the occupied state every 30 scans, seen occupied 60 times (Eq. 11: 0.51)
    le[10, 10:90] = 0.0619
    lx[10, 10:90] = 1 / 30
    occ[10, 10:90] = 60
    # a pallet 1.2 x 1.0 m with the same faces
    for sl in ((slice(30, 50), 40), (slice(30, 50), 63), (30, slice(40, 64)), (49, slice(40, 64))):
        le[sl], lx[sl], occ[sl] = 0.0619, 1 / 30, 60
    got = wall_line_occupied(le, lx, occ, seen, 0.05, **KW)
    assert got[10, 10:90].all()
    assert not got[30:50, 40:64].any()
    # with its line cut to 1 m pieces by 0.3 m gaps, the wall is not a line either
    cut = le.copy()
    for c in range(30, 90, 26):
        cut[10, c:c + 6] = 1e-4
    got = wall_line_occupied(cut, lx, occ, seen, 0.05, **KW)
    assert not got[10, 10:30].any()
    # Eq. 11's cells are occupied whatever their neighbourhood
    le[45, 100], lx[45, 100] = 0.5, 0.01
    assert wall_line_occupied(le, lx, occ, seen, 0.05, **KW)[45, 100]


def test_candidates_need_evidence_and_sight() -> None:
    le, lx, occ = _rates((20, 80))
    seen = np.ones(le.shape, bool)
    le[5, 5:75], lx[5, 5:75] = 0.0619, 1 / 30
    occ[5, 5:75] = 4  # seen occupied fewer than min_occupied times, not a flicker cell
    assert not wall_line_occupied(le, lx, occ, seen, 0.05, **KW).any()
    occ[5, 5:75] = 5
    assert wall_line_occupied(le, lx, occ, seen, 0.05, **KW)[5, 5:75].all()
    seen[5, 5:75] = False
    assert not wall_line_occupied(le, lx, occ, seen, 0.05, **KW).any()


def test_static_map_layer_uses_the_rule_only_when_on() -> None:
    """``static_map`` of a map built with the rule on equals the rule applied to its rates;
    ``MapConfig()`` (the rule off) stays Eq. 11 alone."""
    rng = np.random.default_rng(3)
    angles = np.linspace(-1.2, 1.2, 181)
    base = MapConfig(resolution=0.05, max_range=8.0)
    maps = {name: IMacMap(cfg) for name, cfg in (("off", base),
                                                 ("on", MapConfig.robust(resolution=0.05,
                                                                         max_range=8.0)))}
    for k in range(300):
        pose = np.array([[0.02 * rng.standard_normal(), 0.02 * rng.standard_normal(), 0.0]])
        # a wall at x = 3 m, noisy ranges
        r = (3.0 - pose[0, 0]) / np.cos(angles) + 0.03 * rng.standard_normal(angles.size)
        for m in maps.values():
            m.integrate_arrays(pose, np.array([0, angles.size]), angles, r,
                               np.array([0.0]), np.array([8.0]), np.array([float(k)]))
    for name, m in maps.items():
        le, lx = m.rates()
        seen = m.state.observations > 0
        cfg = m.config
        if name == "on":
            want = wall_line_occupied(
                le, lx, m.state.beta_exit - 1.0, seen, cfg.resolution,
                static_threshold=cfg.static_threshold, flicker_occupancy=cfg.flicker_occupancy,
                flicker_exit=cfg.flicker_exit, occupancy=cfg.wall_occupancy,
                exit_rate=cfg.wall_exit, min_occupied=cfg.wall_min_occupied,
                support=cfg.wall_support, bridge=cfg.wall_bridge, length=cfg.wall_length,
                away=seen_away(m))
        else:
            want = 0.5 * (1 + le - lx) >= cfg.static_threshold
        sm = m.layer("static_map")
        np.testing.assert_array_equal(sm == 100, want & seen)
        np.testing.assert_array_equal(sm == -1, ~seen)
    assert (maps["on"].layer("static_map") == 100).sum() > 0


def _bed_against_a_wall() -> tuple[np.ndarray, ...]:
    """A slowly flickering wall 4 m long (row 10) and a bed 0.9 x 1.0 m standing against it
    (rows 11-28, columns 40-59) whose faces flicker the same way (the wall-line candidates of
    :func:`test_a_flickering_wall_is_kept_and_a_flickering_pallet_is_not`)."""
    le, lx, occ = _rates((60, 120))
    le[10, 10:90], lx[10, 10:90], occ[10, 10:90] = 0.0619, 1 / 30, 60
    for sl in ((slice(11, 29), 40), (slice(11, 29), 59), (28, slice(40, 60))):
        le[sl], lx[sl], occ[sl] = 0.0619, 1 / 30, 60
    return le, lx, occ


def test_a_bed_seen_away_does_not_join_the_wall_line() -> None:
    le, lx, occ = _bed_against_a_wall()
    seen = np.ones(le.shape, bool)
    bed = np.zeros(le.shape, bool)
    bed[11:29, 40:60] = True
    # the wall line extends through the bed: it is kept (what the rule did before)
    got = wall_line_occupied(le, lx, occ, seen, 0.05, **KW)
    assert got[10, 10:90].all() and got[bed].sum() == 54
    # the bed's sides were seen free for a long stretch (it left), but for the cells of its
    # front face: the sides are not occupied, and the front face, whose line to the wall
    # runs only through them, is a 1 m piece: not occupied either; the wall stays
    away = np.zeros(le.shape, bool)
    away[11:28, 40] = away[11:28, 59] = True
    got = wall_line_occupied(le, lx, occ, seen, 0.05, away=away, **KW)
    assert got[10, 10:90].all()
    assert not got[bed].any()
    # cells seen away are not occupied even by Eq. 11; the wall's own cells are Eq. 11 here
    le[10, 10:90], lx[10, 10:90] = 0.5, 0.01
    away[10, 60] = True
    got = wall_line_occupied(le, lx, occ, seen, 0.05, away=away, **KW)
    assert not got[10, 60] and got[10, 10:60].all() and got[10, 61:90].all()


def test_a_compact_body_holding_a_cell_seen_away_is_not_static() -> None:
    le, lx, occ = _rates((40, 60))
    seen = np.ones(le.shape, bool)
    # a pallet 1.0 x 0.8 m in the open whose faces Eq. 11 marks, and a pillar beside it
    le[10:30, 10] = le[10:30, 25] = le[10, 10:26] = le[29, 10:26] = 0.5
    lx[le == 0.5] = 0.01
    le[5:8, 40:43], lx[5:8, 40:43] = 0.5, 0.01
    eq11 = le == 0.5
    assert np.array_equal(wall_line_occupied(le, lx, occ, seen, 0.05, **KW), eq11)
    away = np.zeros(le.shape, bool)
    away[10:30, 10] = True  # a face seen free long and occupied long (>= structure.AWAY_BODY_SHARE)
    got = wall_line_occupied(le, lx, occ, seen, 0.05, away=away, **KW)
    assert not got[10:30, 10:26].any()
    assert got[5:8, 40:43].all()  # the pillar was never seen away
    # an empty mask changes nothing
    none = np.zeros(le.shape, bool)
    assert np.array_equal(wall_line_occupied(le, lx, occ, seen, 0.05, away=none, **KW), eq11)


def _box_in_front_of_a_wall(cfg: MapConfig, noise: float = 0.03,
                            away: tuple[int, int] = (500, 1000)) -> IMacMap:
    """A laser 2.5 m from a box 1.2 m wide standing against a wall (x = 2.5 and 3 m), range
    noise ``noise`` (m), pose jitter 2 cm, 1,500 scans: the box is away in the scans
    ``away`` (the laser sees the wall behind it; by default 500 of them in the middle) and
    stands in the others."""
    rng = np.random.default_rng(5)
    angles = np.linspace(-1.2, 1.2, 241)
    m = IMacMap(cfg)
    for k in range(1500):
        pose = np.array([0.02 * rng.standard_normal(), 0.02 * rng.standard_normal(),
                         0.002 * rng.standard_normal()])
        a = angles + pose[2]
        r = (3.0 - pose[0]) / np.cos(a)
        if not away[0] <= k < away[1]:
            t = (2.5 - pose[0]) / np.cos(a)
            r = np.where(np.abs(pose[1] + t * np.sin(a)) <= 0.6, t, r)
        r = r + noise * rng.standard_normal(a.size)
        m.integrate_arrays(pose[None], np.array([0, angles.size]), angles, r, np.array([0.0]),
                           np.array([8.0]), np.array([float(k)]))
    return m


def test_a_box_that_left_and_came_back_is_not_in_the_static_map() -> None:
    on = _box_in_front_of_a_wall(MapConfig.robust(max_range=8.0))
    off = _box_in_front_of_a_wall(MapConfig.robust(max_range=8.0, away_free=0.0))
    rb, cb = on.row_col(2.52, 0.0)
    rw, cw = on.row_col(3.02, 1.5)
    box = np.s_[rb - 10:rb + 11, cb - 1:cb + 2]
    wall = np.s_[rw - 5:rw + 6, cw - 1:cw + 2]
    s_on, s_off = on.layer("static_map") == 100, off.layer("static_map") == 100
    assert s_off[box].sum() >= 3  # the box's face joined the wall line
    assert s_on[box].sum() == 0
    assert s_on[wall].sum() == s_off[wall].sum() > 10
    away = seen_away(on)
    assert away is not None and away[box].any() and not away[wall].any()
    assert seen_away(off) is None
