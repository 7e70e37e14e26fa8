"""A laser scan with a known sensor pose, and the beam rules of SPEC 3.

Readings that are NaN, negative, -inf or below ``range_min`` are dropped; +inf and readings at
or beyond the effective limit ``min(config.max_range, scan.range_max)`` are no-hits: they clear
free space out to that limit and mark no occupied cell.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from .errors import ScanError

__all__ = ["Scan"]


@dataclass(frozen=True, eq=False)
class Scan:
    """One 2-D laser scan.

    Attributes:
        time: timestamp in seconds (informational; the model steps once per scan).
        pose: sensor pose ``(x, y, theta)`` in the map frame: metres and radians, theta
            counter-clockwise from +x. This is the laser's pose, where the beams start.
        angles: beam bearings in radians in the sensor frame (0 = forward, CCW), shape ``(n,)``.
        ranges: measured ranges in metres, shape ``(n,)``; NaN, +inf allowed (REP 117).
        range_min: readings below this (m) are dropped.
        range_max: the sensor's own maximum (m); readings at or beyond it are no-hits.
    """

    time: float
    pose: tuple[float, float, float]
    angles: npt.NDArray[np.float64]
    ranges: npt.NDArray[np.float64]
    range_min: float = 0.0
    range_max: float = math.inf

    def __post_init__(self) -> None:
        try:
            t = float(self.time)
        except (TypeError, ValueError):
            raise ScanError(f"scan time must be a number, got {self.time!r}") from None
        object.__setattr__(self, "time", t)
        try:
            angles = np.ascontiguousarray(self.angles, dtype=np.float64).reshape(-1)
            ranges = np.ascontiguousarray(self.ranges, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError):
            raise ScanError(f"scan at t={t}: angles and ranges must be arrays of numbers")\
                from None
        if angles.shape != ranges.shape:
            raise ScanError(
                f"scan at t={self.time}: {angles.size} angles but {ranges.size} ranges"
            )
        if isinstance(self.pose, str | bytes | bytearray | set | frozenset | dict):
            raise ScanError(f"scan at t={self.time}: pose must be (x, y, theta), got "
                            f"{type(self.pose).__name__} {self.pose!r:.40}")
        try:
            x, y, theta = (float(v) for v in self.pose)
        except (TypeError, ValueError):
            raise ScanError(f"scan at t={self.time}: pose must be (x, y, theta)") from None
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(theta)):
            raise ScanError(f"scan at t={self.time}: pose {self.pose} is not finite")
        if not np.all(np.isfinite(angles)):
            raise ScanError(f"scan at t={self.time}: beam angles must be finite")
        try:
            rmin = float(self.range_min)
            rmax = float(self.range_max)
        except (TypeError, ValueError):
            raise ScanError(f"scan at t={self.time}: range_min/range_max must be numbers, got "
                             f"{self.range_min!r}/{self.range_max!r}") from None
        if math.isnan(rmin) or math.isnan(rmax):
            raise ScanError(f"scan at t={self.time}: range_min/range_max must not be NaN")
        if rmax < 0.0:
            raise ScanError(f"scan at t={self.time}: range_max {rmax} is negative")
        object.__setattr__(self, "pose", (x, y, theta))
        object.__setattr__(self, "angles", angles)
        object.__setattr__(self, "ranges", ranges)
        object.__setattr__(self, "range_min", rmin)
        object.__setattr__(self, "range_max", rmax)

    @property
    def n_beams(self) -> int:
        """Number of beams (readings) in the scan."""
        return int(self.ranges.size)
