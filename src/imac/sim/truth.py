"""Ground truth per grid cell, from the world's geometry over time (never from the laser).

The truth lives on the map's lattice (SPEC 0): cell ``(i, j)`` covers
``[i*res, (i+1)*res) x [j*res, (j+1)*res)``, arrays ``[row, col] = [j - j0, i - i0]``.

A shape *occupies* a cell according to the occupancy rule (``occupancy=``):

- ``"overlap"`` (the default, the standard occupancy-grid meaning, Elfes; and the sensor
  model's: a hit is counted in the cell that contains the surface point): the shape covers a
  part of the cell of positive area. For a rectangle ``[x0, x1] x [y0, y1]`` these are the
  cells ``floor(x0/res) .. ceil(x1/res) - 1``, by rows likewise (a face on a cell edge
  occupies only the cells on the shape's side of it); for a disc the cells whose square is at
  a distance below the radius from its centre. A cell a face passes through is occupied, so
  every noise-free hit on a face lands in an occupied cell (but for a face exactly on a cell
  edge, whose hits fall in the cell on the edge's upper side; the presets shift their layout
  so that faces avoid cell edges).
- ``"centre"`` (the rule of the first sessions, kept for comparison): the cell's centre lies
  in the closed shape (for a rectangle the cells ``ceil(x0/res - 1/2) .. floor(x1/res -
  1/2)``; for a disc the cells whose centre is within the radius). A face cell that is mostly
  free is then free in the truth although the face's hits land in it (the map sees such a
  cell flip between states: grazing beams cross its free part).

Exact edges are decided with a margin of ``1e-9`` cells. The rule applies to every shape the
truth stamps: static boxes, timed rectangles (slots, doors) and agents (people are discs;
vehicles are rectangles that :meth:`imac.sim.World.agent_shapes` gives axis-aligned, snapped
to the dominant axis of the heading, and the laser casts the same rectangles, so truth and
laser agree on them). The rule is stored in the truth file (``occupancy``; a file without
it was written with ``"centre"``). The 1-cell tolerance of :mod:`imac.evaluate` absorbs
the remaining half-cell ambiguity of faces for the static map.

Arrays (all ``(H, W)``):

- ``class``: the core's codes (:class:`imac.classes.CellClass`), by precedence
  static occupied (2) > door (5) > semi-static (4) > dynamic (3) > static free (1):
  wall / rack cells are 2; door cells are 5; cells of a pallet / cage slot are 4; cells an
  agent (person, vehicle) covered at some scan are 3; every other cell is 1. A door or slot
  cell whose state never changed over the scans takes the class of its constant state
  (occupied throughout: 2; free throughout: the next cause down). Truth never assigns
  6 (sensor noise) or 0 (unknown).
- ``occupied_fraction``: the fraction of scan times at which the cell was occupied (summed
  over causes and clipped at 1; the presets keep causes apart, so overlaps are rare).
- ``occupied_end``: occupied at the time of the last scan.
- ``observable``: a true (noise-free, from the true laser pose) ray passed through or ended
  in the cell at some traced scan; ``observations_possible``: the number of scans in which one
  did; ``hits_possible``: the number of scans in which a true ray ended in the cell on a
  hit (the cell was seen occupied). Rays are traced for every ``stride``-th scan and the
  counts are multiplied by ``stride``
  (an estimate when ``stride > 1``; ``stride`` is stored).
- ``entries_seen`` / ``exits_seen``: the changes of state such a perfect sensor saw, scan by
  scan over the traced scans (free -> occupied / occupied -> free; a cell is seen occupied in
  a scan when a true ray ended in it on a hit, free when rays only passed through it). Not
  scaled by ``stride``: with ``stride > 1`` they are the changes between traced scans.
- ``classes_seen``: ``class`` restricted to what the sensor could know (see
  :func:`seen_classes`): a dynamic cell needs ``dynamic_min_events`` (2) seen entries, a slot
  or door cell at least one seen change; otherwise it takes the class of what was seen of it
  (static occupied if ever hit, else static free). ``class`` itself is unchanged and stays
  the geometric truth; :mod:`imac.evaluate` scores both. ``dynamic_min_events=1`` is the
  reading issue 20 asks for (a cell a moving object was seen crossing once is dynamic);
  ``benchmarks/objects_eval.py`` scores both readings (docs/EVALUATION.md, session 7).

The inputs are the world, the scan times, the true laser poses and the beam geometry: the
measured ranges and the logged (noisy) poses are never used.
"""

# ruff: noqa: RUF046
# (numba kernels take positional arrays; int() casts kept for numba)
from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numba as nb
import numpy as np

from ..classes import CellClass
from ..geometry import GridWindow, window_for_cells
from .laser import cast_scans
from .world import World

if TYPE_CHECKING:
    from .presets import SimResult

__all__ = ["Truth", "compute_truth", "truth_for_window"]

_JIT = {"cache": True, "nogil": True}
#: a truth-dynamic cell counts as dynamic in ``classes_seen`` when a perfect sensor saw it
#: become occupied at least this many times (see the module docstring)
DYNAMIC_MIN_EVENTS = 2
_EPS = 1e-9
#: the occupancy rules (see the module docstring); the first is the default
OCCUPANCY_RULES = ("overlap", "centre")


@dataclass(eq=False)
class Truth:
    """Per-cell ground truth on a window of the lattice (see the module docstring)."""

    origin_cell: tuple[int, int]
    resolution: float
    classes: np.ndarray
    occupied_fraction: np.ndarray
    occupied_end: np.ndarray
    observable: np.ndarray
    observations_possible: np.ndarray
    stride: int = 1
    hits_possible: np.ndarray | None = None
    entries_seen: np.ndarray | None = None
    exits_seen: np.ndarray | None = None
    classes_seen: np.ndarray | None = None
    dynamic_min_events: int = DYNAMIC_MIN_EVENTS
    #: the occupancy rule the shapes were stamped with (``"overlap"`` or ``"centre"``)
    occupancy: str = "overlap"

    @property
    def shape(self) -> tuple[int, int]:
        """``(rows, cols)``."""
        return self.classes.shape  # type: ignore[return-value]

    @property
    def window(self) -> GridWindow:
        """The lattice window of the arrays."""
        h, w = self.shape
        return GridWindow(int(self.origin_cell[0]), int(self.origin_cell[1]), w, h,
                          self.resolution)

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write a compressed ``.npz`` (no pickle) with the arrays and the lattice."""
        np.savez_compressed(
            path, origin_cell=np.array(self.origin_cell, np.int64),
            resolution=np.float64(self.resolution), stride=np.int64(self.stride),
            **{"class": self.classes}, occupied_fraction=self.occupied_fraction,
            occupied_end=self.occupied_end, observable=self.observable,
            observations_possible=self.observations_possible,
            hits_possible=(self.hits_possible if self.hits_possible is not None
                           else np.zeros(self.shape, np.int64)),
            dynamic_min_events=np.int64(self.dynamic_min_events),
            occupancy=np.array(self.occupancy),
            **{name: getattr(self, name) for name in ("entries_seen", "exits_seen",
                                                       "classes_seen")
               if getattr(self, name) is not None})

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> Truth:
        """Read a file written by :meth:`save`."""
        with np.load(path, allow_pickle=False) as z:
            oc = z["origin_cell"]
            return cls((int(oc[0]), int(oc[1])), float(z["resolution"]),
                       z["class"].astype(np.uint8),
                       z["occupied_fraction"], z["occupied_end"].astype(bool),
                       z["observable"].astype(bool), z["observations_possible"],
                       int(z["stride"]) if "stride" in z else 1,
                       z.get("hits_possible", None), z.get("entries_seen", None),
                       z.get("exits_seen", None),
                       z["classes_seen"].astype(np.uint8) if "classes_seen" in z else None,
                       int(z["dynamic_min_events"]) if "dynamic_min_events" in z
                       else DYNAMIC_MIN_EVENTS,
                       # files of the first sessions have no rule: they used the centre rule
                       str(z["occupancy"]) if "occupancy" in z else "centre")


# ------------------------------------------------------------------------- kernels
@nb.njit(**_JIT)
def _rect_range(a0, a1, res, overlap):
    """First and last cell index (along one axis) a rectangle ``[a0, a1]`` occupies."""
    if overlap:
        # cell n covers [n res, (n+1) res): positive-length overlap with [a0, a1]
        return (int(math.floor(a0 / res + _EPS)), int(math.ceil(a1 / res - _EPS)) - 1)
    # the cell centre (n + 1/2) res lies in [a0, a1]
    return (int(math.ceil(a0 / res - 0.5 - _EPS)), int(math.floor(a1 / res - 0.5 + _EPS)))


@nb.njit(**_JIT)
def _stamp_rect(x0, y0, x1, y1, res, i0, j0, w, h, k, stamp, count, ever, overlap):
    ia, ib = _rect_range(x0, x1, res, overlap)
    ja, jb = _rect_range(y0, y1, res, overlap)
    ia = max(ia - i0, 0)
    ib = min(ib - i0, w - 1)
    ja = max(ja - j0, 0)
    jb = min(jb - j0, h - 1)
    for r in range(ja, jb + 1):
        for c in range(ia, ib + 1):
            if stamp[r, c] != k:
                stamp[r, c] = k
                count[r, c] += 1
                ever[r, c] = 1


@nb.njit(**_JIT)
def _disc_in(c, r, cx, cy, rad, res, overlap):
    """Whether a disc occupies cell ``(c, r)`` (absolute lattice indices)."""
    if overlap:
        # distance from the centre to the cell's square below the radius
        dx = max(c * res - cx, 0.0, cx - (c + 1) * res)
        dy = max(r * res - cy, 0.0, cy - (r + 1) * res)
        lim = rad - _EPS * res
        return lim > 0.0 and dx * dx + dy * dy < lim * lim
    dx = (c + 0.5) * res - cx
    dy = (r + 0.5) * res - cy
    return dx * dx + dy * dy <= rad * rad


@nb.njit(**_JIT)
def _stamp_disc(cx, cy, rad, res, i0, j0, w, h, k, stamp, count, ever, overlap):
    ia = max(int(math.floor((cx - rad) / res + _EPS)) - i0, 0)
    ib = min(int(math.floor((cx + rad) / res + _EPS)) - i0, w - 1)
    ja = max(int(math.floor((cy - rad) / res + _EPS)) - j0, 0)
    jb = min(int(math.floor((cy + rad) / res + _EPS)) - j0, h - 1)
    for r in range(ja, jb + 1):
        for c in range(ia, ib + 1):
            if _disc_in(c + i0, r + j0, cx, cy, rad, res, overlap) and stamp[r, c] != k:
                stamp[r, c] = k
                count[r, c] += 1
                ever[r, c] = 1


@nb.njit(**_JIT)
def _agents_kernel(discs, rects, res, i0, j0, w, h, k_base, stamp, count, ever, overlap):
    for k in range(discs.shape[0]):
        kk = k_base + k
        for q in range(discs.shape[1]):
            _stamp_disc(discs[k, q, 0], discs[k, q, 1], discs[k, q, 2], res, i0, j0, w, h, kk,
                        stamp, count, ever, overlap)
        for q in range(rects.shape[1]):
            _stamp_rect(rects[k, q, 0], rects[k, q, 1], rects[k, q, 2], rects[k, q, 3], res, i0,
                        j0, w, h, kk, stamp, count, ever, overlap)


@nb.njit(**_JIT)
def _visit(i, j, i0, j0, w, h, k, buf):
    """Count one observation of cell (i, j) in scan k (once per scan) and the change it shows.

    ``buf[r, c]`` holds, in one cache line: 0 the last scan that observed the cell, 1 the
    observation count, 2 the last scan with a hit in it, 3 the hit count, 4 the last seen
    state (-1 never, 0 free, 1 occupied), 5 the entry and 6 the exit events seen. The cell
    is seen occupied in scan k when a true ray ended in it on a hit (marked before the
    traversal: occupied wins, as in the map's update).
    """
    c = i - i0
    r = j - j0
    if 0 <= c < w and 0 <= r < h and buf[r, c, 0] != k:
        buf[r, c, 0] = k
        buf[r, c, 1] += 1
        s = 1 if buf[r, c, 2] == k else 0
        p = buf[r, c, 4]
        if p == 0 and s == 1:
            buf[r, c, 5] += 1
        elif p == 1 and s == 0:
            buf[r, c, 6] += 1
        buf[r, c, 4] = s


@nb.njit(**_JIT)
def _rays_kernel(poses, cos_a, sin_a, ranges, max_range, res, i0, j0, w, h, k_base, buf):
    """Amanatides-Woo traversal of every true ray, scans in order (``buf``: see ``_visit``)."""
    for k in range(poses.shape[0]):
        kk = k_base + k
        px = poses[k, 0]
        py = poses[k, 1]
        ct = math.cos(poses[k, 2])
        st = math.sin(poses[k, 2])
        # pass 1: the cells seen occupied in this scan
        for b in range(cos_a.shape[0]):
            rr = ranges[k, b]
            if rr < max_range:
                dxu = ct * cos_a[b] - st * sin_a[b]
                dyu = st * cos_a[b] + ct * sin_a[b]
                c = int(math.floor((px + dxu * rr) / res)) - i0
                r = int(math.floor((py + dyu * rr) / res)) - j0
                if 0 <= c < w and 0 <= r < h and buf[r, c, 2] != kk:
                    buf[r, c, 2] = kk
                    buf[r, c, 3] += 1
        # pass 2: every cell a ray passed through or ended in
        for b in range(cos_a.shape[0]):
            dxu = ct * cos_a[b] - st * sin_a[b]
            dyu = st * cos_a[b] + ct * sin_a[b]
            rr = ranges[k, b]
            if not rr < max_range:
                rr = max_range
            ex = px + dxu * rr
            ey = py + dyu * rr
            i = int(math.floor(px / res))
            j = int(math.floor(py / res))
            ie = int(math.floor(ex / res))
            je = int(math.floor(ey / res))
            dx = ex - px
            dy = ey - py
            sx = 1 if dx > 0 else -1
            sy = 1 if dy > 0 else -1
            if dx != 0.0:
                tdx = res / abs(dx)
                bx = (i + 1) * res if dx > 0 else i * res
                tmx = (bx - px) / dx
            else:
                tdx = np.inf
                tmx = np.inf
            if dy != 0.0:
                tdy = res / abs(dy)
                by = (j + 1) * res if dy > 0 else j * res
                tmy = (by - py) / dy
            else:
                tdy = np.inf
                tmy = np.inf
            _visit(i, j, i0, j0, w, h, kk, buf)
            n = abs(ie - i) + abs(je - j)
            for _ in range(n):
                if tmx < tmy:
                    if i == ie:
                        j += sy
                        tmy += tdy
                    else:
                        i += sx
                        tmx += tdx
                elif j == je:
                    i += sx
                    tmx += tdx
                else:
                    j += sy
                    tmy += tdy
                _visit(i, j, i0, j0, w, h, kk, buf)


# ------------------------------------------------------------------------- truth
def _rect_cells(box: np.ndarray, win: GridWindow, overlap: bool = True
                ) -> tuple[slice, slice] | None:
    """The window slices of the cells the rectangle ``(x0, y0, x1, y1)`` occupies."""
    res = win.resolution
    ia, ib = _rect_range(float(box[0]), float(box[2]), res, overlap)
    ja, jb = _rect_range(float(box[1]), float(box[3]), res, overlap)
    ia = max(ia - win.i0, 0)
    ib = min(ib - win.i0, win.width - 1)
    ja = max(ja - win.j0, 0)
    jb = min(jb - win.j0, win.height - 1)
    if ia > ib or ja > jb:
        return None
    return slice(ja, jb + 1), slice(ia, ib + 1)


def default_window(world: World, resolution: float, margin: float = 2.0) -> GridWindow:
    """The window covering the world's bounds plus ``margin`` metres."""
    lo = math.floor(-margin / resolution)
    return window_for_cells(lo, math.floor((world.width + margin) / resolution), lo,
                            math.floor((world.height + margin) / resolution), resolution)


def compute_truth(world: World, times: np.ndarray, true_laser_poses: np.ndarray,
                  angles: np.ndarray, max_range: float, window: GridWindow,
                  stride: int = 1, chunk: int = 8192,
                  dynamic_min_events: int = DYNAMIC_MIN_EVENTS,
                  occupancy: str = "overlap") -> Truth:
    """Truth on ``window`` from the geometry at the scan ``times`` (s).

    Args:
        world: the geometry and schedules.
        times: ``(K,)`` scan times (s).
        true_laser_poses: ``(K, 3)`` noise-free laser poses (m, m, rad), for observability.
        angles: ``(n,)`` beam bearings (rad, laser frame); max_range: the laser's range (m).
        window: the lattice window (resolution included) of the output.
        stride: trace rays for every ``stride``-th scan only (observability).
        dynamic_min_events: entries a perfect sensor must see for ``classes_seen`` to keep a
            truth-dynamic cell dynamic.
        occupancy: the occupancy rule, ``"overlap"`` (a shape occupies every cell it covers
            a part of) or ``"centre"`` (the cells whose centre it contains); see the module
            docstring.
    """
    if occupancy not in OCCUPANCY_RULES:
        raise ValueError(f"occupancy must be one of {OCCUPANCY_RULES}, got {occupancy!r}")
    ov = occupancy == "overlap"
    times = np.asarray(times, np.float64)
    k_all = times.size
    res = window.resolution
    h, w = window.shape
    stride = max(int(stride), 1)
    count = np.zeros((h, w), np.int64)
    # static
    static = np.zeros((h, w), bool)
    for box in world.static_boxes():
        sl = _rect_cells(box, window, ov)
        if sl is not None:
            static[sl] = True
    # timed rectangles (piecewise constant): exact counts of present scans
    door = np.zeros((h, w), bool)
    semi = np.zeros((h, w), bool)
    const_occ = np.zeros((h, w), bool)
    end = static.copy()
    for tr in world.timed:
        sl = _rect_cells(np.asarray(tr.box), window, ov)
        if sl is None:
            continue
        pres = tr.present(times)
        n_on = int(pres.sum())
        count[sl] += n_on
        if pres[-1]:
            end[sl] = True
        if 0 < n_on < k_all:
            (door if tr.is_door else semi)[sl] = True
        elif n_on == k_all:
            const_occ[sl] = True
    # agents: every scan
    stamp = np.full((h, w), -1, np.int64)
    dyn = np.zeros((h, w), np.uint8)
    for s in range(0, k_all, chunk):
        e = min(s + chunk, k_all)
        discs, rects = world.agent_shapes(times[s:e])
        _agents_kernel(discs, rects, res, window.i0, window.j0, w, h, s, stamp, count, dyn, ov)
    d_end, r_end = world.agent_shapes(times[-1:])
    end_dyn = np.zeros((h, w), np.uint8)
    _agents_kernel(d_end, r_end, res, window.i0, window.j0, w, h, 0, np.full((h, w), -1, np.int64),
                   np.zeros((h, w), np.int64), end_dyn, ov)
    end |= end_dyn.astype(bool)
    frac = np.minimum(count / max(k_all, 1), 1.0).astype(np.float32)
    frac[static] = 1.0
    cls = np.full((h, w), CellClass.STATIC_FREE, np.uint8)
    cls[dyn.astype(bool)] = CellClass.DYNAMIC
    cls[semi] = CellClass.SEMI_STATIC
    cls[door] = CellClass.SEMI_STATIC_OCCUPIED
    cls[static | (const_occ & ~semi & ~door)] = CellClass.STATIC_OCCUPIED
    # observability from true rays
    idx = np.arange(0, k_all, stride)
    buf = np.zeros((h, w, 7), np.int64)
    buf[:, :, (0, 2, 4)] = -1
    a = np.asarray(angles, np.float64)
    poses = np.asarray(true_laser_poses, np.float64)
    for s in range(0, idx.size, chunk):
        sel = idx[s:s + chunk]
        rng_true = cast_scans(world, poses[sel], times[sel], a, max_range)
        _rays_kernel(poses[sel], np.cos(a), np.sin(a), rng_true, float(max_range), res,
                     window.i0, window.j0, w, h, s, buf)
    obs, hits = buf[:, :, 1].copy(), buf[:, :, 3].copy()
    ent, exi = buf[:, :, 5].copy(), buf[:, :, 6].copy()
    del buf
    seen = seen_classes(cls, ent, exi, hits, dynamic_min_events)
    return Truth((window.i0, window.j0), res, cls, frac, end, obs > 0, obs * stride, stride,
                 hits * stride, ent, exi, seen, int(dynamic_min_events), occupancy)


def seen_classes(classes: np.ndarray, entries: np.ndarray, exits: np.ndarray,
                 hits: np.ndarray, dynamic_min_events: int = DYNAMIC_MIN_EVENTS) -> np.ndarray:
    """``classes_seen``: the geometric classes, demoted where the sensor never saw the change.

    A dynamic cell with fewer than ``dynamic_min_events`` seen entries, and a slot or door
    cell with no seen change at all, takes the class of what a perfect sensor saw of it:
    static occupied if a true ray ever ended in it on a hit (a slot only ever seen full, a
    door only ever seen closed), static free otherwise (a pallet interior, a lane crossed
    unseen). Static free and static occupied cells are unchanged.
    """
    out = classes.copy()
    ev = entries + exits
    const = np.where(hits > 0, CellClass.STATIC_OCCUPIED, CellClass.STATIC_FREE).astype(np.uint8)
    dyn = (classes == CellClass.DYNAMIC) & (entries < dynamic_min_events)
    out[dyn] = CellClass.STATIC_FREE
    timed = ((classes == CellClass.SEMI_STATIC) | (classes == CellClass.SEMI_STATIC_OCCUPIED)) \
        & (ev == 0)
    out[timed] = const[timed]
    return out


def truth_for_window(sim: SimResult, window: GridWindow | tuple[tuple[int, int], tuple[int, int]]
                     | None = None, resolution: float | None = None,
                     stride: int | None = None, max_traced: int = 10_000,
                     dynamic_min_events: int = DYNAMIC_MIN_EVENTS,
                     occupancy: str = "overlap") -> Truth:
    """Truth of a simulated run on a lattice window.

    Args:
        sim: the run; only its world, times, true laser poses and beam geometry are read.
        window: a :class:`imac.geometry.GridWindow` (e.g. ``imac_map.window``), or
            ``((i0, j0), (rows, cols))`` with ``resolution``; default: the world's bounds
            plus 2 m at ``resolution``.
        resolution: cell size (m) when ``window`` is not a ``GridWindow``.
        stride: trace every ``stride``-th scan for observability (default: so that at most
            ``max_traced`` scans are traced).
        dynamic_min_events, occupancy: see :func:`compute_truth` (``occupancy``: the
            occupancy rule, ``"overlap"`` or ``"centre"``).
    """
    if isinstance(window, GridWindow):
        win = window
    else:
        if resolution is None:
            raise ValueError("resolution is required unless window is a GridWindow")
        if window is None:
            win = default_window(sim.world, resolution)
        else:
            (i0, j0), (rows, cols) = window
            win = GridWindow(int(i0), int(j0), int(cols), int(rows), float(resolution))
    if stride is None:
        stride = max(1, math.ceil(sim.n_scans / max_traced))
    return compute_truth(sim.world, sim.times, sim.true_poses, sim.angles, sim.laser.max_range,
                         win, stride, dynamic_min_events=dynamic_min_events, occupancy=occupancy)
