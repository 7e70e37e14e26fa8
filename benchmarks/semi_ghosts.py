"""Which cells are the static map's semi-static ghosts, and what their histories say.

For each cached run of ``benchmarks/sim_walls.py`` (same ``--runs``, ``--cache``; a run not
in the cache is simulated and built), split the geometric semi-static ghosts (slot cells
the ``static_map`` marks occupied) by the rule that marks them (Eq. 11, or the wall-line
rule's candidates) and by whether the structure they belong to is longer than
``wall_length`` (against a wall), and print, for them and for the true walls, the
distribution of the longest stays in the free and the occupied state
(:func:`imac.structure.longest_stays`); then the truth's semi-static cells by the class
the ``classes`` layer gives them::

    nice -n 10 python benchmarks/semi_ghosts.py --runs warehouse_busy:1 --cache walls_cache

Develop on the training runs only (demo:0, warehouse_busy:1).
"""

from __future__ import annotations

import argparse
import json
from typing import Any

import numpy as np
from sim_walls import build  # benchmarks/ is on the path

from imac import IMacMap, MapConfig
from imac.classes import CLASS_NAMES
from imac.evaluate import align_to_truth
from imac.queries import static_occupancy
from imac.sim import Truth
from imac.structure import component_extent, longest_stays


def stays(m: IMacMap) -> tuple[np.ndarray, np.ndarray]:
    """The map's longest free and occupied stays per cell (zeros without the record)."""
    ev, eo = m.events(), m.event_observations()
    st = m.state
    if eo is None:
        z = np.zeros(m.shape, np.int64)
        return z, z
    i0, j0 = m.origin_cell
    w = m.shape[1]
    cells = (ev[:, 1].astype(np.int64) - j0) * w + (ev[:, 0].astype(np.int64) - i0)
    return longest_stays(cells, eo, st.observations, st.last_state)


def _q(a: np.ndarray) -> str:
    if a.size == 0:
        return "n/a"
    p = np.percentile(a, [10, 50, 90])
    return f"{p[0]:.0f} / {p[1]:.0f} / {p[2]:.0f}"


def diagnose(m: IMacMap, truth: Truth) -> dict[str, Any]:
    cfg = m.config
    oc = m.origin_cell
    le, lx = m.rates()
    seen = m.state.observations > 0
    eq11 = (static_occupancy(le, lx) >= cfg.static_threshold) & seen
    occ = m.layer("static_map") == 100
    free, held = stays(m)
    with np.errstate(invalid="ignore", divide="ignore"):
        stationary = le / (le + lx)
    structure = occ | ((stationary >= cfg.wall_support) & seen)
    extent = component_extent(structure, max(round(cfg.wall_bridge / cfg.resolution), 1))
    long_struct = extent * cfg.resolution >= max(cfg.wall_length, 1e-9)

    def al(a: np.ndarray, fill: Any) -> np.ndarray:
        return align_to_truth(a, oc, truth, fill)

    t_cls = truth.classes
    obs = al(m.state.observations, np.uint32(0)) > 0
    slot = (t_cls == 4) & obs
    wall = (t_cls == 2) & obs
    ghost = slot & al(occ, False)
    a_eq11, a_long = al(eq11, False), al(long_struct, False)
    a_free, a_held = al(free, np.int64(0)), al(held, np.int64(0))
    out: dict[str, Any] = {"slot_cells": int(slot.sum()), "ghosts": int(ghost.sum())}
    groups = {
        "ghost eq11, short structure": ghost & a_eq11 & ~a_long,
        "ghost eq11, long structure": ghost & a_eq11 & a_long,
        "ghost wall-line candidate": ghost & ~a_eq11,
        "wall cells marked": wall & al(occ, False),
        "wall cells missed": wall & ~al(occ, False),
        "slot cells not marked": slot & ~al(occ, False),
    }
    for name, sel in groups.items():
        out[name] = {"cells": int(sel.sum()), "free stay 10/50/90": _q(a_free[sel]),
                     "occupied stay 10/50/90": _q(a_held[sel]),
                     "occupied fraction (truth) 50": float(np.median(
                         truth.occupied_fraction[sel])) if sel.any() else None}
    for f_min in (25, 50, 100, 200, 400):
        for o_min in (25, 50, 100, 200):
            away = (a_free >= f_min) & (a_held >= o_min)
            out[f"away free>={f_min} occ>={o_min}"] = {
                "ghosts": int((ghost & away).sum()),
                "walls marked": int((groups["wall cells marked"] & away).sum())}
    cls = al(m.layer("classes"), np.uint8(0))
    seen_t = truth.classes_seen if truth.classes_seen is not None else t_cls
    sel = (seen_t == 4) & obs
    out["seen semi-static cells by map class"] = {
        CLASS_NAMES[k]: int((cls[sel] == k).sum()) for k in range(len(CLASS_NAMES))}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", default="warehouse_busy:1")
    ap.add_argument("--scans", type=int, default=15000)
    ap.add_argument("--beams", type=int, default=271)
    ap.add_argument("--preset", default="robust")
    ap.add_argument("--cache", default="")
    ap.add_argument("--out", default="")
    args = ap.parse_args()
    cfg = MapConfig.preset(args.preset)
    report = {}
    for spec in filter(None, args.runs.split(",")):
        m, truth, _ = build(spec, cfg, args.scans, args.beams, args.cache)
        report[spec] = diagnose(m, truth)
        print(spec, json.dumps(report[spec], indent=1), flush=True)
    if args.out:
        with open(args.out, "w") as fh:
            json.dump(report, fh, indent=1)


if __name__ == "__main__":
    main()
