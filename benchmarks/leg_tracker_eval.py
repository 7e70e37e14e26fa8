"""The leg_tracker bag as a reference: walls and walked cells from the raw scans, and a map's score.

The bag (``../shared/data/laser/leg_tracker_stationary_people.bag``, README there) is a laser
that never moves, 1,265 scans of 512 beams, with people walking past. A reference is taken
from the raw ranges alone, by rules that know nothing of the iMac model (:func:`reference`):

- **Walls** (the background): a cell is a wall when beams ended in it in at least
  ``wall_min_hits`` (3) scans and in at least ``wall_min_share`` (half) of the scans in which a
  beam passed through it or ended in it (the plain hit/miss rule of issue #20's FR079
  reference). A cell behind a person is not observed in that scan, so people in front of a
  wall do not lower its share.
- **Walked cells** (a person's footprint as the laser sees it): the background range of beam
  ``b`` is the median of its readings over the log (NaN dropped, a no-return counting as
  +inf, so a beam that mostly sees nothing has an infinite background). A return at least
  ``margin`` (0.3 m) in front of its beam's background is a foreground return, and the cell it
  lands in a foreground cell. The walked cells are the foreground cells that are not walls
  and were never foreground in ``stand_scans`` (20, 2 s at 10 Hz) consecutive scans; the latter
  (somebody standing still) are reported apart as *stood* cells. Only the leg surfaces the
  laser hits are counted: the cells inside and between the legs are never seen occupied by
  the laser (the beams end at the legs' front or pass between them), so the reference cannot
  tell which of them a body covered and leaves them out.

Cells are those of the map lattice (cell ``(i, j)`` covers ``[i res, (i+1) res) x [j res,
(j+1) res)``), the sensor at ``(0, 0, 0)``. Rays are traversed exactly enough by sampling each
beam direction every millimetre (a fixed sensor: every scan's beam ``b`` crosses the same
cells). The map is built with the ``imac build`` command line (its default preset, and
``--preset`` choices) and scored by :func:`score`: the share of walked cells the ``classes``
layer calls dynamic, the share of wall cells it calls static occupied (strictly, and with
one cell of tolerance) and the share in the ``static_map``::

    nice -n 10 python benchmarks/leg_tracker_eval.py --out leg_tracker.json
    nice -n 10 python benchmarks/leg_tracker_eval.py --preset robust,default --resolution 0.05,0.1
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from typing import Any

import numpy as np

BAG = os.path.join(os.path.dirname(__file__), "..", "..", "shared", "data", "laser",
                   "leg_tracker_stationary_people.bag")
NPZ = BAG[: -len(".bag")] + ".scans.npz"
CLASS_NAMES = {0: "unknown", 1: "static free", 2: "static occupied", 3: "dynamic",
               4: "semi-static", 5: "door", 6: "sensor noise"}


@dataclass
class Reference:
    """The reference of a fixed-laser log (cells as ``(N, 2)`` int64 lattice ``(i, j)``)."""

    resolution: float
    walls: np.ndarray
    walked: np.ndarray
    stood: np.ndarray
    background: np.ndarray  # (n,) background range per beam (m; inf: no return)
    hits: dict[tuple[int, int], int]  # scans with a beam ending in the cell
    observed: dict[tuple[int, int], int]  # scans with a beam through or ending in the cell


def beam_cells(angle: float, reach: float, res: float, step: float = 1e-3
               ) -> tuple[np.ndarray, np.ndarray]:
    """The lattice cells ``(M, 2)`` a ray from the origin at ``angle`` (rad) crosses up to
    ``reach`` (m), in order, and the distance (m) at which it enters each."""
    t = np.arange(0.0, reach + step, step)
    ij = np.stack([np.floor(t * np.cos(angle) / res), np.floor(t * np.sin(angle) / res)],
                  axis=1).astype(np.int64)
    new = np.ones(t.size, bool)
    new[1:] = np.any(ij[1:] != ij[:-1], axis=1)
    return ij[new], t[new]


def reference(ranges: np.ndarray, angles: np.ndarray, range_max: float, res: float, *,
              margin: float = 0.3, wall_min_hits: int = 3, wall_min_share: float = 0.5,
              stand_scans: int = 20) -> Reference:
    """Walls and walked cells of a fixed laser at the origin (see the module docstring).

    Args:
        ranges: ``(K, n)`` readings (m); NaN invalid, +inf or ``>= range_max`` no return.
        angles: ``(n,)`` beam bearings (rad); range_max: the sensor's range (m); res: cell (m).
    """
    r = np.asarray(ranges, np.float64)
    k_all, n = r.shape
    nohit = ~np.isnan(r) & ~(r < range_max)
    r = np.where(nohit, np.inf, r)
    # every beam's cells, padded into (n, M) arrays of linear ids in a square window
    half = int(np.ceil(range_max / res)) + 2
    side = 2 * half + 1
    per = [beam_cells(float(a), range_max, res) for a in angles]
    m_max = max(c.shape[0] for c, _ in per)
    ids = np.zeros((n, m_max), np.int64)
    enter = np.full((n, m_max), np.inf)
    for b, (c, t) in enumerate(per):
        ids[b, : c.shape[0]] = (c[:, 1] + half) * side + (c[:, 0] + half)
        enter[b, : t.size] = t
    obs = np.zeros(side * side, np.int64)
    hit = np.zeros(side * side, np.int64)
    ang = np.asarray(angles, np.float64)
    cos_a, sin_a = np.cos(ang), np.sin(ang)
    for k in range(k_all):
        rk = r[k]
        reach = np.where(np.isnan(rk), -1.0, np.where(np.isinf(rk), range_max, rk))
        seen = ids[enter <= reach[:, None]]
        fin = np.isfinite(rk)
        hi = (np.floor(rk[fin] * sin_a[fin] / res).astype(np.int64) + half) * side \
            + np.floor(rk[fin] * cos_a[fin] / res).astype(np.int64) + half
        hit[np.unique(hi)] += 1
        obs[np.unique(np.concatenate([seen, hi]))] += 1
    with np.errstate(invalid="ignore"):
        share = np.where(obs > 0, hit / np.maximum(obs, 1), 0.0)
    wall_ids = np.nonzero((hit >= wall_min_hits) & (share >= wall_min_share))[0]
    # foreground returns
    background = np.nanmedian(np.where(np.isnan(ranges), np.nan, r), axis=0)
    fg = np.isfinite(r) & (r < background[None, :] - margin)
    kk, bb = np.nonzero(fg)
    fid = (np.floor(r[kk, bb] * sin_a[bb] / res).astype(np.int64) + half) * side \
        + np.floor(r[kk, bb] * cos_a[bb] / res).astype(np.int64) + half
    order = np.lexsort((kk, fid))
    fid, kk = fid[order], kk[order]
    pairs = np.unique(np.stack([fid, kk], axis=1), axis=0)  # one per cell per scan
    cells, start = np.unique(pairs[:, 0], return_index=True)
    longest = np.zeros(cells.size, np.int64)
    for q, s in enumerate(start):
        e = start[q + 1] if q + 1 < start.size else pairs.shape[0]
        scans = pairs[s:e, 1]
        breaks = np.nonzero(np.diff(scans) > 1)[0]
        bounds = np.concatenate([[-1], breaks, [scans.size - 1]])
        longest[q] = int(np.diff(bounds).max())
    not_wall = ~np.isin(cells, wall_ids)
    walked_ids = cells[not_wall & (longest < stand_scans)]
    stood_ids = cells[not_wall & (longest >= stand_scans)]

    def ij(lin: np.ndarray) -> np.ndarray:
        lin = np.asarray(lin, np.int64)
        return np.stack([lin % side - half, lin // side - half], axis=1)

    def as_dict(a: np.ndarray) -> dict[tuple[int, int], int]:
        nz = np.nonzero(a)[0]
        return {(int(i), int(j)): int(v) for (i, j), v in zip(ij(nz), a[nz], strict=True)}

    return Reference(res, ij(wall_ids), ij(walked_ids), ij(stood_ids), background,
                     as_dict(hit), as_dict(obs))


def _lookup(layer: np.ndarray, origin_cell: tuple[int, int], cells: np.ndarray,
            fill: int) -> np.ndarray:
    i0, j0 = origin_cell
    h, w = layer.shape
    col = cells[:, 0] - i0
    row = cells[:, 1] - j0
    ok = (row >= 0) & (row < h) & (col >= 0) & (col < w)
    out = np.full(cells.shape[0], fill, layer.dtype)
    out[ok] = layer[row[ok], col[ok]]
    return out


def score(classes: np.ndarray, static_map: np.ndarray, origin_cell: tuple[int, int],
          ref: Reference, min_observations: int = 100) -> dict[str, Any]:
    """Shares of the reference's cells by the map's ``classes`` (uint8 codes) and
    ``static_map`` (0 / 100 / -1), both indexed ``[j - j0, i - i0]`` from ``origin_cell``.

    ``walls_gated_*``: the same over the wall cells the laser observed in at least
    ``min_observations`` scans (by the reference's own count; the classes layer leaves cells
    observed fewer times than ``MapConfig.min_observations`` unknown)."""
    out: dict[str, Any] = {}
    gated = np.array([ref.observed.get((int(i), int(j)), 0) >= min_observations
                      for i, j in ref.walls.tolist()], bool).reshape(-1)
    cg = _lookup(classes, origin_cell, ref.walls[gated], 0)
    out["walls_gated"] = int(gated.sum())
    out["walls_gated_static_occupied"] = round(float((cg == 2).sum() / max(gated.sum(), 1)), 4)
    for name, cells in (("walked", ref.walked), ("stood", ref.stood), ("walls", ref.walls)):
        c = _lookup(classes, origin_cell, cells, 0)
        out[name] = {"cells": int(cells.shape[0]),
                     "classes": {CLASS_NAMES[k]: round(float(np.mean(c == k)), 4)
                                 for k in CLASS_NAMES if cells.shape[0]}}
    w = ref.walls
    c = _lookup(classes, origin_cell, w, 0)
    s = _lookup(static_map, origin_cell, w, -1)
    near_occ = np.zeros(w.shape[0], bool)
    near_map = np.zeros(w.shape[0], bool)
    for di in (-1, 0, 1):
        for dj in (-1, 0, 1):
            sh = w + np.array([di, dj])
            near_occ |= _lookup(classes, origin_cell, sh, 0) == 2
            near_map |= _lookup(static_map, origin_cell, sh, -1) == 100
    n_w = max(w.shape[0], 1)
    out["walls_static_occupied"] = round(float((c == 2).sum() / n_w), 4)
    out["walls_static_occupied_tol1"] = round(float(near_occ.sum() / n_w), 4)
    out["walls_in_static_map"] = round(float((s == 100).sum() / n_w), 4)
    out["walls_in_static_map_tol1"] = round(float(near_map.sum() / n_w), 4)
    wk = _lookup(classes, origin_cell, ref.walked, 0)
    out["walked_dynamic"] = round(float((wk == 3).sum() / max(ref.walked.shape[0], 1)), 4)
    return out


def load_scans(npz: str = NPZ) -> tuple[np.ndarray, np.ndarray, float]:
    """The bag's ranges ``(K, n)``, beam angles ``(n,)`` (rad) and range_max (m), from the
    lossless ``.scans.npz`` next to the bag."""
    z = np.load(npz)
    n = z["ranges"].shape[1]
    angles = float(z["angle_min"]) + np.arange(n) * float(z["angle_increment"])
    return z["ranges"], angles, float(z["range_max"])


def build_map(bag: str, preset: str, res: float, folder: str) -> str:
    """``imac build BAG --pose 0,0,0`` with ``preset`` ("" for the command's default)."""
    out = os.path.join(folder, f"people_{preset or 'cli'}_{res}.npz")
    exe = os.path.join(os.path.dirname(sys.executable), "imac")  # the installed command
    cmd = [exe, "build", bag, "-o", out, "--pose", "0,0,0", "--resolution", str(res)]
    if preset:
        cmd += ["--preset", preset]
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    return out


def figure(path: str, ref: Reference, classes: np.ndarray, origin_cell: tuple[int, int],
           row: dict[str, Any]) -> None:
    """The reference (walls black, walked red, stood blue) beside the map's classes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap

    from imac.classes import CLASS_COLORS

    i0, j0 = origin_cell
    h, w = classes.shape
    img = np.zeros((h, w), np.uint8)
    for code, cells in ((1, ref.walls), (2, ref.walked), (3, ref.stood)):
        col, rr = cells[:, 0] - i0, cells[:, 1] - j0
        ok = (rr >= 0) & (rr < h) & (col >= 0) & (col < w)
        img[rr[ok], col[ok]] = code
    ext = (i0 * ref.resolution, (i0 + w) * ref.resolution, j0 * ref.resolution,
           (j0 + h) * ref.resolution)
    fig, ax = plt.subplots(1, 2, figsize=(11, 6), sharey=True)
    ax[0].imshow(img, origin="lower", extent=ext, interpolation="nearest",
                 cmap=ListedColormap(["white", "black", "red", "blue"]), vmin=0, vmax=3)
    ax[0].set_title(f"reference: walls {ref.walls.shape[0]}, walked {ref.walked.shape[0]}, "
                    f"stood {ref.stood.shape[0]} cells", fontsize=9)
    ax[1].imshow(classes, origin="lower", extent=ext, interpolation="nearest",
                 cmap=ListedColormap([CLASS_COLORS[k] for k in range(7)]), vmin=0, vmax=6)
    ax[1].set_title(f"{row['preset']} classes: walked {100 * row['walked_dynamic']:.0f} % "
                    f"dynamic, walls {100 * row['walls_static_occupied']:.0f} % static occupied",
                    fontsize=9)
    for a in ax:
        a.plot(0, 0, "g^")
        a.set_xlabel("x (m)")
    ax[0].set_ylabel("y (m)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bag", default=BAG)
    ap.add_argument("--preset", default=",default",
                    help="comma-separated presets ('' = imac build's default)")
    ap.add_argument("--resolution", default="0.05,0.1", help="cell sizes (m)")
    ap.add_argument("--margin", type=float, default=0.3, help="foreground margin (m)")
    ap.add_argument("--out", default="", help="JSON report")
    ap.add_argument("--figure", default="", help="PNG: the reference and the first map's classes")
    args = ap.parse_args()
    from imac import IMacMap

    ranges, angles, rmax = load_scans(args.bag[: -len(".bag")] + ".scans.npz")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for res in (float(x) for x in args.resolution.split(",")):
            ref = reference(ranges, angles, rmax, res, margin=args.margin)
            for preset in args.preset.split(","):
                m = IMacMap.load(build_map(args.bag, preset, res, tmp))
                s = score(m.layer("classes"), m.layer("static_map"), m.origin_cell, ref,
                          m.config.min_observations)
                row = {"preset": preset or "imac build default", "config": m.config.to_dict(),
                       "resolution": res, **s}
                rows.append(row)
                if args.figure and len(rows) == 1:
                    figure(args.figure, ref, m.layer("classes"), m.origin_cell, row)
                print(f"{row['preset']:>20s} {res:.2f} m: walked {s['walked']['cells']} cells, "
                      f"{100 * s['walked_dynamic']:.1f} % dynamic "
                      f"({s['walked']['classes']}); stood {s['stood']['cells']}; walls "
                      f"{s['walls']['cells']} cells, static occupied "
                      f"{100 * s['walls_static_occupied']:.1f} % "
                      f"({100 * s['walls_gated_static_occupied']:.1f} % of the "
                      f"{s['walls_gated']} observed >= {m.config.min_observations} times) "
                      f"(1-cell tol {100 * s['walls_static_occupied_tol1']:.1f} %), "
                      f"static map {100 * s['walls_in_static_map']:.1f} % "
                      f"(tol {100 * s['walls_in_static_map_tol1']:.1f} %)", flush=True)
    if args.out:
        tmp_out = args.out + ".tmp"
        with open(tmp_out, "w") as fh:
            json.dump(rows, fh, indent=1)
        os.replace(tmp_out, args.out)


if __name__ == "__main__":
    main()
