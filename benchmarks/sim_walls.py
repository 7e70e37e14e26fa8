"""Static map on simulated truth, with and without pose noise: F1 (one-cell tolerance) and ghosts.

For each run (``preset:seed``, with ``+noise`` for 3 cm / 0.3 deg pose noise per scan):
simulate, build with a preset (recording the events), compute the overlap truth, and score the
``static_map`` layer (and the log-odds grid of the same build) with :func:`imac.evaluate`:
static F1 with the one-cell tolerance and the geometric ghost rates (semi-static, door,
dynamic). The static-map rule is a query on the built map, so ``--set`` of a static-map field
(``flicker_*``, ``wall_*``, ``static_threshold``) rescores a cached build without rebuilding::

    nice -n 10 python benchmarks/sim_walls.py --runs demo:0,demo:0+noise --cache walls_cache
    nice -n 10 python benchmarks/sim_walls.py --runs demo:0 --cache walls_cache \\
        --set wall_support=0

Develop on demo:0 and warehouse_busy:1 only; demo:2, warehouse_b:0 and warehouse_busy:0 are
held out (docs/EVALUATION.md, "Walls under pose noise").
"""

from __future__ import annotations

import argparse
import hashlib
import json
import time
from typing import Any

import numpy as np
from objects_eval import cached_run  # the same cached build (benchmarks/ is on the path)

from imac import IMacMap, MapConfig
from imac.evaluate import align_to_truth, evaluate_layers
from imac.sim import Truth

#: the static-map (and classes) fields a cached build can be rescored with (queries on the
#: counters / events)
QUERY_FIELDS = ("static_threshold", "flicker_occupancy", "flicker_exit", "wall_length",
                "wall_occupancy", "wall_exit", "wall_min_occupied", "wall_support",
                "wall_bridge", "away_free", "away_occupied", "semi_min_stay")
POSE_NOISE = {"pose_noise_xy": 0.03, "pose_noise_theta": float(np.deg2rad(0.3))}


def build(spec: str, cfg: MapConfig, scans: int, beams: int, cache: str
          ) -> tuple[IMacMap, Truth, float]:
    """The map and truth of one run (from ``cache`` when there)."""
    name, _, noise = spec.partition("+")
    preset, seed = name.split(":")
    sim_over: dict[str, Any] = {"n_scans": scans}
    if beams:  # 0: the scene's own laser (the hospital scenes': 541 or 361 beams)
        sim_over["laser_n_beams"] = beams
    if noise:
        sim_over.update(POSE_NOISE)
    # the build is the same whatever these; the key of the cache ignores them (the keys
    # of cache files written before the wall-line and seen-away fields existed stay valid)
    build_cfg = cfg.replace(**{k: getattr(MapConfig(), k) for k in QUERY_FIELDS})
    key = {k: v for k, v in build_cfg.to_dict().items()
           if not k.startswith(("wall_", "away_", "semi_min"))}
    digest = hashlib.sha1(json.dumps(key, sort_keys=True).encode()).hexdigest()[:10]
    tag = f"{preset}_{seed}_{'noise' if noise else 'exact'}_{scans}_{beams}_{digest}"
    m, truth, t_build = cached_run(preset, int(seed), build_cfg, sim_over, cache, tag)
    return _reconfig(m, cfg), truth, t_build


def _reconfig(m: IMacMap, cfg: MapConfig) -> IMacMap:
    """``m`` answering its static-map queries with ``cfg``'s static-map fields."""
    m.config = m.config.replace(**{k: getattr(cfg, k) for k in QUERY_FIELDS})
    m._objects = None
    return m


def score(m: IMacMap, truth: Truth) -> dict[str, Any]:
    oc = m.origin_cell
    r = evaluate_layers(
        truth, static_map=align_to_truth(m.layer("static_map"), oc, truth, np.int8(-1)),
        baseline_map=align_to_truth(m.layer("baseline_map"), oc, truth, np.int8(-1)),
        classes=align_to_truth(m.layer("table_one"), oc, truth, np.uint8(0)),
        occupancy=align_to_truth(m.layer("occupancy"), oc, truth, np.nan),
        observations=align_to_truth(m.layer("observations"), oc, truth, 0),
        min_observations=m.config.min_observations)
    return {"f1_tol": r.static_f1_tol, "precision_tol": r.static_precision_tol,
            "recall_tol": r.static_recall_tol, "ghost": r.ghost_rates,
            "ghost_cells": r.ghost_cells, "ghost_baseline": r.ghost_rates_baseline}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", default="demo:0,demo:0+noise")
    ap.add_argument("--scans", type=int, default=15000)
    ap.add_argument("--beams", type=int, default=271)
    ap.add_argument("--preset", default="robust")
    ap.add_argument("--set", nargs="*", default=[], help="field=value (JSON value)")
    ap.add_argument("--cache", default="")
    ap.add_argument("--out", default="")
    args = ap.parse_args()
    over: dict[str, Any] = {}
    for s in args.set:
        k, v = s.split("=", 1)
        over[k] = json.loads(v)
    cfg = MapConfig.preset(args.preset, **over)
    report = []
    for spec in filter(None, args.runs.split(",")):
        m, truth, tb = build(spec, cfg, args.scans, args.beams, args.cache)
        t0 = time.perf_counter()
        r = {"run": spec, "build_s": tb, **score(m, truth),
             "query_s": time.perf_counter() - t0}
        report.append(r)
        g, gb = r["ghost"], r["ghost_baseline"]
        n = r["ghost_cells"]
        print(f"{spec:22s} static F1(tol) {r['f1_tol']:.3f} (P {r['precision_tol']:.3f} R "
              f"{r['recall_tol']:.3f}) | ghosts semi-static {100 * g['semi_static']:.2f} % "
              f"({n['semi_static']} cells) door {100 * g['door']:.2f} % ({n['door']}) dynamic "
              f"{100 * g['dynamic']:.2f} % | grid semi-static {100 * gb['semi_static']:.2f} % "
              f"| build {tb:.0f} s, score {r['query_s']:.1f} s", flush=True)
    if args.out:
        with open(args.out, "w") as fh:
            json.dump(report, fh, indent=1)


if __name__ == "__main__":
    main()
