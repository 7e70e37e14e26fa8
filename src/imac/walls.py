"""Walls of a real log without ground truth: a plain hit/miss reference and a tolerant score.

A real corrected log has no truth, but its walls are what a plain hit/miss count agrees on.
:func:`hit_miss_walls` marks a cell as wall when it is hit in at least ``min_hits`` scans and
in at least ``min_fraction`` of the scans that observe it (the plain traversal of
:class:`imac.IMacMap` with recency off and no effective events); :func:`wall_scores` scores
a predicted occupied grid against it with a one-cell tolerance. ``benchmarks/real_walls.py``
and ``tests/test_real_static_map.py`` use them on FR079 and Intel (docs/REAL_DATA.md).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from .config import MapConfig
from .evaluate import _dilate as dilate  # the one-cell tolerance of the static-map scores
from .map import IMacMap

__all__ = ["embed", "hit_miss_walls", "wall_scores"]


def hit_miss_walls(batches: Sequence[Any], resolution: float, max_range: float = 15.0, *,
                   min_hits: int = 3, min_fraction: float = 0.5
                   ) -> tuple[np.ndarray, tuple[int, int]]:
    """The reference walls of a log and the lattice cell ``(i0, j0)`` of their ``[0, 0]``.

    Args:
        batches: :class:`imac.io.sources.Batch` objects (``imac.io.iter_batches``), in order.
        resolution: cell size (m); max_range: readings at or beyond it are no-hits (m).
        min_hits, min_fraction: a wall cell is hit in at least ``min_hits`` scans and in at
            least ``min_fraction`` of the scans that observe it (one hit per scan).
    """
    m = IMacMap(MapConfig(resolution=resolution, max_range=max_range, recency=False))
    for b in batches:
        m.integrate_arrays(*b.arrays())
    i0, j0 = (int(v) for v in m.origin_cell)
    obs = m.layer("observations").astype(np.int64)
    hits = np.zeros(obs.shape, np.int64)
    for b in batches:
        k = np.repeat(np.arange(b.n_scans), np.diff(b.offsets))
        ok = np.isfinite(b.ranges) & (b.ranges >= 0) & (b.ranges < max_range)
        th = b.poses[k, 2] + b.angles
        x = b.poses[k, 0] + b.ranges * np.cos(th)
        y = b.poses[k, 1] + b.ranges * np.sin(th)
        i = np.floor(x[ok] / resolution).astype(np.int64) - i0
        j = np.floor(y[ok] / resolution).astype(np.int64) - j0
        key = np.unique(np.stack([k[ok], j, i], axis=1), axis=0)
        inside = (key[:, 1] >= 0) & (key[:, 1] < obs.shape[0]) & (key[:, 2] >= 0) & (
            key[:, 2] < obs.shape[1])
        key = key[inside]
        np.add.at(hits, (key[:, 1], key[:, 2]), 1)
    walls = (hits >= min_hits) & (hits >= min_fraction * obs) & (obs > 0)
    return walls, (i0, j0)


def embed(a: np.ndarray, origin: tuple[int, int], shape: tuple[int, int],
          to_origin: tuple[int, int]) -> np.ndarray:
    """``a`` (lattice cell ``origin`` at ``[0, 0]``) on a grid of ``shape`` whose ``[0, 0]``
    is the lattice cell ``to_origin``; cells outside ``a`` are zero."""
    out = np.zeros(shape, a.dtype)
    r0, c0 = origin[1] - to_origin[1], origin[0] - to_origin[0]
    h, w = a.shape
    rs, cs = max(r0, 0), max(c0, 0)
    re, ce = min(r0 + h, shape[0]), min(c0 + w, shape[1])
    if re > rs and ce > cs:
        out[rs:re, cs:ce] = a[rs - r0:re - r0, cs - c0:ce - c0]
    return out


def wall_scores(pred: np.ndarray, walls: np.ndarray) -> dict[str, float]:
    """Recall, precision and F1 of ``pred`` (occupied cells) against ``walls`` with a one-cell
    tolerance: a wall cell is found if a predicted cell lies within one cell (8-neighbour), a
    predicted cell is right if a wall cell does. Also the number of predicted cells."""
    walls = walls.astype(bool)
    pred = pred.astype(bool)
    n_w = int(np.count_nonzero(walls))
    n_p = int(np.count_nonzero(pred))
    rec = np.count_nonzero(walls & dilate(pred)) / n_w if n_w else float("nan")
    prec = np.count_nonzero(pred & dilate(walls)) / n_p if n_p else float("nan")
    f1 = 2 * rec * prec / (rec + prec) if rec + prec > 0 else 0.0
    return {"recall": float(rec), "precision": float(prec), "f1": float(f1), "cells": n_p}
