"""Objects from cells that change together (the paper's future work: cells that communicate).

A single chain cannot tell a door from a pallet slot, a flickering wall face from noise, or a
floor cell a person crossed once from a floor cell with a stray hit: their rates can be the
same. Their *neighbours* tell them apart. This module groups the state changes (events) of
the cells over the whole log into objects and classifies the objects by shape, footprint
and timing. Pure functions over arrays; no I/O.

The input is the event log: for every change of a cell's state (free -> occupied or
occupied -> free), the cell (flat index into the map's ``(rows, cols)`` window) and the scan
index. A cell is observed at most once per scan, so it changes at most once per scan.

0. **Occlusions** (:func:`occluded_events`, with the sensor's position of every scan): a
   wall cell hidden behind a passer-by is not a change of the wall. A cell is hit by some
   beams and grazed by others; when a person blocks the beams that ended in it, a grazing
   beam observes it free, and it is occupied again when the person has gone. An event of a
   cell that is not floor, in a scan in which (or after which) a floor cell at least
   ``occlusion_margin`` in front of it on the sensor's ray was occupied, is an occlusion:
   the map leaves those events out of the grouping and their share out of the cell's
   counters for the classes (:func:`discount_occlusions`, ``IMacMap.class_counters``).
1. **Episodes** (:func:`episodes`): two events are linked when their cells are 8-neighbours
   (or the same cell) and their scans are at most ``max_gap`` scans apart; the connected
   components of the links are episodes: one door opening, one pallet placed, one walk of a
   person (its footprint changes the cells along its path scan after scan).
2. **Moving episodes**: an episode whose footprint travels, the centroid of its first
   events and the centroid of its last events at least ``min_travel`` metres apart, is a
   person or a vehicle. Every cell it changed is crossed (:data:`ObjectClass.MOVING`).
3. **Crossings** (with ``floor``): the floor events are linked again over
   ``crossing_link`` metres (a far person's hits in consecutive scans are not
   8-neighbours); a linked group that changed two or more cells crossed them, even once,
   except beside static structure; a group that changed a burst of cells in one scan and did
   not travel is a thing put down or taken away (a pallet), not a crossing.
4. **Objects** (:func:`group_objects`): with ``rates``, the *solids* first: cells that
   changed in a burst (``burst_length`` metres of one episode in one scan: a leaf opening, a
   pallet placed) with rates slower than a surface's jitter, and the cells put down on; an
   8-connected group of them is a **door** when it is a thin 0.6-2.5 m segment with a wall
   line continuing beyond both ends, else a **pallet** (semi-static). A leaf may enter as
   fast as a quiet wall jitters but not as fast as its own wall: structure cells entering
   at less than ``leaf_contrast`` of the burst-free structure around them join a group
   only as door candidates (dropped unless it is a door a quarter of whose cells changed
   in bursts); a thin group with a wall line beside it along its length is a wall's face,
   neither door nor pallet. The cells of the other
   stationary episodes are joined into objects (cells of one episode are one object;
   episodes sharing a cell are one object), classified from their episodes:

   - one cell in every episode (the cell changed with no partner), or a group that is
     neither flicker nor solid: **noise**;
   - the episodes change on average less than ``min_coherence`` of the object's cells (a
     surface whose cells change a few at a time: a wall face under pose noise): **flicker**;
   - without ``rates`` (the shape alone, session 5's reading): a thin segment, at most
     ``door_thickness`` metres across its main axis and at least ``door_length`` along it,
     is a **door**, another compact blob a **pallet**.

   The crossed cells not in a door or pallet form, per 8-connected region, **moving**
   objects (a path).
5. **Refinement** (:func:`refine_classes`): door cells become door-like (class 5), pallet
   cells semi-static (4), crossed cells that Table I calls static free dynamic (3) even if
   crossed once, flicker cells their surface class; noise leaves Table I's class, except
   that a cell Table I calls door-like whose changes never had a partner (a beam that now
   and then returns nothing) is static occupied: a leaf opens and shuts as one.

Object class codes (the ``object_class`` layer; 0 where a cell is in no object):
0 none, 1 door, 2 pallet (semi-static object), 3 moving (person / vehicle path), 4 noise
(a change with no partner), 5 flicker (a surface changing a few cells at a time).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

import numba as nb
import numpy as np
import numpy.typing as npt

from .classes import CellClass, ClassThresholds
from .structure import grow, label8

__all__ = ["OBJECT_CLASS_NAMES", "SURFACE_THRESHOLDS", "ObjectClass", "ObjectInfo",
           "ObjectParams", "Objects", "discount_occlusions", "episodes", "event_directions",
           "group_objects", "occluded_events", "record_events_by_scan", "refine_classes",
           "refine_noise", "structure_fringe"]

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

    Crossings (floor cells something passed over): floor events link over
    ``crossing_link`` metres (a person moves 0.1 m a scan at 12.5 Hz, a vehicle 0.2 m: the
    cells it changes in consecutive scans are not 8-neighbours) and the ``max_gap``; a
    linked group that changed at least two cells crossed them. Solids (doors, pallets): a
    *burst* is at least ``burst_length`` metres of cells (as a cell count) of one episode
    changing in one scan (a leaf opening, a pallet placed or taken); a solid cell had a
    burst and rates slower than a surface's jitter (revealed lambda_entry below
    ``solid_entry``, lambda_exit below ``solid_exit``, stationary occupancy at least
    ``solid_occupancy``); an 8-connected group of solid cells is a door when it is thin
    (``door_thickness``), ``door_length`` to ``door_max_length`` long and a wall line of
    static structure continues beyond both its ends (starting within ``door_wall_gap``: a
    leaf in a wall), else a pallet. A floor group that changed at least ``placement_length``
    metres of cells in one scan, did not travel ``min_travel``, changed at most twice as
    many cells as in that scan and each of them at most four times on average is a pallet
    put down or taken away: its cells are solid if their entry rate is below ``solid_entry``
    and their exit rate below ``solid_exit`` or still the prior (a stay seen too rarely).

    Pose and range noise (with ``structure``): ``noise_band`` (m) is how far a hit of static
    structure lands off it under the pose / range uncertainty. The floor cells within it of
    structure (Chebyshev distance ``floor(noise_band / resolution)`` cells, at least one) are
    the structure's *fringe*: their events are the structure's hits landing a few
    centimetres off, and the whole line of them changes in the scans whose pose is off. They
    take part in no crossing or placement (a person's track beside a rack does not link
    through the rack's fringe into one group, a line of fringe cells hit in one scan is not a
    pallet put down), an episode is judged moving by its cells outside the fringe, and a
    fringe cell is crossed only where one of its changes came with a change of a crossed
    cell beside it (8-neighbours, ``max_gap`` scans: a passer-by's arc reaching into the
    fringe). 0: the session-7 reading (the crossings alone stop one cell short of
    structure, after linking).

    ``occlusion_margin``: metres in front of a cell a floor cell must be occupied for the
    cell's change in that scan to be an occlusion (:func:`occluded_events`; 0 turns the test
    off); 0.3 m, the foreground margin of the leg_tracker reference. ``leaf_contrast`` /
    ``leaf_window``: a structure cell whose revealed entry rate is below ``leaf_contrast``
    times the mean of the structure cells without bursts within ``leaf_window`` metres is a
    door candidate (0 turns it off; 0.6 and 1.5 m, chosen on demo:0: its missed leaf
    entered at 0.37-0.44, the wall around it at 0.8).
    """

    max_gap: int = 2
    min_travel: float = 0.4
    door_thickness: float = 0.25
    door_length: float = 0.6
    min_coherence: float = 0.35
    min_changes: int = 2
    crossing_link: float = 0.15
    burst_length: float = 0.5
    solid_entry: float = 0.3
    solid_exit: float = 0.1
    solid_occupancy: float = 0.5
    door_max_length: float = 2.5
    door_wall_gap: float = 0.15
    placement_length: float = 0.8
    placement_spread: float = 4.0
    placement_repeats: float = math.inf
    noise_band: float = 0.0
    occlusion_margin: float = 0.3
    leaf_contrast: float = 0.6
    leaf_window: float = 1.5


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


@nb.njit(**_JIT)
def _union_groups(group: np.ndarray, item: np.ndarray, parent: np.ndarray) -> None:
    """Union the items of each group (``group`` sorted; ``parent`` initialised by the caller)
    and leave every item's root in ``parent``."""
    first = -1
    for i in range(group.size):
        if i == 0 or group[i] != group[i - 1]:
            first = item[i]
            continue
        a = _find(parent, first)
        b = _find(parent, item[i])
        if a != b:
            if a < b:
                parent[b] = a
            else:
                parent[a] = b
    for i in range(parent.size):
        parent[i] = _find(parent, i)


_BLOCK = 8  # cells per side of the occlusion sweep's coarse blocks


@nb.njit(**_JIT)
def _block_add(cnt: np.ndarray, c: int, width: int, bw: int, bh: int, v: int) -> None:
    """Add ``v`` to the coarse block of cell ``c`` and its 8 neighbour blocks."""
    br = (c // width) // _BLOCK
    bc = (c % width) // _BLOCK
    for dr in range(-1, 2):
        r = br + dr
        if r < 0 or r >= bh:
            continue
        for dc in range(-1, 2):
            q = bc + dc
            if 0 <= q < bw:
                cnt[r * bw + q] += v


@nb.njit(**_JIT)
def _occlusion_sweep(cell: np.ndarray, scan: np.ndarray, dest: np.ndarray, test: np.ndarray,
                     occluder: np.ndarray, occ: np.ndarray, ox: np.ndarray, oy: np.ndarray,
                     width: int, height: int, margin: float, fresh: int, stand2: float,
                     out: np.ndarray) -> None:
    """``out[e]`` for events in scan order: a ``test`` cell's event in a scan in which, or
    the scan before which, an ``occluder`` cell at least ``margin`` cells in front of it on
    the ray from the scan's sensor position (within half a cell across) was occupied.
    ``occ`` (per cell, modified) holds the occluders' states before their first event; the
    sweep keeps it at the state of the scan before, adds the scan's entries, tests, then
    takes its exits. Coarse blocks count the occupied occluders in and around them, so the
    walk skips ``_BLOCK - 1`` cells where none is near."""
    bw = (width + _BLOCK - 1) // _BLOCK
    bh = (height + _BLOCK - 1) // _BLOCK
    cnt = np.zeros(bw * bh, np.int64)
    since = np.full(occ.size, -(1 << 40), np.int64)  # scan of the occluder's last change
    for c in range(occ.size):
        if occ[c]:
            _block_add(cnt, c, width, bw, bh, 1)
    n = cell.size
    i = 0
    while i < n:
        s = scan[i]
        j = i
        while j < n and scan[j] == s:
            j += 1
        for e in range(i, j):
            c = cell[e]
            if occluder[c]:
                since[c] = s  # it arrives, or leaves in this scan
            if occluder[c] and dest[e] == 1 and not occ[c]:
                occ[c] = True
                _block_add(cnt, c, width, bw, bh, 1)
        still = s > 0 and (ox[s] - ox[s - 1]) ** 2 + (oy[s] - oy[s - 1]) ** 2 <= stand2
        for e in range(i, j):
            c = cell[e]
            if not test[c] or not still:
                continue
            tx = (c % width) + 0.5
            ty = (c // width) + 0.5
            dx = tx - ox[s]
            dy = ty - oy[s]
            length = math.sqrt(dx * dx + dy * dy)
            ux = dx / max(length, 1e-12)
            uy = dy / max(length, 1e-12)
            t = margin
            found = False
            while t < length and not found:
                px = tx - ux * t
                py = ty - uy * t
                ix = math.floor(px)
                iy = math.floor(py)
                if 0 <= ix < width and 0 <= iy < height \
                        and cnt[(iy // _BLOCK) * bw + ix // _BLOCK] == 0:
                    t += _BLOCK - 1.0  # no occupied occluder within _BLOCK cells
                    continue
                for k in range(3):
                    off = 0.5 * (k - 1)
                    qx = math.floor(px - uy * off)
                    qy = math.floor(py + ux * off)
                    if 0 <= qx < width and 0 <= qy < height and occ[qy * width + qx] \
                            and s - since[qy * width + qx] <= fresh:
                        found = True
                        break
                t += 0.5
            out[e] = found
        for e in range(i, j):
            c = cell[e]
            if occluder[c] and dest[e] == 0 and occ[c]:
                occ[c] = False
                _block_add(cnt, c, width, bw, bh, -1)
        i = j


def event_directions(cells: npt.ArrayLike, scans: npt.ArrayLike,
                     last_state: npt.ArrayLike) -> npt.NDArray[np.int8]:
    """The state (1 occupied, 0 free) each event leads to: a cell's changes alternate, and
    its last one led to its ``last_state`` (flat, the map's: -1 unknown is read as occupied)."""
    cells = np.asarray(cells, np.int64).reshape(-1)
    scans = np.asarray(scans, np.int64).reshape(-1)
    last = np.asarray(last_state).reshape(-1)
    out = np.zeros(cells.size, np.int8)
    if cells.size == 0:
        return out
    order = np.lexsort((scans, cells))
    c = cells[order]
    n = c.size
    # position from the end within the cell's run of events
    run_end = np.empty(n, np.int64)
    brk = np.flatnonzero(np.diff(c)) + 1
    ends = np.append(brk, n) - 1
    run_end[:] = np.repeat(ends, np.diff(np.concatenate([[0], ends + 1])))
    back = run_end - np.arange(n)
    final = (last[c] != 0).astype(np.int8)
    out[order] = np.where(back % 2 == 0, final, 1 - final)
    return out


def occluded_events(cells: npt.ArrayLike, scans: npt.ArrayLike, shape: tuple[int, int],
                    resolution: float, origins: npt.ArrayLike, last_state: npt.ArrayLike,
                    floor: npt.ArrayLike, margin: float = 0.3,
                    structure: npt.ArrayLike | None = None, fresh: int = 1 << 40,
                    still: float = 0.02
                    ) -> tuple[npt.NDArray[np.bool_], npt.NDArray[np.int8]]:
    """Which events are a passer-by hiding the cell, not a change of it; and each event's
    direction (:func:`event_directions`).

    A wall cell that a person stands in front of is not observed through the person; but a
    cell is hit by some beams and passed by others, so when the person blocks the beams that
    ended in it, a beam that only grazes it observes it free, and when the person goes, it
    is occupied again: two changes of a wall that did not change. (On the leg_tracker bag at
    0.1 m, every change of the wall cells called door came in a scan in which a leg stood
    between the laser and the cell.) An event of a cell that is not ``floor`` is *occluded*
    when, in its scan or the scan before, a ``floor`` cell at least ``margin`` metres in
    front of it on the ray from that scan's sensor position (within half a cell across the
    ray) was occupied, as the event record says (its state between its changes).

    Args:
        cells, scans: the events (flat window index, scan index).
        shape: ``(rows, cols)`` of the window; resolution: cell size (m).
        origins: ``(n_scans, 2)`` the sensor's position of every scan in window cells
            (``x / resolution - i0``, ``y / resolution - j0``).
        last_state: ``(rows, cols)`` the map's last state (0 free, 1 occupied).
        floor: ``(rows, cols)`` bool, the cells free most of the time (what can stand in
            front: a person, a vehicle); only the other cells' events are tested.
        margin: metres in front of the cell an occluder must be (0 or less: no test).
        still: only scans whose sensor moved at most this far (m) from the scan before are
            tested: a moving sensor changes a wall cell's grazing beams by itself (on FR079,
            a moving robot, the test flagged a quarter of the walls' changes and lowered
            the share of walls called static occupied).
        structure: optional ``(rows, cols)`` bool, static structure (the map passes its
            ``static_map`` occupied cells): a floor cell beside it is no occluder (a wall
            face under pose or range noise lands hits on the floor cell in front, and a ray
            that grazes the wall passes them).
    """
    cells = np.asarray(cells, np.int64).reshape(-1)
    scans = np.asarray(scans, np.int64).reshape(-1)
    dest = event_directions(cells, scans, last_state)
    out = np.zeros(cells.size, bool)
    if cells.size == 0 or margin <= 0:
        return out, dest
    height, width = int(shape[0]), int(shape[1])
    org = np.asarray(origins, np.float64).reshape(-1, 2)
    if scans.max() >= org.shape[0]:
        raise ValueError("an event names a scan without a sensor position")
    order = np.argsort(scans, kind="stable")
    c, s, d = cells[order], scans[order], dest[order].astype(np.int64)
    fl = np.asarray(floor, bool).reshape(-1)
    ncell = height * width
    has = np.bincount(cells, minlength=ncell) > 0
    known = np.asarray(last_state).reshape(-1) >= 0
    occluder = fl & has
    if structure is not None:
        occluder &= ~grow(np.asarray(structure, bool).reshape(height, width), 1).reshape(-1)
    # an occluder's state before its first event: the opposite of where that event led
    ucell, first = np.unique(c, return_index=True)  # each cell's earliest event (stable)
    occ0 = np.zeros(ncell, bool)
    occ0[ucell] = occluder[ucell] & (d[first] == 0)
    res = np.zeros(cells.size, bool)
    _occlusion_sweep(c, s, d, ~fl & has & known, occluder, occ0,
                     np.ascontiguousarray(org[:, 0]), np.ascontiguousarray(org[:, 1]), width,
                     height, float(margin) / float(resolution), int(fresh),
                     (float(still) / float(resolution)) ** 2, res)
    out[order] = res
    return out, dest


def discount_occlusions(alpha_entry: npt.ArrayLike, alpha_exit: npt.ArrayLike,
                        cells: npt.ArrayLike, dest: npt.ArrayLike, occluded: npt.ArrayLike
                        ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """The entry and exit counters (prior 1 included) with the occluded share of each cell's
    recorded entries and exits taken out: ``1 + (alpha - 1) * kept / recorded`` (the
    counters are recency-weighted, the record is not: the share is what is known)."""
    ae = np.array(alpha_entry, np.float64, copy=True)
    ax = np.array(alpha_exit, np.float64, copy=True)
    cells = np.asarray(cells, np.int64).reshape(-1)
    dest = np.asarray(dest).reshape(-1)
    occ = np.asarray(occluded, bool).reshape(-1)
    n = ae.size
    for arr, into in ((ae, 1), (ax, 0)):
        sel = dest == into
        total = np.bincount(cells[sel], minlength=n)
        hidden = np.bincount(cells[sel & occ], minlength=n)
        flat = arr.reshape(-1)
        some = hidden > 0
        flat[some] = 1.0 + (flat[some] - 1.0) * (total[some] - hidden[some]) / total[some]
    return ae, ax


def _crossings(cells: np.ndarray, scans: np.ndarray, floor: np.ndarray, shape: tuple[int, int],
               resolution: float, p: ObjectParams, structure: np.ndarray | None
               ) -> tuple[np.ndarray, np.ndarray]:
    """Flat bools ``(crossed, placed)``: floor cells changed by a group of floor events that
    link over ``p.crossing_link`` metres and ``p.max_gap`` scans and changed at least two
    cells (a person or vehicle passing, even once; a stray hit is one cell alone), except the
    cells within one cell of ``structure``; and the cells of groups that changed a burst in
    one scan without travelling (a pallet put down or taken away)."""
    height, width = int(shape[0]), int(shape[1])
    ncell = height * width
    out = np.zeros(ncell, bool)
    fl = floor[cells]
    if not fl.any():
        return out, out.copy()
    fc, fs = cells[fl], scans[fl]
    k = max(1, round(p.crossing_link / resolution))
    wc, hc = width // k + 1, height // k + 1
    coarse = (fc // width // k) * wc + (fc % width) // k
    ep = episodes(coarse, fs, (hc, wc), p.max_gap)
    n_ep = int(ep.max()) + 1
    pairs = np.unique(ep * np.int64(ncell) + fc)
    n_cells = np.bincount(pairs // ncell, minlength=n_ep)
    # a group that changed a burst of cells in one scan and did not travel is a thing put
    # down or taken away (a pallet), not a crossing
    _, inv, cnt = np.unique(ep * np.int64(int(fs.max()) + 1) + fs, return_inverse=True,
                            return_counts=True)
    widest = np.zeros(n_ep, np.int64)
    np.maximum.at(widest, ep, cnt[inv.reshape(-1)])
    first = np.full(n_ep, np.iinfo(np.int64).max)
    last = np.full(n_ep, -1, np.int64)
    np.minimum.at(first, ep, fs)
    np.maximum.at(last, ep, fs)
    q = 0.25 * (last - first)
    head, tail = fs <= (first + q)[ep], fs >= (last - q)[ep]
    r, c = (fc // width).astype(np.float64), (fc % width).astype(np.float64)

    def mean_of(mask: np.ndarray, v: np.ndarray) -> np.ndarray:
        n = np.bincount(ep[mask], minlength=n_ep)
        return np.bincount(ep[mask], weights=v[mask], minlength=n_ep) / np.maximum(n, 1)

    travel = np.hypot(mean_of(head, r) - mean_of(tail, r), mean_of(head, c) - mean_of(tail, c))
    n_place = max(2, math.ceil(p.placement_length / resolution - 1e-9))
    # (a person walking to and fro ends where it started: what tells it from a pallet is
    # that it changed many more cells than its widest burst)
    # and a thing put down stays: its cells change a few times in the group, not on every
    # scan (a coin-flip fence, sensor noise)
    n_events = np.bincount(ep, minlength=n_ep)
    placed_ep = (widest >= n_place) & (travel < p.min_travel / resolution) \
        & (n_cells <= p.placement_spread * widest) \
        & (n_events <= p.placement_repeats * n_cells)
    placed = np.zeros(ncell, bool)
    placed[fc[placed_ep[ep]]] = True
    out[fc[(n_cells[ep] >= 2) & ~placed_ep[ep]]] = True
    out &= ~placed
    if structure is not None:
        grown = grow(structure.reshape(height, width), 1).reshape(-1)
        out &= ~grown
    return out, placed


@nb.njit(**_JIT)
def _near_keys(keys: np.ndarray, rows: np.ndarray, cols: np.ndarray, scans: np.ndarray,
               width: int, height: int, max_gap: int) -> np.ndarray:
    """Per query (``rows, cols``, ``scans``): whether a key ``scan * cells + cell`` of the
    sorted ``keys`` lies in its 8-neighbourhood (or its cell) within ``max_gap`` scans."""
    n = keys.size
    ncells = np.int64(width) * np.int64(height)
    out = np.zeros(rows.size, np.bool_)
    for i in range(rows.size):
        found = False
        for ds in range(-max_gap, max_gap + 1):
            s = scans[i] + ds
            if s < 0 or found:
                continue
            for dr in range(-1, 2):
                rr = rows[i] + dr
                if rr < 0 or rr >= height or found:
                    continue
                for dc in range(-1, 2):
                    cc = cols[i] + dc
                    if cc < 0 or cc >= width:
                        continue
                    k = s * ncells + rr * width + cc
                    j = np.searchsorted(keys, k)
                    if j < n and keys[j] == k:
                        found = True
                        break
        out[i] = found
    return out


def _attached(cells: np.ndarray, scans: np.ndarray, fringe_floor: np.ndarray,
              crossed: np.ndarray, shape: tuple[int, int], p: ObjectParams) -> np.ndarray:
    """Flat bool: the fringe floor cells with an event that an event of a crossed cell
    accompanies (8-neighbours, within ``max_gap`` scans): the part of a passer-by's arc of
    hits that reaches into the fringe, not a line of the structure's noise beside it."""
    height, width = int(shape[0]), int(shape[1])
    out = np.zeros(height * width, bool)
    fe = fringe_floor[cells]
    ce = crossed[cells]
    if not fe.any() or not ce.any():
        return out
    keys = np.unique(scans[ce] * np.int64(width * height) + cells[ce])
    hit = _near_keys(keys, cells[fe] // width, cells[fe] % width, scans[fe], width, height,
                     p.max_gap)
    out[cells[fe][hit]] = True
    return out


def structure_fringe(structure: npt.ArrayLike, resolution: float, band: float
                     ) -> npt.NDArray[np.bool_]:
    """The cells within ``band`` metres of ``structure`` (2-D bool; Chebyshev distance
    ``floor(band / resolution)`` cells, at least one) that are not structure: where pose and
    range noise land the structure's hits (:class:`ObjectParams` ``noise_band``)."""
    st = np.asarray(structure, bool)
    return grow(st, max(1, math.floor(band / resolution + 1e-9))) & ~st


def _shape_axes(r: np.ndarray, c: np.ndarray) -> tuple[float, float, np.ndarray, float, float]:
    """Extent along and across the principal axis (cells, from the second moments: a uniform
    segment of n cells has variance (n^2 - 1) / 12), the unit axis ``(dr, dc)`` and the
    centroid of the cells ``r, c``."""
    mr, mc = float(r.mean()), float(c.mean())
    if r.size < 2:
        return 1.0, 1.0, np.array([0.0, 1.0]), mr, mc
    cov = np.cov(np.vstack([r, c]).astype(np.float64), bias=True)
    val, vec = np.linalg.eigh(cov)
    along = float(np.sqrt(12.0 * max(val[1], 0.0) + 1.0))
    across = float(np.sqrt(12.0 * max(val[0], 0.0) + 1.0))
    return along, across, vec[:, 1], mr, mc


def _solids(cells: np.ndarray, scans: np.ndarray, ep: np.ndarray, shape: tuple[int, int],
            resolution: float, p: ObjectParams,
            rates: tuple[npt.ArrayLike, npt.ArrayLike], structure: np.ndarray | None,
            placed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Doors and pallets (:class:`ObjectParams`, "Solids"): flat int64 component label of
    every cell (0 none) and the object class of each label (index 0 unused)."""
    height, width = int(shape[0]), int(shape[1])
    ncell = height * width
    le = np.asarray(rates[0], np.float64).reshape(-1)
    lx = np.asarray(rates[1], np.float64).reshape(-1)
    n_burst = max(2, math.ceil(p.burst_length / resolution - 1e-9))
    key = ep * np.int64(int(scans.max()) + 1) + scans
    _, inv, cnt = np.unique(key, return_inverse=True, return_counts=True)
    burst = cnt[inv.reshape(-1)] >= n_burst
    had = np.zeros(ncell, bool)
    had[cells[burst]] = True
    with np.errstate(invalid="ignore", divide="ignore"):
        occ = le / (le + lx)
        cand = had & (le < p.solid_entry) & (lx < p.solid_exit) & (occ >= p.solid_occupancy)
        # floor put down on (a pallet whose stay the map saw too rarely to reveal its rate)
        # (unless its occupied state, revealed, is left fast: not a thing that stays)
        cand |= placed & (le < p.solid_entry) & ((lx < p.solid_exit) | (lx >= 1.0))
        # a leaf may enter as fast as a quiet wall jitters, but never as fast as the wall it
        # sits in: cells of static structure whose entry rate is well below the structure's
        # around them (its cells that did not change in bursts) are door candidates only,
        # kept where they make a door-shaped group that changed in bursts (the robot sees a
        # part of a leaf open at a time: the bursts witness the leaf, its rates outline it)
        extra = np.zeros(ncell, bool)
        if structure is not None and p.leaf_contrast > 0:
            local = _box_mean(np.where(structure & ~had & np.isfinite(le) & (le < 1.0), le,
                                       np.nan),
                              (height, width), max(1, round(p.leaf_window / resolution)))
            extra = structure & ~cand & (le < p.leaf_contrast * local) \
                & (lx < p.solid_exit) & (occ >= p.solid_occupancy)
    lab = np.zeros(ncell, np.int64)
    n = int(label8(cand | extra, width, height, lab))
    kinds = np.zeros(n + 1, np.uint8)
    if n == 0:
        return lab, kinds
    sel = np.flatnonzero(lab)
    order = np.argsort(lab[sel], kind="stable")
    sel = sel[order]
    bounds = np.searchsorted(lab[sel], np.arange(1, n + 2))
    struct2 = None if structure is None else structure.reshape(height, width)
    with np.errstate(invalid="ignore"):
        mostly_occ = (occ >= p.solid_occupancy).reshape(height, width)
    for k in range(1, n + 1):
        idx = sel[bounds[k - 1]:bounds[k]]
        r, c = idx // width, idx % width
        along, across, axis, mr, mc = _shape_axes(r, c)
        kinds[k] = ObjectClass.PALLET
        door = across * resolution <= p.door_thickness \
            and p.door_length <= along * resolution <= p.door_max_length \
            and struct2 is not None
        if door and _alongside(struct2, lab.reshape(height, width), k, axis, mr, mc,
                               0.5 * along):
            # a thin strip with a wall line beside it along its length is the wall's face
            # (the floor in front of a wall, jittering in bursts as the robot passes), not
            # a leaf: a leaf fills a gap in its wall line; neither door nor pallet
            lab[idx] = 0
            continue
        # (a group of door candidates only by their rates must also have opened in bursts)
        door = door and (not extra[idx].any() or 4 * int(had[idx].sum()) >= idx.size) \
            and _walled(struct2, lab.reshape(height, width), k, axis, mr, mc, 0.5 * along,
                        p.door_wall_gap / resolution)
        if not door:
            lab[idx[extra[idx]]] = 0  # door candidates only
            continue
        kinds[k] = ObjectClass.DOOR
        # the leaf: the cells of its line (one cell either side across it) that are
        # mostly occupied and in no other solid
        half = 0.5 * along
        r0, r1 = max(0, int(r.min()) - 2), min(height, int(r.max()) + 3)
        c0, c1 = max(0, int(c.min()) - 2), min(width, int(c.max()) + 3)
        rr, cc = np.mgrid[r0:r1, c0:c1]
        t = (rr - mr) * axis[0] + (cc - mc) * axis[1]
        d = np.abs(-(rr - mr) * axis[1] + (cc - mc) * axis[0])
        box = lab.reshape(height, width)[r0:r1, c0:c1]
        add = (np.abs(t) <= half) & (d <= 0.5 * across + 1.0) & (box == 0) \
            & mostly_occ[r0:r1, c0:c1]
        box[add] = k
    return lab, kinds


def _box_mean(v: np.ndarray, shape: tuple[int, int], half: int) -> np.ndarray:
    """Flat mean of the finite values of ``v`` (flat, NaN elsewhere) over the square of
    ``2 half + 1`` cells around every cell (NaN where none is finite)."""
    h, w = shape
    a = v.reshape(h, w)
    ok = np.isfinite(a)
    s = np.zeros((h + 1, w + 1))
    n = np.zeros((h + 1, w + 1))
    s[1:, 1:] = np.cumsum(np.cumsum(np.where(ok, a, 0.0), 0), 1)
    n[1:, 1:] = np.cumsum(np.cumsum(ok, 0), 1)
    r0 = np.clip(np.arange(h) - half, 0, h)
    r1 = np.clip(np.arange(h) + half + 1, 0, h)
    c0 = np.clip(np.arange(w) - half, 0, w)
    c1 = np.clip(np.arange(w) + half + 1, 0, w)

    def box(t: np.ndarray) -> np.ndarray:
        return (t[r1][:, c1] - t[r0][:, c1] - t[r1][:, c0] + t[r0][:, c0])

    with np.errstate(invalid="ignore", divide="ignore"):
        return (box(s) / box(n)).reshape(-1)


def _alongside(structure: np.ndarray, lab: np.ndarray, k: int, axis: np.ndarray, mr: float,
               mc: float, half: float) -> bool:
    """Whether static structure (outside solid ``k``) lies one cell beside the segment of
    half-length ``half`` (cells) along ``axis`` from ``(mr, mc)`` at half or more of its
    steps of one cell: a strip along a wall, not a leaf in the wall's gap."""
    height, width = structure.shape
    steps = np.arange(-half, half + 1e-9, 1.0)
    hits = 0
    for t in steps:
        for off in (-1.0, 1.0):
            rr = round(mr + t * axis[0] - off * axis[1])
            cc = round(mc + t * axis[1] + off * axis[0])
            if 0 <= rr < height and 0 <= cc < width and structure[rr, cc] \
                    and lab[rr, cc] != k:
                hits += 1
                break
    return 2 * hits >= steps.size


def _walled(structure: np.ndarray, lab: np.ndarray, k: int, axis: np.ndarray, mr: float,
            mc: float, half: float, gap: float) -> bool:
    """Whether a wall line continues beyond both ends of the segment of half-length ``half``
    (cells) along ``axis`` from ``(mr, mc)``: static structure (outside solid ``k``, within
    one cell of the line) at half or more of the steps of one cell from the end out to
    ``gap`` cells plus five (a pallet's corner cells in the static map do not pass)."""
    height, width = structure.shape
    n_steps = int(np.ceil(gap)) + 5
    for sign in (-1.0, 1.0):
        hits = 0
        for step in range(1, n_steps + 1):
            for off in (-1.0, 0.0, 1.0):
                rr = round(mr + sign * (half + step) * axis[0] - off * axis[1])
                cc = round(mc + sign * (half + step) * axis[1] + off * axis[0])
                if 0 <= rr < height and 0 <= cc < width and structure[rr, cc] \
                        and lab[rr, cc] != k:
                    hits += 1
                    break
        if 2 * hits < n_steps:
            return False
    return True


def _add_solids(solid_lab: np.ndarray, solid_kind: np.ndarray, cells: np.ndarray,
                scans: np.ndarray, ep: np.ndarray, width: int, next_id: int,
                labels: np.ndarray, oclass: np.ndarray, table: list[ObjectInfo]) -> int:
    """Write the solids into ``labels`` / ``oclass`` / ``table`` with ids from ``next_id``;
    returns the next free id."""
    sel = np.flatnonzero(solid_lab)
    comp = solid_lab[sel]
    n = solid_kind.size - 1
    present = np.unique(comp)
    ids = np.zeros(n + 1, np.int32)
    ids[present] = np.arange(next_id, next_id + present.size, dtype=np.int32)
    labels[sel] = ids[comp]
    oclass[sel] = solid_kind[comp]
    ev_comp = solid_lab[cells]
    has = ev_comp > 0
    pair = np.unique(ev_comp[has] * np.int64(int(ep.max()) + 1) + ep[has])
    changes = np.bincount(pair // (int(ep.max()) + 1), minlength=n + 1)
    big = np.iinfo(np.int64).max
    f = np.full(n + 1, big, np.int64)
    g = np.full(n + 1, -1, np.int64)
    np.minimum.at(f, ev_comp[has], scans[has])
    np.maximum.at(g, ev_comp[has], scans[has])
    rr, cc = sel // width, sel % width
    bb = [np.full(n + 1, big, np.int64), np.full(n + 1, big, np.int64),
          np.full(n + 1, -1, np.int64), np.full(n + 1, -1, np.int64)]
    np.minimum.at(bb[0], comp, rr)
    np.minimum.at(bb[1], comp, cc)
    np.maximum.at(bb[2], comp, rr)
    np.maximum.at(bb[3], comp, cc)
    n_in = np.bincount(comp, minlength=n + 1)
    for k in present.tolist():
        table.append(ObjectInfo(int(ids[k]), int(solid_kind[k]), int(n_in[k]),
                                (int(bb[0][k]), int(bb[1][k]), int(bb[2][k]), int(bb[3][k])),
                                int(changes[k]), int(f[k]) if changes[k] else -1,
                                int(g[k]) if changes[k] else -1))
    return next_id + present.size


def group_objects(cells: npt.ArrayLike, scans: npt.ArrayLike, shape: tuple[int, int],
                  resolution: float, params: ObjectParams | None = None,
                  floor: npt.ArrayLike | None = None,
                  rates: tuple[npt.ArrayLike, npt.ArrayLike] | None = None,
                  structure: npt.ArrayLike | None = None) -> Objects:
    """Group the event log into objects and classify them (the module docstring's steps 1-3).

    Args:
        cells, scans: the events (flat cell index, scan index), any order.
        shape: ``(rows, cols)`` of the window the cells index.
        resolution: cell size (m).
        params: the grouping's parameters (:class:`ObjectParams`).
        floor: optional boolean ``(rows, cols)``: the cells that are free most of the time
            (the map passes stationary P(occupied) < 0.5). Only their events can make a
            moving episode: a person or a vehicle crosses floor, while the face of a wall
            under pose noise, whose flicker travels along the wall as the robot drives, is
            occupied most of the time. None: every cell. With ``floor`` the floor events
            also make crossings (:class:`ObjectParams`).
        rates: optional ``(lambda_entry, lambda_exit)`` ``(rows, cols)`` as the classes read
            them (:func:`imac.classes.revealed_rates`; NaN or the prior 1 where unknown):
            with them, doors and pallets are found as solids (:class:`ObjectParams`).
        structure: optional boolean ``(rows, cols)``: static structure (the map passes its
            ``static_map`` occupied cells). A crossing stops one cell short of it (range
            noise on a wall face lands hits on the floor cell in front) and a door leaf must
            lie between structure.
    """
    p = params or ObjectParams()
    cells = np.asarray(cells, np.int64).reshape(-1)
    scans = np.asarray(scans, np.int64).reshape(-1)
    height, width = int(shape[0]), int(shape[1])
    ncell = height * width
    labels = np.zeros(ncell, np.int32)
    oclass = np.zeros(ncell, np.uint8)
    crossed = np.zeros(ncell, bool)
    if cells.size == 0:
        return Objects(labels.reshape(shape), oclass.reshape(shape), crossed.reshape(shape), [])
    ep = episodes(cells, scans, shape, p.max_gap)
    n_ep = int(ep.max()) + 1
    rows, cols = cells // width, cells % width
    # per episode: distinct cells, time span, and whether its footprint travelled
    ep_cell = np.unique(ep * ncell + cells)
    n_cells_ep = np.bincount(ep_cell // ncell, minlength=n_ep)
    first = np.full(n_ep, np.iinfo(np.int64).max)
    last = np.full(n_ep, -1, np.int64)
    np.minimum.at(first, ep, scans)
    np.maximum.at(last, ep, scans)
    q = 0.25 * (last - first)
    head = scans <= (first + q)[ep]
    tail = scans >= (last - q)[ep]

    def mean_of(mask: np.ndarray, v: np.ndarray) -> np.ndarray:
        n = np.bincount(ep[mask], minlength=n_ep)
        return np.bincount(ep[mask], weights=v[mask], minlength=n_ep) / np.maximum(n, 1)

    d = np.hypot(mean_of(head, rows) - mean_of(tail, rows),
                 mean_of(head, cols) - mean_of(tail, cols))
    moving = (n_cells_ep >= 2) & (last > first) & (d >= p.min_travel / resolution)
    struct = None if structure is None else np.asarray(structure, bool).reshape(-1)
    fringe = None
    fringe_floor = None
    if floor is not None:
        floor = np.asarray(floor, bool).reshape(-1)
        n_judged = n_cells_ep
        if struct is not None and p.noise_band > 0:
            # the structure's fringe: where pose / range noise lands its hits. Its events
            # link into nothing; an episode is judged by its cells outside the fringe
            fringe = structure_fringe(struct.reshape(height, width), resolution,
                                      p.noise_band).reshape(-1)
            fringe_floor = floor & fringe
            floor = floor & ~fringe
            n_judged = n_cells_ep - np.bincount(ep_cell // ncell,
                                                weights=fringe[ep_cell % ncell],
                                                minlength=n_ep).astype(np.int64)
            moving &= n_judged >= 2
        # an episode moves only if most of its cells are floor
        on_floor = floor[ep_cell % ncell]
        frac = np.bincount(ep_cell // ncell, weights=on_floor, minlength=n_ep) / np.maximum(
            n_judged, 1)
        moving &= frac >= 0.5
    ev_moving = moving[ep]
    crossed[cells[ev_moving]] = True
    placed = np.zeros(ncell, bool)
    if floor is not None:
        more, placed = _crossings(cells, scans, floor, shape, resolution, p, struct)
        crossed |= more
        crossed &= ~placed
    if fringe is not None:
        # a fringe cell is crossed only where its change came with a crossed cell's change
        # beside it (8-neighbours, max_gap scans): a person walking close to a wall, not the
        # wall's noise (a line of fringe cells changing on its own)
        crossed &= ~fringe
        crossed |= _attached(cells, scans, fringe_floor, crossed, shape, p)
    solid_lab = np.zeros(ncell, np.int64)
    solid_kind = np.zeros(1, np.uint8)
    if rates is not None:
        solid_lab, solid_kind = _solids(cells, scans, ep, shape, resolution, p, rates, struct,
                                        placed)
    in_solid = solid_lab > 0
    crossed &= ~in_solid
    # stationary episodes: the cells of one episode are one object; episodes sharing a cell
    # join (union-find over the distinct cells)
    st_pairs = ep_cell[~moving[ep_cell // ncell]]
    st_ep, st_cells = st_pairs // ncell, st_pairs % ncell
    ucells, cinv = np.unique(st_cells, return_inverse=True)
    cinv = cinv.reshape(-1)
    parent = np.arange(ucells.size, dtype=np.int64)
    _union_groups(st_ep, cinv, parent)
    _, obj_of_cell = np.unique(parent, return_inverse=True)
    obj_of_cell = obj_of_cell.reshape(-1)
    n_obj = int(obj_of_cell.max()) + 1 if obj_of_cell.size else 0
    table: list[ObjectInfo] = []
    next_id = 1
    if n_obj:
        ep_obj = np.full(n_ep, -1, np.int64)
        ep_obj[st_ep] = obj_of_cell[cinv]
        n_cells = np.bincount(obj_of_cell, minlength=n_obj).astype(np.float64)
        has = ep_obj >= 0
        eo = ep_obj[has]
        changes = np.bincount(eo, minlength=n_obj)
        coherence = np.bincount(eo, weights=n_cells_ep[has] / n_cells[eo],
                                minlength=n_obj) / np.maximum(changes, 1)
        widest = np.zeros(n_obj, np.int64)
        np.maximum.at(widest, eo, n_cells_ep[has])
        o_first = np.full(n_obj, np.iinfo(np.int64).max)
        o_last = np.full(n_obj, -1, np.int64)
        np.minimum.at(o_first, eo, first[has])
        np.maximum.at(o_last, eo, last[has])
        # extent along and across the principal axis from the second moments (a uniform
        # segment of n cells has variance (n^2 - 1) / 12)
        r = (ucells // width).astype(np.float64)
        c = (ucells % width).astype(np.float64)

        def msum(v: np.ndarray) -> np.ndarray:
            return np.bincount(obj_of_cell, weights=v, minlength=n_obj) / n_cells

        mr, mc = msum(r), msum(c)
        vr, vc, vrc = msum(r * r) - mr * mr, msum(c * c) - mc * mc, msum(r * c) - mr * mc
        half = np.sqrt(np.maximum(0.25 * (vr - vc) ** 2 + vrc * vrc, 0.0))
        lam1 = np.maximum(0.5 * (vr + vc) + half, 0.0)
        lam2 = np.maximum(0.5 * (vr + vc) - half, 0.0)
        along = np.sqrt(12.0 * lam1 + 1.0) * resolution
        across = np.sqrt(12.0 * lam2 + 1.0) * resolution
        # a stationary group of changes that is neither a flicker surface nor a solid (found
        # below from bursts and rates) is noise: measured on the simulator, the groups the
        # shape alone called doors or pallets were mostly edges of people's footprints
        kind = np.full(n_obj, ObjectClass.NOISE, np.uint8)
        if rates is None:
            # without rates, no solids: the shape alone (a thin segment is a door, else a
            # pallet), the first reading
            kind[:] = ObjectClass.PALLET
            kind[(across <= p.door_thickness) & (along >= p.door_length)] = ObjectClass.DOOR
        kind[coherence < p.min_coherence] = ObjectClass.FLICKER
        kind[widest < 2] = ObjectClass.NOISE
        # a crossed or solid cell belongs to the moving or solid object, not to noise or
        # flicker: those objects keep their other cells (and are dropped if none is left)
        keep = ~crossed[ucells] & ~in_solid[ucells]
        kept_cells, kept_obj = ucells[keep], obj_of_cell[keep]
        n_kept = np.bincount(kept_obj, minlength=n_obj)
        ids = np.zeros(n_obj, np.int32)
        alive = np.flatnonzero(n_kept > 0)
        ids[alive] = np.arange(1, alive.size + 1, dtype=np.int32)
        labels[kept_cells] = ids[kept_obj]
        oclass[kept_cells] = kind[kept_obj]
        kr, kc = kept_cells // width, kept_cells % width
        big = np.iinfo(np.int64).max
        bb = [np.full(n_obj, big, np.int64), np.full(n_obj, big, np.int64),
              np.full(n_obj, -1, np.int64), np.full(n_obj, -1, np.int64)]
        np.minimum.at(bb[0], kept_obj, kr)
        np.minimum.at(bb[1], kept_obj, kc)
        np.maximum.at(bb[2], kept_obj, kr)
        np.maximum.at(bb[3], kept_obj, kc)
        for o in alive.tolist():
            table.append(ObjectInfo(int(ids[o]), int(kind[o]), int(n_kept[o]),
                                    (int(bb[0][o]), int(bb[1][o]), int(bb[2][o]),
                                     int(bb[3][o])),
                                    int(changes[o]), int(o_first[o]), int(o_last[o])))
        next_id = alive.size + 1
    if in_solid.any():
        next_id = _add_solids(solid_lab, solid_kind, cells, scans, ep, width, next_id, labels,
                              oclass, table)
    # moving objects: 8-connected regions of crossed cells outside doors and pallets
    free_cross = crossed & ~in_solid
    if free_cross.any():
        reg = np.zeros(ncell, np.int64)
        n_reg = int(label8(free_cross, width, height, reg))
        sel = np.flatnonzero(reg)
        rk = reg[sel]
        labels[sel] = (next_id - 1 + rk).astype(np.int32)
        oclass[sel] = ObjectClass.MOVING
        n_in = np.bincount(rk, minlength=n_reg + 1)
        big = np.iinfo(np.int64).max
        bb = [np.full(n_reg + 1, big, np.int64), np.full(n_reg + 1, big, np.int64),
              np.full(n_reg + 1, -1, np.int64), np.full(n_reg + 1, -1, np.int64)]
        np.minimum.at(bb[0], rk, sel // width)
        np.minimum.at(bb[1], rk, sel % width)
        np.maximum.at(bb[2], rk, sel // width)
        np.maximum.at(bb[3], rk, sel % width)
        ev_reg = np.where(ev_moving, reg[cells], 0)
        mv = ev_reg > 0
        pair = np.unique(ev_reg[mv] * n_ep + ep[mv])
        n_changes = np.bincount(pair // n_ep, minlength=n_reg + 1)
        f = np.full(n_reg + 1, big, np.int64)
        g = np.full(n_reg + 1, -1, np.int64)
        np.minimum.at(f, ev_reg[mv], scans[mv])
        np.maximum.at(g, ev_reg[mv], scans[mv])
        for k in range(1, n_reg + 1):
            table.append(ObjectInfo(next_id - 1 + k, int(ObjectClass.MOVING), int(n_in[k]),
                                    (int(bb[0][k]), int(bb[1][k]), int(bb[2][k]),
                                     int(bb[3][k])),
                                    int(n_changes[k]), int(f[k]) if n_changes[k] else -1,
                                    int(g[k]) if n_changes[k] else -1))
    return Objects(labels.reshape(shape), oclass.reshape(shape), crossed.reshape(shape), table)


#: the thresholds a flickering surface's cells are judged by (:func:`refine_classes`): the
#: robust preset's rates before session 5, calibrated on simulated walls whose faces flicker
#: under pose noise (exits 0.05-0.13 per observation even with effective events); the map
#: applies them with its own ``min_observations`` and door rule (``door_occupancy``: 0.7 in
#: ``MapConfig()``, a mostly shut leaf in a flickering wall is door-like; off in ``robust``)
SURFACE_THRESHOLDS = ClassThresholds(entry_static_free=0.0, entry_high=0.3, exit_low=0.2,
                                     exit_static_occupied=0.2, min_observations=100,
                                     min_events=2.0, door_occupancy=1.0)


def refine_classes(classes: npt.ArrayLike, objects: Objects,
                   surface_classes: npt.ArrayLike | None = None) -> npt.NDArray[np.uint8]:
    """Per-cell classes refined by their object (the module docstring's step 4).

    ``classes`` are Table I's (:func:`imac.classes.classify`); ``surface_classes`` the same
    cells classified with :data:`SURFACE_THRESHOLDS` (None: ``classes``). Cells of flicker
    objects (a surface whose cells change a few at a time with their neighbours: pose noise
    on a wall face, a slot's or a door's edge) take their surface class: their exits are
    mostly the surface's jitter, which the single chain takes for changes. Cells that a
    moving episode crossed, outside flicker objects, and that Table I calls static free
    (a person who passed once or twice: a low entry rate) are dynamic. Unknown cells (0) stay
    unknown; cells of door objects are door-like (5) and of pallet objects semi-static (4)
    (since session 7, when doors and pallets are the solids of :func:`group_objects` with
    rates; session 5's shape-only objects were mostly edges of people's footprints); noise
    objects leave the class as it is.
    """
    out = np.array(classes, np.uint8, copy=True)
    oc = objects.classes
    known = out != CellClass.UNKNOWN
    flicker = (oc == ObjectClass.FLICKER) & known
    if surface_classes is not None:
        out[flicker] = np.asarray(surface_classes, np.uint8)[flicker]
    crossed = objects.crossed & ~flicker & (out == CellClass.STATIC_FREE)
    out[crossed] = CellClass.DYNAMIC
    out[(oc == ObjectClass.PALLET) & known] = CellClass.SEMI_STATIC
    # a door leaf opens and shuts as one: a cell whose rates read door-like (shut nearly
    # always, left now and then) but none of whose changes had a partner (a noise object:
    # a beam that now and then returns nothing) is not a leaf; its few exits are noise
    # (beside a static occupied cell: a door-like cell alone, a leaf seen by one beam, stays)
    beside = grow(out == CellClass.STATIC_OCCUPIED, 1)
    out[(oc == ObjectClass.NOISE) & (out == CellClass.SEMI_STATIC_OCCUPIED) & beside] = \
        CellClass.STATIC_OCCUPIED
    out[(oc == ObjectClass.DOOR) & known] = CellClass.SEMI_STATIC_OCCUPIED
    return out


def refine_noise(classes: npt.ArrayLike, objects: Objects, structure: npt.ArrayLike,
                 fringe: npt.ArrayLike, occupancy: npt.ArrayLike, fringe_occupancy: float,
                 line: npt.ArrayLike | None = None) -> npt.NDArray[np.uint8]:
    """Classes of the cells whose changes are pose and range noise of static structure.

    Under pose noise the hits of a wall land a few centimetres off it, scan after scan in a
    different direction: the wall's own cells leave the occupied state now and then (their
    chain says dynamic, semi-static or sensor noise) and the floor cells in front of it are
    hit now and then (dynamic). What the single chain cannot decide, the neighbourhood does:

    - a cell of ``line`` (static structure on a line at least the wall-line rule's length;
      None: every ``structure`` cell) called dynamic, semi-static or sensor noise is static
      occupied;
    - a ``fringe`` cell (within the pose / range uncertainty of structure,
      :func:`structure_fringe`) called dynamic, semi-static or sensor noise is static free
      if its stationary ``occupancy`` is below ``fringe_occupancy`` (a few hits: the wall's
      noise), else static occupied (hit most of the time: the face of the wall itself, a
      partly covered cell).

    Cells of door and pallet objects, and crossed cells (a moving object changed them), keep
    their class. Returns a new uint8 array.
    """
    out = np.array(classes, np.uint8, copy=True)
    oc = objects.classes
    keep = (oc == ObjectClass.DOOR) | (oc == ObjectClass.PALLET) | objects.crossed
    noisy = ((out == CellClass.DYNAMIC) | (out == CellClass.SEMI_STATIC)
             | (out == CellClass.SENSOR_NOISE)) & ~keep
    st = np.asarray(structure, bool) if line is None else np.asarray(line, bool)
    out[noisy & st] = CellClass.STATIC_OCCUPIED
    fr = noisy & np.asarray(fringe, bool) & ~np.asarray(structure, bool)
    with np.errstate(invalid="ignore"):
        hit = np.asarray(occupancy, np.float64) >= fringe_occupancy
    out[fr & hit] = CellClass.STATIC_OCCUPIED
    out[fr & ~hit] = CellClass.STATIC_FREE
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
