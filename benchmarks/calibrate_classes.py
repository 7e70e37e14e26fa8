"""Calibrate the class thresholds on simulated ground truth, and measure the options.

Method (see docs/EVALUATION.md):

1. Simulate the training runs (``--train``, preset:seed), build an :class:`imac.IMacMap` of
   each and compute its truth (:func:`imac.sim.truth_for_window` on the map's window, every
   scan traced; ``--truth``: the occupancy rule, ``overlap`` by default, see
   :mod:`imac.sim.truth`).
2. Grid-search the thresholds (entry_static_free, entry_high, exit_low, exit_static_occupied,
   min_events, and the door rule's door_occupancy; :data:`GRID`) to maximise the mean
   macro-F1 over the training maps, against the truth's ``classes_seen`` (``--objective
   seen``, the default) or its geometric ``class`` (``--objective geometric``). The cells
   scored are those :func:`imac.evaluate.evaluate` scores (observable, >= min_observations
   observations, truth 1..5). The search is exact but fast: every rate, event count and
   stationary occupancy ``le / (le + lx)`` is replaced by its bin between consecutive grid
   values (a comparison with any grid value depends only on the bin), so each candidate is
   scored on a few thousand bins instead of every cell; the winner is re-scored with
   :func:`imac.classes.classify` on the cells as a check. Only grid points that classify
   every Table I archetype (:mod:`imac.sim.archetypes`: a floor, a wall, a coin-flip noise
   cell, a person pausing 1 or 3 scans, a pallet, doors opened often, now and then and
   rarely, a floor cell with stray hits, a wall face under pose noise; each at 1,500, 6,000
   and 30,000 observations, with both readings of recency's forgetting) as Table I does are
   candidates (since session 4; ``--no-archetypes`` searches
   them all, as sessions 1-3 did), so that the optimum cannot learn a quirk of the simulator
   that contradicts the table.
3. Evaluate the best thresholds (and the earlier defaults, for comparison) on held-out runs
   (``--test``), also against a truth with the other rule (``--compare-truth``, ``centre`` by
   default: ``eval_alt`` in the report), and run the ablations (recency on/off x effective
   events on/off, without and with pose noise) on ``--ablate``.

The held-out summary also gives the semi-static / door / dynamic ghost rates against the
geometric truth and against the seen truth (``ghost_seen`` in the report; see
:mod:`imac.evaluate`), and how many geometric ghosts are cells a perfect sensor saw in one state
only (``ghost_unseen``); ghost rates do not depend on the class thresholds.

Prints a summary and writes the JSON report to ``--out``. ``--cache DIR`` keeps each run's
map (:meth:`imac.IMacMap.save`) and truths (:meth:`imac.sim.Truth.save`, both ``.npz``, no
pickle; a truth is keyed by run, window and occupancy rule, so maps built with other settings
share it) so that a second calibration on the same runs skips simulation and mapping.
The maps are ``MapConfig()``'s (effective events off) unless ``--map`` says otherwise.
The presets' thresholds since session 4 (docs/EVALUATION.md, "Table I archetypes (session
4)"), the ``robust`` preset's and ``MapConfig()``'s::

    python benchmarks/calibrate_classes.py \
        --train demo:0,demo:1,warehouse:1,warehouse_b:1,warehouse_busy:1 \
        --test demo:2,demo:3,warehouse_b:0,warehouse_busy:0 --ablate '' \
        --scans 100000 --beams 271 --workers 1 --compare-truth '' --cache calib100k \
        --map '{"effective_events": true}' --door-grid 1.0 --out calib_robust.json
    python benchmarks/calibrate_classes.py ... (the same without --map and --door-grid) \
        --out calib_default.json

Session 3's run (15k scans, every grid point, ablations with pose noise)::

    python benchmarks/calibrate_classes.py \
        --train demo:0,demo:1,warehouse:1,warehouse_b:1,warehouse_busy:1 \
        --test demo:2,demo:3,warehouse_b:0,warehouse_busy:0 --ablate demo:2 \
        --scans 15000 --beams 271 --pose-noise 0.03 0.005 --workers 1 --no-archetypes \
        --cache calib_cache --map '{"effective_events": true}' --out calib_robust.json
"""

from __future__ import annotations

import argparse
import hashlib
import itertools
import json
import os
import time
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np

from imac import IMacMap, MapConfig
from imac.classes import ClassThresholds, classify, table_one
from imac.evaluate import align_to_truth, class_scores, evaluate
from imac.sim import Truth, simulate, truth_for_window
from imac.sim.archetypes import archetype_counters

GRID: dict[str, list[float]] = {
    # 0.01 and 0.02 added in session 5: a floor cell with 3 stray hits in 1,500 observations
    # (imac.sim.archetypes) has lambda_entry 0.0027 and must be "-> 0"
    "entry_static_free": [0.0, 1e-4, 3e-4, 5e-4, 1e-3, 2e-3, 5e-3, 0.01, 0.02],
    "entry_high": [0.003, 0.01, 0.02, 0.03, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.6],
    # 0.8, 0.9, 1.0 (and 0.6 for "-> 0") added in session 3: under the overlap truth both
    # presets' optima sat on the grid's edge (exit_low = exit_static_occupied = 0.45, then
    # 0.8); lambda_exit <= 1 (exits never outnumber occupied observations), so 1.0 closes it
    # 0.25 and 0.3 added in session 4: the Table I archetypes (imac.sim.archetypes) need
    # exit_low <= 1/3 (a person standing 3 scans leaves quickly) and the grid jumped 0.2 -> 0.35
    # 0.015 and 0.02 added in session 5: a door opened often has lambda_exit 0.0102 ("low") and
    # a wall face with pose noise under exits-only effective events 0.044 ("high")
    "exit_low": [0.01, 0.015, 0.02, 0.03, 0.05, 0.07, 0.08, 0.1, 0.12, 0.15, 0.2, 0.25, 0.3,
                 0.35, 0.45, 0.6, 0.8, 0.9, 1.0],
    "exit_static_occupied": [1e-3, 2e-3, 3e-3, 1e-2, 3e-2, 0.05, 0.07, 0.08, 0.1, 0.12, 0.15, 0.2,
                             0.25, 0.3, 0.35, 0.45, 0.6, 0.8, 0.9, 1.0],
    "min_events": [1.0, 2.0, 3.0, 5.0],
    # door rule (stationary occupancy of Table I's semi-static cells); 1.0 = off (Table I)
    "door_occupancy": [0.5, 0.6, 0.65, 0.68, 0.7, 0.72, 0.75, 0.8, 0.85, 1.0],
}

#: thresholds to compare against on the held-out runs
REFERENCE: dict[str, dict[str, float]] = {
    "first defaults": {"entry_static_free": 0.002, "entry_high": 0.25, "exit_low": 0.05,
                       "exit_static_occupied": 0.002, "min_events": 1.0},
    "quick calibration": {"entry_static_free": 5e-4, "entry_high": 0.4, "exit_low": 0.45,
                          "exit_static_occupied": 0.35, "min_events": 1.0},
    "previous defaults": {"entry_static_free": 0.0, "entry_high": 0.25, "exit_low": 0.1,
                          "exit_static_occupied": 0.1, "min_events": 2.0,
                          "door_occupancy": 1.0},
    # the door rule as calibrated on demo:0, demo:1 alone (doors are seen >= 100 times there)
    "demo-only, door rule": {"entry_static_free": 0.0, "entry_high": 0.2, "exit_low": 0.12,
                             "exit_static_occupied": 0.12, "min_events": 2.0,
                             "door_occupancy": 0.68},
    # the two presets' thresholds as calibrated against the centre-rule truth (session 2)
    "robust, centre-truth calibration": {"entry_static_free": 0.0, "entry_high": 0.3,
                                         "exit_low": 0.12, "exit_static_occupied": 0.12,
                                         "min_events": 2.0, "door_occupancy": 1.0},
    "default, centre-truth calibration": {"entry_static_free": 0.0, "entry_high": 0.3,
                                          "exit_low": 0.35, "exit_static_occupied": 0.35,
                                          "min_events": 2.0, "door_occupancy": 0.68},
    # session 3's calibrations (overlap truth, every grid point; they misclassify the Table I
    # archetypes: imac.sim.archetypes)
    "robust, session 3": {"entry_static_free": 0.0, "entry_high": 0.3, "exit_low": 0.45,
                          "exit_static_occupied": 0.45, "min_events": 2.0,
                          "door_occupancy": 1.0},
    "default, session 3": {"entry_static_free": 0.0, "entry_high": 0.3, "exit_low": 0.9,
                           "exit_static_occupied": 0.8, "min_events": 2.0,
                           "door_occupancy": 0.68},
}

_COUNTERS = ("alpha_entry", "beta_entry", "alpha_exit", "beta_exit")


def _parse(spec: str) -> list[tuple[str, int]]:
    out = []
    for item in filter(None, spec.split(",")):
        name, _, seed = item.partition(":")
        out.append((name, int(seed or 0)))
    return out


def _summary(e: dict[str, Any]) -> dict[str, Any]:
    keys = ("static_f1_tol", "static_precision_tol", "static_recall_tol", "static_f1",
            "macro_f1", "macro_f1_visible", "macro_f1_seen", "occupancy_accuracy")
    out = {k: e.get(k) for k in keys}
    out["ghost"] = e["ghost_rates"]
    out["ghost_baseline"] = e["ghost_rates_baseline"]
    out["ghost_cells"] = e.get("ghost_cells")
    # against the truth's classes_seen ({} for a truth without it; imac.evaluate)
    out["ghost_seen"] = e.get("ghost_rates_seen") or {}
    out["ghost_baseline_seen"] = e.get("ghost_rates_baseline_seen") or {}
    out["ghost_cells_seen"] = e.get("ghost_cells_seen") or {}
    out["ghost_unseen"] = e.get("ghost_unseen") or {}
    out["class_f1_seen"] = e.get("class_f1_seen")
    out["class_f1"] = e.get("class_f1")
    out["surface_free_seen"] = e.get("surface_free_seen")
    return out


def _tag(job: dict[str, Any], extra: dict[str, Any]) -> str:
    key = json.dumps({**{k: job.get(k) for k in ("preset", "seed", "resolution", "sim")},
                      **extra}, sort_keys=True)
    return f"{job['preset']}_{job['seed']}_{hashlib.sha1(key.encode()).hexdigest()[:12]}"


def _map_path(job: dict[str, Any]) -> str | None:
    """The map file of ``job`` in its cache folder (None: no cache)."""
    folder = job.get("cache")
    if not folder:
        return None
    return os.path.join(folder, f"{_tag(job, {'map': job.get('map')})}_map.npz")


def _truth_path(job: dict[str, Any], window: Any, occupancy: str) -> str | None:
    """The truth file of ``job`` on ``window`` with the occupancy rule (None: no cache).

    The truth does not depend on the map's settings, only on the run and the window, so maps
    built with other settings (e.g. the two presets) share it.
    """
    folder = job.get("cache")
    if not folder:
        return None
    win = [int(window.i0), int(window.j0), int(window.width), int(window.height)]
    return os.path.join(folder, f"{_tag(job, {'window': win, 'occupancy': occupancy})}"
                                f"_truth.npz")


def run(job: dict[str, Any]) -> dict[str, Any]:
    """Simulate, build, compute truth (or read them from the cache); return the
    evaluation(s) and, if asked, the arrays.

    ``job["truth"]`` is the occupancy rule of the truth scored (and searched) on;
    ``job["compare_truth"]``, if set, a second rule the thresholds are also scored against
    (``eval_alt``).
    """
    cfg = MapConfig(resolution=job["resolution"], max_range=15.0, **job.get("map", {}))
    map_path = _map_path(job)
    t_sim = t_build = 0.0
    m: IMacMap | None = None
    sim = None
    if map_path and os.path.exists(map_path):
        m = IMacMap.load(map_path)
        # the class thresholds do not change the counters: a map cached under other defaults
        # is the same map
        same = {k: v for k, v in m.config.to_dict().items() if k not in GRID} == \
            {k: v for k, v in cfg.to_dict().items() if k not in GRID}
        if same:
            m.config = cfg
        else:
            m = None
    if m is None:
        t0 = time.perf_counter()
        sim = simulate(job["preset"], job["seed"], **job.get("sim", {}))
        t_sim = time.perf_counter() - t0
        m = IMacMap(cfg)
        t0 = time.perf_counter()
        sim.integrate_into(m)
        t_build = time.perf_counter() - t0
        if map_path:
            os.makedirs(os.path.dirname(map_path) or ".", exist_ok=True)
            m.save(map_path)
    rules = [job.get("truth", "overlap")]
    if job.get("compare_truth"):
        rules.append(job["compare_truth"])
    truths: list[Truth] = []
    for occ in rules:
        path = _truth_path(job, m.window, occ)
        t: Truth | None = None
        if path and os.path.exists(path):
            t = Truth.load(path)
            if t.occupancy != occ:
                t = None
        if t is None:
            if sim is None:
                t0 = time.perf_counter()
                sim = simulate(job["preset"], job["seed"], **job.get("sim", {}))
                t_sim += time.perf_counter() - t0
            t = truth_for_window(sim, m.window, stride=1, occupancy=occ)
            if path:
                os.makedirs(os.path.dirname(path) or ".", exist_ok=True)
                t.save(path)
        truths.append(t)
    del sim
    truth = truths[0]
    out: dict[str, Any] = {"job": {k: v for k, v in job.items()
                                   if k not in ("thresholds", "cache")},
                           "n_scans": m.n_scans, "sim_s": t_sim, "build_s": t_build,
                           "truth": rules[0], "eval": {}}
    for name, thr in job.get("thresholds", {"config": None}).items():
        th = ClassThresholds(**thr, min_observations=cfg.min_observations) if thr else None
        out["eval"][name] = _summary(evaluate(m, truth, th).to_dict())
        if len(truths) > 1:
            out["compare_truth"] = rules[1]
            out.setdefault("eval_alt", {})[name] = _summary(
                evaluate(m, truths[1], th).to_dict())
    if job.get("keep_arrays"):
        st = m.state
        oc = m.origin_cell
        obs = align_to_truth(st.observations, oc, truth, 0)
        sel = (truth.observable & (obs >= cfg.min_observations) & (truth.classes >= 1)
               & (truth.classes <= 5))
        arrays = {name: align_to_truth(getattr(st, name), oc, truth, np.float32(1))[sel]
                  .astype(np.float64) for name in _COUNTERS}
        arrays["observations"] = obs[sel]
        arrays["geometric"] = truth.classes[sel]
        arrays["seen"] = truth.classes_seen[sel]
        out["arrays"] = arrays
    return out


# ------------------------------------------------------------------------- binned search
def _bins(a: dict[str, np.ndarray], min_obs: int, truth_key: str
          ) -> tuple[np.ndarray, np.ndarray]:
    """Unique (bin tuple) rows and their (U, 5) counts per truth class."""
    ae, be, ax, bx = (a[k] for k in _COUNTERS)
    free_seen = be - 1.0 >= min_obs
    occ_seen = bx - 1.0 >= min_obs
    le = np.where(free_seen, ae / be, 1.0)
    lx = np.where(occ_seen, ax / bx, 1.0)
    e_edges, x_edges, m_edges, q_edges = _edges()
    key = np.stack([
        np.searchsorted(e_edges, le, side="right"),
        np.searchsorted(x_edges, lx, side="right"),
        np.searchsorted(m_edges, ae - 1.0, side="right"),
        np.searchsorted(m_edges, ax - 1.0, side="right"),
        free_seen.astype(np.int64), occ_seen.astype(np.int64),
        np.searchsorted(q_edges, le / (le + lx), side="right")], axis=1)
    uniq, inv = np.unique(key, axis=0, return_inverse=True)
    counts = np.zeros((uniq.shape[0], 5), np.int64)
    np.add.at(counts, (inv.ravel(), a[truth_key].astype(np.int64) - 1), 1)
    return uniq, counts


def _edges() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Bin edges of lambda_entry, lambda_exit, event counts and stationary occupancy."""
    return (np.unique(GRID["entry_static_free"] + GRID["entry_high"]),
            np.unique(GRID["exit_low"] + GRID["exit_static_occupied"]),
            np.unique(GRID["min_events"]), np.unique(GRID["door_occupancy"]))


def _below(b: np.ndarray, edges: np.ndarray, t: float) -> np.ndarray:
    """``value < t`` from the bin index ``b`` of value (``t`` one of ``edges``)."""
    # value < t  <=>  fewer than (index of t + 1) edges are <= value
    return b <= int(np.searchsorted(edges, t, side="left"))


def _door_bins(u: np.ndarray, pred: np.ndarray, door_occupancy: float) -> np.ndarray:
    """:func:`imac.classes.door_rule` on bin rows: a copy of ``pred``."""
    out = pred.copy()
    if door_occupancy < 1.0:
        out[(pred == 4) & ~_below(u[:, 6], _edges()[3], door_occupancy)] = 5
    return out


def _classify_bins(u: np.ndarray, p: dict[str, float]) -> np.ndarray:
    """:func:`imac.classes.classify` on bin rows (exact for thresholds on the grid)."""
    e_edges, x_edges, m_edges, _ = _edges()
    below = _below
    eb, xb, ameb, xmeb = u[:, 0], u[:, 1], u[:, 2], u[:, 3]
    free_seen, occ_seen = u[:, 4].astype(bool), u[:, 5].astype(bool)
    entry_zero = free_seen & (below(eb, e_edges, p["entry_static_free"])
                              | below(ameb, m_edges, p["min_events"]))
    entry_high = ~below(eb, e_edges, p["entry_high"])
    exit_zero = occ_seen & (below(xb, x_edges, p["exit_static_occupied"])
                            | below(xmeb, m_edges, p["min_events"]))
    exit_low = below(xb, x_edges, p["exit_low"])
    pred = table_one(entry_zero, entry_high, exit_zero, exit_low).astype(np.int64)
    return _door_bins(u, pred, p.get("door_occupancy", 1.0))


def _macro(counts: np.ndarray, pred: np.ndarray) -> float:
    conf = np.zeros((5, 7), np.int64)
    for c in range(7):
        sel = pred == c
        if sel.any():
            conf[:, c] = counts[sel].sum(axis=0)
    f1 = []
    for n in range(5):
        tp = conf[n, n + 1]
        den = 2 * tp + (conf[:, n + 1].sum() - tp) + (conf[n].sum() - tp)
        if den:
            f1.append(2 * tp / den)
    return float(np.mean(f1)) if f1 else float("nan")


def _archetype_ok(arche: tuple[dict[str, np.ndarray], np.ndarray, np.ndarray] | None,
                  p: dict[str, float], min_obs: int) -> bool:
    """Whether thresholds ``p`` classify every Table I archetype as Table I does."""
    if arche is None:
        return True
    counters, obs, expected = arche
    th = ClassThresholds(**p, min_observations=min_obs)
    got = classify(*(counters[k] for k in _COUNTERS), obs, th)
    return bool(expected[np.arange(got.size), got].all())


def search(train: list[dict[str, np.ndarray]], min_obs: int, truth_key: str,
           archetypes: tuple[dict[str, np.ndarray], np.ndarray, np.ndarray] | None = None
           ) -> tuple[dict[str, float], float, int]:
    """The grid point with the best mean macro-F1 over the training arrays; with
    ``archetypes`` (``(counters, observations, expected)``, :mod:`imac.sim.archetypes`) only
    among the grid points that classify every archetype as Table I does. Returns the best
    thresholds, their score and the number of candidates scored."""
    binned = [_bins(a, min_obs, truth_key) for a in train]
    best: tuple[float, dict[str, float]] = (-1.0, {})
    n = 0
    table_keys = [k for k in GRID if k != "door_occupancy"]
    for combo in itertools.product(*(GRID[k] for k in table_keys)):
        p = dict(zip(table_keys, combo, strict=True))
        if p["entry_static_free"] > p["entry_high"] or p["exit_static_occupied"] > p["exit_low"]:
            continue
        doors = [door for door in GRID["door_occupancy"]
                 if _archetype_ok(archetypes, {**p, "door_occupancy": door}, min_obs)]
        if not doors:  # no training bins classified for a point the archetypes rule out
            continue
        base = [_classify_bins(u, p) for u, _ in binned]
        for door in doors:
            n += 1
            s = float(np.mean([_macro(c, _door_bins(u, b, door))
                               for (u, c), b in zip(binned, base, strict=True)]))
            if s > best[0]:
                best = (s, {**p, "door_occupancy": door})
    if not best[1]:
        raise RuntimeError("no grid point classifies every Table I archetype as Table I does")
    # check the binned score against classify on the cells
    th = ClassThresholds(**best[1], min_observations=min_obs)
    direct = np.mean([class_scores(a[truth_key], classify(
        *(a[k] for k in _COUNTERS), a["observations"], th))[2] for a in train])
    if abs(direct - best[0]) > 1e-9:
        raise AssertionError(f"binned search {best[0]} != classify {direct}")
    return best[1], best[0], n


def _f(v: float | None, pct: bool = False) -> str:
    if v is None or not np.isfinite(v):
        return "n/a"
    return f"{100 * v:.2f} %" if pct else f"{v:.3f}"


def _table(results: list[dict[str, Any]], names: list[str], key: str = "eval") -> str:
    lines = ["| run | " + " | ".join(f"{n}: macro-F1 seen / geometric" for n in names) + " |",
             "|---|" + "---|" * len(names)]
    for r in results:
        j = r["job"]
        cells = [f"{_f(r[key][n]['macro_f1_seen'])} / {_f(r[key][n]['macro_f1'])}"
                 for n in names]
        lines.append(f"| {j['preset']}:{j['seed']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _class_table(results: list[dict[str, Any]], names: list[str], key: str = "eval") -> str:
    short = ("free", "occupied", "dynamic", "semi-static", "door")
    lines = ["| run | thresholds | " + " | ".join(short) + " | static F1 tol | ghost semi (base) |",
             "|---|---|" + "---|" * (len(short) + 2)]
    for r in results:
        j = r["job"]
        for n in names:
            e = r[key][n]
            f1 = list(e["class_f1_seen"].values())
            lines.append(f"| {j['preset']}:{j['seed']} | {n} | " + " | ".join(_f(v) for v in f1)
                         + f" | {_f(e['static_f1_tol'])} | {_f(e['ghost']['semi_static'], True)}"
                         f" ({_f(e['ghost_baseline']['semi_static'], True)}) |")
    return "\n".join(lines)


def _ghost_table(results: list[dict[str, Any]], key: str = "eval") -> str:
    """Ghost rates against the geometric and the seen truth (they do not depend on the class
    thresholds: the static map is the occupancy layer's)."""
    lines = ["| run | class | ghost geometric (base) | cells | ghost seen truth (base) | cells "
             "| geometric ghosts not seen (base) |", "|---|---|---|---|---|---|---|"]
    for r in results:
        j = r["job"]
        e = r[key]["calibrated"]
        for k in ("semi_static", "door", "dynamic"):
            u = e.get("ghost_unseen", {}).get(k, {})
            seen = (f"{_f(e['ghost_seen'].get(k), True)} "
                    f"({_f(e['ghost_baseline_seen'].get(k), True)})" if e.get("ghost_seen")
                    else "n/a")
            lines.append(
                f"| {j['preset']}:{j['seed']} | {k} | {_f(e['ghost'][k], True)} "
                f"({_f(e['ghost_baseline'][k], True)}) | {(e.get('ghost_cells') or {}).get(k)} "
                f"| {seen} | {e.get('ghost_cells_seen', {}).get(k, 'n/a')} | "
                f"{u.get('imac', 'n/a')} of {u.get('imac_total', 'n/a')} "
                f"({u.get('baseline', 'n/a')} of {u.get('baseline_total', 'n/a')}) |")
    return "\n".join(lines)


def _ablation_table(results: list[dict[str, Any]]) -> str:
    lines = ["| pose noise | recency | eff. events | static F1 tol | ghost dyn (base) | "
             "ghost semi (base) | ghost door (base) | macro-F1 seen | macro-F1 |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in results:
        e = r["eval"]["calibrated"]
        g, gb = e["ghost"], e["ghost_baseline"]
        noisy = bool(r["job"]["sim"].get("pose_noise_xy"))
        mp = r["job"]["map"]
        lines.append(
            f"| {'yes' if noisy else 'no'} | {mp['recency']} | {mp['effective_events']} | "
            f"{_f(e['static_f1_tol'])} | "
            + " | ".join(f"{_f(g[k], True)} ({_f(gb[k], True)})"
                         for k in ("dynamic", "semi_static", "door"))
            + f" | {_f(e['macro_f1_seen'])} | {_f(e['macro_f1'])} |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--train", default="demo:0,demo:1")
    ap.add_argument("--test", default="demo:2")
    ap.add_argument("--ablate", default="demo:2")
    ap.add_argument("--resolution", type=float, default=0.05)
    ap.add_argument("--scans", type=int, default=0, help="override n_scans of every run")
    ap.add_argument("--beams", type=int, default=0, help="override the beam count")
    ap.add_argument("--objective", choices=("seen", "geometric"), default="seen")
    ap.add_argument("--pose-noise", type=float, nargs=2, default=(0.03, 0.01),
                    metavar=("XY_M", "THETA_RAD"))
    ap.add_argument("--workers", type=int, default=1,
                    help="processes (each one core; default 1, the machine may be shared)")
    ap.add_argument("--door-grid", default="",
                    help="comma-separated door_occupancy values to search instead of GRID's "
                         "(1.0 alone: plain Table I, the door rule off)")
    ap.add_argument("--cache", default="",
                    help="folder for the runs' maps and truths (.npz); reused when present")
    ap.add_argument("--map", default="{}",
                    help='JSON of MapConfig fields for every map, e.g. \'{"effective_events": '
                         'true}\' (the class thresholds are searched, not taken from here)')
    ap.add_argument("--truth", choices=("overlap", "centre"), default="overlap",
                    help="occupancy rule of the truth searched and scored on (imac.sim.truth)")
    ap.add_argument("--compare-truth", choices=("", "overlap", "centre"), default="centre",
                    help="also score the held-out runs against a truth with this rule "
                         "('' for none)")
    ap.add_argument("--no-archetypes", action="store_true",
                    help="search every grid point (sessions 1-3), not only those that "
                         "classify the Table I archetypes (imac.sim.archetypes) as Table I does")
    ap.add_argument("--out", default="")
    args = ap.parse_args()
    if args.door_grid:
        GRID["door_occupancy"] = sorted({float(v) for v in args.door_grid.split(",")} | {1.0})
    sim_over: dict[str, Any] = {}
    if args.scans:
        sim_over["n_scans"] = args.scans
    if args.beams:
        sim_over["laser_n_beams"] = args.beams
    map_over: dict[str, Any] = json.loads(args.map)
    base = {"resolution": args.resolution, "sim": sim_over, "cache": args.cache,
            "map": map_over, "truth": args.truth}
    t0 = time.perf_counter()
    with ProcessPoolExecutor(args.workers) as pool:
        train_jobs = [dict(base, preset=p, seed=s, keep_arrays=True,
                           thresholds=dict(REFERENCE)) for p, s in _parse(args.train)]
        train = list(pool.map(run, train_jobs))
        min_obs = MapConfig().min_observations
        arche = None
        if not args.no_archetypes:
            # both readings of recency's forgetting: the thresholds must hold for either
            built = [archetype_counters(MapConfig(
                resolution=args.resolution, max_range=15.0, **{**map_over, "forgetting": f}))
                for f in ("at_limit", "every_update")]
            arche = ({k: np.concatenate([b[0][k] for b in built]) for k in built[0][0]},
                     np.concatenate([b[1] for b in built]),
                     np.concatenate([b[2] for b in built]))
        best, score, n_cand = search([t["arrays"] for t in train], min_obs, args.objective,
                                     arche)
        report: dict[str, Any] = {
            "args": vars(args), "grid": GRID, "n_candidates": n_cand,
            "objective": args.objective, "best_thresholds": best, "train_macro_f1": score,
            "train": [{k: v for k, v in t.items() if k != "arrays"} for t in train]}
        del train
        thr_sets = {**REFERENCE, "calibrated": best}
        alt = args.compare_truth if args.compare_truth != args.truth else ""
        test_jobs = [dict(base, preset=p, seed=s, thresholds=thr_sets, compare_truth=alt)
                     for p, s in _parse(args.test)]
        ablations = []
        xy, th = args.pose_noise
        for p, s in _parse(args.ablate):
            for noise in (False, True):
                for rec, eff in ((True, False), (False, False), (True, True), (False, True)):
                    sim = dict(sim_over)
                    if noise:
                        sim.update(pose_noise_xy=xy, pose_noise_theta=th)
                    ablations.append(dict(base, preset=p, seed=s, sim=sim,
                                          map={**map_over, "recency": rec,
                                               "effective_events": eff},
                                          thresholds={"calibrated": best}))
        results = list(pool.map(run, test_jobs + ablations))
    report["test"] = results[:len(test_jobs)]
    report["ablations"] = results[len(test_jobs):]
    report["wall_s"] = time.perf_counter() - t0
    if args.out:  # the data first: a formatting slip must not lose the run
        with open(args.out, "w", encoding="utf-8") as f:
            f.write(json.dumps(report, indent=1, sort_keys=True))
    names = [*REFERENCE, "calibrated"]
    short = [n for n in names if "session 3" in n] + ["calibrated"]
    parts = [
        f"objective {args.objective}, truth {args.truth}, {n_cand} candidates, best {best}, "
        f"train {score:.4f}",
        "train:\n" + _table(report["train"], list(REFERENCE)),
        "held out:\n" + _table(report["test"], names),
        "held out, per class F1 (seen truth):\n" + _class_table(report["test"], short),
        "held out, ghost rates (geometric and seen truth):\n" + _ghost_table(report["test"])]
    if alt:
        parts += [f"held out, {alt} truth:\n" + _table(report["test"], names, "eval_alt"),
                  f"held out, per class F1 ({alt} seen truth):\n"
                  + _class_table(report["test"], short, "eval_alt"),
                  f"held out, ghost rates ({alt} truth):\n"
                  + _ghost_table(report["test"], "eval_alt")]
    if report["ablations"]:
        parts.append("ablations (calibrated thresholds):\n"
                     + _ablation_table(report["ablations"]))
    summary = "\n\n".join(parts)
    if args.out:
        with open(args.out, "w", encoding="utf-8") as f:
            f.write(json.dumps({**report, "summary": summary}, indent=1, sort_keys=True))
    print(summary)


if __name__ == "__main__":
    main()
