"""A second ceiling for ``make bench``: the accumulating (Amanatides and Woo) walk.

Until the fifth session the integrator walked every beam with this walk, two beams in lock
step, and the benchmark's ceiling was this walk writing one byte per cell. The integrator now
takes the union of a scan's runs (:func:`imac.kernel._scan_intervals`), and its own ceiling
(:func:`imac.kernel.traverse_only`, the same per-line traversal beam by beam) is slower than
this one (0.74-0.91x, docs/PERFORMANCE.md). The benchmark times both and measures the
integration against the faster: they pass the same cells (they differ only where rounding
decides an exact corner tie), so it is the stricter bar. Kept here, not in the package:
nothing else uses it.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from imac import kernel

_JIT = {"cache": True, "nogil": True, "fastmath": False, "error_model": "numpy"}


@nb.njit(inline="always")
def _dda_start(u0, v0, u1, v1, i0, j0, width):
    """Start of the accumulating traversal of the lattice segment ``(u0, v0) -> (u1, v1)``.

    Returns ``(idx, rx, ry, sx, syw, tmx, tmy, tdx, tdy)``: the flat index of the sensor's
    cell, the x and y steps left, the flat increments of an x and a y step, the parameters of
    the next x and y cell boundaries and their increments (lattice units).
    """
    ci = np.int64(math.floor(u0))
    cj = np.int64(math.floor(v0))
    ei = np.int64(math.floor(u1))
    ej = np.int64(math.floor(v1))
    rx = abs(ei - ci)
    ry = abs(ej - cj)
    dx = u1 - u0
    dy = v1 - v0
    if dx > 0.0:
        sx = 1
        tmx = ((ci + 1) - u0) / dx
        tdx = 1.0 / dx
    elif dx < 0.0:
        sx = -1
        tmx = (ci - u0) / dx
        tdx = -1.0 / dx
    else:
        sx = 0
        tmx = math.inf
        tdx = math.inf
    if dy > 0.0:
        sy = 1
        tmy = ((cj + 1) - v0) / dy
        tdy = 1.0 / dy
    elif dy < 0.0:
        sy = -1
        tmy = (cj - v0) / dy
        tdy = -1.0 / dy
    else:
        sy = 0
        tmy = math.inf
        tdy = math.inf
    idx = (cj - j0) * width + (ci - i0)
    return idx, rx, ry, sx, sy * width, tmx, tmy, tdx, tdy


@nb.njit(inline="always")
def _dda_step(idx, rx, ry, sx, syw, tmx, tmy, tdx, tdy):
    """One step of the traversal: to the x neighbour if its boundary comes first, else to the
    y neighbour (y first on a tie). Returns ``(idx, rx, ry, tmx, tmy)``."""
    if rx > 0 and (ry == 0 or tmx < tmy):
        return idx + sx, rx - 1, ry, tmx + tdx, tmy
    return idx + syw, rx, ry - 1, tmx, tmy + tdy


@nb.njit(**_JIT)
def _touch_pair(u0, v0, ua, va, ub, vb, i0, j0, width, touched_bytes):
    """The ceiling's walk: two beams in lock step as in :func:`_observe_pair`, one byte
    written per traversed cell, nothing else. Returns the cells traversed by the two."""
    ia, rxa, rya, sxa, sya, tmxa, tmya, tdxa, tdya = _dda_start(u0, v0, ua, va, i0, j0, width)
    ib, rxb, ryb, sxb, syb, tmxb, tmyb, tdxb, tdyb = _dda_start(u0, v0, ub, vb, i0, j0, width)
    na = rxa + rya
    nb_ = rxb + ryb
    touched_bytes[ia] = 1
    touched_bytes[ib] = 1
    common = min(na, nb_)
    for _ in range(common):
        ia, rxa, rya, tmxa, tmya = _dda_step(ia, rxa, rya, sxa, sya, tmxa, tmya, tdxa, tdya)
        touched_bytes[ia] = 1
        ib, rxb, ryb, tmxb, tmyb = _dda_step(ib, rxb, ryb, sxb, syb, tmxb, tmyb, tdxb, tdyb)
        touched_bytes[ib] = 1
    for _ in range(common, na):
        ia, rxa, rya, tmxa, tmya = _dda_step(ia, rxa, rya, sxa, sya, tmxa, tmya, tdxa, tdya)
        touched_bytes[ia] = 1
    for _ in range(common, nb_):
        ib, rxb, ryb, tmxb, tmyb = _dda_step(ib, rxb, ryb, sxb, syb, tmxb, tmyb, tdxb, tdyb)
        touched_bytes[ib] = 1
    return na + nb_ + 2


@nb.njit(**_JIT)
def traverse_dda(touched_bytes, live, i0, j0, width, resolution, poses, offsets, ex, ey, kind):
    """The third and fourth sessions' ceiling: each beam walked by accumulating the crossing
    parameters, two beams in lock step, one byte written per traversed cell; the signature
    and the result of :func:`imac.kernel.traverse_only`. Returns the cells traversed."""
    total = np.int64(0)
    for k in range(poses.shape[0]):
        nl = 0
        for b in range(offsets[k], offsets[k + 1]):
            if kind[b] != kernel.BEAM_DROP:
                live[nl] = b
                nl += 1
        for p in range(0, nl - 1, 2):
            ba = live[p]
            bb = live[p + 1]
            total += _touch_pair(poses[k, 0] / resolution, poses[k, 1] / resolution, ex[ba],
                                 ey[ba], ex[bb], ey[bb], i0, j0, width, touched_bytes)
        if nl % 2 == 1:
            ba = live[nl - 1]
            total += (_touch_pair(poses[k, 0] / resolution, poses[k, 1] / resolution, ex[ba],
                                  ey[ba], ex[ba], ey[ba], i0, j0, width, touched_bytes) // 2)
    return total
