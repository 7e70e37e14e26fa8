"""Write a simulated run as a CARMEN log of ``ROBOTLASER1`` messages (gzipped for ``.gz``).

One message per scan::

    ROBOTLASER1 laser_type start_angle fov angular_res max_range accuracy remission_mode
        n r1..rn m v1..vm laser_x laser_y laser_theta robot_x robot_y robot_theta
        tv rv forward_safety side_safety turn_axis ts host lts

Units m, rad, s. Beam ``i`` is at ``start_angle + i * angular_res``. No-hits are written as
the ``max_range`` value; invalid (dropped-out) readings as ``nan``. The poses are the logged
ones (with pose noise when the run has it): the laser pose and the robot pose it was composed
from. No remission values are written (``m = 0``).
"""

from __future__ import annotations

import gzip
import os
from typing import IO, TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from .presets import SimResult

__all__ = ["write_carmen"]

HOST = "imac-sim"


def _open(path: str | os.PathLike[str]) -> IO[str]:
    if str(path).endswith(".gz"):
        return gzip.open(path, "wt", encoding="ascii", compresslevel=6)
    return open(path, "w", encoding="ascii")


def write_carmen(path: str | os.PathLike[str], sim: SimResult, *, start: int = 0,
                 stop: int | None = None, laser_type: int = 0, accuracy: float = 0.01) -> int:
    """Write scans ``start:stop`` of ``sim`` to ``path``; return the number of messages.

    Ranges are written with millimetre precision, poses with micrometres and microradians,
    timestamps with microseconds.
    """
    lz = sim.laser
    stop = sim.n_scans if stop is None else min(stop, sim.n_scans)
    n = int(sim.angles.size)
    start_angle = float(sim.angles[0])
    res = float(sim.angles[1] - sim.angles[0]) if n > 1 else 0.0
    fov = res * (n - 1) if n > 1 else 0.0
    head = (f"ROBOTLASER1 {laser_type} {start_angle:.9f} {fov:.9f} {res:.9f} "
            f"{lz.max_range:.3f} {accuracy:.3f} 0 {n} ")
    fmt_ranges = " ".join(["%.3f"] * n)
    with _open(path) as f:
        f.write(f"# CARMEN log written by imac.sim: preset {sim.config.name}, seed {sim.seed}\n")
        f.write("# ROBOTLASER1 laser_type start_angle fov angular_res max_range accuracy "
                "remission_mode n r1..rn m v1..vm laser_x laser_y laser_theta robot_x robot_y "
                "robot_theta tv rv forward_safety side_safety turn_axis ts host lts\n")
        f.write(f"PARAM robot_frontlaser_offset {lz.offset[0]:.6f} {HOST} 0.000000\n")
        ranges = sim.ranges
        for k in range(start, stop):
            row = np.where(np.isfinite(ranges[k]), ranges[k], np.nan).astype(np.float64)
            lp = sim.poses[k]
            rp = sim.robot_poses[k]
            tv, rv = sim.velocities[k]
            ts = float(sim.times[k])
            f.write(head)
            f.write(fmt_ranges % tuple(row.tolist()))
            f.write(f" 0 {lp[0]:.6f} {lp[1]:.6f} {lp[2]:.6f} {rp[0]:.6f} {rp[1]:.6f} "
                    f"{rp[2]:.6f} {tv:.6f} {rv:.6f} 0.000000 0.000000 0.000000 "
                    f"{ts:.6f} {HOST} {ts:.6f}\n")
    return max(stop - start, 0)
