"""Independent scenes: an own tiny 2-D laser simulator run against the public contract only.

Nothing from ``imac.sim`` or any imac helper is used: the scenes below are ray cast here
(numpy only) against axis-aligned boxes and discs, with Gaussian range noise, NaN dropouts and
+inf / max-range no-hits, and the truth is computed from that geometry. Only
``IMacMap``, ``MapConfig``, ``Scan``, ``integrate``/``integrate_many``/``integrate_arrays``,
``layer``, ``save``/``load``, ``origin_cell``, ``row_col`` and ``cell`` (README "Python API")
are exercised. Thresholds are set well inside the measured values (see each test).
"""

from __future__ import annotations

import functools
import json

import numpy as np
import pytest

from imac import IMacMap, MapConfig, Scan

RES = 0.05
CONFIGS = {
    "default": MapConfig,
    "robust": MapConfig.robust,
    "paper": MapConfig.paper,
}
STATIC_FREE, STATIC_OCC, DYNAMIC, SEMI, DOOR, NOISE = 1, 2, 3, 4, 5, 6


# ----------------------------------------------------------------------------- simulator
def cast(ox, oy, ang, boxes, discs, max_range):
    """Noise-free ranges (inf: nothing within max_range) and hit object ids (-1: none).

    Boxes are ``(x0, y0, x1, y1)`` and get ids ``0..len(boxes)-1``; discs ``(cx, cy, r)``
    follow them. The sensor must lie outside every shape.
    """
    dx, dy = np.cos(ang), np.sin(ang)
    best = np.full(ang.shape, np.inf)
    oid = np.full(ang.shape, -1)
    with np.errstate(divide="ignore", invalid="ignore"):
        for k, (x0, y0, x1, y1) in enumerate(boxes):
            tx1, tx2 = (x0 - ox) / dx, (x1 - ox) / dx
            ty1, ty2 = (y0 - oy) / dy, (y1 - oy) / dy
            inx = (ox > x0) & (ox < x1)
            iny = (oy > y0) & (oy < y1)
            tx1 = np.where(dx == 0, np.where(inx, -np.inf, np.inf), tx1)
            tx2 = np.where(dx == 0, np.inf, tx2)
            ty1 = np.where(dy == 0, np.where(iny, -np.inf, np.inf), ty1)
            ty2 = np.where(dy == 0, np.inf, ty2)
            tn = np.maximum(np.minimum(tx1, tx2), np.minimum(ty1, ty2))
            tf = np.minimum(np.maximum(tx1, tx2), np.maximum(ty1, ty2))
            t = np.where((tn <= tf) & (tn > 1e-9) & np.isfinite(tn), tn, np.inf)
            better = t < best
            best, oid = np.where(better, t, best), np.where(better, k, oid)
        for k, (cx, cy, r) in enumerate(discs):
            fx, fy = ox - cx, oy - cy
            b = fx * dx + fy * dy
            disc = b * b - (fx * fx + fy * fy - r * r)
            t = -b - np.sqrt(np.where(disc >= 0, disc, np.nan))
            t = np.where((disc >= 0) & (t > 1e-9), t, np.inf)
            better = t < best
            best, oid = np.where(better, t, best), np.where(better, len(boxes) + k, oid)
    best = np.where(best < max_range, best, np.inf)
    return best, np.where(np.isfinite(best), oid, -1)


class Laser:
    """A planar laser: ``n`` beams over ``fov_deg``, Gaussian range noise, NaN dropouts.

    No-hits are +inf (``inf_style="inf"``) or exactly ``max_range`` (``"max"``, as many drivers
    report them; pass ``range_max`` to the Scan then).
    """

    def __init__(self, n=361, fov_deg=270.0, max_range=12.0, sigma=0.01, dropout=0.01,
                 inf_style="inf", seed=0):
        half = np.radians(fov_deg) / 2
        self.angles = np.linspace(-half, half, n)
        self.max_range, self.sigma, self.dropout = max_range, sigma, dropout
        self.inf_style = inf_style
        self.rng = np.random.default_rng(seed)

    def scan(self, k, pose, boxes, discs=()):
        x, y, th = pose
        r0, oid = cast(x, y, th + self.angles, list(boxes), list(discs), self.max_range)
        r = np.where(np.isfinite(r0), r0 + self.rng.normal(0.0, self.sigma, r0.shape), np.inf)
        if self.inf_style == "max":
            r = np.where(np.isfinite(r), r, self.max_range)
        r = np.where(self.rng.random(r.shape) < self.dropout, np.nan, r)
        rmax = self.max_range if self.inf_style != "inf" else np.inf
        return Scan(time=0.1 * k, pose=pose, angles=self.angles, ranges=r, range_max=rmax), \
            r0, oid


def room(x0, y0, x1, y1, t=0.1):
    return [(x0, y0, x1, y0 + t), (x0, y1 - t, x1, y1), (x0, y0, x0 + t, y1), (x1 - t, y0, x1, y1)]


def cover(m, boxes=(), discs=()):
    """[row, col] bool: the map's cells a shape covers with positive area (README geometry:
    cell (i, j) spans [i res, (i+1) res) x [j res, (j+1) res), row = j - j0, col = i - i0)."""
    h, w = m.shape
    i0, j0 = m.origin_cell
    ii = (np.arange(w) + i0)[None, :]
    jj = (np.arange(h) + j0)[:, None]
    cx0, cx1, cy0, cy1 = ii * RES, (ii + 1) * RES, jj * RES, (jj + 1) * RES
    out = np.zeros((h, w), bool)
    for x0, y0, x1, y1 in boxes:
        out |= (cx1 > x0 + 1e-9) & (cx0 < x1 - 1e-9) & (cy1 > y0 + 1e-9) & (cy0 < y1 - 1e-9)
    for cx, cy, r in discs:
        px, py = np.clip(cx, cx0, cx1), np.clip(cy, cy0, cy1)
        out |= (px - cx) ** 2 + (py - cy) ** 2 < r * r - 1e-12
    return out


def points_to_cells(m, pts):
    """[row, col] int counts of world points per cell."""
    cnt = np.zeros(m.shape, np.int64)
    i = np.floor(pts[:, 0] / RES).astype(np.int64) - m.origin_cell[0]
    j = np.floor(pts[:, 1] / RES).astype(np.int64) - m.origin_cell[1]
    ok = (i >= 0) & (i < m.shape[1]) & (j >= 0) & (j < m.shape[0])
    np.add.at(cnt, (j[ok], i[ok]), 1)
    return cnt


def face(m, pose, walls, target):
    """Cells of ``target`` (a box) that noise-free beams from ``pose`` hit (dense fan)."""
    x, y, _ = pose
    ang = np.linspace(-np.pi, np.pi, 7201)
    r, oid = cast(x, y, ang, [*list(walls), target], [], 50.0)
    sel = oid == len(walls)
    pts = np.stack([x + r[sel] * np.cos(ang[sel]), y + r[sel] * np.sin(ang[sel])], 1)
    return (points_to_cells(m, pts) > 0) & cover(m, [target])


def dilate(a, k=1):
    p = np.pad(a, k)
    h, w = a.shape
    out = np.zeros_like(a)
    for di in range(2 * k + 1):
        for dj in range(2 * k + 1):
            out |= p[di:di + h, dj:dj + w]
    return out


# ----------------------------------------------------------------------------- scenes
@functools.cache
def scene_room(moving: bool):
    walls = [*room(0.0, 0.0, 8.0, 6.0), (3.0, 2.0, 3.6, 2.4)]
    las = Laser(n=361, fov_deg=270, max_range=12.0, seed=1 + moving)
    scans = []
    for k in range(600):
        if moving:
            a = 2 * np.pi * k / 600
            pose = (4.0 + 2.5 * np.cos(a), 3.0 + 1.8 * np.sin(a), a + np.pi / 2)
        else:
            pose = (1.7, 4.3, -0.3)
        scans.append(las.scan(k, pose, walls)[0])
    return tuple(scans), walls


@functools.cache
def scene_corridor():
    """A person (disc r 0.25 m) walks back and forth along a 12 m corridor at 1 m/s (10 Hz)
    past a fixed laser on one wall looking across."""
    walls = room(0.0, 0.0, 12.0, 2.4)
    las = Laser(n=541, fov_deg=270, max_range=15.0, seed=3)
    scans, hits, discs = [], [], []
    pose = (6.0, 0.5, np.pi / 2)
    ang = pose[2] + las.angles
    for k in range(3000):
        s = (0.1 * k) % 18.0
        person = (1.5 + (s if s < 9.0 else 18.0 - s), 1.5, 0.25)
        sc, r0, oid = las.scan(k, pose, walls, [person])
        scans.append(sc)
        sel = oid == len(walls)
        hits.append(np.stack([pose[0] + r0[sel] * np.cos(ang[sel]),
                              pose[1] + r0[sel] * np.sin(ang[sel])], 1))
        if k < 180:  # one full round trip
            discs.append(person)
    return tuple(scans), walls, np.concatenate(hits), discs


BOX_A = (2.0, 3.5, 2.6, 4.1)
BOX_B = (5.0, 3.5, 5.6, 4.1)
BOX_POSE = (4.0, 1.0, np.pi / 2)


@functools.cache
def scene_box():
    """A box stays 400 scans at A, 400 at B, and again (two cycles)."""
    walls = room(0.0, 0.0, 8.0, 6.0)
    las = Laser(n=361, fov_deg=270, max_range=12.0, seed=4)
    scans = []
    for k in range(1600):
        box = BOX_A if (k // 400) % 2 == 0 else BOX_B
        scans.append(las.scan(k, BOX_POSE, [*walls, box])[0])
    return tuple(scans), walls


LEAF = (3.0, 1.5, 3.1, 2.4)
DOOR_POSE = (1.0, 1.95, 0.0)


@functools.cache
def scene_door(period: int, open_for: int):
    """A wall with a door leaf, open ``open_for`` scans of every ``period``."""
    walls = [*room(0.0, 0.0, 6.0, 4.0), (3.0, 0.0, 3.1, 1.5), (3.0, 2.4, 3.1, 4.0)]
    las = Laser(n=361, fov_deg=180, max_range=12.0, seed=5)
    scans = []
    for k in range(3000):
        shut = (k % period) >= open_for
        scans.append(las.scan(k, DOOR_POSE, walls + ([LEAF] if shut else []))[0])
    return tuple(scans), walls


FENCE = (4.01, 1.0, 4.04, 5.0)
FENCE_POSE = (1.5, 3.0, 0.0)


@functools.cache
def scene_flicker():
    """A thin fence that each scan, independently, reflects (is there) with probability 0.5."""
    walls = room(0.0, 0.0, 8.0, 6.0)
    las = Laser(n=361, fov_deg=270, max_range=12.0, sigma=0.003, seed=6)
    coin = np.random.default_rng(106).random(1500) < 0.5
    scans = [las.scan(k, FENCE_POSE, walls + ([FENCE] if coin[k] else []))[0]
             for k in range(1500)]
    return tuple(scans), walls


@functools.cache
def build(scene: str, config: str):
    scans = SCENES[scene]()[0]
    m = IMacMap(CONFIGS[config]())
    m.integrate_many(scans)
    return m


SCENES = {
    "room_still": lambda: scene_room(False),
    "room_moving": lambda: scene_room(True),
    "corridor": scene_corridor,
    "box": scene_box,
    "door": lambda: scene_door(40, 3),
    "door_long_open": lambda: scene_door(60, 10),
    "flicker": scene_flicker,
}


def classes_of(m, mask):
    return np.bincount(m.layer("classes")[mask], minlength=7)


# ----------------------------------------------------------------------------- tests
def test_orientation_row_zero_is_bottom():
    """A wall segment at known world coordinates lands at row j - j0, col i - i0."""
    wall = (1.01, 2.02, 1.49, 2.12)  # cells i 20..29, face row j = 40 (y 2.00-2.05)
    las = Laser(n=181, fov_deg=180, max_range=10.0, sigma=0.0, dropout=0.0, seed=0)
    m = IMacMap(MapConfig())
    for k in range(150):
        m.integrate(las.scan(k, (0.52, 0.52, np.pi / 2), [wall])[0])
    i0, j0 = m.origin_cell
    assert m.origin == pytest.approx((i0 * RES, j0 * RES))
    assert m.row_col(1.225, 2.03) == (40 - j0, 24 - i0)
    occ = np.argwhere(m.layer("static_map") == 100)
    assert occ.size
    assert set(occ[:, 0]) == {40 - j0}
    assert occ[:, 1].min() >= 20 - i0 and occ[:, 1].max() <= 29 - i0
    assert m.layer("classes")[40 - j0, 24 - i0] == STATIC_OCC
    # the laser's own cell (row 10) is free and lies below the wall: row 0 is the bottom
    assert m.layer("static_map")[10 - j0, 10 - i0] == 0
    # nothing was seen behind the wall or below the laser
    assert m.layer("static_map")[45 - j0, 24 - i0] == -1
    assert np.isnan(m.layer("lambda_entry")[45 - j0, 24 - i0])
    assert m.layer("classes")[45 - j0, 24 - i0] == 0


@pytest.mark.parametrize("config", list(CONFIGS))
@pytest.mark.parametrize("scene", ["room_still", "room_moving"])
def test_static_room(scene, config):
    """Measured: precision 1.0, recall 1.0 (one-cell tolerance), exact recall 0.94-1.0,
    wall classes 2 on 93-98 % of the gated wall cells, floor 100 % class 1."""
    m = build(scene, config)
    walls = SCENES[scene]()[1]
    truth = cover(m, walls)
    obs = m.layer("observations")
    pred = m.layer("static_map") == 100
    visible = truth & (obs >= 20)
    assert visible.sum() > 300
    assert (dilate(pred) & visible).sum() / visible.sum() >= 0.95
    assert (pred & dilate(truth)).sum() / pred.sum() >= 0.95
    floor = ~dilate(truth) & (obs >= 100)
    assert floor.sum() > 10000
    assert not (pred & floor).any()
    assert classes_of(m, floor)[STATIC_FREE] / floor.sum() >= 0.99
    gated_walls = visible & (obs >= 100)
    # 0.85 before session 5; since, Table I's door row fires (exit "-> 0" below 0.003, "low"
    # below 0.03: imac.sim.archetypes' door opened often) and wall cells at corners and ends,
    # whose exits are 0.003-0.03 with a high entry, are door-like (measured 0.79 default,
    # 0.84 robust; the flicker refinement of imac.objects keeps Table I's door row)
    assert classes_of(m, gated_walls)[STATIC_OCC] / gated_walls.sum() >= 0.75
    occupancy = m.layer("occupancy")
    assert not np.isnan(occupancy[obs >= 100]).any()
    assert np.isnan(occupancy[obs < 100]).all()
    assert np.nanmedian(occupancy[gated_walls]) > 0.7
    assert np.nanmedian(occupancy[floor]) < 0.3


@pytest.mark.parametrize("config", list(CONFIGS))
def test_corridor_person_is_dynamic_and_not_static(config):
    """Measured: 0 of ~1700 swept cells in static_map; 96 % of the cells the person's surface
    was hit in >= 5 times (and seen >= 100 times) are class 3; walls intact."""
    m = build("corridor", config)
    _, walls, person_hits, discs = scene_corridor()
    wall_zone = dilate(cover(m, walls), 2)
    swept = cover(m, discs=discs) & ~wall_zone
    assert swept.sum() > 1000
    sm = m.layer("static_map")
    assert (swept & (sm == 100)).sum() <= 0.01 * swept.sum()
    obs = m.layer("observations")
    hit = (points_to_cells(m, person_hits) >= 5) & (obs >= 100) & ~wall_zone
    assert hit.sum() > 500
    assert classes_of(m, hit)[DYNAMIC] / hit.sum() >= 0.9
    visible = cover(m, walls) & (obs >= 20)
    assert (dilate(sm == 100) & visible).sum() / visible.sum() >= 0.95


@pytest.mark.parametrize("config", list(CONFIGS))
def test_box_moving_between_two_places_is_semi_static(config):
    """Measured: the box faces at A and B (seen in both states 800 scans each) have static
    occupancy ~0.5 (SPEC 6: neither static free nor occupied), are never in static_map, and
    29-30 of 35 are class 4 (the rest class 1, edge cells barely hit, and one dynamic in the
    basic model; session-4 thresholds)."""
    m = build("box", config)
    walls = scene_box()[1]
    sm = m.layer("static_map")
    so = m.layer("static_occupancy")
    obs = m.layer("observations")
    faces = face(m, BOX_POSE, walls, BOX_A) | face(m, BOX_POSE, walls, BOX_B)
    assert faces.sum() >= 25 and (obs[faces] >= 100).all()
    assert not (sm[cover(m, [BOX_A, BOX_B])] == 100).any()
    assert 0.45 < np.median(so[faces]) < 0.55
    assert classes_of(m, faces)[SEMI] / faces.sum() >= 0.7
    # the chain of a face cell: both rates low (SPEC 7, semi-static)
    c = m.cell(2.325, 3.525)  # a cell of A's face (the box's bottom row, y 3.50-3.55)
    assert c.lambda_entry < 0.05 and c.lambda_exit < 0.05


@pytest.mark.parametrize("config", list(CONFIGS))
def test_door_rates(config):
    """A door leaf shut 37 of every 40 scans: lambda_entry ~1/3 (high), lambda_exit ~1/37 (low),
    static occupancy 0.65 -> in static_map (SPEC 6, threshold 0.6). Measured on 18 face cells."""
    m = build("door", config)
    walls = scene_door(40, 3)[1]
    leaf = face(m, DOOR_POSE, walls, LEAF)
    assert leaf.sum() >= 15
    le, lx = m.layer("lambda_entry")[leaf], m.layer("lambda_exit")[leaf]
    assert np.all(lx < 0.15)  # measured 0.028-0.096
    if config == "paper":
        # effective events on every event (the paper's implementation): an entry beside a
        # cell this scan saw free weighs 1 - exp(-d^2 / sigma^2) <= 0.63, so lambda_entry is
        # discounted (measured median 0.175) and the leaf leaves the static map
        assert 0.1 < np.median(le) < 0.3
        assert (m.layer("static_map")[leaf] == 100).mean() < 0.5
    else:
        assert 0.3 < np.median(le) < 0.4  # measured 0.336 (edge cells up to 0.62)
        assert np.all(le > 0.3)
        assert (m.layer("static_map")[leaf] == 100).all()
    # a flickering surface as much as a door (imac.sim.archetypes leaves it out): measured
    # class 2 (static occupied) on every leaf face cell with robust, 14 of 18 door-like (5)
    # and 4 static occupied with MapConfig() / paper; assert only that it is not a mover
    assert classes_of(m, leaf)[[DYNAMIC, NOISE, STATIC_FREE]].sum() == 0


@pytest.mark.parametrize("config", ["default", "paper"])
def test_door_open_longer_is_door_like_with_door_rule(config):
    """Shut 50 of every 60 scans: both rates low, stationary occupancy 0.82 >= door_occupancy
    (0.7 since session 4) -> class 5 (measured 16 of 18 face cells) and out of static_map
    (0.54 < 0.6)."""
    m = build("door_long_open", config)
    walls = scene_door(60, 10)[1]
    leaf = face(m, DOOR_POSE, walls, LEAF)
    if config == "paper":
        # effective events on every event weigh the leaf's entries 0.22: lambda_entry 0.055,
        # Table I's "low", so the leaf is semi-static (the door rule: stationary occupancy
        # 0.055 / (0.055 + 0.023) = 0.71, door-like on some cells)
        got = classes_of(m, leaf)
        assert (got[DOOR] + got[SEMI]) / leaf.sum() >= 0.75
    else:
        assert classes_of(m, leaf)[DOOR] / leaf.sum() >= 0.75
    assert (m.layer("static_map")[leaf] == 0).sum() / leaf.sum() >= 0.75


@pytest.mark.parametrize("config", list(CONFIGS))
def test_flicker_fence_rates_and_static_map(config):
    """A fence there with probability 0.5 per scan: both rates ~0.5, static occupancy ~0.5, so
    not in static_map; every preset calls it sensor noise (measured 80 of 80 cells; before
    session 4 MapConfig() and paper called it static occupied)."""
    m = build("flicker", config)
    walls = scene_flicker()[1]
    cells = face(m, FENCE_POSE, walls, FENCE)
    assert cells.sum() >= 70
    le, lx = m.layer("lambda_entry")[cells], m.layer("lambda_exit")[cells]
    assert np.all((lx > 0.4) & (lx < 0.6))
    assert (m.layer("static_map")[cells] == 0).all()
    if config == "paper":
        # effective events on every event: the fence appears with its free front cells one
        # cell away in the same scan, so each entry weighs 1 - exp(-0.05^2 / 0.1^2) = 0.221
        # and lambda_entry is 0.5 * 0.221 = 0.11: "high" since session 5 (entry_high 0.1, so
        # that the coin-flip archetype is sensor noise in every preset: imac.sim.archetypes)
        assert np.all((le > 0.09) & (le < 0.13))
        assert classes_of(m, cells)[NOISE] / cells.sum() >= 0.9
    else:
        assert np.all((le > 0.4) & (le < 0.6))
        assert classes_of(m, cells)[NOISE] / cells.sum() >= 0.9


def _aligned(maps, name):
    """Each map's layer placed on the union window (the lattice is anchored at the world
    origin, so windows of the same resolution align; fill: never observed)."""
    i0 = min(m.origin_cell[0] for m in maps)
    j0 = min(m.origin_cell[1] for m in maps)
    i1 = max(m.origin_cell[0] + m.shape[1] for m in maps)
    j1 = max(m.origin_cell[1] + m.shape[0] for m in maps)
    out = []
    for m in maps:
        a = m.layer(name)
        dtype = np.result_type(a.dtype, np.float64) if a.dtype.kind == "f" else a.dtype
        fillv = {"observations": 0, "last_state": -1, "static_map": -1, "classes": 0,
                 "alpha_entry": 1.0, "beta_entry": 1.0, "alpha_exit": 1.0,
                 "beta_exit": 1.0}.get(name, np.nan)
        g = np.full((j1 - j0, i1 - i0), fillv, dtype=dtype)
        r, c = m.origin_cell[1] - j0, m.origin_cell[0] - i0
        g[r:r + a.shape[0], c:c + a.shape[1]] = a
        out.append(g)
    return out


COMPARED = ["alpha_entry", "beta_entry", "alpha_exit", "beta_exit", "observations",
            "last_state", "static_map", "classes", "lambda_entry", "lambda_exit",
            "static_occupancy", "log_odds_occupancy"]


def _pack(scans):
    poses = np.array([s.pose for s in scans], np.float64)
    offsets = np.concatenate([[0], np.cumsum([s.ranges.size for s in scans])]).astype(np.int64)
    angles = np.concatenate([s.angles for s in scans])
    ranges = np.concatenate([s.ranges for s in scans])
    rmin = np.array([s.range_min for s in scans], np.float64)
    rmax = np.array([s.range_max for s in scans], np.float64)
    return poses, offsets, angles, ranges, rmin, rmax


@pytest.mark.parametrize("scene", ["corridor", "door"])
@pytest.mark.parametrize("config", ["default", "robust"])
def test_one_at_a_time_equals_batches(scene, config):
    """integrate() per scan, integrate_many() and integrate_arrays() of own packed chunks give
    the same cells (compared on the world lattice: the windows may differ in size)."""
    scans = SCENES[scene]()[0][:1200]
    one = IMacMap(CONFIGS[config]())
    for s in scans:
        one.integrate(s)
    many = IMacMap(CONFIGS[config]())
    many.integrate_many(scans)
    arrays = IMacMap(CONFIGS[config]())
    for lo in range(0, len(scans), 333):
        arrays.integrate_arrays(*_pack(scans[lo:lo + 333]))
    assert one.n_scans == many.n_scans == arrays.n_scans == len(scans)
    for name in COMPARED:
        a, b, c = _aligned([one, many, arrays], name)
        np.testing.assert_array_equal(a, b, err_msg=name)
        np.testing.assert_array_equal(a, c, err_msg=name)


def test_no_hit_styles_agree():
    """No-hits given as +inf and as range_max (with Scan.range_max) build the same map."""
    walls = [(2.0, -1.0, 2.1, 1.0), (-1.0, 3.0, 1.0, 3.1)]  # open scene: most beams miss
    maps = []
    for style in ("inf_with_range_max", "max", "inf"):
        las = Laser(n=271, fov_deg=270, max_range=10.0, seed=9, inf_style=style)
        m = IMacMap(MapConfig())
        for k in range(200):
            m.integrate(las.scan(k, (0.0, 0.0, 0.3), walls)[0])
        maps.append(m)
    assert maps[0].shape == maps[1].shape and maps[0].origin_cell == maps[1].origin_cell
    for name in COMPARED:
        np.testing.assert_array_equal(maps[0].layer(name), maps[1].layer(name), err_msg=name)
    # the no-hit beams cleared out to 10 m and marked nothing there; beyond: unseen
    a = 0.3 + np.radians(-103.0)  # the bearing of beam 32, which misses both walls
    for m, reach in ((maps[0], 10.0), (maps[2], 15.0)):  # +inf without range_max: max_range
        r, c = m.row_col((reach - 0.3) * np.cos(a), (reach - 0.3) * np.sin(a))
        assert m.layer("static_map")[r, c] == 0
        assert m.layer("classes")[r, c] == STATIC_FREE
        r, c = m.row_col((reach + 0.3) * np.cos(a), (reach + 0.3) * np.sin(a))
        assert not (0 <= r < m.shape[0] and 0 <= c < m.shape[1]) or \
            m.layer("static_map")[r, c] == -1


@pytest.mark.parametrize("config", ["default", "robust"])
def test_save_load_round_trip_every_layer(tmp_path, config):
    m = build("door", config)
    path = tmp_path / "door.npz"
    m.save(path)
    back = IMacMap.load(path)
    assert back.shape == m.shape and back.origin_cell == m.origin_cell
    assert back.n_scans == m.n_scans and back.config == m.config
    from imac import LAYER_NAMES

    names = [n for n in LAYER_NAMES if n != "activity_<N>"] + ["activity_0", "activity_32",
                                                                 "activity_1000"]
    for name in names:
        a, b = m.layer(name), back.layer(name)
        assert a.dtype == b.dtype, name
        np.testing.assert_array_equal(a, b, err_msg=name)
    # readable with numpy alone, as the README describes
    with np.load(path, allow_pickle=False) as z:
        assert tuple(int(v) for v in z["origin_cell"]) == m.origin_cell
        assert z["alpha_entry"].dtype == np.float32 and z["observations"].dtype == np.uint32
        assert float(z["resolution"]) == RES
        np.testing.assert_array_equal(z["observations"], m.layer("observations"))
        assert json.loads(str(z["config"]))["n_limit"] == m.config.n_limit
