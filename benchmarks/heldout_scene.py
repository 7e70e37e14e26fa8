"""Score a checkout on the scene written from scratch (``imac.sim.scenes``, held out).

For each run (``variant:seed``, default ``hospital:0,hospital:1``) and each pose noise (default
none and 3 cm / 0.3 deg per scan): simulate, build the map with a preset (default ``robust``,
what ``imac build`` uses) at its default resolution and range, compute the truth (overlap rule,
every scan traced; it depends on the true poses only, so both pose noises share it) and score
with :func:`imac.evaluate.evaluate`: class macro-F1 and per-class F1 against the seen truth
(and, as ``one_entry``, against the seen truth in which one seen entry makes a crossed cell
dynamic instead of the truth's two; ``table_one``: Table I alone, without the objects),
static map F1 with one-cell tolerance, and the ghost rates (geometric and seen) of the static
map and of the log-odds grid of the same build. Only public API is used, so the script scores
any checkout::

    nice -n 10 python benchmarks/heldout_scene.py --out heldout.json
    nice -n 10 python benchmarks/heldout_scene.py --runs hospital_b:0 --scans 5000 --out b.json

``--cache DIR`` keeps the truths (keyed by run, scans and beams) between invocations.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import time
from typing import Any

import numpy as np

from imac import IMacMap, MapConfig
from imac.evaluate import evaluate
from imac.sim import Truth, simulate, truth_for_window

CLASS_KEYS = ("static free", "static occupied", "dynamic", "semi-static",
              "semi-static occupied (door)")  # the names imac.evaluate reports


def _truth(sim: Any, m: IMacMap, cache: str, tag: str) -> Truth:
    path = os.path.join(cache, f"{tag}_truth.npz") if cache else ""
    if path and os.path.exists(path):
        t = Truth.load(path)
        if abs(t.resolution - m.resolution) < 1e-12:
            return t
    t = truth_for_window(sim, resolution=m.resolution, stride=1, occupancy="overlap")
    if path:
        os.makedirs(cache, exist_ok=True)
        t.save(path)
    return t


def _one_entry(truth: Truth) -> Truth:
    """The truth with a cell people crossed dynamic in ``classes_seen`` after one seen entry
    (the truth's default asks for two; issue #20: a cell crossed once is dynamic)."""
    from imac.sim.truth import seen_classes

    return dataclasses.replace(truth, classes_seen=seen_classes(
        truth.classes, truth.entries_seen, truth.exits_seen, truth.hits_possible, 1),
        dynamic_min_events=1)


def _table_one(m: IMacMap, truth: Truth) -> dict[str, Any] | None:
    """Class scores of Table I alone (the ``table_one`` layer), where the checkout has it."""
    from imac.evaluate import align_to_truth, evaluate_layers

    try:
        t1 = m.layer("table_one")
    except Exception:  # an older checkout: no such layer
        return None
    oc = m.origin_cell
    r = evaluate_layers(
        truth, classes=align_to_truth(t1, oc, truth, np.uint8(0)),
        static_map=align_to_truth(m.layer("static_map"), oc, truth, np.int8(-1)),
        baseline_map=align_to_truth(m.layer("baseline_map"), oc, truth, np.int8(-1)),
        occupancy=align_to_truth(m.layer("occupancy"), oc, truth, np.nan),
        observations=align_to_truth(m.layer("observations"), oc, truth, 0),
        min_observations=m.config.min_observations)
    return {"macro_f1_seen": _num(r.macro_f1_seen),
            "class_f1_seen": {k: _num(r.class_f1_seen.get(k)) for k in CLASS_KEYS}}


def _num(v: Any) -> float | None:
    return None if v is None or not np.isfinite(v) else round(float(v), 4)


def figure(path: str, truth: Truth, m: IMacMap, title: str) -> None:
    """The seen truth's classes beside the map's ``classes`` layer (same lattice window)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    from imac.classes import CLASS_COLORS, CLASS_NAMES
    from imac.evaluate import align_to_truth

    cls = align_to_truth(m.layer("classes"), m.origin_cell, truth, np.uint8(0))
    seen = truth.classes_seen.copy()
    seen[~truth.observable] = 0
    res = truth.resolution
    i0, j0 = truth.origin_cell
    h, w = seen.shape
    ext = (i0 * res, (i0 + w) * res, j0 * res, (j0 + h) * res)
    cmap = ListedColormap([CLASS_COLORS[k] for k in range(7)])
    fig, ax = plt.subplots(2, 1, figsize=(12, 14), sharex=True)
    for a, img, name in ((ax[0], seen, "truth (seen classes; grey: never observable)"),
                         (ax[1], cls, f"map classes: {title}")):
        a.imshow(img, origin="lower", extent=ext, cmap=cmap, vmin=0, vmax=6,
                 interpolation="nearest")
        a.set_title(name, fontsize=10)
        a.set_ylabel("y (m)")
    ax[1].set_xlabel("x (m)")
    ax[0].legend(handles=[Patch(facecolor=CLASS_COLORS[k], edgecolor="0.4",
                                label=CLASS_NAMES[k]) for k in range(7)],
                 loc="upper center", bbox_to_anchor=(0.5, 1.12), ncol=7, fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def score_run(variant: str, seed: int, preset: str, scans: int, beams: int,
              noises: list[float], cache: str, fig: str = "") -> list[dict[str, Any]]:
    """Rows of scores of one run, one per pose noise (m); ``fig``: a PNG of the first."""
    out = []
    over: dict[str, Any] = {}
    if scans:
        over["n_scans"] = scans
    if beams:
        over["laser_n_beams"] = beams
    truth = None
    for noise in noises:
        o = dict(over)
        if noise > 0:
            o.update(pose_noise_xy=noise, pose_noise_theta=math.radians(10.0 * noise))
        t0 = time.perf_counter()
        sim = simulate(variant, seed, **o)
        t_sim = time.perf_counter() - t0
        m = IMacMap(MapConfig.preset(preset))
        t0 = time.perf_counter()
        sim.integrate_into(m)
        t_build = time.perf_counter() - t0
        if truth is None:
            t0 = time.perf_counter()
            tag = f"{variant}_{seed}_{sim.n_scans}_{sim.angles.size}"
            truth = _truth(sim, m, cache, tag)
            t_truth = time.perf_counter() - t0
        else:
            t_truth = 0.0
        t0 = time.perf_counter()
        r = evaluate(m, truth)
        t_eval = time.perf_counter() - t0
        r1 = evaluate(m, _one_entry(truth))
        t1 = _table_one(m, truth)
        row = {
            "run": f"{variant}:{seed}", "preset": preset, "pose_noise_m": noise,
            "scans": sim.n_scans, "beams": int(sim.angles.size),
            "macro_f1_seen": _num(r.macro_f1_seen),
            "class_f1_seen": {k: _num(r.class_f1_seen.get(k)) for k in CLASS_KEYS},
            "cells_seen": {k: int(v) for k, v in r.n_class_cells_seen.items()},
            "confusion_seen": r.confusion_seen,  # rows: truth codes 1..5, columns: map 0..6
            "one_entry": {"macro_f1_seen": _num(r1.macro_f1_seen),
                          "class_f1_seen": {k: _num(r1.class_f1_seen.get(k)) for k in CLASS_KEYS}},
            "table_one": t1,
            "static_f1_tol": _num(r.static_f1_tol),
            "static_precision_tol": _num(r.static_precision_tol),
            "static_recall_tol": _num(r.static_recall_tol),
            "ghost": {k: _num(v) for k, v in r.ghost_rates.items()},
            "ghost_baseline": {k: _num(v) for k, v in r.ghost_rates_baseline.items()},
            "ghost_seen": {k: _num(v) for k, v in r.ghost_rates_seen.items()},
            "ghost_baseline_seen": {k: _num(v) for k, v in r.ghost_rates_baseline_seen.items()},
            "seconds": {"simulate": round(t_sim, 1), "build": round(t_build, 1),
                        "truth": round(t_truth, 1), "evaluate": round(t_eval, 1)},
        }
        out.append(row)
        print(_line(row), flush=True)
        if fig and len(out) == 1:
            figure(fig, truth, m, f"{variant}:{seed}, {preset}, pose noise {noise} m, "
                   f"macro-F1 (seen) {row['macro_f1_seen']}")
    return out


def _pct(v: float | None) -> str:
    return "n/a" if v is None else f"{100 * v:.2f} %"


def _f(v: float | None) -> str:
    return "n/a" if v is None else f"{v:.3f}"


def _line(r: dict[str, Any]) -> str:
    c = r["class_f1_seen"]
    g, gs, gb = r["ghost"], r["ghost_seen"], r["ghost_baseline"]
    return (f"| {r['run']} | {r['preset']} | {100 * r['pose_noise_m']:.0f} cm | "
            f"{_f(r['macro_f1_seen'])} | " + " | ".join(_f(c[k]) for k in CLASS_KEYS)
            + f" | {_f(r['static_f1_tol'])} | {_pct(g.get('semi_static'))} "
            f"({_pct(gb.get('semi_static'))}) | {_pct(gs.get('semi_static'))} | "
            f"{_pct(g.get('door'))} | {_pct(g.get('dynamic'))} |")


HEADER = ("| run | preset | pose noise | macro-F1 (seen) | free | occupied | dynamic | "
          "semi-static | door | static F1 (tol) | semi-static ghosts (grid) | "
          "seen semi-static ghosts | door ghosts | dynamic ghosts |\n"
          "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", default="hospital:0,hospital:1", help="variant:seed,...")
    ap.add_argument("--scans", type=int, default=15000, help="scans per run (0: the preset's)")
    ap.add_argument("--beams", type=int, default=0, help="beams per scan (0: the preset's)")
    ap.add_argument("--preset", default="robust", help="MapConfig preset(s), comma-separated")
    ap.add_argument("--pose-noise", default="0,0.03",
                    help="logged pose noise (m; heading noise 10 x that in degrees)")
    ap.add_argument("--cache", default="", help="folder keeping the truths")
    ap.add_argument("--out", default="", help="JSON report")
    ap.add_argument("--figure", default="", help="PNG of the first run's truth and classes")
    args = ap.parse_args()
    noises = [float(x) for x in args.pose_noise.split(",") if x.strip()]
    rows: list[dict[str, Any]] = []
    print(HEADER, flush=True)
    for preset in filter(None, args.preset.split(",")):
        for spec in filter(None, args.runs.split(",")):
            variant, seed = spec.split(":")
            rows += score_run(variant, int(seed), preset, args.scans, args.beams, noises,
                              args.cache, "" if rows else args.figure)
            if args.out:  # keep what is done
                tmp = args.out + ".tmp"
                with open(tmp, "w") as fh:
                    json.dump(rows, fh, indent=1)
                os.replace(tmp, args.out)


if __name__ == "__main__":
    main()
