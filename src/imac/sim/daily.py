"""Wall-clock schedules: a multi-day warehouse run whose world follows the hour of the day.

The world of :mod:`imac.sim.presets` (walls, racks, pallet slots, doors in the top wall) with
schedules in local time (``utc_offset`` s east of UTC, as ``MapConfig.time_utc_offset``):

- **day doors**: every door is open (absent) from ``door_open_hour`` to ``door_close_hour``
  and shut (present) at night; each day's opening and closing are jittered by
  ``Normal(0, schedule_jitter)`` seconds;
- **night pallets**: a fraction ``night_fraction`` of the slots gets a pallet put down at
  ``pallet_down_hour`` and taken away at ``pallet_up_hour`` the next morning (jittered the
  same way); the other slots follow the time-independent renewal process of the presets;
- **day-shift traffic**: ``n_people`` people and ``n_vehicles`` vehicles walk the aisles from
  ``shift_start_hour`` to ``shift_end_hour`` and are parked far outside the building (out of
  laser range) otherwise;
- **night patrol**: ``n_night_people`` people walk the aisles from ``pallet_down_hour`` to
  ``pallet_up_hour``;
- the robot patrols the whole aisle graph all day, a scan every ``scan_period`` s; scan times
  are Unix seconds from ``start_unix`` (default 2026-03-02 12:00 UTC, so the run crosses
  midnight ``days`` times).

The truth per hour of day (:func:`hourly_truth`) is computed from the geometry: for every cell
covered by exactly one timed rectangle and by no static one, the fraction of each hour of the
day (over all days of the run) that the rectangle is present; static cells are 1 at every
hour, floor cells (no shape ever, nor any agent's path within ``floor_margin``) 0.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from ..geometry import GridWindow
from .laser import LaserSpec, add_noise, cast_scans, compose
from .presets import SimConfig, SimResult, _layout, _place, _walk
from .truth import _rect_cells, default_window
from .world import Agent, TimedRect, Trajectory, World, alternating_toggles

__all__ = ["DAILY_PRESETS", "DailyConfig", "HourlyTruth", "build_daily_world", "hourly_truth",
           "simulate_daily"]

_PARK = (-5000.0, -5000.0)  # where off-shift agents wait: far beyond any laser's range


@dataclass(frozen=True)
class DailyConfig:
    """A multi-day run (see the module docstring; hours are local, 0..24, seconds are s)."""

    name: str = "daily"
    base: SimConfig = field(default_factory=lambda: SimConfig(
        name="daily", width=36.0, height=24.0, n_rack_rows=4, n_doors=2,
        laser=LaserSpec(n_beams=181, max_range=12.0, rate=0.5)))
    days: float = 3.0
    scan_period: float = 2.0
    start_unix: float = 1772452800.0  # 2026-03-02 12:00:00 UTC
    utc_offset: float = 0.0
    door_open_hour: float = 7.0
    door_close_hour: float = 19.0
    pallet_down_hour: float = 22.0
    pallet_up_hour: float = 6.0
    night_fraction: float = 0.5
    schedule_jitter: float = 900.0
    shift_start_hour: float = 8.0
    shift_end_hour: float = 18.0
    n_people: int = 4
    n_vehicles: int = 1
    n_night_people: int = 1

    def replace(self, **changes: object) -> DailyConfig:
        """A copy with fields changed; ``base_<field>`` keys change the base layout."""
        base = {k[5:]: v for k, v in changes.items() if k.startswith("base_")}
        rest = {k: v for k, v in changes.items() if not k.startswith("base_")}
        if base:
            rest["base"] = dataclasses.replace(self.base, **base)
        return dataclasses.replace(self, **rest)

    @property
    def n_scans(self) -> int:
        """Scans in the run."""
        return int(self.days * 86400.0 / self.scan_period)


DAILY_PRESETS: dict[str, DailyConfig] = {
    "daily": DailyConfig(),
    "daily_b": DailyConfig(name="daily_b", base=SimConfig(
        name="daily_b", width=30.0, height=30.0, n_rack_rows=6, aisle_width=3.2,
        rack_fraction=0.55, transpose=True, n_doors=2,
        laser=LaserSpec(n_beams=181, max_range=12.0, rate=0.5)), utc_offset=3600.0),
}
"""``daily`` is developed on; ``daily_b`` (another layout, local time UTC+1) is held out."""


def _local_days(cfg: DailyConfig) -> tuple[float, int]:
    """Unix time of the local midnight before the start, and the number of days to cover."""
    t0 = cfg.start_unix + cfg.utc_offset
    midnight = math.floor(t0 / 86400.0) * 86400.0 - cfg.utc_offset
    n = math.ceil((cfg.start_unix + cfg.days * 86400.0 - midnight) / 86400.0) + 1
    return midnight, n


def _daily_toggles(cfg: DailyConfig, rng: np.random.Generator, on_hour: float,
                   off_hour: float) -> tuple[np.ndarray, bool]:
    """Toggle times (Unix s) of an object present from ``on_hour`` to ``off_hour`` (local,
    wrapping past midnight when ``off_hour < on_hour``), and its presence at the start."""
    midnight, n = _local_days(cfg)
    spans = []
    for d in range(-1, n):
        a = midnight + d * 86400.0 + on_hour * 3600.0 + rng.normal(0.0, cfg.schedule_jitter)
        length = ((off_hour - on_hour) % 24.0) * 3600.0
        b = midnight + d * 86400.0 + on_hour * 3600.0 + length + rng.normal(
            0.0, cfg.schedule_jitter)
        spans.append((a, max(b, a + 60.0)))
    t_start = cfg.start_unix
    t_end = cfg.start_unix + cfg.days * 86400.0
    toggles: list[float] = []
    present = False
    for a, b in spans:
        if b <= t_start:
            continue
        if a <= t_start:
            present = True
        else:
            toggles.append(a)
        if b < t_end + 86400.0:
            toggles.append(b)
    return np.array(sorted(toggles), np.float64), present


def _shift_trajectory(walk: Trajectory, spans: list[tuple[float, float]]) -> Trajectory:
    """The walk during ``spans`` (Unix s), parked at :data:`_PARK` outside them."""
    ts: list[float] = []
    xs: list[tuple[float, float]] = []
    for a, b in spans:
        inside = (walk.t > a) & (walk.t < b)
        ts += [a - 1e-3, a]
        pa = walk.position([a])[0]
        xs += [_PARK, (float(pa[0]), float(pa[1]))]
        ts += list(walk.t[inside])
        xs += [tuple(p) for p in walk.xy[inside]]
        pb = walk.position([b])[0]
        ts += [b, b + 1e-3]
        xs += [(float(pb[0]), float(pb[1])), _PARK]
    if not ts:
        return Trajectory(np.array([0.0]), np.array([_PARK]))
    return Trajectory(np.array(ts), np.array(xs))


def _spans(cfg: DailyConfig, on_hour: float, off_hour: float) -> list[tuple[float, float]]:
    midnight, n = _local_days(cfg)
    length = ((off_hour - on_hour) % 24.0) * 3600.0
    return [(midnight + d * 86400.0 + on_hour * 3600.0,
             midnight + d * 86400.0 + on_hour * 3600.0 + length) for d in range(-1, n)]


def build_daily_world(cfg: DailyConfig, seed: int) -> tuple[World, Trajectory, np.ndarray]:
    """The world, the robot's true trajectory (Unix s) and a bool per timed rectangle (True:
    a night pallet) for ``cfg`` and ``seed``."""
    base = cfg.base
    rng = np.random.default_rng(seed)
    lay = _layout(base, rng)
    t0 = cfg.start_unix
    dur = cfg.days * 86400.0
    agents: list[Agent] = []
    day = _spans(cfg, cfg.shift_start_hour, cfg.shift_end_hour)
    night = _spans(cfg, cfg.pallet_down_hour, cfg.pallet_up_hour)
    kinds = (["person"] * cfg.n_people + ["vehicle"] * cfg.n_vehicles
             + ["patrol"] * cfg.n_night_people)
    for kind in kinds:
        person = kind != "vehicle"
        speed = (base.person_speed * rng.uniform(0.8, 1.2) if person
                 else base.vehicle_speed * rng.uniform(0.85, 1.15))
        seq = _walk(lay.nodes, lay.edges, speed * (dur + 2 * 86400.0), rng,
                    start=int(rng.integers(len(lay.nodes))), cover=kind == "patrol")
        path = lay.nodes[seq].copy()
        if person:
            path = path + rng.choice([-0.6, 0.6])
        pauses = np.where(rng.random(len(path)) < base.pause_probability,
                          rng.exponential(base.pause_mean, len(path)), 0.0)
        walk = Trajectory.from_path(path, speed, pauses, t0=t0 - 86400.0)
        traj = _shift_trajectory(walk, night if kind == "patrol" else day)
        size = (base.person_radius, base.person_radius) if person else base.vehicle_size
        agents.append(Agent("person" if person else "vehicle", size, traj))
    timed: list[TimedRect] = []
    is_night: list[bool] = []
    p_on = base.slot_on_mean / (base.slot_on_mean + base.slot_off_mean)
    for box, _kind in lay.slots:
        if rng.random() < cfg.night_fraction:
            tog, on = _daily_toggles(cfg, rng, cfg.pallet_down_hour, cfg.pallet_up_hour)
            timed.append(TimedRect(box, "pallet", tog, on))
            is_night.append(True)
        else:
            on = bool(rng.random() < p_on)
            tog = t0 + alternating_toggles(rng, dur, base.slot_on_mean, base.slot_off_mean,
                                           start_on=on, min_on=base.slot_min_on,
                                           min_off=base.slot_min_off)
            timed.append(TimedRect(box, _kind, tog, on))
            is_night.append(False)
    for box in lay.doors:
        # a door is present while shut: shut from the closing hour to the opening hour
        tog, on = _daily_toggles(cfg, rng, cfg.door_close_hour, cfg.door_open_hour)
        timed.append(TimedRect(box, "door", tog, on))
        is_night.append(False)
    seq = _walk(lay.nodes, lay.edges, base.robot_speed * dur + 20.0, rng, start=0, cover=True)
    robot = Trajectory.from_path(lay.nodes[seq], base.robot_speed, t0=t0)
    statics, timed, agents, robot, w, h = _place(lay.statics, timed, agents, robot,
                                                 (base.width, base.height), base.transpose,
                                                 base.shift)
    world = World(w, h, tuple(statics), tuple(agents), tuple(timed), name=cfg.name,
                  meta={"seed": seed})
    return world, robot, np.array(is_night, bool)


def simulate_daily(preset_or_config: str | DailyConfig = "daily", seed: int = 0,
                   **overrides: object) -> SimResult:
    """Simulate a multi-day run; ``times`` are Unix seconds. ``world.meta["night"]`` holds
    the night-pallet flag of every timed rectangle, ``world.meta["daily"]`` the config."""
    cfg = (DAILY_PRESETS[preset_or_config] if isinstance(preset_or_config, str)
           else preset_or_config)
    if overrides:
        cfg = cfg.replace(**overrides)
    world, robot, night = build_daily_world(cfg, seed)
    world.meta.update(night=night, daily=cfg)
    lz = cfg.base.laser
    times = cfg.start_unix + np.arange(cfg.n_scans, dtype=np.float64) * cfg.scan_period
    xy = robot.position(times)
    true_robot = np.column_stack([xy, robot.heading(times)])
    true_laser = compose(true_robot, lz.offset)
    angles = lz.angles()
    true_ranges = cast_scans(world, true_laser, times, angles, lz.max_range)
    noise_rng = np.random.default_rng([seed, 1])
    ranges = add_noise(true_ranges, lz, noise_rng)
    tv = robot.velocity(times)
    return SimResult(cfg.base, seed, world, robot, times, true_laser.copy(), true_robot.copy(),
                     true_laser, true_robot, ranges, angles,
                     np.column_stack([tv, np.zeros_like(tv)]))


@dataclass(frozen=True)
class HourlyTruth:
    """Truth per hour of the day on a window (arrays ``[row, col]`` of the window).

    Attributes:
        window: the lattice window.
        hourly: ``(bins, H, W)`` float64 fraction of each hour (local) a shape covers the
            cell; NaN where the cell is not one of the evaluated kinds.
        kind: ``(H, W)`` uint8: 0 other, 1 static structure, 2 floor, 3 door, 4 night pallet,
            5 other semi-static slot.
        observed: ``(bins, H, W)`` int32 observations of the cell by noise-free rays of every
            ``stride``-th scan in each hour (times ``stride``): where a cell-hour can be judged
            (a pallet's inside is never seen while it stands there).
        hits: ``(bins, H, W)`` int32 hits of those rays per hour (times ``stride``).
    """

    window: GridWindow
    hourly: np.ndarray
    kind: np.ndarray
    observed: np.ndarray
    hits: np.ndarray

    KINDS = ("other", "static", "floor", "door", "night_pallet", "slot")

    def solid(self, present: float = 0.95, ratio: float = 0.5) -> np.ndarray:
        """``(H, W)`` cells a laser sees occupied while their shape stands: over the hours
        the truth has them present at least ``present`` of the time, at least ``ratio`` of the
        noise-free rays' observations are hits (a door's or pallet's face cells; inner cells
        are never seen, and a cell the shape covers only a sliver of is mostly seen free)."""
        on = self.hourly >= present
        obs = np.where(on, self.observed, 0).sum(axis=0)
        hit = np.where(on, self.hits, 0).sum(axis=0)
        return (obs > 0) & (hit >= ratio * np.maximum(obs, 1))


def hourly_truth(sim: SimResult, window: GridWindow | None = None, *, bins: int = 24,
                 resolution: float = 0.1, step: float = 30.0, floor_margin: float = 0.8,
                 stride: int = 4) -> HourlyTruth:
    """The truth per hour of day of a :func:`simulate_daily` run (see the module docstring).

    ``step`` (s) samples the schedules; ``floor_margin`` (m) keeps floor cells that far from
    any agent's path and any shape.
    """
    cfg: DailyConfig = sim.world.meta["daily"]  # type: ignore[assignment]
    night = np.asarray(sim.world.meta["night"], bool)
    win = window if window is not None else default_window(sim.world, resolution)
    res = win.resolution
    shape = win.shape
    t = np.arange(sim.times[0], sim.times[-1] + 1e-9, step)
    hour = np.floor(((t + cfg.utc_offset) % 86400.0) / (86400.0 / bins)).astype(np.int64)
    n_static = np.zeros(shape, np.int32)
    for box in sim.world.static_boxes():
        sl = _rect_cells(box, win)
        if sl is not None:
            n_static[sl] += 1
    n_timed = np.zeros(shape, np.int32)
    owner = np.full(shape, -1, np.int64)
    for n, box in enumerate(sim.world.timed_boxes()):
        sl = _rect_cells(box, win)
        if sl is not None:
            n_timed[sl] += 1
            owner[sl] = n
    # agents' swept paths, dilated by the margin: not floor
    swept = np.zeros(shape, bool)
    for a in sim.world.agents:
        tr = a.trajectory
        sel = (tr.t >= t[0] - 1) & (tr.t <= t[-1] + 1)
        xy = tr.xy[sel]
        if xy.shape[0] < 2:
            continue
        a, b = xy[:-1], xy[1:]
        keep = (np.abs(a).max(axis=1) < 1000.0) & (np.abs(b).max(axis=1) < 1000.0)
        a, b = a[keep], b[keep]
        n = np.ceil(np.hypot(*(b - a).T) / (0.5 * res)).astype(np.int64) + 1
        seg = np.repeat(np.arange(a.shape[0]), n)
        frac = (np.arange(seg.size) - np.repeat(np.cumsum(n) - n, n)) / np.repeat(
            np.maximum(n - 1, 1), n)
        p = a[seg] + (b[seg] - a[seg]) * frac[:, None]
        c = np.floor(p[:, 0] / res).astype(np.int64) - win.i0
        r = np.floor(p[:, 1] / res).astype(np.int64) - win.j0
        ok = (c >= 0) & (c < shape[1]) & (r >= 0) & (r < shape[0])
        swept[r[ok], c[ok]] = True
    grow = math.ceil((floor_margin + 1.0) / res)
    near = _dilate(swept, grow)
    shapes = (n_static > 0) | (n_timed > 0)
    near |= _dilate(shapes, math.ceil(floor_margin / res))
    kind = np.zeros(shape, np.uint8)
    kind[n_static > 0] = 1
    kind[~near] = 2
    single = (n_timed == 1) & (n_static == 0) & ~_dilate(swept, 0)
    timed = sim.world.timed
    per_rect = np.full((len(timed), bins), np.nan)
    counts = np.bincount(hour, minlength=bins).astype(np.float64)
    for n, r in enumerate(timed):
        pres = r.present(t).astype(np.float64)
        per_rect[n] = np.bincount(hour, weights=pres, minlength=bins) / np.maximum(counts, 1)
    is_door = np.array([r.is_door for r in timed], bool)
    sel = single & (owner >= 0)
    kind[sel & is_door[np.maximum(owner, 0)]] = 3
    kind[sel & night[np.maximum(owner, 0)]] = 4
    kind[sel & ~is_door[np.maximum(owner, 0)] & ~night[np.maximum(owner, 0)]] = 5
    hourly = np.full((bins, *shape), np.nan)
    hourly[:, kind == 1] = 1.0
    hourly[:, kind == 2] = 0.0
    rows, cols = np.nonzero(kind >= 3)
    hourly[:, rows, cols] = per_rect[owner[rows, cols]].T
    observed, hits = _observed_per_bin(sim, win, bins, cfg.utc_offset, stride)
    return HourlyTruth(win, hourly, kind, observed, hits)


def _observed_per_bin(sim: SimResult, win: GridWindow, bins: int, utc_offset: float,
                      stride: int) -> tuple[np.ndarray, np.ndarray]:
    """``(bins, H, W)`` observations and hits by noise-free rays of every ``stride``-th
    scan."""
    from .truth import _rays_kernel

    h, w = win.shape
    a = np.asarray(sim.angles, np.float64)
    lz = sim.laser
    idx = np.arange(0, sim.n_scans, max(int(stride), 1))
    hour = np.floor(((sim.times[idx] + utc_offset) % 86400.0) / (86400.0 / bins)).astype(int)
    out = np.zeros((bins, h, w), np.int32)
    hits = np.zeros((bins, h, w), np.int32)
    buf = np.zeros((h, w, 7), np.int64)
    for b in range(bins):
        sel = idx[hour == b]
        if sel.size == 0:
            continue
        buf[:] = 0
        buf[:, :, (0, 2, 4)] = -1
        for s in range(0, sel.size, 8192):
            part = sel[s:s + 8192]
            true = cast_scans(sim.world, sim.true_poses[part], sim.times[part], a, lz.max_range)
            _rays_kernel(sim.true_poses[part], np.cos(a), np.sin(a), true, float(lz.max_range),
                         win.resolution, win.i0, win.j0, w, h, s, buf)
        out[b] = (buf[:, :, 1] * stride).astype(np.int32)
        hits[b] = (buf[:, :, 3] * stride).astype(np.int32)
    return out, hits


def _dilate(mask: np.ndarray, r: int) -> np.ndarray:
    """``mask`` grown by ``r`` cells (a square structuring element)."""
    out = mask.copy()
    if r <= 0:
        return out
    for axis in (0, 1):
        acc = out.copy()
        for s in range(1, r + 1):
            acc |= np.roll(out, s, axis=axis)
            acc |= np.roll(out, -s, axis=axis)
        out = acc
    return out
