"""Localisation on the simulator: map from the first part of a run, localise in a later part.

The later part has moved pallets, changed doors and walking people; its odometry is the true
robot poses with :func:`imac.sim.drifting_odometry` (1-2 % scale error, heading bias, noise
growing with motion), composed with the laser offset. Prints, per seed and model, translation
RMSE / max (m), heading RMSE (deg), scans flagged unsure / lost, and the real-time factor on
one core (CPU time of the filter, process_time; the three models side by side in one
run). Seed 0 (and the tests' tiny scene) was used to tune LocalizationConfig; report others.

    .venv/bin/python benchmarks/localization.py --seeds 2,3,4 [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from imac import IMacMap, MapConfig
from imac.localization import (
    MODELS,
    LocalizationConfig,
    ParticleFilter,
    SensorModel,
    pose_errors,
    valid_hits,
)
from imac.sim import drifting_odometry, simulate
from imac.sim.laser import compose

BUSY = {"n_people": 12, "n_vehicles": 3, "slot_on_mean": 200.0, "slot_off_mean": 100.0,
        "slot_min_on": 50.0, "slot_min_off": 20.0, "door_closed_mean": 45.0}
"""The `demo` layout with three times the people, more vehicles and pallets that move about
twice as often (the held-out scenario with more change)."""


def scenario(seed: int, map_scans: int, start: int, length: int, noise: float = 0.02,
             busy: bool = False):
    """(map, sim, odometry laser poses of scans start:start+length)."""
    sim = simulate("demo", seed=seed, n_scans=start + length, laser_n_beams=541,
                   laser_rate=10.0, laser_range_noise=noise, **(BUSY if busy else {}))
    m = IMacMap(MapConfig.robust())
    for s in range(0, map_scans, 2000):
        m.integrate_arrays(*sim.packed(s, min(s + 2000, map_scans)))
    odo = drifting_odometry(sim.true_robot_poses[start:start + length], seed=1000 + seed)
    return m, sim, compose(odo, sim.laser.offset)


def changed_share(sim, map_scans: int, start: int, length: int) -> np.ndarray:
    """Per scan of start:start+length, the share of beams whose true range differs by more
    than 0.1 m from the world the map saw: its walls and racks plus every pallet, cage and
    door in the state it had most of the mapping time, nobody walking. Those beams end on
    (or pass where the map had) a person, a vehicle, a moved pallet or a changed door."""
    import dataclasses

    from imac.sim.laser import cast_scans
    from imac.sim.world import Rect

    w = sim.world
    pm = w.timed_presence(sim.times[:map_scans]).mean(axis=0)
    kept = tuple(Rect(*r.box, kind="rack") for r, p in zip(w.timed, pm, strict=True)
                 if p >= 0.5)
    seen = dataclasses.replace(w, statics=w.statics + kept, agents=(), timed=())
    sl = slice(start, start + length)
    lz = sim.laser
    now = cast_scans(w, sim.true_poses[sl], sim.times[sl], sim.angles, lz.max_range)
    then = cast_scans(seen, sim.true_poses[sl], sim.times[sl], sim.angles, lz.max_range)
    now = np.nan_to_num(now, posinf=lz.max_range)
    then = np.nan_to_num(then, posinf=lz.max_range)
    return (np.abs(now - then) > 0.1).mean(axis=1)


def run(sensor: SensorModel, sim, odom: np.ndarray, start: int, cfg: LocalizationConfig,
        initial: bool = True):
    k = odom.shape[0]
    truth = sim.true_poses[start:start + k]
    pf = ParticleFilter(sensor, tuple(truth[0]) if initial else None, cfg)
    lz = sim.laser
    est = np.empty((k, 3))
    unsure = lost = 0
    t0 = time.process_time()
    for i in range(k):
        a, r = valid_hits(sim.angles, sim.ranges[start + i], lz.range_min, lz.max_range)
        e = pf.step(odom[i], a, r, time=float(sim.times[start + i]))
        est[i] = e.pose
        unsure += e.unsure
        lost += e.lost
    dt = time.process_time() - t0
    out = pose_errors(est, truth)
    out.update(unsure=unsure / k, lost=lost, realtime=(k / lz.rate) / dt)
    return out, est


def greedy(sensor: SensorModel, sim, odom: np.ndarray, start: int):
    """The comparison: a greedy matcher of each scan against the static map's distance field.

    Predict with the odometry increment, then hill-climb the scan's score (the same
    likelihood field, unweighted) over x, y, theta with steps halving from 4 cm / 1 deg to
    1 mm / 0.025 deg; no motion prior beyond the start, no particles.
    """
    from imac.localization import relative_motion

    k = odom.shape[0]
    truth = sim.true_poses[start:start + k]
    lz = sim.laser
    est = np.empty((k, 3))
    pose = truth[0].copy()
    t0 = time.process_time()
    for i in range(k):
        if i:
            dx, dy, dth = relative_motion(odom[i - 1], odom[i])
            c, s_ = np.cos(pose[2]), np.sin(pose[2])
            pose = pose + np.array([c * dx - s_ * dy, s_ * dx + c * dy, dth])
        a, r = valid_hits(sim.angles, sim.ranges[start + i], lz.range_min, lz.max_range)
        step = np.array([0.04, 0.04, np.radians(1.0)])
        best = sensor.log_likelihoods(pose[None, :], a, r)[0][0]
        while step[0] >= 0.001:
            moves = np.vstack([np.diag(step), -np.diag(step)])
            cand = pose + moves
            ll, _ = sensor.log_likelihoods(cand, a, r)
            j = int(np.argmax(ll))
            if ll[j] > best:
                best, pose = ll[j], cand[j]
            else:
                step = step / 2
        est[i] = pose
    dt = time.process_time() - t0
    out = pose_errors(est, truth)
    out.update(unsure=0.0, lost=0, realtime=(k / lz.rate) / dt)
    return out, est


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="2,3,4")
    ap.add_argument("--map-scans", type=int, default=6000)
    ap.add_argument("--start", type=int, default=9000)
    ap.add_argument("--length", type=int, default=3000)
    ap.add_argument("--models", default=",".join((*MODELS, "greedy")))
    ap.add_argument("--json", default=None)
    ap.add_argument("--busy", action="store_true", help="the scenario with more change (BUSY)")
    ap.add_argument("--changed", type=float, default=0.2,
                    help="a scan is 'changed' when at least this share of its beams is")
    ap.add_argument("--set", action="append", default=[], help="config field=value")
    args = ap.parse_args()
    changes = {}
    for kv in args.set:
        k, v = kv.split("=")
        changes[k] = type(getattr(LocalizationConfig(), k))(float(v) if "." in v else int(v))
    cfg = LocalizationConfig(**changes)
    rows = []
    for seed in [int(s) for s in args.seeds.split(",")]:
        m, sim, odom = scenario(seed, args.map_scans, args.start, args.length,
                                busy=args.busy)
        share = changed_share(sim, args.map_scans, args.start, args.length)
        changed = share >= args.changed
        truth = sim.true_poses[args.start:args.start + args.length]
        print(f"seed {seed}: {changed.mean():.1%} of the scans changed (median share of "
              f"changed beams {np.median(share):.1%})")
        dead = pose_errors(odom - odom[0] + sim.true_poses[args.start], sim.true_poses[
            args.start:args.start + args.length])
        print(f"seed {seed}: dead reckoning max {dead['max_m']:.2f} m")
        for model in args.models.split(","):
            if model == "greedy":
                sensor = SensorModel.from_map(m, "unweighted", cfg)
                res, est = greedy(sensor, sim, odom, args.start)
            else:
                sensor = SensorModel.from_map(m, model, cfg)
                res, est = run(sensor, sim, odom, args.start, cfg)
            ch = pose_errors(est[changed], truth[changed]) if changed.any() else {
                "rmse_m": float("nan"), "max_m": float("nan")}
            res.update(seed=seed, model=model, busy=args.busy, changed_scans=float(
                changed.mean()), changed_rmse_m=ch["rmse_m"], changed_max_m=ch["max_m"])
            rows.append(res)
            print(f"  {model:<10} rmse {res['rmse_m']:.4f} m  max {res['max_m']:.3f} m  "
                  f"heading {res['heading_rmse_deg']:.3f} deg  unsure {res['unsure']:.3f}  "
                  f"lost {res['lost']}  {res['realtime']:.1f}x real time | changed scans rmse "
                  f"{res['changed_rmse_m']:.4f} max {res['changed_max_m']:.3f}", flush=True)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=1)


if __name__ == "__main__":
    main()
