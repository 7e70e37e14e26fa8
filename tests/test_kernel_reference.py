"""The compiled kernel against the plain-Python reference, bit for bit, on random scenes."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from _scenes import random_scans, static_room_scans
from imac import IMacMap, MapConfig, Scan
from imac.geometry import cell_of
from imac.kernel import trace_beam
from imac.reference import ReferenceCell, ReferenceMap, reference_beam_cells

CONFIGS = {
    "basic": dict(recency=False),
    "recency_at_limit": dict(recency=True, n_limit=6.0, eta=0.9, forgetting="at_limit"),
    "recency_every_update": dict(recency=True, n_limit=6.0, eta=0.9, forgetting="every_update"),
    "effective": dict(recency=False, effective_events=True),
    "effective_exits_only": dict(recency=False, effective_events=True,
                                 effective_exits_only=True),
    "effective_recency": dict(recency=True, n_limit=5.0, eta=0.8, effective_events=True,
                              effective_sigma=0.07),
    "effective_recency_at_limit": dict(recency=True, n_limit=5.0, eta=0.8,
                                       effective_events=True, effective_sigma=0.07,
                                       forgetting="at_limit"),
    "float64": dict(recency=True, n_limit=4.0, eta=0.95, count_dtype="float64"),
    "float64_at_limit": dict(recency=True, n_limit=4.0, eta=0.95, count_dtype="float64",
                             forgetting="at_limit"),
}


def assert_same(m: IMacMap, ref: ReferenceMap) -> None:
    st = m.state
    w = st.window
    seen = np.zeros(w.shape, bool)
    for (i, j), cell in ref.cells.items():
        r, c = j - w.j0, i - w.i0
        assert 0 <= r < w.height and 0 <= c < w.width, "observed cell outside the window"
        seen[r, c] = True
        # every per-cell array of the state, a new one included, against the reference's field
        for name, a in st.arrays().items():
            assert float(a[r, c]) == float(getattr(cell, name)), (name, i, j)
    # ... and no other cell was touched: each array still holds its never-observed value
    unseen = ReferenceCell()
    for name, a in st.arrays().items():
        assert np.all(a[~seen] == getattr(unseen, name)), name


@pytest.mark.parametrize("name", list(CONFIGS))
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_kernel_matches_reference(name: str, seed: int) -> None:
    rng = np.random.default_rng(seed)
    res = float(rng.choice([0.05, 0.1, 0.25]))
    cfg = MapConfig(resolution=res, max_range=4.0, **CONFIGS[name])
    scans = random_scans(rng, 25, 40, res=res)
    # revisit one place often so that counts reach n_limit and events happen
    scans += [Scan(time=100.0 + k, pose=(0.5, 0.5, 0.0), angles=np.linspace(-3, 3, 30),
                   ranges=np.where(np.arange(30) % (2 + k % 3) == 0, 1.0, 1.7))
              for k in range(40)]
    m = IMacMap(cfg)
    ref = ReferenceMap(cfg)
    # integrate in uneven batches: batching must not change anything
    cut = [0, 1, 7, 30, len(scans)]
    for a, b in zip(cut[:-1], cut[1:], strict=True):
        m.integrate_many(scans[a:b])
    ref.integrate_many(scans)
    assert m.n_scans == len(scans)
    assert_same(m, ref)


@pytest.mark.parametrize("forgetting", ["every_update", "at_limit"])
def test_paper_preset_matches_reference(forgetting: str) -> None:
    """MapConfig.paper() (effective events on every event, recency) equals the reference bit
    for bit, with both forgetting readings; n_limit lowered so that the limit is reached."""
    rng = np.random.default_rng(11)
    cfg = MapConfig.paper(resolution=0.1, max_range=4.0, n_limit=8.0, forgetting=forgetting)
    scans = random_scans(rng, 25, 40, res=0.1)
    scans += [Scan(time=100.0 + k, pose=(0.5, 0.5, 0.0), angles=np.linspace(-3, 3, 30),
                   ranges=np.where(np.arange(30) % (2 + k % 3) == 0, 1.0, 1.7))
              for k in range(40)]
    m = IMacMap(cfg)
    ref = ReferenceMap(cfg)
    m.integrate_many(scans[:9])
    m.integrate_many(scans[9:])
    ref.integrate_many(scans)
    assert_same(m, ref)


def test_traversal_matches_reference_on_awkward_segments() -> None:
    rng = np.random.default_rng(5)
    res = 0.1
    buf = np.empty(4096, np.int64)
    segments = [
        (0.0, 0.0, 1.0, 0.0),    # along a grid line
        (0.0, 0.0, 0.0, -1.0),
        (0.0, 0.0, 0.5, 0.5),    # through cell corners
        (0.05, 0.05, -0.55, 0.65),
        (0.3, 0.3, 0.3, 0.3),    # zero length
        (0.31, 0.22, 0.34, 0.28),  # inside one cell
        (-0.1, -0.1, 0.7, -0.1),
        (0.0, 0.0, 0.35, -0.1),  # from a corner, leaving its row at once (a clamp)
        (0.0, 0.0, -0.1, -0.35),
        (0.2, 0.3, 0.55, 0.2),
    ]
    segments += [tuple(rng.uniform(-2, 2, 4)) for _ in range(300)]
    for x0, y0, x1, y1 in segments:
        want = reference_beam_cells(x0, y0, x1, y1, res)
        i0, j0 = -100, -100
        n = trace_beam(x0, y0, x1, y1, res, i0, j0, 200, buf, 0)
        got = [(int(v % 200) + i0, int(v // 200) + j0) for v in buf[:n]]
        assert got == want
        # 4-connected, from the sensor's cell to the endpoint's cell
        ci, cj = cell_of(x0, y0, res)
        ei, ej = cell_of(x1, y1, res)
        assert got[0] == (ci, cj) and got[-1] == (ei, ej)
        assert all(abs(a[0] - b[0]) + abs(a[1] - b[1]) == 1 for a, b in zip(got, got[1:]))
        assert len(got) == abs(ei - ci) + abs(ej - cj) + 1


def _union_of_traces(x0, y0, ends, res, i0, j0, width):
    buf = np.empty(1 << 16, np.int64)
    want: set[int] = set()
    steps = 0
    for x1, y1 in ends:
        n = trace_beam(x0, y0, x1, y1, res, i0, j0, width, buf, 0)
        want.update(buf[:n].tolist())
        steps += n
    return want, steps


def _intervals(x0, y0, ends, res, i0, j0, width, height):
    from imac.kernel import _EMPTY_HI, _EMPTY_LO, _scan_intervals

    ex = np.array([e[0] for e in ends], float) / res  # lattice units, as prepare_beams
    ey = np.array([e[1] for e in ends], float) / res
    live = np.arange(len(ends), dtype=np.int64)
    lo_r = np.full(height, _EMPTY_LO, np.int64)
    hi_r = np.full(height, _EMPTY_HI, np.int64)
    lo_c = np.full(width, _EMPTY_LO, np.int64)
    hi_c = np.full(width, _EMPTY_HI, np.int64)
    cap = sum(len(reference_beam_cells(x0, y0, x1, y1, res)) for x1, y1 in ends) + 1
    ivb = np.empty(cap, np.int64)
    ivn = np.empty(cap, np.int64)
    scratch = (np.empty(len(ends), np.int64), np.empty(len(ends)), np.empty(len(ends), np.int64))
    nr, nc = _scan_intervals(x0, y0, live, len(ends), ex, ey, res, i0, j0, width, lo_r, hi_r,
                             lo_c, hi_c, ivb, ivn, *scratch)
    # the line states are left empty for the next scan
    for arr, v in ((lo_r, _EMPTY_LO), (hi_r, _EMPTY_HI), (lo_c, _EMPTY_LO), (hi_c, _EMPTY_HI)):
        assert np.all(arr == v)
    cells: list[int] = []
    for q in range(nr):
        assert ivn[q] >= 1
        row = ivb[q] // width
        cells += list(range(ivb[q], ivb[q] + ivn[q]))
        assert (ivb[q] + ivn[q] - 1) // width == row  # a row interval stays in its row
    for q in range(cap - nc, cap):
        assert ivn[q] >= 1
        cells += [int(ivb[q] + t * width) for t in range(ivn[q])]
    return cells, nr + nc


def _scene(rng, trial):
    """A sensor and a fan of beams: sorted like a scanner's, shuffled, through lattice
    corners, along grid lines, zero-length and repeated; long beams, nearly parallel ones,
    equal slopes of different lengths, a sensor on a lattice line, near-axis beams."""
    x0, y0 = (0.0, 0.0) if trial % 3 == 0 else tuple(rng.uniform(-2, 2, 2))
    if trial % 11 == 5:  # on a row line: beams going down start on a boundary (t0 = 0)
        y0 = 0.3
    nb_ = int(rng.integers(1, 60))
    ang = np.sort(rng.uniform(-math.pi, math.pi, nb_))
    r = rng.uniform(0, 2.5, nb_)
    if trial % 6 == 4:  # a dense narrow fan of long beams (the bracket rule at work)
        ang = np.sort(float(rng.uniform(-math.pi, math.pi)) + rng.uniform(0, 1e-3, nb_))
        r = rng.uniform(5.0, 9.5, nb_)
    if trial % 13 == 7:  # equal slopes, different lengths; near-axis beams
        ang = np.repeat(ang, 3)[:nb_]
        ang[::4] = float(rng.choice([0.0, math.pi / 2, -math.pi])) + 1e-9
        r = rng.uniform(0, 9.5, nb_)
    ends = [(x0 + float(rr * math.cos(a)), y0 + float(rr * math.sin(a)))
            for a, rr in zip(ang, r, strict=True)]
    if trial % 4 == 1:
        rng.shuffle(ends)
    if trial % 5 == 2:  # through lattice corners and along grid lines
        ends += [(x0 + float(rng.integers(-9, 10)) / 10, y0 + float(rng.integers(-9, 10)) / 10)
                 for _ in range(5)]
        ends += [(x0, y0), (x0 + 1.0, y0), (x0, y0 - 1.3)]
    if trial % 7 == 3:
        ends += ends[:3]
    return x0, y0, ends


def test_scan_intervals_cover_exactly_the_traced_cells() -> None:
    """The union of a scan's runs (what the integrator observes) is exactly the union of the
    cells trace_beam lists for its beams; each interval stays in its line, and there are at
    most as many intervals as cells."""
    rng = np.random.default_rng(21)
    res, i0, j0, width, height = 0.1, -150, -150, 300, 300
    for trial in range(600):
        x0, y0, ends = _scene(rng, trial)
        want, steps = _union_of_traces(x0, y0, ends, res, i0, j0, width)
        cells, n_iv = _intervals(x0, y0, ends, res, i0, j0, width, height)
        assert set(cells) == want
        assert n_iv <= steps


_coord = st.one_of(st.floats(-3.0, 3.0, allow_nan=False, allow_infinity=False),
                   st.integers(-30, 30).map(lambda v: v / 10.0))  # on lattice lines / corners


@settings(max_examples=300, deadline=None)
@given(x0=_coord, y0=_coord, ends=st.lists(st.tuples(_coord, _coord), min_size=1, max_size=40),
       order=st.sampled_from(["sorted", "given", "reversed"]))
def test_union_of_runs_is_the_union_of_traces(x0, y0, ends, order) -> None:
    """Whatever the beams (any order, repeated, zero length, through corners, along lines),
    the intervals of a scan hold exactly the cells its beams' traces list."""
    if order != "given":
        ends = sorted(ends, key=lambda e: math.atan2(e[1] - y0, e[0] - x0),
                      reverse=order == "reversed")
    res, i0, j0, width, height = 0.1, -70, -70, 140, 140
    want, steps = _union_of_traces(x0, y0, ends, res, i0, j0, width)
    cells, n_iv = _intervals(x0, y0, ends, res, i0, j0, width, height)
    assert set(cells) == want
    assert n_iv <= steps


def test_many_beams_out_of_order_on_a_small_window_grow_the_buffers() -> None:
    """Runs arriving out of order each end an interval, so a scan can have more intervals
    than the window has cells: the kernel grows its buffers instead of writing past them."""
    cfg = MapConfig(resolution=0.05, max_range=2.0)
    ang = np.random.default_rng(3).uniform(-math.pi, math.pi, 4000)  # not sorted
    scans = [Scan(time=float(k), pose=(0.01, 0.02, 0.0), angles=ang,
                  ranges=np.full(4000, 1.0 + 0.3 * k)) for k in range(2)]
    m = IMacMap(cfg)
    ref = ReferenceMap(cfg)
    m.integrate_many(scans)
    ref.integrate_many(scans)
    assert_same(m, ref)
    assert m.state.window.n_cells < 4000 * 20  # more runs than cells


def test_covered_lines_are_covered() -> None:
    """_covered_lines against brute force: for random triples of beams of one frame (the
    middle slope between the others, nearly parallel ones included), every line it skips
    holds the middle beam's run within the union of the outer two; and it skips often."""
    from imac.kernel import _beam_frame, _covered_lines

    rng = np.random.default_rng(12)
    skipped = 0
    for trial in range(3000):
        u0, v0 = rng.uniform(-50, 50, 2)
        if trial % 5 == 0:
            v0 = float(round(v0))  # on a lattice line
        if trial % 7 == 0:
            u0, v0 = u0 + 1e6, v0 - 1e6  # far from the origin
        base = rng.uniform(-math.pi, math.pi)
        spread = 10 ** rng.uniform(-7, -1)
        th = np.sort(base + rng.uniform(0, spread, 3))
        lengths = rng.uniform(1, 300, 3)
        frames, cells = [], []
        for t, r in zip(th, lengths, strict=True):
            u1, v1 = u0 + r * math.cos(t), v0 + r * math.sin(t)
            frames.append(_beam_frame.py_func(u0, v0, u1, v1, 0, 0))
            cells.append(reference_beam_cells(u0, v0, u1, v1, 1.0))
        key = [(f[0], f[5], f[10]) for f in frames]  # orientation, sq, fs
        if len(set(key)) != 1 or any(f[14] or f[4] == 0 for f in frames):
            continue
        nq = [f[4] for f in frames]
        k = [f[9] for f in frames]
        sq, t0, pz = frames[1][5], frames[1][6] - frames[1][7], frames[1][8]
        skip = _covered_lines.py_func(k[0], k[1], k[2], sq, nq[1], nq[0], nq[2], t0, pz)
        if skip == 0:
            continue
        skipped += skip > 1
        ax = 1 if frames[1][0] else 0  # the lines: rows of an x-major beam, else columns
        q0 = cells[1][0][ax]
        for m in range(skip):
            q = q0 + m * sq
            mid = {c for c in cells[1] if c[ax] == q}
            outer = {c for c in cells[0] + cells[2] if c[ax] == q}
            assert mid <= outer, (trial, m, skip)
    assert skipped > 500


def test_dense_fans_list_most_cells_once() -> None:
    """A scanner-like fan (sorted, dense) repeats half of its steps; the union lists almost
    every cell once."""
    res, i0, j0, width, height = 0.05, -400, -400, 800, 800
    ang = np.linspace(-2.35, 2.35, 541)
    ends = [(0.013 + 3.0 * math.cos(a), 0.021 + 3.0 * math.sin(a)) for a in ang]
    want, steps = _union_of_traces(0.013, 0.021, ends, res, i0, j0, width)
    cells, _ = _intervals(0.013, 0.021, ends, res, i0, j0, width, height)
    assert set(cells) == want
    assert steps > 1.5 * len(want)
    assert len(cells) < 1.05 * len(want)


def test_ceiling_walk_touches_what_traces_list() -> None:
    from imac.kernel import _touch_beam

    rng = np.random.default_rng(8)
    res, i0, j0, width = 0.1, -150, -150, 300
    for trial in range(200):
        x0, y0, ends = _scene(rng, trial)
        tb = np.zeros(width * width, np.uint8)
        total = sum(_touch_beam(x0, y0, x1 / res, y1 / res, res, i0, j0, width, tb)
                    for x1, y1 in ends)
        want, steps = _union_of_traces(x0, y0, ends, res, i0, j0, width)
        assert total == steps
        assert set(np.flatnonzero(tb).tolist()) == want


def test_traversal_does_not_depend_on_the_window() -> None:
    """Crossings are computed in absolute lattice coordinates: moving the window's origin
    moves the flat indices, never the cells."""
    rng = np.random.default_rng(4)
    buf = np.empty(4096, np.int64)
    for _ in range(500):
        x0, y0, x1, y1 = rng.uniform(-3, 3, 4)
        res = float(rng.choice([0.05, 0.1, 0.3]))
        cells = None
        for i0, j0 in ((-200, -200), (-1000, -333), (-257, -1999)):
            width = 4000
            n = trace_beam(x0, y0, x1, y1, res, i0, j0, width, buf, 0)
            got = [(int(v % width) + i0, int(v // width) + j0) for v in buf[:n]]
            assert cells is None or got == cells
            cells = got
        assert cells == reference_beam_cells(x0, y0, x1, y1, res)


def test_corner_ties_hold_where_accumulation_rounded_them_away() -> None:
    """A segment ending exactly on a cell corner (binary-exact coordinates): the y step comes
    first. Accumulating 1/7 step by step (the earlier walk) rounded this tie to an x step."""
    res = 0.5
    cells = reference_beam_cells(-2.0, -0.75, 1.5, 0.5, res)
    assert cells[-3:] == [(2, 0), (2, 1), (3, 1)]
    buf = np.empty(64, np.int64)
    n = trace_beam(-2.0, -0.75, 1.5, 0.5, res, -10, -10, 30, buf, 0)
    assert [(int(c) % 30 - 10, int(c) // 30 - 10) for c in buf[:n]] == cells

def test_traversal_visits_cells_the_segment_crosses() -> None:
    # every cell listed must intersect the segment (checked by dense sampling of the segment)
    rng = np.random.default_rng(9)
    res = 0.1
    for _ in range(200):
        x0, y0, x1, y1 = rng.uniform(-1, 1, 4)
        cells = set(reference_beam_cells(x0, y0, x1, y1, res))
        t = np.linspace(0, 1, 20001)
        i, j = cell_of(x0 + t * (x1 - x0), y0 + t * (y1 - y0), res)
        sampled = set(zip(i.tolist(), j.tolist(), strict=True))
        assert sampled <= cells
        assert len(cells - sampled) <= 1  # only a corner-touching cell may be missed by sampling


def test_beam_rules() -> None:
    cfg = MapConfig(resolution=0.1, max_range=2.0, recency=False)
    m = IMacMap(cfg)
    m.integrate(Scan(time=0.0, pose=(0.05, 0.05, 0.0),
                     angles=[0.0, math.pi / 2, math.pi, -math.pi / 2, 0.3],
                     ranges=[1.0, np.inf, 5.0, np.nan, -1.0], range_min=0.0))
    obs = m.layer("observations")
    last = m.layer("last_state")
    r0, c0 = m.row_col(0.05, 0.05)
    # hit: 10 free cells then the occupied endpoint cell
    assert list(last[r0, c0:c0 + 11]) == [0] * 10 + [1]
    assert last[r0, c0 + 11] == -1
    # +inf: free out to max_range, the last cell included, no occupied cell
    assert list(last[r0:r0 + 21, c0]) == [0] * 21
    assert last[r0 + 21, c0] == -1
    # beyond max_range: likewise, towards -x
    assert list(last[r0, c0 - 20:c0 + 1]) == [0] * 21
    # NaN and negative: dropped
    assert last[r0 - 1, c0] == -1
    assert obs.sum() == 11 + 20 + 20  # the sensor cell is shared by all three beams
    assert np.all(obs <= 1)


def test_occupied_wins_within_a_scan_and_one_observation_per_scan() -> None:
    cfg = MapConfig(resolution=0.1, max_range=5.0, recency=False)
    m = IMacMap(cfg)
    # beam 0 ends in cell x=[1.0,1.1); beam 1 passes through it
    m.integrate(Scan(time=0.0, pose=(0.05, 0.05, 0.0), angles=[0.0, 0.0], ranges=[1.0, 2.0]))
    r, c = m.row_col(1.05, 0.05)
    assert m.layer("last_state")[r, c] == 1
    assert m.layer("observations")[r, c] == 1


def test_range_min_and_zero_length() -> None:
    cfg = MapConfig(resolution=0.1, max_range=5.0)
    m = IMacMap(cfg)
    m.integrate(Scan(time=0.0, pose=(0.05, 0.05, 0.0), angles=[0.0, 1.0], ranges=[0.03, 0.0],
                     range_min=0.02))
    r, c = m.row_col(0.05, 0.05)
    assert m.layer("last_state")[r, c] == 1  # the endpoint lies in the sensor's own cell
    assert m.layer("observations").sum() == 1


def test_growth_never_moves_a_cell() -> None:
    rng = np.random.default_rng(3)
    scans = random_scans(rng, 40, 20, res=0.1)
    m1 = IMacMap(MapConfig(resolution=0.1, max_range=4.0))
    m1.integrate_many(scans)
    m2 = IMacMap(MapConfig(resolution=0.1, max_range=4.0))
    for s in scans:
        m2.integrate(s)
    # compare on the lattice, whatever the windows
    for m in (m1, m2):
        m.crop = m.cropped(margin=0)
    a, b = m1.crop, m2.crop
    assert a.origin_cell == b.origin_cell and a.shape == b.shape
    for name in ("alpha_entry", "beta_entry", "alpha_exit", "beta_exit", "observations"):
        np.testing.assert_array_equal(a.layer(name), b.layer(name))


@pytest.mark.parametrize("name", ["basic", "recency_long", "recency_every_update_long",
                                  "float64_long", "effective_exits_only"])
def test_deferred_free_observations_match_reference(name: str) -> None:
    """Long runs of free observations in one call (the kernel defers them, up to 126 at a time,
    and flushes before events, at the limit and at the end) give the reference's counters."""
    long = {
        "basic": dict(recency=False),
        "recency_long": dict(recency=True, n_limit=60.0, eta=0.9, forgetting="at_limit"),
        "recency_every_update_long": dict(recency=True, n_limit=60.0, eta=0.9,
                                          forgetting="every_update"),
        "float64_long": dict(recency=True, n_limit=150.0, eta=0.97, count_dtype="float64"),
        "effective_exits_only": dict(recency=True, n_limit=90.0, effective_events=True),
    }
    cfg = MapConfig(resolution=0.1, max_range=6.0, **long[name])
    # a room with a door open a quarter of the time: inner cells are seen free 400 times in a
    # row, door cells alternate after 50-150 scans (their entry pair is forgotten while closed,
    # so its beta is no longer an integer when the free run starts)
    scans = static_room_scans(400, res=0.1, n_beams=120, door=True, seed=3)
    m = IMacMap(cfg)
    ref = ReferenceMap(cfg)
    m.integrate_many(scans[:3])
    m.integrate_many(scans[3:])
    ref.integrate_many(scans)
    assert_same(m, ref)
    assert int(m.state.observations.max()) >= 390
    assert set(np.unique(m.state.last_state)) <= {-1, 0, 1}


def test_deferral_table_is_the_rule() -> None:
    """kernel._DEFERRED (a table over the byte of last_state) against the rule it encodes:
    free (0) -> 2, 2..125 pending -> one more, anything else (unknown -1, occupied 1, a full
    run 126) not deferred (0); the table of calls that do not defer defers nothing."""
    from imac.kernel import _DEFERRED, _NOT_DEFERRED

    def rule(s: int) -> int:
        return 2 if s == 0 else (s + 1 if 2 <= s < 126 else 0)

    for s in range(-128, 128):
        assert int(_DEFERRED[np.uint8(np.int8(s))]) == rule(s), s
        assert int(_NOT_DEFERRED[np.uint8(np.int8(s))]) == 0


def test_exact_corner_ties_step_in_y_first() -> None:
    """At an exact corner the y step comes first, as in Amanatides and Woo's pseudo-code and
    OctoMap's computeRayKeys (``if tMax[0] < tMax[1]: x else: y``)."""
    res = 0.5  # binary-exact coordinates: every crossing is an exact tie
    want = [(0, 0), (0, 1), (1, 1), (1, 2), (2, 2)]
    assert reference_beam_cells(0.25, 0.25, 1.25, 1.25, res) == want
    buf = np.empty(16, np.int64)
    n = trace_beam(0.25, 0.25, 1.25, 1.25, res, 0, 0, 10, buf, 0)
    assert [(int(c) % 10, int(c) // 10) for c in buf[:n]] == want
    # and the other diagonal directions
    assert reference_beam_cells(1.25, 1.25, 0.25, 0.25, res) == [(2, 2), (2, 1), (1, 1),
                                                                  (1, 0), (0, 0)]
    assert reference_beam_cells(0.25, 1.25, 1.25, 0.25, res) == [(0, 2), (0, 1), (1, 1),
                                                                  (1, 0), (2, 0)]


def test_replay_of_many_cells_in_chunks_matches_reference() -> None:
    """Deferred runs that have no closed form (forgetting on every update) are replayed many
    cells at a time; a robot driving on leaves more such cells pending at the end of the call
    than one scan observes, so the final replay runs in several chunks."""
    cfg = MapConfig(resolution=0.1, max_range=3.0, recency=True, n_limit=40.0, eta=0.9,
                    forgetting="every_update")
    angles = np.linspace(-math.pi, math.pi, 90, endpoint=False)
    rng = np.random.default_rng(5)
    scans = []
    for k in range(300):  # driving along x, back and forth, walls 1.2 m to the sides
        x = 0.05 * (k % 150) if k < 150 else 0.05 * (300 - k)
        y = 0.013 * (k % 7)
        s = np.sin(angles)
        with np.errstate(divide="ignore"):
            r = np.where(s > 0, (1.2 - y) / s, np.where(s < 0, (-1.2 - y) / s, np.inf))
        r = np.where(rng.random(angles.size) < 0.05, np.nan, r)
        scans.append(Scan(time=float(k), pose=(x, y, 0.0), angles=angles, ranges=r))
    m = IMacMap(cfg)
    ref = ReferenceMap(cfg)
    m.integrate_many(scans)
    ref.integrate_many(scans)
    pending_cells = int(np.count_nonzero(m.state.observations))
    assert pending_cells > m._touched.size  # the final replay needed more than one chunk
    assert_same(m, ref)
    assert not m._mark.any()  # the scratch marks are all cleared between calls


@settings(max_examples=12, deadline=None)
@given(st.floats(1.0, 60.0), st.floats(0.01, 1.0), st.sampled_from(["at_limit", "every_update"]),
       st.sampled_from(["float32", "float64"]), st.booleans(), st.integers(0, 2**16))
def test_deferral_and_replay_match_reference_for_any_recency(
        n_limit: float, eta: float, forgetting: str, dtype: str, effective: bool,
        seed: int) -> None:
    # a room with a door, in one call (deferred runs, replays at the limit, events between)
    cfg = MapConfig(resolution=0.1, max_range=6.0, recency=True, n_limit=n_limit, eta=eta,
                    forgetting=forgetting, count_dtype=dtype, effective_events=effective)
    scans = static_room_scans(160, res=0.1, n_beams=48, door=True, seed=seed)
    m = IMacMap(cfg)
    ref = ReferenceMap(cfg)
    m.integrate_many(scans)
    ref.integrate_many(scans)
    assert_same(m, ref)
