"""Static-map walls of real corrected logs against a plain hit/miss map of the same log.

The reference (:func:`imac.walls.hit_miss_walls`): cells hit in at least 3 scans and in at
least half of the scans that observe them. Scores with a one-cell tolerance
(:func:`imac.walls.wall_scores`) for the static map of the preset and for the log-odds grid
(``baseline_map``) of the same build:

    python benchmarks/real_walls.py [--res 0.05 0.1] [--logs fr079 intel] [--preset robust]
        [--set field=value ...] [--png DIR]

Reads ``../shared/data/laser/``; prints one row per log and resolution; ``--png`` renders the
static maps beside the grid.
"""

from __future__ import annotations

import argparse
import json
import time
import warnings
from pathlib import Path

import numpy as np

from imac import IMacMap, MapConfig
from imac.io import iter_batches, open_scans
from imac.walls import embed, hit_miss_walls, wall_scores

LOGS = {"fr079": "fr079_corrected.log.gz", "intel": "intel_corrected.log.gz"}
DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "laser"


def load(log: str) -> list:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # Intel's 4 backward timestamps (kept in file order)
        return list(iter_batches(open_scans(DATA / LOGS[log])))


def run(log: str, cfg: MapConfig, batches: list, ref=None) -> dict:
    walls, origin = ref if ref is not None else hit_miss_walls(batches, cfg.resolution)
    m = IMacMap(cfg)
    t = time.perf_counter()
    for b in batches:
        m.integrate_arrays(*b.arrays())
    dt = time.perf_counter() - t
    sm = m.layer("static_map") == 100
    bm = m.layer("baseline_map") == 100
    w = embed(walls, origin, sm.shape, tuple(int(v) for v in m.origin_cell))
    return {"log": log, "res": cfg.resolution, "static": wall_scores(sm, w),
            "grid": wall_scores(bm, w), "walls": int(np.count_nonzero(walls)), "seconds": dt,
            "map": m, "walls_grid": w}


def render(r: dict, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    m = r["map"]
    rows, cols = np.nonzero(r["walls_grid"])
    pad = 10
    r0, r1 = max(rows.min() - pad, 0), rows.max() + pad
    c0, c1 = max(cols.min() - pad, 0), cols.max() + pad
    fig, axes = plt.subplots(2, 1, figsize=(14, 14 * (r1 - r0) / (c1 - c0) * 2 + 1))
    for ax, name, title in ((axes[0], "static_map", "iMac static map"),
                            (axes[1], "baseline_map", "log-odds grid")):
        a = m.layer(name).astype(float)[r0:r1, c0:c1]
        img = np.where(a < 0, 0.75, np.where(a == 100, 0.0, 1.0))
        ax.imshow(img, origin="lower", cmap="gray", vmin=0, vmax=1, interpolation="nearest")
        s = r["static" if name == "static_map" else "grid"]
        ax.set_title(f"{r['log']} {r['res']:g} m, {title}: recall {s['recall']:.3f}, "
                     f"F1 {s['f1']:.3f}")
        ax.set_xticks([])
        ax.set_yticks([])
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--res", type=float, nargs="+", default=[0.05, 0.1])
    ap.add_argument("--logs", nargs="+", default=list(LOGS))
    ap.add_argument("--preset", default="robust")
    ap.add_argument("--set", nargs="*", default=[], help="field=value (JSON value)")
    ap.add_argument("--png", type=Path, default=None)
    args = ap.parse_args()
    over = {}
    for s in args.set:
        k, v = s.split("=", 1)
        try:
            over[k] = json.loads(v)
        except json.JSONDecodeError:
            over[k] = v
    for log in args.logs:
        batches = load(log)
        for res in args.res:
            cfg = MapConfig.preset(args.preset, resolution=res, **over)
            r = run(log, cfg, batches)
            s, g = r["static"], r["grid"]
            print(f"{log:6} {res:4.2f} walls {r['walls']:6d} | static R {s['recall']:.3f} "
                  f"P {s['precision']:.3f} F1 {s['f1']:.3f} ({s['cells']}) | grid R "
                  f"{g['recall']:.3f} P {g['precision']:.3f} F1 {g['f1']:.3f} ({g['cells']}) "
                  f"| {r['seconds']:.1f}s", flush=True)
            if args.png:
                args.png.mkdir(parents=True, exist_ok=True)
                render(r, args.png / f"{log}_{res:g}_static.png")


if __name__ == "__main__":
    main()
