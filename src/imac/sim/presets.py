"""Presets, the procedural warehouse generator and :func:`simulate`.

A :class:`SimConfig` describes a warehouse (racks in rows with aisles, a cross aisle, a pallet
staging area with slots, dock doors in the outer wall), its traffic (people, vehicles), the
semi-static and door schedules, the robot's patrol and the laser. :func:`build_world` turns it
and a seed into a :class:`imac.sim.world.World` and the robot's :class:`Trajectory`;
:func:`simulate` then casts every scan. Everything is drawn from
``numpy.random.default_rng(seed)``: the same config and seed give identical arrays.

Presets (:data:`PRESETS`): ``tiny`` (tests), ``demo`` (a minute end to end), ``warehouse``
(paper-like, 100k scans at 12.5 Hz = 2.2 h), ``warehouse_b`` (another layout: racks along y,
other size), ``warehouse_busy`` (the warehouse layout with much more traffic and turnover),
``hospital`` and ``hospital_b`` (a hospital floor laid out by :mod:`imac.sim.scenes`, its own
generator, written to be held out: corridors, rooms, internal doors, beds, people).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np

from ..scan import Scan
from .laser import LaserSpec, add_noise, cast_scans, compose
from .world import Agent, Rect, TimedRect, Trajectory, World, alternating_toggles

__all__ = ["PRESETS", "SimConfig", "SimResult", "build_world", "get_preset", "simulate"]


@dataclass(frozen=True)
class SimConfig:
    """Parameters of a simulated warehouse run (m, s, Hz).

    Geometry: ``width`` x ``height`` (m) with ``n_rack_rows`` racks of ``rack_depth`` between
    aisles of ``aisle_width``; racks fill ``rack_fraction`` of the width, pallet slots (pitch
    ``slot_pitch``) the rest; ``transpose`` swaps x and y. ``shift`` (m) moves everything off
    the lattice so that shape faces do not coincide with cell edges (a face exactly on an edge
    makes noise-free hits fall on a tie).
    Traffic: people (discs, ``person_radius``, ``person_speed``) and vehicles (rectangles
    ``vehicle_size`` = length, width; ``vehicle_speed``) on random walks over the aisle
    graph, pausing at a node with ``pause_probability`` for ``pause_mean`` s on average.
    Semi-static slots alternate present / empty with exponential periods (means
    ``slot_on_mean`` / ``slot_off_mean`` s plus minima); doors are closed for
    ``door_closed_mean`` s and open for ``door_open_min + Exp(door_open_mean)`` s (10 + 30 s
    on average: a dock door stays open while a truck is loaded, tens of seconds to minutes;
    the first version opened them for 1.5 + 3 s, which a laser cannot tell from a wall).
    The robot patrols the aisle graph at ``robot_speed`` (m/s); the logged pose gets Gaussian
    noise ``pose_noise_xy`` (m) and ``pose_noise_theta`` (rad) per scan.
    ``layout``: ``"warehouse"`` (the generator of this module) or the name of a scene of
    :data:`imac.sim.scenes.SCENE_LAYOUTS` (``"hospital"``, ``"hospital_b"``), which lays out
    its own floor and reads only the size, traffic counts, pauses, robot speed, shift, scan
    count, pose noise and laser of this config.
    """

    name: str = "custom"
    width: float = 60.0
    height: float = 40.0
    n_rack_rows: int = 6
    rack_depth: float = 1.0
    aisle_width: float = 3.0
    rack_fraction: float = 0.62
    transpose: bool = False
    n_scans: int = 100_000
    n_people: int = 6
    n_vehicles: int = 2
    person_radius: float = 0.25
    person_speed: float = 1.3
    vehicle_size: tuple[float, float] = (2.0, 1.0)
    vehicle_speed: float = 2.2
    pause_probability: float = 0.3
    pause_mean: float = 8.0
    slot_pitch: float = 1.7
    slot_on_mean: float = 2400.0
    slot_off_mean: float = 900.0
    slot_min_on: float = 300.0
    slot_min_off: float = 60.0
    n_doors: int = 3
    door_width: float = 2.0
    door_closed_mean: float = 240.0
    door_open_mean: float = 30.0
    door_open_min: float = 10.0
    robot_speed: float = 1.0
    pose_noise_xy: float = 0.0
    pose_noise_theta: float = 0.0
    shift: tuple[float, float] = (0.0137, 0.0219)
    laser: LaserSpec = field(default_factory=LaserSpec)
    layout: str = "warehouse"

    def replace(self, **changes: object) -> SimConfig:
        """A copy with fields changed; ``laser_<field>`` keys change the laser."""
        laser_changes = {k[6:]: v for k, v in changes.items() if k.startswith("laser_")}
        rest = {k: v for k, v in changes.items() if not k.startswith("laser_")}
        if laser_changes:
            rest["laser"] = dataclasses.replace(self.laser, **laser_changes)
        return dataclasses.replace(self, **rest)

    @property
    def duration(self) -> float:
        """Simulated time (s)."""
        return self.n_scans / self.laser.rate


PRESETS: dict[str, SimConfig] = {
    "tiny": SimConfig(
        name="tiny", width=20.0, height=15.0, n_rack_rows=2, n_scans=2500, n_people=3,
        n_vehicles=1, slot_on_mean=60.0, slot_off_mean=40.0, slot_min_on=20.0,
        slot_min_off=10.0, n_doors=1, door_closed_mean=20.0, door_open_mean=4.0,
        door_open_min=3.0,
        slot_pitch=1.6, laser=LaserSpec(n_beams=271, max_range=12.0),
    ),
    "demo": SimConfig(
        name="demo", width=36.0, height=24.0, n_rack_rows=4, n_scans=15_000, n_people=4,
        n_vehicles=1, slot_on_mean=400.0, slot_off_mean=200.0, slot_min_on=100.0,
        slot_min_off=30.0, n_doors=2, door_closed_mean=90.0,
        laser=LaserSpec(n_beams=271),
    ),
    "warehouse": SimConfig(name="warehouse"),
    "warehouse_b": SimConfig(
        name="warehouse_b", width=44.0, height=56.0, n_rack_rows=8, aisle_width=3.2,
        rack_fraction=0.58, transpose=True, n_people=5, n_vehicles=2, n_doors=2,
    ),
    "warehouse_busy": SimConfig(
        name="warehouse_busy", n_people=14, n_vehicles=4, pause_probability=0.5,
        slot_on_mean=1200.0, slot_off_mean=600.0, slot_min_on=200.0,
        door_closed_mean=120.0, door_open_mean=40.0,
    ),
    # scenes written from scratch (imac.sim.scenes), held out from every calibration
    "hospital": SimConfig(
        name="hospital", layout="hospital", width=42.0, height=25.0, n_scans=15_000,
        n_people=8, n_vehicles=1, pause_probability=0.25, pause_mean=15.0, robot_speed=0.8,
        shift=(0.0311, 0.0173),
        laser=LaserSpec(n_beams=541, fov=math.radians(270.0), max_range=20.0,
                        range_noise=0.015, dropout_nan=0.003, dropout_nohit=0.001,
                        offset=(0.12, 0.0, 0.0), rate=10.0),
    ),
    "hospital_b": SimConfig(
        name="hospital_b", layout="hospital_b", width=30.0, height=31.0, n_scans=15_000,
        n_people=6, n_vehicles=1, pause_probability=0.35, pause_mean=20.0, robot_speed=0.7,
        shift=(0.0077, 0.0283),
        laser=LaserSpec(n_beams=361, fov=math.radians(240.0), max_range=20.0,
                        range_noise=0.015, dropout_nan=0.003, dropout_nohit=0.001,
                        offset=(0.12, 0.0, 0.0), rate=10.0),
    ),
}


def get_preset(name: str) -> SimConfig:
    """The preset called ``name`` (see :data:`PRESETS`)."""
    try:
        return PRESETS[name]
    except KeyError:
        raise KeyError(f"unknown sim preset {name!r} (known: {', '.join(PRESETS)})") from None


# ---------------------------------------------------------------------------- layout
@dataclass
class _Layout:
    statics: list[Rect]
    slots: list[tuple[tuple[float, float, float, float], str]]
    doors: list[tuple[float, float, float, float]]
    nodes: np.ndarray  # (N, 2) graph node positions
    edges: list[tuple[int, int]]


def _layout(cfg: SimConfig, rng: np.random.Generator) -> _Layout:
    w, h, t = cfg.width, cfg.height, 0.2
    aw, rd = cfg.aisle_width, cfg.rack_depth
    # horizontal aisle centre lines: bottom aisle, between rack rows, top aisle
    y_first = 0.2 + aw  # first rack row starts here
    ys = [0.2 + 0.5 * aw]
    for r in range(cfg.n_rack_rows):
        ys.append(y_first + r * (rd + aw) + rd + 0.5 * aw)
    top_aisle = ys[-1]
    if top_aisle + 0.5 * aw > h - t:
        raise ValueError(f"{cfg.n_rack_rows} rack rows do not fit in {h} m")
    xa = 0.2 + aw  # racks start
    xb = cfg.rack_fraction * w
    xm = 0.5 * (xa + xb)
    xs = [0.2 + 0.5 * aw, xm, xb + 0.5 * aw, w - 0.2 - 0.5 * aw]
    statics: list[Rect] = []
    for r in range(cfg.n_rack_rows):
        y0 = y_first + r * (rd + aw)
        statics.append(Rect(xa, y0, xm - 0.5 * aw, y0 + rd, "rack"))
        statics.append(Rect(xm + 0.5 * aw, y0, xb, y0 + rd, "rack"))
    # staging slots in the rack-row bands east of the racks
    slots: list[tuple[tuple[float, float, float, float], str]] = []
    sx0, sx1 = xb + aw, w - 0.2 - aw
    n_slot = max(int((sx1 - sx0) // cfg.slot_pitch), 1)
    for r in range(cfg.n_rack_rows):
        y0 = y_first + r * (rd + aw)
        for m in range(n_slot):
            x0 = sx0 + m * cfg.slot_pitch + 0.1
            if rng.random() < 0.7:
                slots.append(((x0, y0, x0 + 1.2, y0 + rd), "pallet"))
            else:
                slots.append(((x0 + 0.2, y0 + 0.15, x0 + 1.0, y0 + rd - 0.15), "cage"))
    # outer walls with door gaps in the top wall
    doors: list[tuple[float, float, float, float]] = []
    cuts: list[tuple[float, float]] = []
    if cfg.n_doors:
        span = np.linspace(3.0, w - 3.0 - cfg.door_width, cfg.n_doors + 2)[1:-1]
        for x0 in span:
            x0 = float(round(x0 + rng.uniform(-1.0, 1.0), 2))
            cuts.append((x0, x0 + cfg.door_width))
            doors.append((x0, h - t, x0 + cfg.door_width, h))
    x = 0.0
    for a, b in cuts:
        statics.append(Rect(x, h - t, a, h, "wall"))
        x = b
    statics.append(Rect(x, h - t, w, h, "wall"))
    statics += [Rect(0.0, 0.0, w, t, "wall"), Rect(0.0, t, t, h - t, "wall"),
                Rect(w - t, t, w, h - t, "wall")]
    # aisle graph: every horizontal line meets every vertical line
    nodes = np.array([(x, y) for y in ys for x in xs], np.float64)
    nx = len(xs)
    edges: list[tuple[int, int]] = []
    for r in range(len(ys)):
        for c in range(nx - 1):
            edges.append((r * nx + c, r * nx + c + 1))
    for c in (0, 2, 3):  # vertical lines clear of racks; the cross aisle too
        for r in range(len(ys) - 1):
            edges.append((r * nx + c, (r + 1) * nx + c))
    for r in range(len(ys) - 1):
        edges.append((r * nx + 1, (r + 1) * nx + 1))
    return _Layout(statics, slots, doors, nodes, edges)


def _transpose_box(b: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
    return (b[1], b[0], b[3], b[2])


def _walk(nodes: np.ndarray, edges: list[tuple[int, int]], length: float,
          rng: np.random.Generator, *, start: int, cover: bool) -> np.ndarray:
    """Node sequence of a walk on the aisle graph of at least ``length`` metres.

    ``cover``: take the least-travelled edge at every node (a patrol that keeps covering the
    whole graph); otherwise a random walk that avoids turning straight back.
    """
    adj: dict[int, list[int]] = {i: [] for i in range(len(nodes))}
    for a, b in edges:
        adj[a].append(b)
        adj[b].append(a)
    used: dict[tuple[int, int], int] = {}
    seq = [start]
    prev = -1
    total = 0.0
    while total < length:
        cur = seq[-1]
        nbrs = adj[cur]
        if cover:
            counts = np.array([used.get((min(cur, v), max(cur, v)), 0) for v in nbrs], float)
            counts += rng.random(len(nbrs)) * 0.5 + np.array([v == prev for v in nbrs]) * 0.75
            nxt = nbrs[int(np.argmin(counts))]
        else:
            choice = [v for v in nbrs if v != prev] or nbrs
            nxt = choice[int(rng.integers(len(choice)))]
        key = (min(cur, nxt), max(cur, nxt))
        used[key] = used.get(key, 0) + 1
        total += float(np.hypot(*(nodes[nxt] - nodes[cur])))
        prev = cur
        seq.append(nxt)
    return np.array(seq, np.int64)


def build_world(cfg: SimConfig, seed: int) -> tuple[World, Trajectory]:
    """The world and the robot's (true) trajectory for ``cfg`` and ``seed``."""
    if cfg.layout != "warehouse":
        from .scenes import SCENE_LAYOUTS, build_hospital

        if cfg.layout not in SCENE_LAYOUTS:
            raise ValueError(f"unknown layout {cfg.layout!r} (known: warehouse, "
                             f"{', '.join(SCENE_LAYOUTS)})")
        return build_hospital(cfg, seed)
    rng = np.random.default_rng(seed)
    lay = _layout(cfg, rng)
    dur = cfg.duration
    agents: list[Agent] = []
    n_agents = cfg.n_people + cfg.n_vehicles
    for n in range(n_agents):
        person = n < cfg.n_people
        speed = (cfg.person_speed * rng.uniform(0.8, 1.2) if person
                 else cfg.vehicle_speed * rng.uniform(0.85, 1.15))
        seq = _walk(lay.nodes, lay.edges, speed * dur + 50.0, rng,
                    start=int(rng.integers(len(lay.nodes))), cover=False)
        path = lay.nodes[seq].copy()
        if person:  # walk in a lane beside the aisle centre line
            lane = rng.choice([-0.6, 0.6])
            # shift the whole path diagonally: horizontal and vertical legs alike get the
            # same lateral offset, so the path stays connected
            path = path + lane
        pauses = np.where(rng.random(len(path)) < cfg.pause_probability,
                          rng.exponential(cfg.pause_mean, len(path)), 0.0)
        traj = Trajectory.from_path(path, speed, pauses, t0=-float(rng.uniform(0, 60.0)))
        size = (cfg.person_radius, cfg.person_radius) if person else cfg.vehicle_size
        agents.append(Agent("person" if person else "vehicle", size, traj))
    timed: list[TimedRect] = []
    p_on = cfg.slot_on_mean / (cfg.slot_on_mean + cfg.slot_off_mean)
    for box, kind in lay.slots:
        on = bool(rng.random() < p_on)
        tog = alternating_toggles(rng, dur, cfg.slot_on_mean, cfg.slot_off_mean, start_on=on,
                                  min_on=cfg.slot_min_on, min_off=cfg.slot_min_off)
        timed.append(TimedRect(box, kind, tog, on))
    for box in lay.doors:
        tog = alternating_toggles(rng, dur, cfg.door_closed_mean, cfg.door_open_mean,
                                  start_on=True, min_off=cfg.door_open_min)
        timed.append(TimedRect(box, "door", tog, True))
    seq = _walk(lay.nodes, lay.edges, cfg.robot_speed * dur + 20.0, rng, start=0, cover=True)
    robot = Trajectory.from_path(lay.nodes[seq], cfg.robot_speed)
    statics, timed, agents, robot, w, h = _place(lay.statics, timed, agents, robot,
                                                 (cfg.width, cfg.height), cfg.transpose,
                                                 cfg.shift)
    world = World(w, h, tuple(statics), tuple(agents), tuple(timed), name=cfg.name,
                  meta={"seed": seed})
    return world, robot


def _place(statics: list[Rect], timed: list[TimedRect], agents: list[Agent], robot: Trajectory,
           size: tuple[float, float], transpose: bool, shift: tuple[float, float]
           ) -> tuple[list[Rect], list[TimedRect], list[Agent], Trajectory, float, float]:
    """A laid-out world transposed (x <-> y) and shifted as a config asks: the shapes, the
    agents and the robot, and the world's width and height (m)."""
    w, h = size
    if transpose:
        statics = [Rect(*_transpose_box(r.box), r.kind) for r in statics]
        timed = [TimedRect(_transpose_box(r.box), r.kind, r.toggles, r.present_at_start)
                 for r in timed]
        agents = [Agent(a.kind, a.size, Trajectory(a.trajectory.t, a.trajectory.xy[:, ::-1]))
                  for a in agents]
        robot = Trajectory(robot.t, robot.xy[:, ::-1])
        w, h = h, w
    sx, sy = shift
    if sx or sy:  # keep faces off the cell edges of usual resolutions (see SimConfig)
        statics = [Rect(r.x0 + sx, r.y0 + sy, r.x1 + sx, r.y1 + sy, r.kind) for r in statics]
        timed = [TimedRect((r.box[0] + sx, r.box[1] + sy, r.box[2] + sx, r.box[3] + sy), r.kind,
                           r.toggles, r.present_at_start) for r in timed]
        offset = np.array([sx, sy])
        agents = [Agent(a.kind, a.size, Trajectory(a.trajectory.t, a.trajectory.xy + offset))
                  for a in agents]
        robot = Trajectory(robot.t, robot.xy + offset)
    return statics, timed, agents, robot, w, h


# ---------------------------------------------------------------------------- results
@dataclass(eq=False)
class SimResult:
    """A simulated log.

    Attributes:
        config: the :class:`SimConfig`; seed: its seed; world: the geometry.
        times: ``(K,)`` scan times (s).
        poses: ``(K, 3)`` logged laser poses (robot pose with pose noise, composed with the
            mounting offset): what a mapper is given.
        robot_poses: ``(K, 3)`` logged robot poses.
        true_poses, true_robot_poses: ``(K, 3)`` the noise-free poses used for ray casting.
        ranges: ``(K, n)`` float32 measured ranges (m): no-hits are ``max_range``, dropouts
            NaN or ``max_range``.
        angles: ``(n,)`` beam bearings (rad, laser frame).
        velocities: ``(K, 2)`` robot translational (m/s) and rotational (rad/s) velocity.
    """

    config: SimConfig
    seed: int
    world: World
    robot: Trajectory
    times: np.ndarray
    poses: np.ndarray
    robot_poses: np.ndarray
    true_poses: np.ndarray
    true_robot_poses: np.ndarray
    ranges: np.ndarray
    angles: np.ndarray
    velocities: np.ndarray

    @property
    def laser(self) -> LaserSpec:
        """The laser."""
        return self.config.laser

    @property
    def n_scans(self) -> int:
        """Number of scans K."""
        return int(self.times.size)

    @property
    def offsets(self) -> np.ndarray:
        """``(K + 1,)`` int64 beam offsets of the packed arrays."""
        return np.arange(self.n_scans + 1, dtype=np.int64) * self.angles.size

    def packed(self, start: int = 0, stop: int | None = None
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Scans ``start:stop`` as ``(poses, offsets, angles, ranges, range_min, range_max)``,
        the arguments of :meth:`imac.IMacMap.integrate_arrays` (float64, offsets from 0)."""
        stop = self.n_scans if stop is None else min(stop, self.n_scans)
        k = max(stop - start, 0)
        n = self.angles.size
        poses = self.poses[start:stop].astype(np.float64)
        offsets = np.arange(k + 1, dtype=np.int64) * n
        angles = np.tile(self.angles, k)
        ranges = self.ranges[start:stop].reshape(-1).astype(np.float64)
        return (poses, offsets, angles, ranges, np.full(k, self.laser.range_min),
                np.full(k, self.laser.max_range))

    def batches(self, batch: int = 2000) -> Iterator[tuple[np.ndarray, ...]]:
        """:meth:`packed` in consecutive batches of ``batch`` scans."""
        for s in range(0, self.n_scans, batch):
            yield self.packed(s, s + batch)

    def scans(self) -> Iterator[Scan]:
        """The scans as :class:`imac.Scan` objects (laser pose, ranges as measured)."""
        lz = self.laser
        for k in range(self.n_scans):
            yield Scan(time=float(self.times[k]), pose=tuple(self.poses[k]),  # type: ignore[arg-type]
                       angles=self.angles, ranges=self.ranges[k].astype(np.float64),
                       range_min=lz.range_min, range_max=lz.max_range)

    def integrate_into(self, imac_map: object, batch: int = 2000) -> None:
        """Feed every scan to ``imac_map.integrate_arrays`` in batches (with their times)."""
        for s, args in zip(range(0, self.n_scans, batch), self.batches(batch), strict=True):
            imac_map.integrate_arrays(  # type: ignore[attr-defined]
                *args, times=self.times[s:s + batch])


def simulate(preset_or_config: str | SimConfig, seed: int = 0, **overrides: object
             ) -> SimResult:
    """Simulate a run: build the world for ``seed``, drive the robot, cast and perturb scans.

    Args:
        preset_or_config: a preset name (see :data:`PRESETS`) or a :class:`SimConfig`.
        seed: seed of ``numpy.random.default_rng``; the layout, traffic, schedules, noise and
            dropouts all derive from it.
        overrides: :meth:`SimConfig.replace` changes (``laser_<field>`` for the laser).
    """
    cfg = get_preset(preset_or_config) if isinstance(preset_or_config, str) else preset_or_config
    if overrides:
        cfg = cfg.replace(**overrides)
    world, robot = build_world(cfg, seed)
    lz = cfg.laser
    times = np.arange(cfg.n_scans, dtype=np.float64) / lz.rate
    xy = robot.position(times)
    true_robot = np.column_stack([xy, robot.heading(times)])
    true_laser = compose(true_robot, lz.offset)
    angles = lz.angles()
    true_ranges = cast_scans(world, true_laser, times, angles, lz.max_range)
    noise_rng = np.random.default_rng([seed, 1])
    ranges = add_noise(true_ranges, lz, noise_rng)
    logged = true_robot.copy()
    if cfg.pose_noise_xy > 0 or cfg.pose_noise_theta > 0:
        logged[:, :2] += noise_rng.normal(0.0, cfg.pose_noise_xy, (times.size, 2))
        logged[:, 2] += noise_rng.normal(0.0, cfg.pose_noise_theta, times.size)
        logged[:, 2] = np.arctan2(np.sin(logged[:, 2]), np.cos(logged[:, 2]))
    logged_laser = compose(logged, lz.offset)
    tv = robot.velocity(times)
    dth = np.diff(true_robot[:, 2], append=true_robot[-1:, 2])
    rv = np.arctan2(np.sin(dth), np.cos(dth)) * lz.rate
    return SimResult(cfg, seed, world, robot, times, logged_laser, logged, true_laser, true_robot,
                     ranges, angles, np.column_stack([tv, rv]))
