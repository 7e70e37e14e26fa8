"""The wall-line rule of the static map: a flickering cell on a line of structure is wall.

A single chain cannot tell a wall face that flickers under pose and range error from the face
of a pallet that stood for minutes: both are hit most of the time and observed free now and
then (docs/REAL_DATA.md, docs/EVALUATION.md "Walls under pose noise"). Their neighbourhoods
differ: a wall face lies on a long line of structure, a pallet's face on the outline of a
compact body (1-2 m across) with floor around it. :func:`wall_line_occupied` keeps a
*candidate* cell (one that flickers: :func:`imac.queries.flicker_occupied`, or occupied at
least ``occupancy`` of the time with a revealed occupied state that it leaves at a rate of at
least ``exit_rate``) only when the structure it belongs to is at least ``length`` metres
across. The structure is the 8-connected component, after bridging gaps of up to
``2 bridge`` metres, of the Eq. 11 cells, the candidates and the *support* cells (observed,
occupied at least ``support`` of the time). Pure functions over arrays; no I/O.
"""

from __future__ import annotations

import numba as nb
import numpy as np
import numpy.typing as npt

from .queries import flicker_occupied, static_occupancy

__all__ = ["component_extent", "grow", "label8", "longest_stays", "wall_line_occupied"]

#: a compact structure (shorter than ``length``) is an object seen away, dropped whole, when
#: at least this share of its cells were seen away (the static box of
#: tests/test_independent_scenes.py's moving room, grazed at its corners: 5 of about 40;
#: training runs warehouse_busy:1 / demo:0 semi-static ghosts 1.93 / 0.00 % when one cell
#: drops a body, 2.15 / 0.77 % at 0.25 and 0.5, 2.57 / 1.48 % without the test)
AWAY_BODY_SHARE = 0.25

_JIT = {"cache": True, "nogil": True, "fastmath": False, "error_model": "numpy"}


@nb.njit(**_JIT)
def label8(mask: np.ndarray, width: int, height: int, out: np.ndarray) -> int:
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


def grow(mask: npt.NDArray[np.bool_], cells: int) -> npt.NDArray[np.bool_]:
    """``mask`` dilated by ``cells`` (square neighbourhood, Chebyshev distance)."""
    out = mask.copy()
    for _ in range(cells):
        grown = out.copy()
        grown[1:, :] |= out[:-1, :]
        grown[:-1, :] |= out[1:, :]
        out = grown.copy()
        out[:, 1:] |= grown[:, :-1]
        out[:, :-1] |= grown[:, 1:]
    return out


def component_extent(cells: npt.ArrayLike, bridge_cells: int) -> np.ndarray:
    """Per cell of ``cells`` (2-D bool), the diagonal of the bounding box, in cells, of the
    ``cells`` of its component; components are 8-connected after dilating ``cells`` by
    ``bridge_cells`` (so gaps of up to ``2 bridge_cells`` cells join). 0 outside ``cells``."""
    return _components(cells, bridge_cells)[0]


def _components(cells: npt.ArrayLike, bridge_cells: int) -> tuple[np.ndarray, np.ndarray]:
    """:func:`component_extent` and the component label of every cell (0 outside)."""
    cells = np.asarray(cells, dtype=bool)
    h, w = cells.shape
    flat = np.zeros(h * w, np.int64)
    n = label8(np.ascontiguousarray(grow(cells, max(int(bridge_cells), 0))).ravel(), w, h,
               flat)
    labels = flat.reshape(h, w)
    rr, cc = np.nonzero(cells)
    lab = labels[rr, cc]
    big = np.iinfo(np.int64).max
    rmin = np.full(n + 1, big)
    cmin = np.full(n + 1, big)
    rmax = np.full(n + 1, -1)
    cmax = np.full(n + 1, -1)
    np.minimum.at(rmin, lab, rr)
    np.minimum.at(cmin, lab, cc)
    np.maximum.at(rmax, lab, rr)
    np.maximum.at(cmax, lab, cc)
    diag = np.hypot((rmax - rmin + 1).astype(np.float64), (cmax - cmin + 1).astype(np.float64))
    out = np.zeros(cells.shape)
    out[rr, cc] = diag[lab]
    return out, np.where(cells, labels, 0)


def longest_stays(cells: npt.ArrayLike, event_obs: npt.ArrayLike, observations: npt.ArrayLike,
                  last_state: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Per cell, the longest stay in the free state and in the occupied state, in
    observations (two int64 arrays of ``observations``' shape).

    ``cells`` (flat indices into ``observations``) and ``event_obs`` are the event record:
    one change of a cell between free and occupied per entry, with the cell's observations
    counted with that change's own (:meth:`imac.IMacMap.event_observations`); ``last_state``
    the cells' states now (0 free, 1 occupied). A cell's changes alternate, so the state
    after each is known from the last state; its stays are the observations before its first
    change (in the state it left), between two changes, and from its last change on. A cell
    without a change stays in its state for all its observations.
    """
    obs = np.asarray(observations).astype(np.int64).reshape(-1)
    last = np.asarray(last_state).astype(np.int64).reshape(-1)
    cells = np.asarray(cells, np.int64).reshape(-1)
    n = np.asarray(event_obs).astype(np.int64).reshape(-1)
    free = np.zeros(obs.size, np.int64)
    occ = np.zeros(obs.size, np.int64)
    quiet = obs > 0
    free[quiet & (last == 0)] = obs[quiet & (last == 0)]
    occ[quiet & (last == 1)] = obs[quiet & (last == 1)]
    if cells.size == 0:
        return free.reshape(np.shape(observations)), occ.reshape(np.shape(observations))
    order = np.lexsort((n, cells))
    c, n = cells[order], n[order]
    start = np.r_[True, c[1:] != c[:-1]]
    end = np.r_[c[1:] != c[:-1], True]
    group = np.cumsum(start) - 1
    count = np.bincount(group)
    first_idx = np.flatnonzero(start)
    rank = np.arange(c.size) - first_idx[group]
    # the state after each change: the last state for the cell's last change, alternating
    # back from it
    after = np.where((count[group] - 1 - rank) % 2 == 0, last[c], 1 - last[c])
    # the stay that each change ends (before the first: from the first observation), and
    # the stay after the last change (to the last observation, the change's own counted)
    prev = np.where(start, 1, np.r_[0, n[:-1]])
    ended = n - prev
    ended_state = 1 - after
    tail = obs[c] - n + 1
    length = np.concatenate([ended, tail[end]])
    state = np.concatenate([ended_state, after[end]])
    cell = np.concatenate([c, c[end]])
    changed = c[end]
    free[changed] = 0
    occ[changed] = 0
    np.maximum.at(free, cell[state == 0], length[state == 0])
    np.maximum.at(occ, cell[state == 1], length[state == 1])
    shape = np.shape(observations)
    return free.reshape(shape), occ.reshape(shape)


def wall_line_occupied(le: npt.ArrayLike, lx: npt.ArrayLike, occupied_observations: npt.ArrayLike,
                       seen: npt.ArrayLike, resolution: float, *, static_threshold: float,
                       flicker_occupancy: float, flicker_exit: float, occupancy: float,
                       exit_rate: float, min_occupied: float, support: float, bridge: float,
                       length: float, away: npt.ArrayLike | None = None
                       ) -> npt.NDArray[np.bool_]:
    """The occupied cells of the static map under the wall-line rule (2-D bool).

    Args:
        le, lx: the rates (per scan), 2-D arrays of the map's window.
        occupied_observations: observations in the occupied state (``beta_exit - 1``).
        seen: cells observed at least once.
        resolution: cell size (m).
        static_threshold: Eq. 11's threshold: those cells are occupied whatever their
            neighbourhood.
        flicker_occupancy, flicker_exit: the flicker rule (candidates; 1 / any: none).
        occupancy, exit_rate, min_occupied: the other candidates: stationary occupancy at or
            above ``occupancy`` (0..1), ``lx`` at or above ``exit_rate`` (per scan), and at
            least ``min_occupied`` observations in the occupied state.
        support: observed cells occupied at least this fraction of the time (0..1) join the
            structure (they connect a line) without being marked.
        bridge: gaps of up to twice this (m) join a structure (at least one cell).
        length: a candidate is occupied when its structure's bounding box diagonal is at
            least this (m).
        away: optional 2-D bool, the cells seen away (something stood there and left:
            :func:`longest_stays` long in both states). They are not occupied, not even by
            Eq. 11, and a candidate's line is measured without them (a wall line does not
            extend through a bed or a pallet that stood against it); a structure shorter
            than ``length`` holding one is an object that was seen away: none of its cells
            is occupied.
    """
    le = np.asarray(le, np.float64)
    lx = np.asarray(lx, np.float64)
    seen = np.asarray(seen, bool)
    with np.errstate(invalid="ignore", divide="ignore"):
        stationary = le / (le + lx)
    eq11 = (static_occupancy(le, lx) >= static_threshold) & seen
    cand = ((stationary >= occupancy) & (lx >= exit_rate)
            & (np.asarray(occupied_observations) >= min_occupied))
    if flicker_occupancy < 1.0:
        cand |= flicker_occupied(le, lx, flicker_occupancy, flicker_exit)
    cand &= seen & ~eq11
    structure = eq11 | cand | ((stationary >= support) & seen)
    bridge_cells = max(round(bridge / resolution), 1)
    if away is None:
        extent = component_extent(structure, bridge_cells) * resolution
        return eq11 | (cand & (extent >= length))
    away = np.asarray(away, bool) & structure
    extent, labels = _components(structure, bridge_cells)
    # compact structures holding a cell seen away: objects that stood and left
    # (a quarter of its cells at least: a static box or pillar that a moving robot grazes
    # at a corner for a long stretch shows a few cells 'seen away', a body that left shows
    # most of its faces so)
    n_lab = int(labels.max()) + 1
    size = np.bincount(labels[structure], minlength=n_lab)
    n_away = np.bincount(labels[away & (extent * resolution < length)], minlength=n_lab)
    gone = n_away >= AWAY_BODY_SHARE * np.maximum(size, 1)
    gone &= n_away > 0
    gone[0] = False
    dropped = gone[labels] | away
    line = component_extent(structure & ~away, bridge_cells) * resolution
    return (eq11 | (cand & (line >= length))) & ~dropped
