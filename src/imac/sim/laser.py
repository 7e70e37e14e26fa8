"""The simulated laser: analytic ray casting against the world's shapes at time t, and noise.

Ray casting is exact against axis-aligned rectangles and discs (no rasterisation). For speed,
each shape within range is projected to the interval of beams it subtends as seen from the
sensor, and only those beams are intersected with it (so the cost per scan is about the
number of beams times the depth of overlapping shapes, not beams times shapes). A sensor
inside a shape (a person walking through the robot) ignores that shape. Compiled serially by
numba with ``cache=True``.
"""

# ruff: noqa: RUF046
# (numba kernels take positional arrays; int() casts kept for numba)
from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np
import numpy.typing as npt

from .world import World

__all__ = ["LaserSpec", "add_noise", "cast_scans", "compose"]

_JIT = {"cache": True, "nogil": True, "fastmath": False}
_TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class LaserSpec:
    """A 2-D laser scanner.

    Attributes:
        n_beams: number of beams.
        fov: field of view (rad); beam ``i`` is at ``-fov/2 + i * fov/(n_beams - 1)``.
        max_range: no return beyond this (m); a no-hit is reported as ``max_range``.
        range_min: the sensor's minimum range (m).
        range_noise: standard deviation of the Gaussian range noise (m).
        dropout_nan: probability that a reading is NaN (invalid).
        dropout_nohit: probability that a reading is a spurious no-hit (``max_range``).
        offset: mounting pose ``(x, y, theta)`` of the laser on the robot (m, m, rad).
        rate: scan rate (Hz).
    """

    n_beams: int = 541
    fov: float = math.radians(270.0)
    max_range: float = 15.0
    range_min: float = 0.05
    range_noise: float = 0.01
    dropout_nan: float = 0.002
    dropout_nohit: float = 0.002
    offset: tuple[float, float, float] = (0.2, 0.0, 0.0)
    rate: float = 12.5

    @property
    def start_angle(self) -> float:
        """Bearing (rad) of beam 0 in the laser frame."""
        return -0.5 * self.fov

    @property
    def angular_res(self) -> float:
        """Angle (rad) between consecutive beams."""
        return self.fov / max(self.n_beams - 1, 1)

    def angles(self) -> np.ndarray:
        """The beam bearings (rad), ``(n_beams,)`` float64."""
        return self.start_angle + np.arange(self.n_beams) * self.angular_res


def compose(robot: np.ndarray, offset: tuple[float, float, float]) -> np.ndarray:
    """Laser poses ``(K, 3)``: robot poses ``(K, 3)`` composed with the mounting ``offset``."""
    x, y, th = robot[:, 0], robot[:, 1], robot[:, 2]
    ox, oy, ot = offset
    c, s = np.cos(th), np.sin(th)
    out = np.empty_like(robot)
    out[:, 0] = x + c * ox - s * oy
    out[:, 1] = y + s * ox + c * oy
    out[:, 2] = np.arctan2(np.sin(th + ot), np.cos(th + ot))
    return out


@nb.njit(**_JIT)
def _rect_dist(px, py, x0, y0, x1, y1):
    dx = max(x0 - px, 0.0, px - x1)
    dy = max(y0 - py, 0.0, py - y1)
    return math.sqrt(dx * dx + dy * dy)


@nb.njit(**_JIT)
def _beam_span(px, py, cang, half, base, inc, n):
    """Beam index range ``[k0, k1]`` (possibly two intervals when wrapping) of a shape seen
    under direction ``cang`` +- ``half`` (rad). Returns k0a, k1a, k0b, k1b."""
    rel0 = (cang - half - base) % _TWO_PI
    rel1 = rel0 + 2.0 * half
    k0a = int(math.ceil(rel0 / inc - 1e-9))
    k1a = min(int(math.floor(rel1 / inc + 1e-9)), n - 1)
    k0b = 0
    k1b = min(int(math.floor((rel1 - _TWO_PI) / inc + 1e-9)), n - 1)
    return k0a, k1a, k0b, k1b


@nb.njit(**_JIT)
def _hit_rect(px, py, c, s, x0, y0, x1, y1):
    tmin = -1e300
    tmax = 1e300
    if c != 0.0:
        ta = (x0 - px) / c
        tb = (x1 - px) / c
        if ta > tb:
            ta, tb = tb, ta
        tmin = max(tmin, ta)
        tmax = min(tmax, tb)
    elif px < x0 or px > x1:
        return 1e300
    if s != 0.0:
        ta = (y0 - py) / s
        tb = (y1 - py) / s
        if ta > tb:
            ta, tb = tb, ta
        tmin = max(tmin, ta)
        tmax = min(tmax, tb)
    elif py < y0 or py > y1:
        return 1e300
    if tmin <= tmax and tmin > 0.0:
        return tmin
    return 1e300


@nb.njit(**_JIT)
def _cast_rect(out, px, py, base, inc, n, cos_t, sin_t, x0, y0, x1, y1, rmax):
    if px >= x0 and px <= x1 and py >= y0 and py <= y1:
        return  # sensor inside: ignore this shape
    if _rect_dist(px, py, x0, y0, x1, y1) >= rmax:
        return
    cx = 0.5 * (x0 + x1)
    cy = 0.5 * (y0 + y1)
    cang = math.atan2(cy - py, cx - px)
    lo = 0.0
    hi = 0.0
    for q in range(4):
        qx = x0 if q < 2 else x1
        qy = y0 if q % 2 == 0 else y1
        d = math.atan2(qy - py, qx - px) - cang
        d = (d + math.pi) % _TWO_PI - math.pi
        lo = min(lo, d)
        hi = max(hi, d)
    mid = cang + 0.5 * (lo + hi)
    half = 0.5 * (hi - lo) + 1e-9
    k0a, k1a, k0b, k1b = _beam_span(px, py, mid, half, base, inc, n)
    for part in range(2):
        ka = k0a if part == 0 else k0b
        kb = k1a if part == 0 else k1b
        for k in range(ka, kb + 1):
            c = cos_t[k]
            s = sin_t[k]
            t = _hit_rect(px, py, c, s, x0, y0, x1, y1)
            out[k] = min(out[k], t)


@nb.njit(**_JIT)
def _cast_disc(out, px, py, base, inc, n, cos_t, sin_t, cx, cy, r, rmax):
    dx = cx - px
    dy = cy - py
    d2 = dx * dx + dy * dy
    if d2 <= r * r:
        return
    d = math.sqrt(d2)
    if d - r >= rmax:
        return
    cang = math.atan2(dy, dx)
    half = math.asin(min(r / d, 1.0)) + 1e-9
    k0a, k1a, k0b, k1b = _beam_span(px, py, cang, half, base, inc, n)
    for part in range(2):
        ka = k0a if part == 0 else k0b
        kb = k1a if part == 0 else k1b
        for k in range(ka, kb + 1):
            c = cos_t[k]
            s = sin_t[k]
            b = dx * c + dy * s
            disc = b * b - (d2 - r * r)
            if disc >= 0.0 and b > 0.0:
                t = b - math.sqrt(disc)
                if t > 0.0 and t < out[k]:
                    out[k] = t


@nb.njit(**_JIT)
def _cast_kernel(poses, cos_a, sin_a, base_a, inc, rmax, statics, timed, present, discs, rects,
                 out):
    n = cos_a.shape[0]
    cos_t = np.empty(n)
    sin_t = np.empty(n)
    row = np.empty(n)
    for k in range(poses.shape[0]):
        px = poses[k, 0]
        py = poses[k, 1]
        th = poses[k, 2]
        ct = math.cos(th)
        st = math.sin(th)
        for b in range(n):
            cos_t[b] = ct * cos_a[b] - st * sin_a[b]
            sin_t[b] = st * cos_a[b] + ct * sin_a[b]
            row[b] = np.inf
        base = th + base_a
        for q in range(statics.shape[0]):
            _cast_rect(row, px, py, base, inc, n, cos_t, sin_t, statics[q, 0], statics[q, 1],
                       statics[q, 2], statics[q, 3], rmax)
        for q in range(timed.shape[0]):
            if present[k, q]:
                _cast_rect(row, px, py, base, inc, n, cos_t, sin_t, timed[q, 0], timed[q, 1],
                           timed[q, 2], timed[q, 3], rmax)
        for q in range(rects.shape[1]):
            _cast_rect(row, px, py, base, inc, n, cos_t, sin_t, rects[k, q, 0], rects[k, q, 1],
                       rects[k, q, 2], rects[k, q, 3], rmax)
        for q in range(discs.shape[1]):
            _cast_disc(row, px, py, base, inc, n, cos_t, sin_t, discs[k, q, 0], discs[k, q, 1],
                       discs[k, q, 2], rmax)
        for b in range(n):
            v = row[b]
            out[k, b] = v if v < rmax else np.inf


def cast_scans(world: World, laser_poses: npt.ArrayLike, times: npt.ArrayLike,
               angles: npt.ArrayLike, max_range: float, chunk: int = 8192) -> np.ndarray:
    """True (noise-free) ranges ``(K, n)`` float32 (m) of beams from ``laser_poses`` at ``times``.

    ``angles`` must be evenly spaced and increasing (rad, laser frame). Beams that hit nothing
    within ``max_range`` are ``+inf``.
    """
    poses = np.ascontiguousarray(laser_poses, np.float64).reshape(-1, 3)
    tt = np.ascontiguousarray(times, np.float64).reshape(-1)
    a = np.ascontiguousarray(angles, np.float64)
    inc = float(a[1] - a[0]) if a.size > 1 else 1.0
    if a.size > 1 and not np.allclose(np.diff(a), inc, rtol=1e-9, atol=1e-12):
        raise ValueError("beam angles must be evenly spaced")
    if inc <= 0:
        raise ValueError("beam angles must increase")
    k_all = poses.shape[0]
    out = np.empty((k_all, a.size), np.float32)
    statics = world.static_boxes()
    timed = world.timed_boxes()
    buf = np.empty((min(chunk, max(k_all, 1)), a.size), np.float64)
    for s in range(0, k_all, chunk):
        e = min(s + chunk, k_all)
        present = world.timed_presence(tt[s:e])
        discs, rects = world.agent_shapes(tt[s:e])
        view = buf[: e - s]
        _cast_kernel(poses[s:e], np.cos(a), np.sin(a), float(a[0]), inc, float(max_range),
                     statics, timed, present, discs, rects, view)
        out[s:e] = view
    return out


def add_noise(true_ranges: np.ndarray, laser: LaserSpec, rng: np.random.Generator) -> np.ndarray:
    """Measured ranges (float32, m): Gaussian noise on hits, no-hits as ``max_range``, dropouts.

    A reading (after noise) at or beyond ``max_range`` is written as ``max_range``; with
    probability ``dropout_nan`` a reading is NaN and with ``dropout_nohit`` a spurious
    ``max_range``. Noise is clipped at ``range_min``.
    """
    out = np.empty(true_ranges.shape, np.float32)
    rows = max(1, (1 << 22) // max(true_ranges.shape[1], 1))
    for s in range(0, true_ranges.shape[0], rows):
        r = true_ranges[s:s + rows].astype(np.float64)
        noisy = r + rng.normal(0.0, laser.range_noise, r.shape) if laser.range_noise > 0 else r
        noisy = np.where(np.isfinite(r), np.maximum(noisy, laser.range_min), laser.max_range)
        noisy = np.minimum(noisy, laser.max_range)
        u = rng.random(r.shape)
        noisy[u < laser.dropout_nohit] = laser.max_range
        noisy[(u >= laser.dropout_nohit) & (u < laser.dropout_nohit + laser.dropout_nan)] = np.nan
        out[s:s + rows] = noisy
    return out
