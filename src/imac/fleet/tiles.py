"""Tiles of the world-anchored lattice: which scans and beams reach a tile, and one tile's build.

A tile ``(ti, tj)`` of side ``T`` cells holds the lattice cells ``ti*T <= i < (ti+1)*T``,
``tj*T <= j < (tj+1)*T``. The kernel works in absolute lattice coordinates, so a cell's
observations do not depend on the window it is integrated in; what a cell's update reads is
its own state and, with effective events, the marks of the *same scan* within
``effective_radius`` cells. So a tile is integrated exactly (bit for bit as in the
one-machine build) from the beams whose cells can reach the tile grown by that halo:

* a beam's cells all lie in the box of its sensor cell and its endpoint cell (the traversal
  is clamped to that box, :func:`imac.kernel._beam_frame`), so a beam whose box misses the
  grown tile observes nothing there and is dropped;
* a scan observes the union of its beams' cells (occupied wins), which does not depend on
  the order of the beams or on which other beams are present, so the kept beams mark every
  cell of the grown tile exactly as the whole scan does;
* the cells outside the tile that the kept beams also reach are integrated and thrown away
  (their effective events may lack neighbours' marks; they are not kept).

The first pass (:func:`scan_boxes`) gives each scan the box of every cell its kept beams can
touch (pose and range bound: sensor cell and endpoint cells after the range rules), from which
the tiles it reaches follow (:func:`tiles_of_boxes`).
"""

from __future__ import annotations

import numpy as np

from .. import kernel
from ..config import MapConfig

__all__ = ["beam_boxes", "halo_cells", "scan_boxes", "select_beams", "tile_counts",
           "tiles_of_boxes"]

_NONE = np.int64(2**62)


def halo_cells(config: MapConfig) -> int:
    """Cells around a tile whose marks its updates read (effective events' radius, else 0)."""
    return int(config.effective_radius) if config.effective_events else 0


def _prepared(poses: np.ndarray, offsets: np.ndarray, angles: np.ndarray, ranges: np.ndarray,
              range_min: np.ndarray, range_max: np.ndarray, config: MapConfig
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Endpoints (lattice coordinates) and kinds exactly as the kernel computes them."""
    limit = np.minimum(np.asarray(range_max, np.float64), config.max_range)
    nb = ranges.shape[0]
    ex, ey, kind = np.empty(nb), np.empty(nb), np.empty(nb, np.int8)
    if poses.shape[0]:
        kernel.prepare_beams(np.ascontiguousarray(poses, np.float64),
                             np.ascontiguousarray(offsets, np.int64),
                             np.ascontiguousarray(angles, np.float64),
                             np.ascontiguousarray(ranges, np.float64),
                             np.ascontiguousarray(range_min, np.float64), limit,
                             config.resolution, ex, ey, kind)
    return ex, ey, kind


def beam_boxes(poses: np.ndarray, offsets: np.ndarray, angles: np.ndarray, ranges: np.ndarray,
               range_min: np.ndarray, range_max: np.ndarray, config: MapConfig
               ) -> tuple[np.ndarray, np.ndarray]:
    """Per beam, the inclusive lattice box ``(imin, imax, jmin, jmax)`` holding every cell it
    can observe, ``(B, 4)`` int64, and whether it is kept at all (not dropped by the rules)."""
    ex, ey, kind = _prepared(poses, offsets, angles, ranges, range_min, range_max, config)
    res = config.resolution
    counts = np.diff(offsets)
    ci = np.repeat(np.floor(poses[:, 0] / res).astype(np.int64), counts)
    cj = np.repeat(np.floor(poses[:, 1] / res).astype(np.int64), counts)
    ei = np.floor(ex).astype(np.int64)
    ej = np.floor(ey).astype(np.int64)
    box = np.stack([np.minimum(ci, ei), np.maximum(ci, ei),
                    np.minimum(cj, ej), np.maximum(cj, ej)], axis=1)
    return box, kind != kernel.BEAM_DROP


def scan_boxes(poses: np.ndarray, offsets: np.ndarray, angles: np.ndarray, ranges: np.ndarray,
               range_min: np.ndarray, range_max: np.ndarray, config: MapConfig) -> np.ndarray:
    """Per scan, the inclusive lattice box of every cell its kept beams can observe,
    ``(K, 4)`` int64; a scan without kept beams gets ``imin > imax``."""
    k = poses.shape[0]
    out = np.empty((k, 4), np.int64)
    out[:, 0] = out[:, 2] = _NONE
    out[:, 1] = out[:, 3] = -_NONE
    if k == 0 or ranges.size == 0:
        return out
    box, kept = beam_boxes(poses, offsets, angles, ranges, range_min, range_max, config)
    scan_of = np.repeat(np.arange(k), np.diff(offsets))[kept]
    b = box[kept]
    np.minimum.at(out[:, 0], scan_of, b[:, 0])
    np.maximum.at(out[:, 1], scan_of, b[:, 1])
    np.minimum.at(out[:, 2], scan_of, b[:, 2])
    np.maximum.at(out[:, 3], scan_of, b[:, 3])
    return out


def tiles_of_boxes(boxes: np.ndarray, tile: int, halo: int) -> np.ndarray:
    """Per box, the inclusive tile range ``(ti0, ti1, tj0, tj1)`` it reaches when grown by
    ``halo`` cells (a tile reads marks that far outside it); empty boxes give ``ti0 > ti1``."""
    empty = boxes[:, 0] > boxes[:, 1]
    out = np.stack([(boxes[:, 0] - halo) // tile, (boxes[:, 1] + halo) // tile,
                    (boxes[:, 2] - halo) // tile, (boxes[:, 3] + halo) // tile], axis=1)
    out[empty, 0] = 1
    out[empty, 1] = 0
    return out


def tile_counts(tile_ranges: np.ndarray) -> dict[tuple[int, int], int]:
    """How many of the scans reach each tile, from their tile ranges."""
    live = tile_ranges[tile_ranges[:, 0] <= tile_ranges[:, 1]]
    out: dict[tuple[int, int], int] = {}
    if live.size == 0:
        return out
    uniq, n = np.unique(live, axis=0, return_counts=True)
    for (ti0, ti1, tj0, tj1), c in zip(uniq.tolist(), n.tolist()):
        for tj in range(tj0, tj1 + 1):
            for ti in range(ti0, ti1 + 1):
                out[(ti, tj)] = out.get((ti, tj), 0) + c
    return out


def select_beams(poses: np.ndarray, offsets: np.ndarray, angles: np.ndarray,
                 ranges: np.ndarray, range_min: np.ndarray, range_max: np.ndarray,
                 config: MapConfig, box: tuple[int, int, int, int]
                 ) -> tuple[np.ndarray, ...]:
    """The packed scans cut down to the beams that can observe a cell of the inclusive
    lattice ``box`` (a tile grown by its halo); scans left without beams are dropped.

    Returns ``(poses, offsets, angles, ranges, range_min, range_max, scan_index)``, the first
    six as :meth:`imac.IMacMap.integrate_arrays` takes them, ``scan_index`` the kept scans'
    positions in the input.
    """
    bb, kept = beam_boxes(poses, offsets, angles, ranges, range_min, range_max, config)
    imin, imax, jmin, jmax = box
    keep = kept & (bb[:, 1] >= imin) & (bb[:, 0] <= imax) & (bb[:, 3] >= jmin) & (
        bb[:, 2] <= jmax)
    k = poses.shape[0]
    scan_of = np.repeat(np.arange(k), np.diff(offsets))
    per_scan = np.bincount(scan_of[keep], minlength=k)
    live = per_scan > 0
    new_off = np.zeros(int(live.sum()) + 1, np.int64)
    np.cumsum(per_scan[live], out=new_off[1:])
    return (poses[live], new_off, angles[keep], ranges[keep], range_min[live],
            range_max[live], np.flatnonzero(live))
