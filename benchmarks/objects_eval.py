"""Objects from cells that change together: class scores before and after the refinement.

For each run (``preset:seed``): simulate, build the map recording its events, compute the
truth, classify with Table I alone (the ``classes`` layer) and with the object refinement
(:mod:`imac.objects`), and score both against the seen truth (:func:`imac.evaluate.evaluate`).
``--cache DIR`` keeps the map (with its events) and the truth, so that a second run with other
grouping parameters skips simulation and mapping::

    nice -n 10 python benchmarks/objects_eval.py --runs demo:2,warehouse_b:0 --scans 15000 \\
        --beams 271 --cache objects_cache --out objects.json
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import os
import time
from typing import Any

import numpy as np

from imac import IMacMap, MapConfig
from imac.evaluate import align_to_truth, evaluate_layers
from imac.objects import OBJECT_CLASS_NAMES, ObjectParams
from imac.sim import Truth, simulate, truth_for_window
from imac.sim.truth import seen_classes


def build(preset: str, seed: int, cfg: MapConfig, sim_over: dict[str, Any], cache: str
          ) -> tuple[IMacMap, Truth, float]:
    key = json.dumps([cfg.to_json(), sim_over], sort_keys=True)
    tag = f"{preset}_{seed}_{hashlib.sha1(key.encode()).hexdigest()[:10]}"
    return cached_run(preset, seed, cfg, sim_over, cache, tag)


def cached_run(preset: str, seed: int, cfg: MapConfig, sim_over: dict[str, Any], cache: str,
               tag: str) -> tuple[IMacMap, Truth, float]:
    """Simulate ``preset:seed``, build its map with ``cfg`` and its overlap truth; kept in
    ``cache`` under ``tag`` (and read from there when present, build time 0)."""
    mp = os.path.join(cache, f"{tag}_map.npz") if cache else ""
    tp = os.path.join(cache, f"{tag}_truth.npz") if cache else ""
    if mp and os.path.exists(mp) and os.path.exists(tp):
        return IMacMap.load(mp), Truth.load(tp), 0.0
    sim = simulate(preset, seed, **sim_over)
    m = IMacMap(cfg)
    t0 = time.perf_counter()
    sim.integrate_into(m)
    t_build = time.perf_counter() - t0
    truth = truth_for_window(sim, m.window, stride=1, occupancy="overlap")
    if cache:
        os.makedirs(cache, exist_ok=True)
        m.save(mp)
        truth.save(tp)
    return m, truth, t_build


def score(m: IMacMap, truth: Truth, params: ObjectParams) -> dict[str, Any]:
    events = m.events()
    oc = m.origin_cell
    t0 = time.perf_counter()
    # the map's grouping (occlusions left out when the map holds its sensor positions),
    # with these parameters (the refinement of m.layer("classes") uses them too)
    m.object_params = params
    objs = m.grouped_objects()
    t_group = time.perf_counter() - t0
    base = m.layer("table_one")
    refined = m.layer("classes")
    out: dict[str, Any] = {"events": int(events.shape[0]), "group_s": t_group,
                           "object_counts": {OBJECT_CLASS_NAMES[c]: sum(o.object_class == c
                                                                  for o in objs.table)
                                       for c in OBJECT_CLASS_NAMES if c}}
    common = dict(
        static_map=align_to_truth(m.layer("static_map"), oc, truth, np.int8(-1)),
        baseline_map=align_to_truth(m.layer("baseline_map"), oc, truth, np.int8(-1)),
        occupancy=align_to_truth(m.layer("occupancy"), oc, truth, np.nan),
        observations=align_to_truth(m.layer("observations"), oc, truth, 0),
        min_observations=m.config.min_observations)
    # the seen truth with a dynamic cell needing one seen entry instead of two (a cell a
    # moving object was seen crossing once is dynamic: issue 20; see docs/EVALUATION.md)
    once = dataclasses.replace(truth, dynamic_min_events=1, classes_seen=seen_classes(
        truth.classes, truth.entries_seen, truth.exits_seen, truth.hits_possible, 1))
    for name, cls in (("table_one", base), ("objects", refined)):
        aligned = align_to_truth(cls, oc, truth, np.uint8(0))
        r = evaluate_layers(truth, classes=aligned, **common)
        r1 = evaluate_layers(once, classes=aligned, **common)
        out[name] = {"macro_f1_seen": r.macro_f1_seen, "class_f1_seen": r.class_f1_seen,
                     "static_f1_tol": r.static_f1_tol, "confusion_seen": r.confusion_seen,
                     "macro_f1_seen_once": r1.macro_f1_seen,
                     "class_f1_seen_once": r1.class_f1_seen,
                     "confusion_seen_once": r1.confusion_seen}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", default="demo:2")
    ap.add_argument("--scans", type=int, default=0)
    ap.add_argument("--beams", type=int, default=0)
    ap.add_argument("--preset", default="robust")
    ap.add_argument("--map", default="{}", help="MapConfig overrides (JSON)")
    ap.add_argument("--sim", default="{}", help="SimConfig overrides (JSON)")
    ap.add_argument("--params", default="{}", help="ObjectParams overrides (JSON)")
    ap.add_argument("--cache", default="")
    ap.add_argument("--out", default="")
    args = ap.parse_args()
    cfg = MapConfig.preset(args.preset, **json.loads(args.map))
    sim_over: dict[str, Any] = json.loads(args.sim)
    if args.scans:
        sim_over["n_scans"] = args.scans
    if args.beams:
        sim_over["laser_n_beams"] = args.beams
    params = ObjectParams(**json.loads(args.params))
    report = []
    for spec in filter(None, args.runs.split(",")):
        preset, seed = spec.split(":")
        m, truth, tb = build(preset, int(seed), cfg, sim_over, args.cache)
        r = {"run": spec, "build_s": tb, **score(m, truth, params)}
        report.append(r)
        print(f"{spec}: events {r['events']}, grouping {r['group_s']:.1f} s, "
              f"{r['object_counts']}")
        for k in ("table_one", "objects"):
            for t in ("", "_once"):
                f = [round(v, 3) if np.isfinite(v) else None
                     for v in r[k][f"class_f1_seen{t}"].values()]
                print(f"  {k:9s} {'2 entries' if not t else '1 entry  '} macro-F1 "
                      f"{r[k][f'macro_f1_seen{t}']:.3f} (free, occupied, dynamic, semi, door) "
                      f"{f}")
    if args.out:
        with open(args.out, "w") as fh:
            json.dump(report, fh, indent=1)


if __name__ == "__main__":
    main()
