"""Global localisation (no initial pose) on the simulator: how often and how fast it converges.

For each seed: the map of the first 6,000 scans of a `demo` run (541 beams, 10 Hz), then a
global start at each of several later scans (drifting odometry); reports the scans until the
filter settled (cloud agrees and fits, after at least ``global_min_travel`` of motion; until
then every estimate is flagged ``ambiguous``), whether the pose it settled on was right (the
last 100 of 300 scans within 0.15 m) and the worst error over them.

    .venv/bin/python benchmarks/localization_global.py --seeds 2,3
"""

from __future__ import annotations

import argparse

import numpy as np
from localization import scenario

from imac.localization import LocalizationConfig, ParticleFilter, SensorModel, valid_hits


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="2,3,5")
    ap.add_argument("--starts", default="9000,9600,10200")
    args = ap.parse_args()
    cfg = LocalizationConfig()
    starts = [int(s) for s in args.starts.split(",")]
    for seed in [int(s) for s in args.seeds.split(",")]:
        m, sim, odom = scenario(seed, 6000, min(starts), max(starts) + 300 - min(starts))
        sensor = SensorModel.from_map(m, "imac", cfg)
        lz = sim.laser
        for st in starts:
            pf = ParticleFilter(sensor, None, cfg.replace(seed=st))
            conv = None
            errs = []
            ambiguous = 0
            for i in range(300):
                k = st + i
                a, r = valid_hits(sim.angles, sim.ranges[k], lz.range_min, lz.max_range)
                e = pf.step(odom[k - min(starts)], a, r)
                ambiguous += e.ambiguous
                if conv is None and pf.converged:
                    conv = i
                if conv is not None:
                    errs.append(np.hypot(*(np.array(e.pose[:2]) - sim.true_poses[k, :2])))
            errs = np.array(errs)
            ok = conv is not None and bool(np.all(errs[-100:] < 0.15))
            worst = errs[-100:].max() if errs.size else np.nan
            print(f"seed {seed} start {st}: settled after {conv} scans, right: {ok}, "
                  f"max error of the last 100 scans {worst:.3f} m, ambiguous scans "
                  f"{ambiguous}, lost {pf.n_lost}", flush=True)


if __name__ == "__main__":
    main()
