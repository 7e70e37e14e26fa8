"""Objects from cells that change together (the paper's future work: cells that communicate).

A single chain cannot tell a door from a pallet slot, a flickering wall face from noise, or a
floor cell a person crossed once from a floor cell with a stray hit: their rates can be the
same. Their *neighbours* tell them apart. This module groups the state changes (events) of
the cells over the whole log into objects and classifies the objects by shape, footprint
and timing. Pure functions over arrays; no I/O.

The input is the event log: for every change of a cell's state (free -> occupied or
occupied -> free), the cell (flat index into the map's ``(rows, cols)`` window) and the scan
index. A cell is observed at most once per scan, so it changes at most once per scan.

1. **Episodes** (:func:`episodes`): two events are linked when their cells are 8-neighbours
   (or the same cell) and their scans are at most ``max_gap`` scans apart; the connected
   components of the links are episodes: one door opening, one pallet placed, one walk of a
   person (its footprint changes the cells along its path scan after scan).
2. **Moving episodes**: an episode whose footprint travels, the centroid of its first
   events and the centroid of its last events at least ``min_travel`` metres apart, is a
   person or a vehicle. Every cell it changed is crossed (:data:`ObjectClass.MOVING`).
3. **Objects** (:func:`group_objects`): the cells of the stationary episodes are joined into
   objects (cells of one episode are one object; episodes sharing a cell are one object),
   and each object is classified from its episodes:

   - one cell in every episode (the cell changed with no partner): **noise**;
   - the episodes change on average less than ``min_coherence`` of the object's cells (a
     surface whose cells change a few at a time: a wall face under pose noise): **flicker**;
   - a thin segment, at most ``door_thickness`` metres across its main axis and at least
     ``door_length`` along it, that opens and shuts as one: **door**;
   - otherwise a compact blob that changes as one: **pallet** (semi-static).

   The cells crossed by moving episodes and not in a door or pallet object form, per
   8-connected region, **moving** objects (a path).
4. **Refinement** (:func:`refine_classes`): door cells become door-like (class 5), pallet
   cells semi-static (4), crossed cells dynamic (3) even if crossed once; noise and flicker
   leave Table I's class. Static-occupied cells of a pallet or door object that changed
   fewer than ``min_changes`` times keep their class.

Object class codes (the ``object_class`` layer; 0 where a cell is in no object):
0 none, 1 door, 2 pallet (semi-static object), 3 moving (person / vehicle path), 4 noise
(a change with no partner), 5 flicker (a surface changing a few cells at a time).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numba as nb
import numpy as np
import numpy.typing as npt

from .classes import CellClass

__all__ = ["OBJECT_CLASS_NAMES", "ObjectClass", "ObjectInfo", "ObjectParams", "Objects",
           "episodes", "group_objects", "refine_classes"]

_JIT = {"cache": True, "nogil": True, "fastmath": False, "error_model": "numpy"}


class ObjectClass(IntEnum):
    """Codes of the ``object_class`` layer."""

    NONE = 0
    DOOR = 1
    PALLET = 2
    MOVING = 3
    NOISE = 4
    FLICKER = 5


OBJECT_CLASS_NAMES: dict[int, str] = {0: "none", 1: "door", 2: "pallet", 3: "moving",
                                      4: "noise", 5: "flicker"}


@dataclass(frozen=True)
class ObjectParams:
    """Parameters of the grouping (lengths in metres, gaps in scans, fractions 0..1).

    ``max_gap``: events at most this many scans apart link (a person moving a cell every
    other scan still links). ``min_travel``: an episode whose footprint moves this far is
    moving. ``door_thickness`` / ``door_length``: the door test on an object's extent across
    and along its principal axis. ``min_coherence``: the mean fraction of an object's cells
    its episodes change, below which it is flicker. ``min_changes``: episodes an object
    needs before it overrides a static-occupied cell's class.
    """

    max_gap: int = 2
    min_travel: float = 0.4
    door_thickness: float = 0.25
    door_length: float = 0.6
    min_coherence: float = 0.35
    min_changes: int = 2


@dataclass(frozen=True)
class ObjectInfo:
    """One object: ``id`` (>= 1), ``object_class`` (an :class:`ObjectClass` code), ``cells``
    (number of cells), ``bbox`` (``row_min, col_min, row_max, col_max`` in the window,
    inclusive), ``changes`` (episodes: times the object changed), ``first_scan`` /
    ``last_scan`` (scan indices of its first and last event); ``bbox_m`` (``x_min, y_min,
    x_max, y_max`` in metres, the cells' outer edges) where the map filled it in."""

    id: int
    object_class: int
    cells: int
    bbox: tuple[int, int, int, int]
    changes: int
    first_scan: int
    last_scan: int
    bbox_m: tuple[float, float, float, float] | None = None

    @property
    def class_name(self) -> str:
        """The object class's name."""
        return OBJECT_CLASS_NAMES[self.object_class]


@dataclass(frozen=True)
class Objects:
    """Result of :func:`group_objects`: ``labels`` (int32 ``(rows, cols)``, object id, 0 none),
    ``classes`` (uint8 ``(rows, cols)``, the cell's object class), ``crossed`` (bool
    ``(rows, cols)``: changed by a moving episode) and ``table`` (one :class:`ObjectInfo` per
    id, in id order)."""

    labels: npt.NDArray[np.int32]
    classes: npt.NDArray[np.uint8]
    crossed: npt.NDArray[np.bool_]
    table: list[ObjectInfo]


# ----------------------------------------------------------------------------- union-find


@nb.njit(**_JIT)
def _find(parent: np.ndarray, i: int) -> int:
    root = i
    while parent[root] != root:
        root = parent[root]
    while parent[i] != root:  # path compression
        nxt = parent[i]
        parent[i] = root
        i = nxt
    return root


@nb.njit(**_JIT)
def _link_events(keys: np.ndarray, rows: np.ndarray, cols: np.ndarray, scans: np.ndarray,
                 width: int, height: int, max_gap: int, parent: np.ndarray) -> None:
    """Union every pair of events (sorted by ``key = scan * cells + cell``) whose cells are
    8-neighbours or equal and whose scans differ by at most ``max_gap``."""
    n = keys.size
    ncells = np.int64(width) * np.int64(height)
    for i in range(n):
        parent[i] = i
    for i in range(n):
        r = rows[i]
        c = cols[i]
        for ds in range(0, max_gap + 1):
            s = scans[i] - ds
            if s < 0:
                break
            for dr in range(-1, 2):
                rr = r + dr
                if rr < 0 or rr >= height:
                    continue
                for dc in range(-1, 2):
                    cc = c + dc
                    if cc < 0 or cc >= width:
                        continue
                    if ds == 0 and (dr > 0 or (dr == 0 and dc >= 0)):
                        continue  # same scan: each pair once (and not with itself)
                    k = s * ncells + rr * width + cc
                    j = np.searchsorted(keys, k)
                    if j < n and keys[j] == k:
                        a = _find(parent, i)
                        b = _find(parent, j)
                        if a != b:
                            if a < b:
                                parent[b] = a
                            else:
                                parent[a] = b
    for i in range(n):
        parent[i] = _find(parent, i)


@nb.njit(**_JIT)
def _label8(mask: np.ndarray, width: int, height: int, out: np.ndarray) -> int:
    """8-connected components of the flat boolean ``mask``: labels 1..n into ``out`` (0
    outside), in order of first cell; returns n."""
    stack = np.empty(mask.size, np.int64)
    n = 0
    for start in range(mask.size):
        if not mask[start] or out[start] != 0:
            continue
        n += 1
        out[start] = n
        top = 0
        stack[0] = start
        top = 1
        while top > 0:
            top -= 1
            i = stack[top]
            r = i // width
            c = i - r * width
            for dr in range(-1, 2):
                rr = r + dr
                if rr < 0 or rr >= height:
                    continue
                for dc in range(-1, 2):
                    cc = c + dc
                    if cc < 0 or cc >= width:
                        continue
                    j = rr * width + cc
                    if mask[j] and out[j] == 0:
                        out[j] = n
                        stack[top] = j
                        top += 1
    return n


def episodes(cells: npt.ArrayLike, scans: npt.ArrayLike, shape: tuple[int, int],
             max_gap: int = 2) -> npt.NDArray[np.int64]:
    """Episode label (0..E-1, in order of first event) of every event.

    Args:
        cells: flat cell indices (``row * cols + col``) of the events.
        scans: scan indices of the events (a cell changes at most once per scan; duplicates
            of a (scan, cell) pair are one event).
        shape: ``(rows, cols)`` of the window.
        max_gap: events of 8-neighbouring (or equal) cells at most this many scans apart link.
    """
    cells = np.asarray(cells, np.int64).reshape(-1)
    scans = np.asarray(scans, np.int64).reshape(-1)
    if cells.shape != scans.shape:
        raise ValueError("cells and scans must have the same length")
    height, width = int(shape[0]), int(shape[1])
    if cells.size == 0:
        return np.zeros(0, np.int64)
    if cells.min() < 0 or cells.max() >= height * width or scans.min() < 0:
        raise ValueError("event cells must lie in the window and scans be >= 0")
    keys = scans * np.int64(height * width) + cells
    order = np.argsort(keys, kind="stable")
    k = keys[order]
    parent = np.empty(k.size, np.int64)
    _link_events(k, (cells[order] // width), (cells[order] % width), scans[order], width,
                 height, int(max_gap), parent)
    # relabel 0..E-1 by first occurrence in key order (scan, then cell)
    _, first, inv = np.unique(parent, return_index=True, return_inverse=True)
    rank = np.empty(first.size, np.int64)
    rank[np.argsort(first, kind="stable")] = np.arange(first.size)
    out = np.empty(cells.size, np.int64)
    out[order] = rank[inv.reshape(-1)]
    return out


def _principal_extent(rows: np.ndarray, cols: np.ndarray) -> tuple[float, float]:
    """Extent (cells, end to end, plus one) of a set of cells along and across its principal
    axis."""
    if rows.size == 1:
        return 1.0, 1.0
    pts = np.column_stack([rows, cols]).astype(np.float64)
    pts -= pts.mean(axis=0)
    cov = pts.T @ pts / pts.shape[0]
    _, vec = np.linalg.eigh(cov)
    major = pts @ vec[:, 1]
    minor = pts @ vec[:, 0]
    return float(np.ptp(major) + 1.0), float(np.ptp(minor) + 1.0)


def group_objects(cells: npt.ArrayLike, scans: npt.ArrayLike, shape: tuple[int, int],
                  resolution: float, params: ObjectParams | None = None) -> Objects:
    """Group the event log into objects and classify them (the module docstring's steps 1-3).

    Args:
        cells, scans: the events (flat cell index, scan index), any order.
        shape: ``(rows, cols)`` of the window the cells index.
        resolution: cell size (m).
        params: the grouping's parameters (:class:`ObjectParams`).
    """
    p = params or ObjectParams()
    cells = np.asarray(cells, np.int64).reshape(-1)
    scans = np.asarray(scans, np.int64).reshape(-1)
    height, width = int(shape[0]), int(shape[1])
    labels = np.zeros(height * width, np.int32)
    oclass = np.zeros(height * width, np.uint8)
    crossed = np.zeros(height * width, bool)
    if cells.size == 0:
        return Objects(labels.reshape(shape), oclass.reshape(shape), crossed.reshape(shape), [])
    ep = episodes(cells, scans, shape, p.max_gap)
    n_ep = int(ep.max()) + 1
    order = np.lexsort((scans, ep))  # by episode, then scan
    e_sorted = ep[order]
    bounds = np.flatnonzero(np.diff(e_sorted)) + 1
    starts = np.concatenate([[0], bounds])
    ends = np.concatenate([bounds, [e_sorted.size]])
    moving = np.zeros(n_ep, bool)
    n_cells_ep = np.zeros(n_ep, np.int64)
    travel_cells = p.min_travel / resolution
    for e, (a, b) in enumerate(zip(starts, ends, strict=True)):
        idx = order[a:b]
        c = cells[idx]
        uc = np.unique(c)
        n_cells_ep[e] = uc.size
        if uc.size < 2:
            continue
        s = scans[idx]
        if s[-1] == s[0]:
            continue
        # centroids of the first and the last quarter of the episode's time
        q = 0.25 * (s[-1] - s[0])
        head = s <= s[0] + q
        tail = s >= s[-1] - q
        r, cc = c // width, c % width
        d = np.hypot(r[head].mean() - r[tail].mean(), cc[head].mean() - cc[tail].mean())
        moving[e] = d >= travel_cells
    ev_moving = moving[ep]
    crossed[np.unique(cells[ev_moving])] = True
    # stationary episodes: union their (distinct) cells; episodes sharing a cell join
    st = ~ev_moving
    st_cells, st_ep = cells[st], ep[st]
    pairs = np.unique(np.column_stack([st_ep, st_cells]), axis=0) if st_cells.size else \
        np.zeros((0, 2), np.int64)
    ucells, cinv = np.unique(pairs[:, 1], return_inverse=True)
    cinv = cinv.reshape(-1)
    # union-find over the distinct cells: the cells of one episode are one object
    parent = np.arange(ucells.size, dtype=np.int64)
    if pairs.shape[0]:
        first_of_ep = {}
        for e, ci in zip(pairs[:, 0].tolist(), cinv.tolist(), strict=True):
            f = first_of_ep.setdefault(e, ci)
            if f != ci:
                a, b = _find(parent, f), _find(parent, ci)
                if a != b:
                    parent[max(a, b)] = min(a, b)
    roots = np.array([_find(parent, i) for i in range(ucells.size)], np.int64)
    _, obj_of_cell = np.unique(roots, return_inverse=True)
    obj_of_cell = obj_of_cell.reshape(-1)
    n_obj = int(obj_of_cell.max()) + 1 if obj_of_cell.size else 0
    # per object: its cells, its episodes (with their cell counts) and its scans
    ep_obj = np.full(n_ep, -1, np.int64)
    if pairs.shape[0]:
        ep_obj[pairs[:, 0]] = obj_of_cell[cinv]
    table: list[ObjectInfo] = []
    obj_cells = [[] for _ in range(n_obj)]
    for ci, o in enumerate(obj_of_cell.tolist()):
        obj_cells[o].append(int(ucells[ci]))
    ep_first = np.full(n_ep, np.iinfo(np.int64).max)
    ep_last = np.full(n_ep, -1)
    np.minimum.at(ep_first, ep, scans)
    np.maximum.at(ep_last, ep, scans)
    eps_of_obj = [[] for _ in range(n_obj)]
    for e in np.flatnonzero(ep_obj >= 0).tolist():
        eps_of_obj[int(ep_obj[e])].append(e)
    next_id = 1
    for o in range(n_obj):
        oc = np.asarray(obj_cells[o], np.int64)
        es = np.asarray(eps_of_obj[o], np.int64)
        r, c = oc // width, oc % width
        if n_cells_ep[es].max() < 2:
            kind = ObjectClass.NOISE
        elif float(np.mean(n_cells_ep[es] / oc.size)) < p.min_coherence:
            kind = ObjectClass.FLICKER
        else:
            along, across = _principal_extent(r, c)
            if (across * resolution <= p.door_thickness
                    and along * resolution >= p.door_length):
                kind = ObjectClass.DOOR
            else:
                kind = ObjectClass.PALLET
        labels[oc] = next_id
        oclass[oc] = kind
        table.append(ObjectInfo(next_id, int(kind), int(oc.size),
                                (int(r.min()), int(c.min()), int(r.max()), int(c.max())),
                                int(es.size), int(ep_first[es].min()), int(ep_last[es].max())))
        next_id += 1
    # moving objects: 8-connected regions of crossed cells outside doors and pallets
    free_cross = crossed & ~np.isin(oclass, (ObjectClass.DOOR, ObjectClass.PALLET))
    if free_cross.any():
        reg = np.zeros(height * width, np.int64)
        n_reg = int(_label8(free_cross, width, height, reg))
        ev_reg = reg[cells]
        for k in range(1, n_reg + 1):
            sel = np.flatnonzero(reg == k)
            r, c = sel // width, sel % width
            evk = ev_moving & (ev_reg == k)
            n_changes = int(np.unique(ep[evk]).size)
            labels[sel] = next_id
            oclass[sel] = ObjectClass.MOVING
            table.append(ObjectInfo(next_id, int(ObjectClass.MOVING), int(sel.size),
                                    (int(r.min()), int(c.min()), int(r.max()), int(c.max())),
                                    n_changes, int(scans[evk].min()), int(scans[evk].max())))
            next_id += 1
    return Objects(labels.reshape(shape), oclass.reshape(shape), crossed.reshape(shape), table)


def refine_classes(classes: npt.ArrayLike, objects: Objects, min_changes: int = 2
                   ) -> npt.NDArray[np.uint8]:
    """Per-cell classes refined by their object (the module docstring's step 4).

    Door cells become door-like (5), pallet cells semi-static (4), cells a moving episode
    crossed dynamic (3); a static-occupied cell of an object that changed fewer than
    ``min_changes`` times, and cells of noise and flicker objects, keep their class; unknown
    cells (0) stay unknown.
    """
    out = np.array(classes, np.uint8, copy=True)
    oc = objects.classes
    changes = np.zeros(len(objects.table) + 1, np.int64)
    for info in objects.table:
        changes[info.id] = info.changes
    few = changes[objects.labels] < min_changes
    known = out != CellClass.UNKNOWN
    keep_static = (out == CellClass.STATIC_OCCUPIED) & few
    crossed = objects.crossed & known & ~np.isin(oc, (ObjectClass.DOOR, ObjectClass.PALLET))
    out[crossed] = CellClass.DYNAMIC
    out[(oc == ObjectClass.PALLET) & known & ~keep_static] = CellClass.SEMI_STATIC
    out[(oc == ObjectClass.DOOR) & known & ~keep_static] = CellClass.SEMI_STATIC_OCCUPIED
    return out


def record_events_by_scan(imac_map: object, poses: np.ndarray, offsets: np.ndarray,
                          angles: np.ndarray, ranges: np.ndarray, range_min: np.ndarray,
                          range_max: np.ndarray) -> npt.NDArray[np.int64]:
    """Integrate a packed batch one scan at a time and return its events (the reference).

    Every scan is integrated on its own (``integrate_arrays`` with one scan) and the cells
    whose ``last_state`` changed between known states (free <-> occupied; a first observation
    is no event) are the scan's events. Returns an ``(E, 3)`` int64 array of
    ``(lattice column i, lattice row j, scan index)``, the scan index counted from the map's
    ``n_scans`` before the call. Slow (one call per scan and a comparison of the window):
    the map records events itself; this is the plain definition its record is tested on.
    """
    m = imac_map
    out: list[np.ndarray] = []
    for k in range(poses.shape[0]):
        before = m.state.last_state.copy()  # type: ignore[attr-defined]
        oc0 = m.origin_cell  # type: ignore[attr-defined]
        scan = m.n_scans  # type: ignore[attr-defined]
        a, b = offsets[k], offsets[k + 1]
        m.integrate_arrays(poses[k:k + 1], np.array([0, b - a], np.int64),  # type: ignore[attr-defined]
                           angles[a:b], ranges[a:b], range_min[k:k + 1], range_max[k:k + 1])
        after = m.state.last_state  # type: ignore[attr-defined]
        oc = m.origin_cell  # type: ignore[attr-defined]
        prev = np.full(after.shape, -1, np.int8)
        dj, di = oc0[1] - oc[1], oc0[0] - oc[0]
        prev[dj:dj + before.shape[0], di:di + before.shape[1]] = before
        rows, cols = np.nonzero((prev >= 0) & (after >= 0) & (prev != after))
        if rows.size:
            out.append(np.column_stack([cols + oc[0], rows + oc[1],
                                        np.full(rows.size, scan, np.int64)]))
    return np.concatenate(out) if out else np.zeros((0, 3), np.int64)
