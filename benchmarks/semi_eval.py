"""The stays tests (seen away, never stood) on and off: static map and classes, same builds.

For each run of ``benchmarks/sim_walls.py`` (``preset:seed[+noise]``, its ``--cache``; a run
not in the cache is simulated and built; ``--beams 0``: the scene's own laser), score the
``robust`` map once with the stays tests off (``away_free=0``, ``semi_min_stay=0``: the
rules before them) and once as configured: static F1 (one-cell tolerance), geometric
semi-static and door ghosts, class macro-F1 and per-class F1 against the seen truth (two
entries, and one entry in ``once``)::

    nice -n 10 python benchmarks/semi_eval.py --runs demo:0,warehouse_busy:1 --cache walls_cache
    nice -n 10 python benchmarks/semi_eval.py --runs hospital:0 --beams 0 --cache walls_cache

Develop on the training runs only (demo:0, warehouse_busy:1); docs/EVALUATION.md "Objects
seen away" names the held-out ones.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from typing import Any

import numpy as np
from sim_walls import _reconfig, build  # benchmarks/ is on the path

from imac import IMacMap, MapConfig
from imac.evaluate import align_to_truth, evaluate_layers
from imac.sim import Truth
from imac.sim.truth import seen_classes

OFF = {"away_free": 0.0, "semi_min_stay": 0.0}


def scores(m: IMacMap, truth: Truth) -> dict[str, Any]:
    oc = m.origin_cell

    def al(name: str, fill: Any) -> np.ndarray:
        return align_to_truth(m.layer(name), oc, truth, fill)

    common = dict(static_map=al("static_map", np.int8(-1)),
                  baseline_map=al("baseline_map", np.int8(-1)),
                  classes=al("classes", np.uint8(0)), occupancy=al("occupancy", np.nan),
                  observations=al("observations", np.uint32(0)),
                  min_observations=m.config.min_observations)
    r = evaluate_layers(truth, **common)
    once = dataclasses.replace(truth, dynamic_min_events=1, classes_seen=seen_classes(
        truth.classes, truth.entries_seen, truth.exits_seen, truth.hits_possible, 1))
    r1 = evaluate_layers(once, **common)

    def num(v: float) -> float | None:
        return None if not np.isfinite(v) else round(float(v), 4)

    return {"static_f1_tol": num(r.static_f1_tol), "recall_tol": num(r.static_recall_tol),
            "ghost_semi_static": num(r.ghost_rates["semi_static"]),
            "ghost_door": num(r.ghost_rates["door"]), "macro_f1_seen": num(r.macro_f1_seen),
            "class_f1_seen": {k: num(v) for k, v in r.class_f1_seen.items()},
            "macro_f1_once": num(r1.macro_f1_seen),
            "class_f1_once": {k: num(v) for k, v in r1.class_f1_seen.items()}}


def _line(spec: str, name: str, s: dict[str, Any]) -> str:
    f = s["class_f1_seen"]
    return (f"{spec:22s} {name:6s} static F1 {s['static_f1_tol']} semi ghosts "
            f"{100 * (s['ghost_semi_static'] or 0):.2f} % door ghosts "
            f"{100 * (s['ghost_door'] or 0):.2f} % | macro {s['macro_f1_seen']} "
            f"semi {f.get('semi-static')} door {f.get('semi-static occupied (door)')} "
            f"dyn {f.get('dynamic')} | once macro {s['macro_f1_once']} "
            f"semi {s['class_f1_once'].get('semi-static')}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", default="demo:0")
    ap.add_argument("--scans", type=int, default=15000)
    ap.add_argument("--beams", type=int, default=271)
    ap.add_argument("--cache", default="")
    ap.add_argument("--out", default="")
    args = ap.parse_args()
    cfg = MapConfig.robust()
    report = []
    for spec in filter(None, args.runs.split(",")):
        m, truth, _ = build(spec, cfg.replace(**OFF), args.scans, args.beams, args.cache)
        before = scores(m, truth)
        after = scores(_reconfig(m, cfg), truth)
        report.append({"run": spec, "before": before, "after": after})
        print(_line(spec, "before", before), flush=True)
        print(_line(spec, "after", after), flush=True)
    if args.out:
        with open(args.out, "w") as fh:
            json.dump(report, fh, indent=1)


if __name__ == "__main__":
    main()
