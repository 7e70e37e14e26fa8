"""Odometry with a realistic drift, synthesised from true poses (for localisation tests).

Wheel odometry is wrong in systematic ways: the wheel radius is off by a percent or two
(a scale error on every metre), the wheels' base is off (a heading bias that grows with the
distance driven) and the floor adds noise that grows with the motion. :func:`drifting_odometry`
applies all three to the increments of a true trajectory and integrates them again from an
arbitrary start, so that dead reckoning drifts many metres off after a few minutes while each
increment stays close to the truth.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

__all__ = ["drifting_odometry"]


def drifting_odometry(true_poses: npt.ArrayLike, seed: int | np.random.Generator = 0, *,
                      scale_error: float | None = None, rotation_scale_error: float = 0.01,
                      heading_bias: float = 0.002, translation_noise: float = 0.01,
                      rotation_noise: float = 0.01, rotation_noise_per_m: float = 0.002,
                      start: Sequence[float] = (0.0, 0.0, 0.0)) -> np.ndarray:
    """Odometry poses ``(K, 3)`` for the true poses ``(K, 3)`` (m, m, rad).

    Every increment ``(dx, dy, dtheta)`` of the truth (in the previous pose's frame) becomes
    ``dx (1 + s) + n_x``, ``dy (1 + s) + n_y`` and
    ``dtheta (1 + rotation_scale_error) + heading_bias * |d| + n_theta``, with ``|d|`` the
    increment's length, ``s`` = ``scale_error`` (default: drawn uniformly from +-[1 %, 2 %]),
    the noise Gaussian with standard deviations ``translation_noise * |d|`` (m) and
    ``rotation_noise * |dtheta| + rotation_noise_per_m * |d|`` (rad); ``heading_bias`` is in
    rad per metre. The result is integrated from ``start`` (not from the true first pose: a
    user of odometry may only use its increments).
    """
    g = np.asarray(true_poses, np.float64).reshape(-1, 3)
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    if scale_error is None:
        scale_error = float(rng.uniform(0.01, 0.02) * rng.choice([-1.0, 1.0]))
    k = g.shape[0]
    out = np.empty((k, 3))
    if k == 0:
        return out
    out[0] = start
    c, s = np.cos(g[:-1, 2]), np.sin(g[:-1, 2])
    ex, ey = g[1:, 0] - g[:-1, 0], g[1:, 1] - g[:-1, 1]
    dx = c * ex + s * ey
    dy = -s * ex + c * ey
    dth = np.arctan2(np.sin(g[1:, 2] - g[:-1, 2]), np.cos(g[1:, 2] - g[:-1, 2]))
    d = np.hypot(dx, dy)
    n = rng.standard_normal((k - 1, 3))
    ox = dx * (1 + scale_error) + translation_noise * d * n[:, 0]
    oy = dy * (1 + scale_error) + translation_noise * d * n[:, 1]
    ot = (dth * (1 + rotation_scale_error) + heading_bias * d
          + (rotation_noise * np.abs(dth) + rotation_noise_per_m * d) * n[:, 2])
    x, y, th = (float(v) for v in start)
    for i in range(k - 1):
        cc, ss = math.cos(th), math.sin(th)
        x += cc * ox[i] - ss * oy[i]
        y += ss * ox[i] + cc * oy[i]
        th = math.atan2(math.sin(th + ot[i]), math.cos(th + ot[i]))
        out[i + 1] = (x, y, th)
    return out
