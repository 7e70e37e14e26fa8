"""Time of day: the binned chains against the whole-day map, per-hour counting and FreMEn.

Runs of :func:`imac.sim.daily.simulate_daily` (3 days, Unix times across midnight) are built
without bins and with 24 bins; each model's per-hour ``P(occupied)`` is compared with the
truth per hour of day (:func:`imac.sim.daily.hourly_truth`) on the cell-hours the robot's
noise-free rays observed (at least twice; door and pallet cells only where a laser sees
them occupied while they stand, ``HourlyTruth.solid``: their faces; inner cells are never
seen while the shape stands, and a cell it covers a sliver of is mostly seen free):

- ``whole-day``: the time-independent map's ``stationary_occupied`` at every hour;
- ``binned``: ``m.layer("stationary_occupied", time=t)`` (the per-cell test decides);
- ``bins apart``: the same map with ``time_split_p=1`` (every cell that saw events answered
  by its bins' own counters: the "24 independent chains" of the issue);
- ``counting``: per-hour occupied fraction of the observations, ``o_b / (o_b + f_b)``;
- ``binned surface``: ``m.layer("surface_occupied", time=t)``: the same chains, a surface
  that flickers (``static_map``'s flicker rule of the ``robust`` preset, thresholds as
  chosen for wall faces, not tuned here) read as occupied;
- ``FreMEn-n``: Krajnik et al.'s spectral model (ICRA 2014; the structure of ``CFrelement``
  in github.com/gestom/fremen: mean ``gain``, spectrum of the states minus the mean's
  "balance" at periods ``24 h / k``, the ``n`` strongest components kept,
  ``gain + sum 2 |c| cos(2 pi t / T - phase)`` clipped to [0, 1]) computed from the same
  per-hour observation counts (observation times at the hour's centre).

Two truths per cell-hour: the geometry's (the fraction of the hour a shape stands on the cell,
``HourlyTruth.hourly``) and the laser's (the fraction of the noise-free rays' observations of
the cell in that hour that are hits, ``HourlyTruth.hits / observed``: what an observation of
the cell finds, which is what ``stationary_occupied`` estimates; a face cell a pallet covers in
part is crossed free by the rays through its uncovered part, so the two differ there).

Bytes per cell: the state of the map (``IMacMap.nbytes``) over its cells; for FreMEn the
whole-day map plus, per cell with bins, ``gain`` and ``n`` (amplitude, phase, period) float32
(what FreMEn keeps to predict).

Usage: ``python benchmarks/time_of_day.py [--runs dev|held_out|new|all] [--days 3] [--json F]
[--cache DIR]`` (``--cache``: keep each run's scans and truth in ``DIR`` as ``.npz``, and reuse
them).
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from imac import IMacMap, MapConfig
from imac.geometry import GridWindow
from imac.sim.daily import DAILY_PRESETS, HourlyTruth, hourly_truth, simulate_daily

RUNS = {
    "dev": [("daily", 1), ("daily", 2)],
    "quick": [("daily", 1)],
    "held_out": [("daily_b", 11), ("daily_b", 12), ("daily", 13)],
    # measured once, after every change of the model was made (never looked at before)
    "new": [("daily_b", 21), ("daily", 23)],
}
FREMEN_ORDERS = (1, 2, 3, 4, 6)


def bin_counts(m: IMacMap) -> tuple[np.ndarray, np.ndarray]:
    """``(o, f)`` ``(K, H, W)``: observations from the occupied / free state per bin (cells
    without bins: their whole-day counts spread evenly, which keeps their fraction)."""
    bins = m.time_bins
    assert bins is not None
    st = m.state
    k = bins.bins
    o = np.repeat(((st.beta_exit - 1.0) / k)[None].astype(np.float64), k, axis=0)
    f = np.repeat(((st.beta_entry - 1.0) / k)[None].astype(np.float64), k, axis=0)
    flat = bins.slot.reshape(-1)
    cells = np.flatnonzero(flat >= 0)
    c = bins.counts[flat[cells]].astype(np.float64)
    o.reshape(k, -1)[:, cells] = (c[:, :, 3] - 1.0).T
    f.reshape(k, -1)[:, cells] = (c[:, :, 1] - 1.0).T
    return o, f


def counting(o: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Per-bin occupied fraction (NaN where a bin saw nothing)."""
    n = o + f
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, o / n, np.nan)


def fremen(o: np.ndarray, f: np.ndarray, order: int, period: float = 86400.0) -> np.ndarray:
    """FreMEn's per-bin prediction from per-bin counts (see the module docstring)."""
    k = o.shape[0]
    t = (np.arange(k) + 0.5) * period / k
    n = o + f
    tot = n.sum(axis=0)
    gain = np.where(tot > 0, o.sum(axis=0) / np.maximum(tot, 1e-12), np.nan)
    periods = period / np.arange(1, k // 2 + 1)
    amp = np.empty((periods.size, *o.shape[1:]))
    phase = np.empty_like(amp)
    for i, per in enumerate(periods):
        w = 2 * np.pi * t / per
        re = np.tensordot(np.cos(w), o - gain * n, axes=1)
        im = np.tensordot(np.sin(w), o - gain * n, axes=1)
        amp[i] = np.hypot(re, im) / np.maximum(tot, 1e-12)
        phase[i] = np.arctan2(im, re)
    best = np.argsort(-amp, axis=0)[:order]
    out = np.repeat(gain[None], k, axis=0)
    for j in range(order):
        a = np.take_along_axis(amp, best[j:j + 1], 0)[0]
        ph = np.take_along_axis(phase, best[j:j + 1], 0)[0]
        per = periods[best[j]]
        out += 2 * a[None] * np.cos(2 * np.pi * t[:, None, None] / per[None] - ph[None])
    return np.clip(out, 0.0, 1.0)


def hour_times(m: IMacMap, cfg_offset: float, first: float) -> np.ndarray:
    """A Unix time in the middle of each local hour (the day of the first scan)."""
    midnight = np.floor((first + cfg_offset) / 86400.0) * 86400.0 - cfg_offset
    return midnight + (np.arange(24) + 0.5) * 3600.0


def hourly_maps(sim: Run, base: MapConfig, utc_offset: float) -> list[IMacMap]:
    """24 independent maps, map ``h`` fed only the scans of hour ``h`` (local)."""
    from imac.timebins import bin_of

    hour = bin_of(sim.times, 24, 86400.0, utc_offset)
    maps = []
    for h in range(24):
        m = IMacMap(base)
        sim.integrate_into(m, np.flatnonzero(hour == h))
        maps.append(m)
    return maps


def _on_window(m: IMacMap, layer: np.ndarray, window: Any) -> np.ndarray:
    """``layer`` of ``m`` placed on ``window`` of the same lattice (NaN outside)."""
    out = np.full(window.shape, np.nan)
    i0, j0 = m.origin_cell
    h, w = layer.shape
    r0, c0 = j0 - window.j0, i0 - window.i0
    rs, cs = max(r0, 0), max(c0, 0)
    re_, ce = min(r0 + h, window.shape[0]), min(c0 + w, window.shape[1])
    if rs < re_ and cs < ce:
        out[rs:re_, cs:ce] = layer[rs - r0:re_ - r0, cs - c0:ce - c0]
    return out


@dataclass
class Run:
    """A run's scans (the arguments of ``integrate_arrays``) and its truth."""

    poses: np.ndarray
    angles: np.ndarray
    ranges: np.ndarray
    times: np.ndarray
    range_min: float
    max_range: float
    truth: HourlyTruth

    def integrate_into(self, m: IMacMap, sel: np.ndarray | None = None,
                       batch: int = 2000) -> None:
        """Feed the scans ``sel`` (all by default) in batches, with their times."""
        idx = np.arange(self.times.size) if sel is None else sel
        n = self.angles.size
        for a in range(0, idx.size, batch):
            s = idx[a:a + batch]
            m.integrate_arrays(self.poses[s].astype(np.float64),
                               np.arange(s.size + 1, dtype=np.int64) * n,
                               np.tile(self.angles, s.size),
                               self.ranges[s].reshape(-1).astype(np.float64),
                               np.full(s.size, self.range_min), np.full(s.size, self.max_range),
                               times=self.times[s])


def load_run(preset: str, seed: int, days: float, flat: IMacMap, cache: str | None) -> Run:
    """Simulate a run, integrate it into ``flat`` and compute its truth on ``flat``'s window
    (or read scans and truth from ``cache``)."""
    res = flat.config.resolution
    path = Path(cache) / f"{preset}_{seed}_{days:g}d_{res:g}m.npz" if cache else None
    if path is not None and path.exists():
        z = np.load(path)
        win = GridWindow(*(int(v) for v in z["window"]), float(z["resolution"]))
        truth = HourlyTruth(win, z["hourly"], z["kind"], z["observed"], z["hits"])
        run = Run(z["poses"], z["angles"], z["ranges"], z["times"], float(z["range_min"]),
                  float(z["max_range"]), truth)
        run.integrate_into(flat)
        return run
    sim = simulate_daily(preset, seed=seed, days=days)
    lz = sim.laser
    probe = flat
    run = Run(sim.poses, sim.angles, sim.ranges, sim.times, lz.range_min, lz.max_range,
              None)  # type: ignore[arg-type]
    run.integrate_into(probe)
    run.truth = hourly_truth(sim, probe.window, stride=8)
    if path is not None:
        w = probe.window
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp.npz")
        np.savez(tmp, poses=run.poses, angles=run.angles, ranges=run.ranges, times=run.times,
                 range_min=run.range_min, max_range=run.max_range,
                 window=np.array([w.i0, w.j0, w.width, w.height]), resolution=w.resolution,
                 hourly=run.truth.hourly, kind=run.truth.kind, observed=run.truth.observed,
                 hits=run.truth.hits)
        tmp.replace(path)
    return run


def evaluate_run(preset: str, seed: int, days: float, base: MapConfig,
                 with_hourly_maps: bool = False, only_hourly_maps: bool = False,
                 cache: str | None = None) -> dict[str, Any]:
    """Every model on one run; returns the metrics."""
    t0 = time.perf_counter()
    flat = IMacMap(base)
    sim = load_run(preset, seed, days, flat, cache)
    binned = IMacMap(base.replace(time_bins=24, time_utc_offset=DAILY_PRESETS[preset].utc_offset))
    sim.integrate_into(binned)
    truth = sim.truth
    assert flat.window == truth.window

    def on_truth(m: IMacMap, arr: np.ndarray) -> np.ndarray:
        """A layer (or a stack of them) of ``m`` on the truth's window: batches cut at bin
        boundaries can grow the binned map's window to other margins."""
        if m.window == truth.window:
            return arr
        if arr.ndim == 2:
            return _on_window(m, arr, truth.window)
        return np.stack([_on_window(m, a, truth.window) for a in arr])

    ts = hour_times(binned, DAILY_PRESETS[preset].utc_offset, float(sim.times[0]))
    preds: dict[str, np.ndarray] = {}
    preds["whole-day"] = np.repeat(flat.layer("stationary_occupied")[None], 24, axis=0)
    nbytes: dict[str, float] = {}
    if with_hourly_maps or only_hourly_maps:
        maps = hourly_maps(sim, base, DAILY_PRESETS[preset].utc_offset)
        preds["24 maps"] = np.stack([_on_window(mh, mh.layer("stationary_occupied"),
                                                binned.window) for mh in maps])
        nbytes["24 maps"] = 24 * flat.nbytes() / (binned.shape[0] * binned.shape[1])
    if only_hourly_maps:
        preds = {k: preds[k] for k in ("whole-day", "24 maps")}
    preds["binned"] = on_truth(binned, np.stack([binned.layer("stationary_occupied", time=t)
                                                 for t in ts]))
    preds["binned surface"] = on_truth(binned, np.stack([binned.layer("surface_occupied", time=t)
                                                         for t in ts]))
    preds["whole-day surface"] = np.repeat(flat.layer("surface_occupied")[None], 24, axis=0)
    cells = binned.shape[0] * binned.shape[1]
    slots = binned.time_bins.n_slots
    # the same map with nothing borrowed from the whole day: no per-cell test, and the cells
    # without bins (never changed, or bins dropped as alike) answered by the whole day anyway
    binned.config = binned.config.replace(time_split_p=1.0)
    preds["bins apart"] = on_truth(binned, np.stack([binned.layer("stationary_occupied", time=t)
                                                     for t in ts]))
    binned.config = binned.config.replace(time_split_p=base.time_split_p)
    o, f = (on_truth(binned, a) for a in bin_counts(binned))
    preds["counting"] = counting(o, f)
    for n in FREMEN_ORDERS:
        preds[f"FreMEn-{n}"] = fremen(o, f, n)
    nbytes.update({"whole-day": flat.nbytes() / cells, "binned": binned.nbytes() / cells,
                   "binned surface": binned.nbytes() / cells,
                   "whole-day surface": flat.nbytes() / cells,
                   "bins apart": binned.nbytes() / cells,
                   "counting": (flat.nbytes() + slots * 24 * 8 + cells * 4) / cells})
    for n in FREMEN_ORDERS:
        nbytes[f"FreMEn-{n}"] = (flat.nbytes() + slots * (4 + 12 * n) + cells * 4) / cells
    seen = truth.observed >= 2
    solid = truth.solid()
    with np.errstate(invalid="ignore", divide="ignore"):
        laser = np.where(truth.observed > 0, truth.hits / np.maximum(truth.observed, 1), np.nan)
    out: dict[str, Any] = {"preset": preset, "seed": seed, "days": days,
                           "cells": cells, "cells_with_bins": slots, "models": {}}
    for name, p in preds.items():
        if only_hourly_maps and name not in ("whole-day", "24 maps"):
            continue
        row: dict[str, float] = {"bytes_per_cell": nbytes[name]}
        for kname, code in (("door", 3), ("night_pallet", 4), ("static", 1), ("floor", 2)):
            sel = seen & (truth.kind == code)[None] & np.isfinite(p)
            if code in (3, 4):  # cells whose occupied state the laser can see: the faces
                sel &= solid[None]
            err = np.abs(p[sel] - truth.hourly[sel])
            row[f"mae_{kname}"] = float(err.mean()) if err.size else float("nan")
            row[f"n_{kname}"] = int(err.size)
            err = np.abs(p[sel] - laser[sel])
            row[f"laser_mae_{kname}"] = float(err.mean()) if err.size else float("nan")
        sel = seen & (np.isin(truth.kind, (3, 4)) & solid)[None] & np.isfinite(p)
        row["half_hour_right"] = float(np.mean((p[sel] > 0.5) == (truth.hourly[sel] > 0.5)))
        out["models"][name] = row
    out["seconds"] = time.perf_counter() - t0
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", default="dev", choices=["dev", "quick", "held_out", "new", "all"])
    ap.add_argument("--days", type=float, default=3.0)
    ap.add_argument("--preset", default="robust", choices=["robust", "default"])
    ap.add_argument("--split-p", type=float, default=None)
    ap.add_argument("--resolution", type=float, default=0.05)
    ap.add_argument("--json", default=None)
    ap.add_argument("--hourly-maps", action="store_true",
                    help="also 24 independent maps, one per hour of day")
    ap.add_argument("--only-hourly-maps", action="store_true",
                    help="only the whole-day map and the 24 independent maps")
    ap.add_argument("--run", default=None, help="runs PRESET:SEED[,PRESET:SEED...]")
    ap.add_argument("--cache", default=None, help="keep / reuse scans and truth in this folder")
    args = ap.parse_args()
    base = MapConfig.preset(args.preset, resolution=args.resolution)
    if args.split_p is not None:
        base = base.replace(time_split_p=args.split_p)
    runs = (RUNS["dev"] + RUNS["held_out"] + RUNS["new"] if args.runs == "all"
            else RUNS[args.runs])
    if args.run:
        runs = [(r.split(":")[0], int(r.split(":")[1])) for r in args.run.split(",")]
    results = []
    for preset, seed in runs:
        r = evaluate_run(preset, seed, args.days, base, args.hourly_maps, args.only_hourly_maps,
                         args.cache)
        results.append(r)
        print(f"\n{preset} seed {seed}: {r['cells_with_bins']:,} of {r['cells']:,} cells with "
              f"bins ({r['seconds']:.0f} s)")
        print(f"{'model':18s} {'B/cell':>7s} {'door':>7s} {'pallet':>7s} {'>half':>7s} "
              f"{'static':>7s} {'floor':>7s} | laser: {'door':>6s} {'pallet':>6s} "
              f"{'static':>6s}")
        for name, row in r["models"].items():
            print(f"{name:18s} {row['bytes_per_cell']:7.1f} {row['mae_door']:7.3f} "
                  f"{row['mae_night_pallet']:7.3f} {row['half_hour_right']:7.3f} "
                  f"{row['mae_static']:7.3f} {row['mae_floor']:7.3f} |        "
                  f"{row['laser_mae_door']:6.3f} {row['laser_mae_night_pallet']:6.3f} "
                  f"{row['laser_mae_static']:6.3f}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(results, fh, indent=1)


if __name__ == "__main__":
    main()
