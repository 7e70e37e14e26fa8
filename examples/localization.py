"""Localise a later run against a map, scan by scan, from your own loop.

Run:  .venv/bin/python examples/localization.py [N_SCANS]

A small simulated warehouse: the map is built from the first minutes, then the robot drives on
while pallets move, doors open and people walk; its odometry drifts (1-2 % scale error, a
heading bias, noise growing with motion). The particle filter is fed one scan at a time, the
way a robot's own code would call it; the script prints the error against the true poses and
how far dead reckoning alone would be off, then writes the trajectory as TUM.
"""

from __future__ import annotations

import sys

import numpy as np

from imac import IMacMap, MapConfig
from imac.localization import (
    LocalizationConfig,
    ParticleFilter,
    SensorModel,
    pose_errors,
    valid_hits,
    write_tum,
)
from imac.sim import drifting_odometry, simulate
from imac.sim.laser import compose

MAP_SCANS = 1200  # the map: the first 2 minutes at 10 Hz
START = 1500      # localise from here on


def main(argv: list[str] | None = None) -> dict[str, float]:
    args = sys.argv[1:] if argv is None else argv
    n = int(args[0]) if args else 300
    sim = simulate("tiny", seed=5, n_scans=START + n, laser_rate=10.0)
    m = IMacMap(MapConfig.robust())
    m.integrate_arrays(*sim.packed(0, MAP_SCANS))

    # what a robot has: odometry in its own frame (only increments are used) and its scans
    odometry = compose(drifting_odometry(sim.true_robot_poses[START:], seed=1), sim.laser.offset)
    truth = sim.true_poses[START:]

    cfg = LocalizationConfig(particles=200)          # motion noise etc. as fields
    sensor = SensorModel.from_map(m, "imac", cfg)    # likelihood field + beam weights
    pf = ParticleFilter(sensor, initial_pose=tuple(truth[0]), config=cfg)
    poses, times = [], []
    for k in range(n):
        angles, ranges = valid_hits(sim.angles, sim.ranges[START + k], sim.laser.range_min,
                                    sim.laser.max_range)
        est = pf.step(odometry[k], angles, ranges, time=float(sim.times[START + k]))
        poses.append(est.pose)
        times.append(est.time)
        if est.unsure:
            print(f"scan {k}: unsure (spread {max(est.std[:2]):.3f} m, fit {est.fit:.2f})")

    err = pose_errors(poses, truth[:n])
    dead = pose_errors(odometry[:n] - odometry[0] + truth[0], truth[:n])
    print(f"{n} scans: RMSE {err['rmse_m']:.3f} m, max {err['max_m']:.3f} m, heading RMSE "
          f"{err['heading_rmse_deg']:.2f} deg (dead reckoning: max {dead['max_m']:.2f} m off)")
    write_tum("trajectory.tum", np.array(times), np.array(poses))
    print("wrote trajectory.tum")
    return err


if __name__ == "__main__":
    main()
