"""Classes under pose noise (issue #20): the ``classes`` layer with the structure's fringe
(``noise_band``) against without, on the same maps.

For each run (``preset:seed``, ``@NOISE`` metres of pose noise per scan, heading noise 10 x
that in degrees; e.g. ``demo:2@0.03``): simulate and build with ``robust`` (cached with
``--cache``, as ``objects_eval.py`` does; the hospital scenes at their own laser, the
warehouses at ``--beams``), then score the ``classes`` layer with ``noise_band`` 0 (the code
before) and the preset's value (or ``--band``) with :func:`imac.evaluate.evaluate`: class
macro-F1 and per-class F1 against the seen truth with one seen entry making a crossed cell
dynamic (and two, the truth's default), the static map F1 (one-cell tolerance) and the
semi-static and door ghost rates (which the band does not change: it is a classes rule)::

    nice -n 5 python benchmarks/noise_classes.py --runs demo:2@0,demo:2@0.03 \\
        --cache objects_cache --out noise.json
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
from typing import Any

from objects_eval import build

from imac import MapConfig
from imac.evaluate import evaluate
from imac.mapfile import atomic_write
from imac.sim.truth import seen_classes

KEYS = ("static free", "static occupied", "dynamic", "semi-static",
        "semi-static occupied (door)")


def _r(v: Any) -> float | None:
    return None if v is None or not math.isfinite(v) else round(float(v), 3)


def score(spec: str, band: float | None, scans: int, beams: int, cache: str) -> list[dict]:
    run, _, noise = spec.partition("@")
    preset, seed = run.split(":")
    over: dict[str, Any] = {"n_scans": scans}
    if not preset.startswith("hospital") and beams:
        over["laser_n_beams"] = beams
    if noise and float(noise) > 0:
        over.update(pose_noise_xy=float(noise), pose_noise_theta=math.radians(10 * float(noise)))
    cfg = MapConfig.robust()
    m, truth, _ = build(preset, int(seed), cfg, over, cache)
    once = dataclasses.replace(truth, dynamic_min_events=1, classes_seen=seen_classes(
        truth.classes, truth.entries_seen, truth.exits_seen, truth.hits_possible, 1))
    rows = []
    after = cfg.noise_band if band is None else band
    for name, b in (("before", 0.0), ("after", after)):
        m.config = m.config.replace(noise_band=b)
        m._objects = None
        r1, r2 = evaluate(m, once), evaluate(m, truth)
        rows.append({"run": spec, "classes": name, "noise_band": b,
                     "macro_f1_once": _r(r1.macro_f1_seen), "macro_f1_twice": _r(r2.macro_f1_seen),
                     "f1_once": {k: _r(r1.class_f1_seen.get(k)) for k in KEYS},
                     "static_f1_tol": _r(r1.static_f1_tol),
                     "ghost_semi": _r(r1.ghost_rates.get("semi_static")),
                     "ghost_door": _r(r1.ghost_rates.get("door")),
                     "confusion_once": r1.confusion_seen})
        f = rows[-1]["f1_once"]
        print(f"| {spec} | {name} | {rows[-1]['macro_f1_once']} ({rows[-1]['macro_f1_twice']}) | "
              + " | ".join(str(f[k]) for k in KEYS)
              + f" | {rows[-1]['static_f1_tol']} | {rows[-1]['ghost_semi']} |", flush=True)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", default="demo:2@0,demo:2@0.03")
    ap.add_argument("--scans", type=int, default=15000)
    ap.add_argument("--beams", type=int, default=271, help="warehouse beams (hospital: its own)")
    ap.add_argument("--band", type=float, default=None, help="noise_band (default robust's)")
    ap.add_argument("--cache", default="")
    ap.add_argument("--out", default="")
    args = ap.parse_args()
    print("| run | classes | macro-F1 1 entry (2) | free | occupied | dynamic | semi-static | door "
          "| static F1 (tol) | semi-static ghosts |")
    rows: list[dict] = []
    for spec in filter(None, args.runs.split(",")):
        rows += score(spec, args.band, args.scans, args.beams, args.cache)
        if args.out:  # keep what is done
            with atomic_write(args.out, "w") as fh:
                json.dump(rows, fh, indent=1)


if __name__ == "__main__":
    main()
