"""The ``surface_occupied`` layer: stationary P(occupied) with a flickering surface read as
occupied (static_map's flicker rule), with and without a time."""

from __future__ import annotations

import numpy as np

from imac import IMacMap, MapConfig, Scan

T0 = 1772409600.0  # 2026-03-02 00:00:00 UTC


def _flicker_scans(n: int = 600, seed: int = 0) -> list[Scan]:
    """One beam along +x ending in the cell at 0.5-0.6 m 70 % of the time (a face crossed free
    by 30 % of the rays) and in the cell at 0.7-0.8 m otherwise, through hours 0-5."""
    rng = np.random.default_rng(seed)
    return [Scan(time=T0 + 30.0 * k, pose=(0.05, 0.05, 0.0), angles=[0.0],
                 ranges=[0.5 if rng.random() < 0.7 else 0.7]) for k in range(n)]


def _reference(m: IMacMap, le: np.ndarray, lx: np.ndarray) -> np.ndarray:
    """Plain Python: where a cell passes the bare flicker rule 1, else le / (le + lx)."""
    cfg = m.config
    out = np.full(le.shape, np.nan)
    for (r, c), a in np.ndenumerate(le):
        if m.state.observations[r, c] == 0:
            continue
        b = lx[r, c]
        p = a / (a + b)
        flick = cfg.flicker_occupancy < 1.0 and p >= cfg.flicker_occupancy and (
            b >= cfg.flicker_exit)
        out[r, c] = 1.0 if flick else p
    return out


def test_a_flickering_face_reads_occupied_and_other_cells_their_stationary_occupancy() -> None:
    """The bare flicker rule (``wall_length = 0``): every cell it passes reads 1."""
    m = IMacMap(MapConfig.robust(resolution=0.1, wall_length=0.0))
    m.integrate_many(_flicker_scans())
    le, lx = m.rates()
    got = m.layer("surface_occupied")
    np.testing.assert_array_equal(np.isnan(got), np.isnan(_reference(m, le, lx)))
    np.testing.assert_allclose(got, _reference(m, le, lx), equal_nan=True)
    face = m.row_col(0.55, 0.05)
    far = m.row_col(0.75, 0.05)  # seen only when hit: occupied, never leaves it
    near = m.row_col(0.25, 0.05)  # always crossed free
    stat = m.layer("stationary_occupied")
    assert 0.5 < stat[face] < 0.95
    assert got[face] == 1.0
    assert got[far] == stat[far] > 0.95
    assert got[near] == stat[near] < 0.05


def test_without_the_flicker_rule_it_is_stationary_occupied() -> None:
    m = IMacMap(MapConfig(resolution=0.1))
    m.integrate_many(_flicker_scans(200))
    np.testing.assert_array_equal(m.layer("surface_occupied"), m.layer("stationary_occupied"))


def test_at_a_time_it_follows_the_bin() -> None:
    """By night (hours 0-5) the face flickers; by day (hours 8-10) the beam ends short of it
    (the cell unobserved) and at 0.35 m: the face's day bin is the whole day's, and the cell at
    0.35 m flickers by day only."""
    scans = _flicker_scans()
    rng = np.random.default_rng(1)
    scans += [Scan(time=T0 + 8 * 3600.0 + 30.0 * k, pose=(0.05, 0.05, 0.0), angles=[0.0],
                   ranges=[0.3 if rng.random() < 0.8 else 0.4]) for k in range(600)]
    m = IMacMap(MapConfig.robust(resolution=0.1, time_bins=24, wall_length=0.0))
    m.integrate_many(scans)
    night, day = T0 + 2.5 * 3600.0, T0 + 9.5 * 3600.0
    cell = m.row_col(0.35, 0.05)
    assert m.layer("surface_occupied", time=day)[cell] == 1.0
    assert m.layer("surface_occupied", time=night)[cell] < 0.2
    for t in (night, day):
        bins = m.time_bins
        assert bins is not None
        c = bins.counters_at(m.state, m.time_bin(t), m.config.time_split_p)
        ref = _reference(m, c.alpha_entry / c.beta_entry, c.alpha_exit / c.beta_exit)
        np.testing.assert_allclose(m.layer("surface_occupied", time=t), ref, equal_nan=True)


def _markov(rng: np.random.Generator, cells: int, n: int, enter: float = 0.42,
            leave: float = 0.25) -> np.ndarray:
    """``(n, cells)`` occupied states of flickering faces: P(free -> occupied) ``enter``,
    P(occupied -> free) ``leave`` per scan (by default occupied 63 % of the time, Eq. 11's
    static occupancy 0.585)."""
    out = np.zeros((n, cells), bool)
    cur = rng.random(cells) < enter / (enter + leave)
    for k in range(n):
        u = rng.random(cells)
        cur = np.where(cur, u >= leave, u < enter)
        out[k] = cur
    return out


def _wall_scans(n: int = 400, seed: int = 0) -> list[Scan]:
    """A fan of beams from the origin: a 2.5 m wall of such faces at x = 1 m (a beam ends on
    its cell when the face is there, else on a wall at x = 2 m)."""
    rng = np.random.default_rng(seed)
    ang = np.linspace(-0.9, 0.9, 61)
    seg = np.floor(np.tan(ang) / 0.1).astype(int) + 20  # the wall cell each beam meets
    hit = _markov(rng, 41, n)
    return [Scan(time=T0 + 30.0 * k, pose=(0.0, 0.0, 0.0), angles=ang,
                 ranges=np.where(hit[k][seg], 1.0, 2.0) / np.cos(ang) - 1e-3)
            for k in range(n)]


def _lone_scans(n: int = 1500, seed: int = 1) -> list[Scan]:
    """One beam ending on one such face at 0.5-0.6 m (occupied 61 % of the time, static
    occupancy 0.59: below robust's static_threshold, so only a flicker rule marks it), else at
    0.7-0.8 m."""
    hit = _markov(np.random.default_rng(seed), 1, n, 0.5, 0.32)[:, 0]
    return [Scan(time=T0 + 30.0 * k, pose=(0.05, 0.05, 0.0), angles=[0.0],
                 ranges=[0.5 if hit[k] else 0.7]) for k in range(n)]


def _flickering(m: IMacMap) -> np.ndarray:
    le, lx = m.rates()
    cfg = m.config
    with np.errstate(invalid="ignore", divide="ignore"):
        p = le / (le + lx)
    return (p >= cfg.flicker_occupancy) & (lx >= cfg.flicker_exit) & (m.state.observations > 0)


def test_under_the_wall_line_rule_a_flickering_face_of_any_length_reads_occupied() -> None:
    """With ``wall_length > 0`` (``robust``) ``static_map`` keeps only flicker on structure at
    least 2 m long, but surface_occupied ("does something stand here") reads every cell the
    bare flicker rule passes as 1: a face along a 2.5 m wall and an isolated face (one beam,
    a pallet's face) alike, while static_map still leaves the isolated one free. Before, the
    isolated face read its stationary occupancy (about 0.6): the night pallets' miss."""
    cfg = MapConfig.robust(resolution=0.1)
    assert cfg.wall_length > 0 and cfg.flicker_occupancy < 1.0
    wall = IMacMap(cfg)
    wall.integrate_many(_wall_scans())
    lone = IMacMap(cfg)
    lone.integrate_many(_lone_scans())
    for m in (wall, lone):
        got = m.layer("surface_occupied")
        stat = m.layer("stationary_occupied")
        flick = _flickering(m)
        assert flick.any()
        assert np.all(got[flick] == 1.0)
        np.testing.assert_array_equal(got[~flick], stat[~flick])
    face = wall.row_col(0.95, 0.05)
    assert _flickering(wall)[face] and wall.layer("surface_occupied")[face] == 1.0
    assert wall.layer("static_map")[face] == 100
    lone_face = lone.row_col(0.55, 0.05)
    assert _flickering(lone)[lone_face]
    assert lone.layer("static_map")[lone_face] == 0  # static_map's rule is unchanged
    assert lone.layer("stationary_occupied")[lone_face] < 0.95
    assert lone.layer("surface_occupied")[lone_face] == 1.0


def test_at_a_time_under_robust_a_short_face_reads_occupied_in_its_bin() -> None:
    """A pallet's face (one beam, short structure) flickering at night (hours 0-4, occupied
    about 65 % of the time, static occupancy below 0.6), the beam crossing it free by day,
    under ``robust`` with bins: at night surface_occupied reads 1 there while the night bins'
    static_map leaves it free; by day it reads its free stationary occupancy."""
    hit = _markov(np.random.default_rng(2), 1, 1800, 0.3, 0.16)[:, 0]
    night = [Scan(time=T0 + 10.0 * k, pose=(0.05, 0.05, 0.0), angles=[0.0],
                  ranges=[0.5 if hit[k] else 0.7]) for k in range(1800)]
    day = [Scan(time=T0 + 8 * 3600.0 + 30.0 * k, pose=(0.05, 0.05, 0.0), angles=[0.0],
                ranges=[0.7]) for k in range(600)]
    m = IMacMap(MapConfig.robust(resolution=0.1, time_bins=24))
    m.integrate_many(night + day)
    face = m.row_col(0.55, 0.05)
    for h in (1.5, 2.5, 3.5):
        t = T0 + h * 3600.0
        assert not m.layer("time_fallback", time=t)[face]
        assert m.layer("static_map", time=t)[face] == 0
        assert m.layer("stationary_occupied", time=t)[face] < 0.95
        assert m.layer("surface_occupied", time=t)[face] == 1.0
    assert m.layer("surface_occupied", time=T0 + 9.5 * 3600.0)[face] < 0.1
