"""Localisation on the real recordings: FR079 and Intel with synthetic odometry drift.

The logs' poses are SLAM-corrected; the map is built from them (all scans, the `robust`
preset), and each log is then localised against its own map with odometry synthesised from the
corrected poses by :func:`imac.sim.drifting_odometry` (the same drift as on the simulator),
starting at the first corrected pose. Errors are against the corrected poses. Writes the
trajectory-over-map figures to ``--figures`` (docs/figures by default).

    .venv/bin/python benchmarks/localization_real.py [--figures docs/figures]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from imac import IMacMap, MapConfig
from imac.io import open_scans
from imac.localization import (
    LocalizationConfig,
    ParticleFilter,
    SensorModel,
    pose_errors,
    valid_hits,
)
from imac.plotting import write_trajectory_figure
from imac.sim import drifting_odometry

DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "laser"
LOGS = {"fr079": "fr079_corrected.log.gz", "intel": "intel_corrected.log.gz"}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--figures", default=str(Path(__file__).resolve().parents[1] / "docs"
                                             / "figures"))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--logs", default=",".join(LOGS))
    args = ap.parse_args()
    for name in args.logs.split(","):
        fname = LOGS[name]
        path = DATA / fname
        if not path.exists():
            print(f"{name}: {path} not found, skipped")
            continue
        scans = list(open_scans(path))
        m = IMacMap(MapConfig.robust())
        m.integrate_many(scans)
        truth = np.array([s.pose for s in scans])
        odo = drifting_odometry(truth, seed=args.seed)
        dead = pose_errors(odo - odo[0] + truth[0], truth)
        # Intel keeps only keyframes (one per ~3 s, up to metres apart): no jump limit there
        cfg = LocalizationConfig(jump_translation=5.0)  # `imac localize --jump-translation 5`
        trajs = {"corrected poses (truth)": truth[:, :2]}
        print(f"{name}: {len(scans)} scans, dead reckoning max {dead['max_m']:.2f} m")
        for model in ("imac", "baseline"):
            pf = ParticleFilter(SensorModel.from_map(m, model, cfg), tuple(truth[0]), cfg)
            est = np.empty((len(scans), 3))
            unsure = lost = 0
            t0 = time.process_time()
            for k, s in enumerate(scans):
                a, r = valid_hits(s.angles, s.ranges, s.range_min,
                                  min(s.range_max, m.config.max_range))
                e = pf.step(odo[k], a, r, time=s.time)
                est[k] = e.pose
                unsure += e.unsure
                lost += e.lost
            dt = time.process_time() - t0
            err = pose_errors(est, truth)
            span = scans[-1].time - scans[0].time
            print(f"  {model:<9} rmse {err['rmse_m']:.4f} m  max {err['max_m']:.3f} m  heading "
                  f"{err['heading_rmse_deg']:.3f} deg  unsure {unsure / len(scans):.3f}  "
                  f"lost {lost}  {span / dt:.0f}x real time", flush=True)
            trajs[f"localised ({model})"] = est[:, :2]
        out = write_trajectory_figure(
            m, {k: v for k, v in trajs.items() if "baseline" not in k},
            Path(args.figures) / f"localization_{name}.png",
            title=f"{name}: localised with drifting odometry (iMac model)")
        print(f"  wrote {out}")


if __name__ == "__main__":
    main()
