"""Calibrate the class thresholds on simulated ground truth, and measure the options.

Method (see docs/EVALUATION.md):

1. Simulate the training runs (``--train``, preset:seed), build an :class:`imac.IMacMap` of
   each and compute its truth (:func:`imac.sim.truth_for_window` on the map's window).
2. Grid-search the four thresholds (entry_static_free, entry_high, exit_low,
   exit_static_occupied) to maximise the mean macro-F1 over the training maps. Classes come
   from :func:`imac.classes.classify` on the maps' counters (no rebuild per candidate), on the
   cells the evaluation scores (observable, >= min_observations observations, truth 1..5).
3. Evaluate the best thresholds on held-out runs (``--test``) and run the ablations
   (recency on/off, effective events on/off, with/without pose noise) on ``--ablate``.

Prints a JSON report (also written to ``--out``). Example::

    python benchmarks/calibrate_classes.py --train demo:0,demo:1 --test demo:2 \
        --ablate demo:2 --out calib.json
"""

from __future__ import annotations

import argparse
import itertools
import json
import time
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np

from imac import IMacMap, MapConfig
from imac.classes import ClassThresholds, classify
from imac.evaluate import align_to_truth, class_scores, evaluate
from imac.sim import simulate, truth_for_window

GRID = {
    "entry_static_free": [1e-4, 3e-4, 1e-3, 2e-3, 5e-3, 1e-2, 3e-2],
    "entry_high": [0.01, 0.03, 0.1, 0.25, 0.5, 0.9],
    "exit_low": [0.01, 0.03, 0.05, 0.1, 0.2, 0.35, 0.5],
    "exit_static_occupied": [1e-3, 2e-3, 5e-3, 1e-2, 3e-2, 0.1, 0.2, 0.35],
}


def _parse(spec: str) -> list[tuple[str, int]]:
    out = []
    for item in filter(None, spec.split(",")):
        name, _, seed = item.partition(":")
        out.append((name, int(seed or 0)))
    return out


def run(job: dict[str, Any]) -> dict[str, Any]:
    """Simulate, build, compute truth; return the map arrays needed and the evaluation."""
    t0 = time.perf_counter()
    sim = simulate(job["preset"], job["seed"], **job.get("sim", {}))
    t_sim = time.perf_counter() - t0
    cfg = MapConfig(resolution=job["resolution"], max_range=15.0, **job.get("map", {}))
    m = IMacMap(cfg)
    t0 = time.perf_counter()
    sim.integrate_into(m)
    t_build = time.perf_counter() - t0
    truth = truth_for_window(sim, m.window)
    thr = job.get("thresholds")
    res = evaluate(m, truth, ClassThresholds(**thr) if thr else None)
    out: dict[str, Any] = {"job": {k: v for k, v in job.items() if k != "thresholds"},
                           "eval": res.to_dict(), "n_scans": sim.n_scans,
                           "sim_s": t_sim, "build_s": t_build}
    out["eval"].pop("extra", None)
    if job.get("keep_arrays"):
        st = m.state
        oc = m.origin_cell
        obs = align_to_truth(st.observations, oc, truth, 0)
        sel = (truth.observable & (obs >= cfg.min_observations) & (truth.classes >= 1)
               & (truth.classes <= 5))
        out["arrays"] = {
            name: align_to_truth(getattr(st, name), oc, truth, np.float32(1))[sel]
            for name in ("alpha_entry", "beta_entry", "alpha_exit", "beta_exit")}
        out["arrays"]["observations"] = obs[sel]
        out["arrays"]["truth"] = truth.classes[sel]
    return out


def search(train: list[dict[str, Any]], min_obs: int) -> tuple[dict[str, float], float]:
    """The grid point with the best mean macro-F1 over the training arrays."""
    best: tuple[float, dict[str, float]] = (-1.0, {})
    for esf, eh, xl, xso in itertools.product(*GRID.values()):
        if esf > eh or xso > xl:
            continue
        th = ClassThresholds(esf, eh, xl, xso, min_obs)
        scores = []
        for a in train:
            pred = classify(a["alpha_entry"], a["beta_entry"], a["alpha_exit"], a["beta_exit"],
                            a["observations"], th)
            scores.append(class_scores(a["truth"], pred)[2])
        s = float(np.mean(scores))
        if s > best[0]:
            best = (s, {"entry_static_free": esf, "entry_high": eh, "exit_low": xl,
                        "exit_static_occupied": xso})
    return best[1], best[0]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--train", default="demo:0,demo:1")
    ap.add_argument("--test", default="demo:2")
    ap.add_argument("--ablate", default="demo:2")
    ap.add_argument("--resolution", type=float, default=0.05)
    ap.add_argument("--scans", type=int, default=0, help="override n_scans of every run")
    ap.add_argument("--beams", type=int, default=0, help="override the beam count")
    ap.add_argument("--pose-noise", type=float, nargs=2, default=(0.03, 0.01),
                    metavar=("XY_M", "THETA_RAD"))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default="")
    args = ap.parse_args()
    sim_over: dict[str, Any] = {}
    if args.scans:
        sim_over["n_scans"] = args.scans
    if args.beams:
        sim_over["laser_n_beams"] = args.beams
    base = {"resolution": args.resolution, "sim": sim_over}
    with ProcessPoolExecutor(args.workers) as pool:
        train_jobs = [dict(base, preset=p, seed=s, keep_arrays=True)
                      for p, s in _parse(args.train)]
        train = list(pool.map(run, train_jobs))
        min_obs = MapConfig().min_observations
        best, score = search([t["arrays"] for t in train], min_obs)
        report: dict[str, Any] = {"grid": GRID, "best_thresholds": best,
                                  "train_macro_f1": score,
                                  "train_default": [t["eval"] for t in train]}
        for t in train:
            del t["arrays"]
        test_jobs = [dict(base, preset=p, seed=s, thresholds={**best, "min_observations":
                                                               min_obs})
                     for p, s in _parse(args.test)]
        ablations = []
        xy, th = args.pose_noise
        for p, s in _parse(args.ablate):
            for noise in (False, True):
                for rec, eff in ((True, False), (False, False), (True, True)):
                    sim = dict(sim_over)
                    if noise:
                        sim.update(pose_noise_xy=xy, pose_noise_theta=th)
                    ablations.append(dict(base, preset=p, seed=s, sim=sim,
                                          map={"recency": rec, "effective_events": eff},
                                          thresholds={**best, "min_observations": min_obs}))
        results = list(pool.map(run, test_jobs + ablations))
    report["test"] = results[:len(test_jobs)]
    report["ablations"] = results[len(test_jobs):]
    text = json.dumps(report, indent=1, sort_keys=True)
    if args.out:
        with open(args.out, "w", encoding="utf-8") as f:
            f.write(text)
    print(text)


if __name__ == "__main__":
    main()
