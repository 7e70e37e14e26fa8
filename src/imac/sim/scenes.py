"""Scenes written from scratch: a hospital floor (not a parameterisation of the warehouse).

:func:`build_hospital` lays out an office / hospital floor by rules of its own, unlike the
warehouse generator of :mod:`imac.sim.presets` (racks in rows, a staging area, dock doors in
the outer wall):

- **Corridors**: two parallel horizontal corridors (``corridor_width`` m clear) joined by
  ``n_cross`` vertical cross corridors; rooms line the outer side of each horizontal corridor
  (a "double-loaded" racetrack) and fill the core between them (one row of rooms, or two
  back-to-back rows when the core is deep). Room widths are drawn from ``room_width`` (m).
- **Internal doors** (``TimedRect`` kind ``"door"``, present = shut), one per room, in the
  wall between the room and its corridor, of widths drawn from ``door_widths`` (0.8-1.6 m).
  A share ``sliding_fraction`` are sliding doors: when open, the leaf is parked beside the gap
  against the wall on the room side (a second ``"door"`` rectangle present while the door is
  open), so those cells change too. Every door gets one of three schedules of its own
  (alternating exponential periods, means in s): ``"open"`` (open most of the time),
  ``"shut"`` (shut most of the time, opened now and then) and ``"toggle"`` (opened and shut
  often); see :data:`DOOR_SCHEDULES`.
- **Semi-static objects** (``TimedRect`` kinds ``"bed"`` 0.9 x 2.0 m, ``"cart"`` 0.7 x 1.2 m,
  ``"box"`` 0.4 x 0.4 m, ``"pallet"`` 1.0 x 1.2 m): beds against the back walls of rooms,
  boxes in back corners, pallets along the back wall of ``n_storage`` storage rooms, beds and
  carts parked along the corridor walls (clear of doors and junctions). Each is placed and
  removed at rare times with one of three dwell patterns: ``"minutes"`` (one to three stays
  of 1.5-7 min), ``"long"`` (one stay over most of the run), ``"rare"`` (there all the run but
  for one absence of a few minutes).
- **People** (discs of radius 0.22-0.28 m, each with its own speed drawn from
  ``person_speeds``, 0.5-1.6 m/s) walk from room to room *through the doors*: corridor
  centre line (in a lane 0.35 m beside it), the door, a spot 1.2-2.0 m inside the room, a
  pause there (``room_pause`` s), and on. A person waits at a shut door until it opens (when
  leaving a room always; when entering at most 40 s, otherwise they turn to another room).
  In the corridor people stop now and then (``SimConfig.pause_probability`` at a node, for
  ``Exp(SimConfig.pause_mean)`` s).
- **Vehicles** (``SimConfig.n_vehicles``, a cleaning cart 1.2 x 0.7 m at 0.6-0.9 m/s) wander
  the corridor junctions, stopping for a while at some.
- **The robot** patrols the corridor graph (the least-travelled edge next) at
  ``SimConfig.robot_speed`` and enters a room (to 1.6 m inside the door, then backs out) with
  probability ``room_visit_probability`` when it passes an open door that stays open long
  enough.

Everything is in the map frame (m, s) and shifted by ``SimConfig.shift`` so that faces avoid
cell edges; everything is drawn from ``numpy.random.default_rng([seed, 20])``. The floor of a
seed does not depend on the run's length, the schedules and the traffic do (they span
``SimConfig.duration``). The scenes are
reached like the warehouse presets, through :data:`imac.sim.PRESETS` (``hospital``,
``hospital_b``) and :func:`imac.sim.simulate`, since a :class:`~imac.sim.SimConfig` whose
``layout`` names a scene of :data:`SCENE_LAYOUTS` is built here.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .world import Agent, Rect, TimedRect, Trajectory, World, alternating_toggles

if TYPE_CHECKING:
    from .presets import SimConfig, SimResult

__all__ = ["DOOR_SCHEDULES", "SCENE_LAYOUTS", "HospitalLayout", "build_hospital", "hospital"]

_OUTER = 0.25  # outer wall thickness (m)
_WALL = 0.15  # corridor / core wall thickness (m)
_PART = 0.12  # partition wall thickness (m)
_SLIDE = 0.06  # a parked sliding leaf's thickness (m)

DOOR_SCHEDULES: dict[str, tuple[float, float, float, float]] = {
    # name: (mean shut, mean open, min shut, min open), s
    "open": (40.0, 300.0, 8.0, 30.0),
    "shut": (500.0, 25.0, 60.0, 10.0),
    "toggle": (30.0, 30.0, 10.0, 10.0),
}
"""Door schedules: mean shut / open periods (exponential) plus minima, in seconds."""

OBJECT_SIZES: dict[str, tuple[float, float]] = {
    "bed": (0.9, 2.0), "cart": (0.7, 1.2), "box": (0.4, 0.4), "pallet": (1.0, 1.2)}
"""Footprints (m, short side x long side) of the semi-static objects."""


@dataclass(frozen=True)
class HospitalLayout:
    """Layout rules of a hospital floor (m, s); the floor's size comes from ``SimConfig``.

    Attributes:
        corridor_width: clear width of the horizontal corridors (m); the cross corridors are
            0.4 m narrower.
        n_cross: number of vertical cross corridors joining the two horizontal ones.
        room_depth: range (m) of the depth of the rooms on the outer side of a corridor.
        room_width: range (m) of room widths along their corridor.
        door_widths: the door widths (m) drawn from.
        door_mix: probabilities of the ``"open"``, ``"shut"`` and ``"toggle"`` schedules.
        sliding_fraction: share of doors that slide (their parked leaf is a timed shape too).
        bed_probability: chance that a room has a bed against its back wall.
        box_probability: chance that a room has a box in a back corner.
        n_storage: rooms turned into stores with pallets along the back wall.
        n_corridor_parked: beds / carts parked along the corridor walls.
        dwell_mix: probabilities of the ``"minutes"``, ``"long"`` and ``"rare"`` dwell patterns.
        person_speeds: range (m/s) of the people's walking speeds.
        room_pause: range (s) of a person's stay at a spot in a room.
        room_visit_probability: chance that the robot enters a room whose door it passes open.
    """

    corridor_width: float = 3.4
    n_cross: int = 2
    room_depth: tuple[float, float] = (5.0, 6.0)
    room_width: tuple[float, float] = (3.0, 6.0)
    door_widths: tuple[float, ...] = (0.8, 0.9, 1.0, 1.1, 1.2, 1.4, 1.6)
    door_mix: tuple[float, float, float] = (0.4, 0.3, 0.3)
    sliding_fraction: float = 0.3
    bed_probability: float = 0.55
    box_probability: float = 0.5
    n_storage: int = 2
    n_corridor_parked: int = 6
    dwell_mix: tuple[float, float, float] = (0.4, 0.35, 0.25)
    person_speeds: tuple[float, float] = (0.5, 1.6)
    room_pause: tuple[float, float] = (4.0, 60.0)
    room_visit_probability: float = 0.35


SCENE_LAYOUTS: dict[str, HospitalLayout] = {
    "hospital": HospitalLayout(),
    "hospital_b": HospitalLayout(corridor_width=3.0, n_cross=1, room_depth=(4.5, 5.5),
                                 room_width=(2.8, 5.0), door_mix=(0.25, 0.4, 0.35),
                                 sliding_fraction=0.5, n_storage=1, n_corridor_parked=0,
                                 bed_probability=0.7, dwell_mix=(0.5, 0.3, 0.2),
                                 room_visit_probability=0.5),
}
"""Scene layouts a ``SimConfig.layout`` may name (``"warehouse"`` is :mod:`imac.sim.presets`)."""


# ------------------------------------------------------------------------------- layout
@dataclass
class _Room:
    x0: float
    x1: float
    y0: float
    y1: float
    corridor: int  # 0: the lower corridor, 1: the upper one
    inward: int  # +1: the room lies at larger y than its door wall, -1: smaller
    wall_y: float  # centre line of the door wall (m)
    door: tuple[float, float] = (0.0, 0.0)  # door gap (x0, x1)
    storage: bool = False

    @property
    def depth(self) -> float:
        return self.y1 - self.y0

    def at_depth(self, d: float) -> float:
        """y (m) at depth ``d`` from the door wall's face into the room."""
        face = self.wall_y + self.inward * 0.5 * _WALL
        return face + self.inward * d


def _split(a: float, b: float, widths: tuple[float, float], rng: np.random.Generator
           ) -> list[float]:
    """Cut positions (m) splitting ``[a, b]`` into rooms of widths drawn from ``widths``."""
    cuts = [a]
    while True:
        w = float(rng.uniform(*widths))
        if b - (cuts[-1] + w) < 0.8 * widths[0]:
            break
        cuts.append(cuts[-1] + w)
    cuts.append(b)
    if len(cuts) > 2 and cuts[-1] - cuts[-2] < 0.8 * widths[0]:
        del cuts[-2]
    return cuts


def _wall_line(y0: float, y1: float, x0: float, x1: float, gaps: list[tuple[float, float]]
               ) -> list[Rect]:
    out: list[Rect] = []
    x = x0
    for a, b in sorted(gaps):
        if a > x + 1e-6:
            out.append(Rect(x, y0, a, y1, "wall"))
        x = max(x, b)
    if x1 > x + 1e-6:
        out.append(Rect(x, y0, x1, y1, "wall"))
    return out


def _overlaps(box: tuple[float, float, float, float],
              boxes: list[tuple[float, float, float, float]], margin: float) -> bool:
    return any(box[0] < b[2] + margin and b[0] < box[2] + margin and box[1] < b[3] + margin
               and b[1] < box[3] + margin for b in boxes)


def _dwell(rng: np.random.Generator, pattern: str, dur: float) -> tuple[np.ndarray, bool]:
    """Toggle times (s) and presence at the start of a semi-static object."""
    if pattern == "minutes":
        stays: list[tuple[float, float]] = []
        for _ in range(int(rng.integers(1, 4))):
            length = min(float(rng.uniform(90.0, 420.0)), 0.3 * dur)
            a = float(rng.uniform(0.03, 0.97) * dur - 0.5 * length)
            stays.append((max(a, 1.0), min(a + length, dur - 1.0)))
        stays.sort()
        merged: list[list[float]] = []
        for a, b in stays:
            if merged and a <= merged[-1][1] + 30.0:
                merged[-1][1] = max(merged[-1][1], b)
            else:
                merged.append([a, b])
        return np.array([t for ab in merged for t in ab if 0.0 < t < dur]), False
    if pattern == "long":
        if rng.random() < 0.5:  # there at the start, taken away late
            return np.array([float(rng.uniform(0.6, 0.95)) * dur]), True
        return np.array([float(rng.uniform(0.02, 0.2)) * dur,
                         float(rng.uniform(0.8, 0.98)) * dur]), False
    # "rare": there all the run but for one absence of a few minutes
    length = min(float(rng.uniform(120.0, 400.0)), 0.25 * dur)
    a = float(rng.uniform(0.1, 0.9) * dur)
    return np.array([a, min(a + length, dur - 1.0)]), True


def _pick(rng: np.random.Generator, names: tuple[str, ...], p: tuple[float, ...]) -> str:
    q = np.asarray(p, np.float64)
    return names[int(rng.choice(len(names), p=q / q.sum()))]


@dataclass
class _Floor:
    statics: list[Rect]
    rooms: list[_Room]
    corridor_y: tuple[float, float]  # centre lines of the two corridors
    cross_x: list[float]  # centre lines of the cross corridors
    x_ends: tuple[float, float]  # where the horizontal corridors' centre lines end
    parked: list[tuple[float, float, float, float]]  # boxes of corridor-parked objects


def _floor(w: float, h: float, lay: HospitalLayout, rng: np.random.Generator) -> _Floor:
    cw, t = lay.corridor_width, _WALL
    cwv = cw - 0.4
    d_lo = float(rng.uniform(*lay.room_depth))
    d_hi = float(rng.uniform(*lay.room_depth))
    ca0 = _OUTER + d_lo + t  # lower corridor, clear from ca0 to ca0 + cw
    cb1 = h - _OUTER - d_hi - t  # upper corridor, clear from cb1 - cw to cb1
    cb0 = cb1 - cw
    core0, core1 = ca0 + cw + t, cb0 - t
    if core1 - core0 < 3.0:
        raise ValueError(f"a {h} m deep floor leaves no core between the corridors")
    x_in0, x_in1 = _OUTER, w - _OUTER
    # cross corridors, evenly spread with jitter
    cross: list[float] = []
    for k in range(lay.n_cross):
        xc = x_in0 + (k + 1) * (x_in1 - x_in0) / (lay.n_cross + 1) + float(rng.uniform(-1.5, 1.5))
        cross.append(round(xc, 2))
    statics = [Rect(0.0, 0.0, w, _OUTER), Rect(0.0, h - _OUTER, w, h),
               Rect(0.0, _OUTER, _OUTER, h - _OUTER), Rect(w - _OUTER, _OUTER, w, h - _OUTER)]
    rooms: list[_Room] = []
    # rooms on the outer sides
    cuts = _split(x_in0, x_in1, lay.room_width, rng)
    for a, b in zip(cuts[:-1], cuts[1:], strict=True):
        rooms.append(_Room(a, b, _OUTER, ca0 - t, 0, -1, ca0 - 0.5 * t))
    cuts = _split(x_in0, x_in1, lay.room_width, rng)
    for a, b in zip(cuts[:-1], cuts[1:], strict=True):
        rooms.append(_Room(a, b, cb1 + t, h - _OUTER, 1, +1, cb1 + 0.5 * t))
    # the core: blocks between the cross corridors, one row or two back to back
    edges = [x_in0] + [v for xc in cross for v in (xc - 0.5 * cwv - t, xc + 0.5 * cwv + t)] \
        + [x_in1]
    two_rows = core1 - core0 >= 9.0
    core_mid = 0.5 * (core0 + core1)
    for a, b in zip(edges[0::2], edges[1::2], strict=True):
        cuts = _split(a, b, lay.room_width, rng)
        for ra, rb in zip(cuts[:-1], cuts[1:], strict=True):
            if two_rows:
                rooms.append(_Room(ra, rb, core0, core_mid - 0.5 * _PART, 0, +1,
                                   ca0 + cw + 0.5 * t))
                rooms.append(_Room(ra, rb, core_mid + 0.5 * _PART, core1, 1, -1,
                                   cb0 - 0.5 * t))
            elif rng.random() < 0.5:
                rooms.append(_Room(ra, rb, core0, core1, 0, +1, ca0 + cw + 0.5 * t))
            else:
                rooms.append(_Room(ra, rb, core0, core1, 1, -1, cb0 - 0.5 * t))
        if two_rows:
            statics.append(Rect(a, core_mid - 0.5 * _PART, b, core_mid + 0.5 * _PART))
    # partitions between neighbouring rooms of the same row
    for r in rooms:
        for x in (r.x0, r.x1):
            if x_in0 + 0.01 < x < x_in1 - 0.01 and not any(
                    abs(x - e) < 1e-6 for e in edges[1:-1]):
                statics.append(Rect(x - 0.5 * _PART, r.y0, x + 0.5 * _PART, r.y1))
    # a door per room; store rooms drawn at random
    for r in rooms:
        dw = float(rng.choice(lay.door_widths))
        lo, hi = r.x0 + 0.5 * _PART + 0.3, r.x1 - 0.5 * _PART - 0.3 - dw
        x0 = round(float(rng.uniform(lo, hi)), 2) if hi > lo else round(0.5 * (r.x0 + r.x1 - dw), 2)
        r.door = (x0, x0 + dw)
    for k in rng.permutation(len(rooms))[: lay.n_storage]:
        rooms[int(k)].storage = True
    # the corridor walls, with the door gaps (and the cross corridors' openings in the core)
    cross_gaps = [(xc - 0.5 * cwv, xc + 0.5 * cwv) for xc in cross]
    lines = {(0, -1): ca0 - t, (0, +1): ca0 + cw, (1, -1): cb0 - t, (1, +1): cb1}
    for (c, side), y in lines.items():
        gaps = [r.door for r in rooms if r.corridor == c and abs(r.wall_y - (y + 0.5 * t)) < 1e-6]
        core_side = (c == 0 and side > 0) or (c == 1 and side < 0)
        statics += _wall_line(y, y + t, x_in0, x_in1, gaps + (cross_gaps if core_side else []))
    for xc in cross:  # the cross corridors' side walls
        statics.append(Rect(xc - 0.5 * cwv - t, ca0 + cw, xc - 0.5 * cwv, cb0))
        statics.append(Rect(xc + 0.5 * cwv, ca0 + cw, xc + 0.5 * cwv + t, cb0))
    # beds / carts parked along the corridor walls (clear of doors and junctions)
    parked: list[tuple[float, float, float, float]] = []
    if cw >= 3.2:
        tries = 0
        while len(parked) < lay.n_corridor_parked and tries < 200:
            tries += 1
            kind = "bed" if rng.random() < 0.5 else "cart"
            sw, sl = OBJECT_SIZES[kind]
            c, side = int(rng.integers(2)), int(rng.choice([-1, 1]))
            y_face = (ca0, ca0 + cw)[side > 0] if c == 0 else (cb0, cb1)[side > 0]
            x0 = float(rng.uniform(x_in0 + 1.5, x_in1 - 1.5 - sl))
            box = ((x0, y_face - 0.1 - sw, x0 + sl, y_face - 0.1) if side > 0
                   else (x0, y_face + 0.1, x0 + sl, y_face + 0.1 + sw))
            keep_out = [(r.door[0] - 0.6, 0.0, r.door[1] + 0.6, h) for r in rooms
                        if r.corridor == c]
            keep_out += [(a - 0.8, 0.0, b + 0.8, h) for a, b in cross_gaps]
            if not _overlaps(box, keep_out + parked, 0.3):
                parked.append(box)
    return _Floor(statics, rooms, (ca0 + 0.5 * cw, cb0 + 0.5 * cw), cross,
                  (x_in0 + 1.0, x_in1 - 1.0), parked)


# ------------------------------------------------------------------------------- graph
class _Graph:
    """The corridor graph: nodes on the centre lines (ends, junctions, door fronts)."""

    def __init__(self, fl: _Floor) -> None:
        ya, yb = fl.corridor_y
        xe0, xe1 = fl.x_ends
        pts: list[tuple[float, float]] = []
        self.door_node: dict[int, int] = {}
        rows: list[list[tuple[float, int]]] = [[], []]

        def add(x: float, y: float) -> int:
            pts.append((x, y))
            return len(pts) - 1

        for c, y in ((0, ya), (1, yb)):
            for x in (xe0, xe1, *fl.cross_x):
                rows[c].append((x, add(x, y)))
        self.junctions = list(range(len(pts)))
        for n, r in enumerate(fl.rooms):
            y = (ya, yb)[r.corridor]
            node = add(0.5 * (r.door[0] + r.door[1]), y)
            self.door_node[n] = node
            rows[r.corridor].append((pts[node][0], node))
        self.xy = np.array(pts, np.float64)
        self.adj: dict[int, list[int]] = {i: [] for i in range(len(pts))}
        for row in rows:
            row.sort()
            for (_, a), (_, b) in zip(row[:-1], row[1:], strict=True):
                self._link(a, b)
        # the cross corridors join junction k of the lower corridor with junction k of the upper
        per_row = 2 + len(fl.cross_x)
        for k in range(len(fl.cross_x)):
            self._link(2 + k, per_row + 2 + k)

    def _link(self, a: int, b: int) -> None:
        if b not in self.adj[a]:
            self.adj[a].append(b)
            self.adj[b].append(a)

    def dist(self, a: int, b: int) -> float:
        return float(np.hypot(*(self.xy[a] - self.xy[b])))

    def route(self, a: int, b: int) -> list[int]:
        """Shortest node path from ``a`` to ``b`` (Dijkstra)."""
        best = {a: 0.0}
        prev: dict[int, int] = {}
        heap = [(0.0, a)]
        while heap:
            d, u = heapq.heappop(heap)
            if u == b:
                break
            if d > best.get(u, math.inf):
                continue
            for v in self.adj[u]:
                nd = d + self.dist(u, v)
                if nd < best.get(v, math.inf):
                    best[v] = nd
                    prev[v] = u
                    heapq.heappush(heap, (nd, v))
        path = [b]
        while path[-1] != a:
            path.append(prev[path[-1]])
        return path[::-1]


# --------------------------------------------------------------------------- motion
class _Path:
    """Knots of a trajectory built forward in time."""

    def __init__(self, t: float, xy: tuple[float, float]) -> None:
        self.t = [t]
        self.xy = [np.asarray(xy, np.float64)]

    @property
    def now(self) -> float:
        return self.t[-1]

    @property
    def here(self) -> np.ndarray:
        return self.xy[-1]

    def go(self, xy: tuple[float, float] | np.ndarray, speed: float) -> None:
        p = np.asarray(xy, np.float64)
        d = float(np.hypot(*(p - self.here)))
        if d > 1e-9:
            self.t.append(self.now + d / speed)
            self.xy.append(p)

    def wait(self, dt: float) -> None:
        if dt > 0:
            self.t.append(self.now + dt)
            self.xy.append(self.here.copy())

    def trajectory(self) -> Trajectory:
        return Trajectory(np.array(self.t), np.array(self.xy))


def _open_over(door: TimedRect, t0: float, t1: float) -> bool:
    """Whether ``door`` is open (absent) throughout ``[t0, t1]`` (s)."""
    tt = np.arange(t0, t1 + 0.05, 0.05)
    return not bool(door.present(tt).any())


def _next_open(door: TimedRect, t: float, hold: float) -> float:
    """The first time (s) at or after ``t`` from which ``door`` stays open ``hold`` s."""
    cand = [t] + [float(x) for x in door.toggles if x > t]
    for c in cand:
        if _open_over(door, c + 0.01, c + hold):
            return c + 0.01
    return math.inf


def _door_points(r: _Room, lane_y: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The point in the corridor 0.5 m before the door, the door centre, 1.0 m inside."""
    xd = 0.5 * (r.door[0] + r.door[1])
    face_out = r.wall_y - r.inward * 0.5 * _WALL
    before = np.array([xd, face_out - r.inward * 0.5])
    if abs(before[1] - lane_y) < 0.05:
        before[1] = face_out - r.inward * 0.3
    return before, np.array([xd, r.wall_y]), np.array([xd, r.at_depth(1.0)])


def _person(g: _Graph, fl: _Floor, doors: list[TimedRect], dur: float, pause_p: float,
            pause_mean: float, lay: HospitalLayout, rng: np.random.Generator) -> Agent:
    speed = float(rng.uniform(*lay.person_speeds))
    radius = float(rng.uniform(0.22, 0.28))
    lane = float(rng.choice([-0.35, 0.35]))
    off = np.array([lane, lane])  # diagonal: the same lateral offset on x and y legs
    node = int(rng.choice(g.junctions))
    p = _Path(-float(rng.uniform(0.0, 30.0)), g.xy[node] + off)
    cross = (0.5 * _WALL + 1.5) / speed + 0.5
    while p.now < dur:
        target = int(rng.integers(len(fl.rooms)))
        r = fl.rooms[target]
        dn = g.door_node[target]
        route = g.route(node, dn)
        for a, b in zip(route[:-1], route[1:], strict=True):
            p.go(g.xy[b] + off, speed)
            if b in g.junctions and rng.random() < pause_p:
                p.wait(float(rng.exponential(pause_mean)))
            del a
        node = dn
        lane_y = g.xy[dn][1] + lane
        before, centre, inside = _door_points(r, lane_y)
        p.go(before, speed)
        door = doors[target]
        t_in = _next_open(door, p.now, cross)
        if t_in - p.now > 40.0:  # shut for long: go elsewhere
            p.go(g.xy[dn] + off, speed)
            continue
        p.wait(t_in - p.now)
        p.go(centre, speed)
        p.go(inside, speed)
        xs = float(np.clip(centre[0] + rng.uniform(-1.5, 1.5), r.x0 + 0.5, r.x1 - 0.5))
        spot = np.array([xs, r.at_depth(float(rng.uniform(1.2, 2.0)))])
        p.go(spot, speed)
        p.wait(float(rng.uniform(*lay.room_pause)))
        p.go(inside, speed)
        t_out = _next_open(door, p.now, cross)
        if not math.isfinite(t_out):  # shut till the end: stays in the room
            p.wait(dur + 1.0 - p.now)
            break
        p.wait(t_out - p.now)
        p.go(centre, speed)
        p.go(before, speed)
        p.go(g.xy[dn] + off, speed)
    return Agent("person", (radius, radius), p.trajectory())


def _vehicle(g: _Graph, dur: float, rng: np.random.Generator) -> Agent:
    speed = float(rng.uniform(0.6, 0.9))
    off = np.array([-0.25, -0.25])
    node = int(rng.choice(g.junctions))
    prev = -1
    p = _Path(0.0, g.xy[node] + off)
    junction_adj = _junction_graph(g)
    while p.now < dur:
        nbrs = [v for v in junction_adj[node] if v != prev] or junction_adj[node]
        nxt = nbrs[int(rng.integers(len(nbrs)))]
        p.go(g.xy[nxt] + off, speed)
        if rng.random() < 0.3:
            p.wait(float(rng.uniform(10.0, 60.0)))
        prev, node = node, nxt
    return Agent("vehicle", (1.2, 0.7), p.trajectory())


def _junction_graph(g: _Graph) -> dict[int, list[int]]:
    """Junction-to-junction adjacency (door nodes contracted)."""
    out: dict[int, list[int]] = {j: [] for j in g.junctions}
    jset = set(g.junctions)
    for j in g.junctions:
        for v in g.adj[j]:
            prev, cur = j, v
            while cur not in jset:
                nxt = [u for u in g.adj[cur] if u != prev]
                if not nxt:  # a door beyond the corridor's end: a dead end
                    break
                prev, cur = cur, nxt[0]
            if cur in jset and cur != j and cur not in out[j]:
                out[j].append(cur)
    return out


def _robot(g: _Graph, fl: _Floor, doors: list[TimedRect], dur: float, speed: float,
           lay: HospitalLayout, rng: np.random.Generator) -> Trajectory:
    node = g.junctions[0]
    p = _Path(0.0, g.xy[node])
    used: dict[tuple[int, int], int] = {}
    room_of = {v: k for k, v in g.door_node.items()}
    prev = -1
    visit = 2 * (1.6 + 0.5 * _WALL) / speed + 2.0
    while p.now < dur + 5.0:
        nbrs = g.adj[node]
        counts = np.array([used.get((min(node, v), max(node, v)), 0) for v in nbrs], float)
        counts += rng.random(len(nbrs)) * 0.5 + np.array([v == prev for v in nbrs]) * 0.75
        nxt = nbrs[int(np.argmin(counts))]
        key = (min(node, nxt), max(node, nxt))
        used[key] = used.get(key, 0) + 1
        p.go(g.xy[nxt], speed)
        prev, node = node, nxt
        k = room_of.get(node)
        if k is not None and rng.random() < lay.room_visit_probability:
            r = fl.rooms[k]
            xd = 0.5 * (r.door[0] + r.door[1])
            if _open_over(doors[k], p.now, p.now + visit + 1.0):
                p.go((xd, r.wall_y), speed)
                p.go((xd, r.at_depth(1.6)), speed)
                p.wait(1.0)
                p.go((xd, r.wall_y), speed)
                p.go(g.xy[node], speed)
    return p.trajectory()


# ---------------------------------------------------------------------------- world
def build_hospital(cfg: SimConfig, seed: int) -> tuple[World, Trajectory]:
    """The hospital floor of ``cfg`` (a :class:`~imac.sim.SimConfig` whose ``layout`` names a
    :data:`SCENE_LAYOUTS` entry) for ``seed``, and the robot's true trajectory.

    Of the config it reads ``width`` / ``height`` (m), ``n_people``, ``n_vehicles``,
    ``pause_probability``, ``pause_mean`` (s), ``robot_speed`` (m/s), ``shift`` (m), and
    ``duration`` (s); the layout rules come from ``SCENE_LAYOUTS[cfg.layout]``.
    """
    lay = SCENE_LAYOUTS[cfg.layout]
    rng = np.random.default_rng([seed, 20])
    dur = float(cfg.duration)
    fl = _floor(float(cfg.width), float(cfg.height), lay, rng)
    # doors (one per room; a sliding door's parked leaf is present while the door is open)
    doors: list[TimedRect] = []
    leaves: list[TimedRect] = []
    for r in fl.rooms:
        sched = _pick(rng, ("open", "shut", "toggle"), lay.door_mix)
        m_shut, m_open, n_shut, n_open = DOOR_SCHEDULES[sched]
        start_shut = bool(rng.random() < (m_shut + n_shut) / (m_shut + n_shut + m_open + n_open))
        tog = alternating_toggles(rng, dur, m_shut, m_open, start_on=start_shut,
                                  min_on=n_shut, min_off=n_open)
        y0, y1 = r.wall_y - 0.5 * _WALL, r.wall_y + 0.5 * _WALL
        door = TimedRect((r.door[0], y0, r.door[1], y1), "door", tog, start_shut)
        doors.append(door)
        dw = r.door[1] - r.door[0]
        if rng.random() < lay.sliding_fraction:
            face = r.at_depth(0.0)
            ya, yb = sorted((face, face + r.inward * _SLIDE))
            if r.door[0] - dw >= r.x0 + 0.5 * _PART + 0.02:  # park on the left
                box = (r.door[0] - dw, ya, r.door[0], yb)
            elif r.door[1] + dw <= r.x1 - 0.5 * _PART - 0.02:
                box = (r.door[1], ya, r.door[1] + dw, yb)
            else:
                continue
            leaves.append(TimedRect(box, "door", tog, not start_shut))
    # semi-static objects
    objects: list[tuple[tuple[float, float, float, float], str]] = []
    for r in fl.rooms:
        far = r.depth - 0.05  # 5 cm off the back wall
        xa, xb = r.x0 + 0.5 * _PART + 0.15, r.x1 - 0.5 * _PART - 0.15
        if r.storage:
            n = int(rng.integers(2, 5))
            x = xa
            for _ in range(n):
                sw, sl = OBJECT_SIZES["pallet"]
                if x + sl > xb:
                    break
                ya, yb = sorted((r.at_depth(far), r.at_depth(far - sw)))
                objects.append(((x, ya, x + sl, yb), "pallet"))
                x += sl + float(rng.uniform(0.3, 0.6))
            continue
        if rng.random() < lay.bed_probability and r.depth >= 4.6 and xb - xa > 1.2:
            sw, sl = OBJECT_SIZES["bed"]
            x = float(rng.uniform(xa, xb - sw))
            ya, yb = sorted((r.at_depth(far), r.at_depth(far - sl)))
            objects.append(((x, ya, x + sw, yb), "bed"))
        if rng.random() < lay.box_probability:
            s = OBJECT_SIZES["box"][0]
            x = xa if rng.random() < 0.5 else xb - s
            ya, yb = sorted((r.at_depth(far), r.at_depth(far - s)))
            box = (x, ya, x + s, yb)
            if not _overlaps(box, [b for b, _ in objects], 0.15):
                objects.append((box, "box"))
    for box in fl.parked:
        objects.append((box, "bed" if max(box[2] - box[0], box[3] - box[1]) > 1.5 else "cart"))
    slots: list[TimedRect] = []
    for box, kind in objects:
        pattern = _pick(rng, ("minutes", "long", "rare"), lay.dwell_mix)
        tog, start = _dwell(rng, pattern, dur)
        slots.append(TimedRect(box, kind, np.sort(tog), start))
    # traffic and the robot
    g = _Graph(fl)
    agents = [_person(g, fl, doors, dur, float(cfg.pause_probability), float(cfg.pause_mean),
                      lay, rng) for _ in range(int(cfg.n_people))]
    agents += [_vehicle(g, dur, rng) for _ in range(int(cfg.n_vehicles))]
    robot = _robot(g, fl, doors, dur, float(cfg.robot_speed), lay, rng)
    world = World(float(cfg.width), float(cfg.height), tuple(fl.statics), tuple(agents),
                  tuple(doors + leaves + slots), name=cfg.name,
                  meta={"seed": seed, "layout": cfg.layout, "rooms": len(fl.rooms)})
    return _shifted(world, robot, cfg.shift)


def _shifted(world: World, robot: Trajectory, shift: tuple[float, float]
             ) -> tuple[World, Trajectory]:
    sx, sy = shift
    o = np.array([sx, sy])
    statics = tuple(Rect(r.x0 + sx, r.y0 + sy, r.x1 + sx, r.y1 + sy, r.kind)
                    for r in world.statics)
    timed = tuple(TimedRect((r.box[0] + sx, r.box[1] + sy, r.box[2] + sx, r.box[3] + sy),
                            r.kind, r.toggles, r.present_at_start) for r in world.timed)
    agents = tuple(Agent(a.kind, a.size, Trajectory(a.trajectory.t, a.trajectory.xy + o))
                   for a in world.agents)
    w = World(world.width, world.height, statics, agents, timed, world.name, world.meta)
    return w, Trajectory(robot.t, robot.xy + o)


def hospital(seed: int = 0, variant: str = "hospital", **overrides: object) -> SimResult:
    """Simulate the hospital floor ``variant`` (``"hospital"`` or ``"hospital_b"``) for
    ``seed``: :func:`imac.sim.simulate` of that preset with ``overrides``."""
    from .presets import simulate

    return simulate(variant, seed, **overrides)
