"""Fig. 7's recency effect on a pallet that stands for a long stretch.

A fixed laser (361 beams over 360 deg, 15 m) in an 8 x 6 m room; the floor in front of it is
free for the first 3,000 scans, then a pallet (1.2 x 0.8 m) stands there to the end (30,000
scans); a second pallet stands for 1,500 scans only (6,000-7,500) and leaves. Built three
times from the same scans: recency forgetting on every update (the default), recency
forgetting only at the limit (the option), recency off. Draws the static occupancy of the
long pallet's face over time, and the final static maps with and without recency
(:func:`imac.plotting.fig7_recency`).

    python benchmarks/fig7_pallet.py -o docs/figures
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from imac import IMacMap, MapConfig

ROOM = (0.0, 0.0, 8.0, 6.0)
LONG = (5.0, 2.6, 6.2, 3.4)      # the pallet that stays (from scan 3,000)
SHORT = (3.0, 4.2, 3.8, 5.0)     # the pallet that comes and goes (6,000-7,500)
SENSOR = (1.5, 3.0)
N_SCANS = 30_000
ANGLES = np.linspace(-math.pi, math.pi, 361, endpoint=False)


def _box_hits(ox: float, oy: float, d: np.ndarray, box: tuple[float, ...],
              inside: bool) -> np.ndarray:
    """Distance along unit rays ``d`` to a box's boundary (inf: missed)."""
    x0, y0, x1, y1 = box
    with np.errstate(divide="ignore", invalid="ignore"):
        tx0, tx1 = (x0 - ox) / d[:, 0], (x1 - ox) / d[:, 0]
        ty0, ty1 = (y0 - oy) / d[:, 1], (y1 - oy) / d[:, 1]
    tmin = np.maximum(np.minimum(tx0, tx1), np.minimum(ty0, ty1))
    tmax = np.minimum(np.maximum(tx0, tx1), np.maximum(ty0, ty1))
    if inside:
        return np.where(tmax > 0, tmax, np.inf)
    return np.where((tmax >= tmin) & (tmin > 0), tmin, np.inf)


def ranges_at(k: int, rng: np.random.Generator) -> np.ndarray:
    d = np.column_stack([np.cos(ANGLES), np.sin(ANGLES)])
    r = _box_hits(*SENSOR, d, ROOM, inside=True)
    if k >= 3000:
        r = np.minimum(r, _box_hits(*SENSOR, d, LONG, inside=False))
    if 6000 <= k < 7500:
        r = np.minimum(r, _box_hits(*SENSOR, d, SHORT, inside=False))
    return r + rng.normal(0.0, 0.01, r.size)


def face_cells(m: IMacMap, box: tuple[float, ...]) -> tuple[np.ndarray, np.ndarray]:
    """Rows and columns of the cells of the box's face towards the sensor (its x0 side)."""
    ys = np.arange(box[1] + 0.1, box[3] - 0.1, m.resolution)
    rc = [m.row_col(box[0] + 0.02, y) for y in ys]
    return np.array([r for r, _ in rc]), np.array([c for _, c in rc])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("-o", "--out", type=Path, default=Path("docs/figures"))
    args = ap.parse_args()
    configs = {
        "recency, forgetting on every update (default)": MapConfig(),
        "recency, forgetting at the limit only": MapConfig(forgetting="at_limit"),
        "no recency": MapConfig(recency=False),
    }
    maps = {k: IMacMap(c) for k, c in configs.items()}
    rng = np.random.default_rng(7)
    step = 250
    t_axis, series, short_series = [], {k: [] for k in maps}, {k: [] for k in maps}
    for k0 in range(0, N_SCANS, step):
        ranges = np.concatenate([ranges_at(k, rng) for k in range(k0, k0 + step)])
        n = ANGLES.size
        poses = np.tile([SENSOR[0], SENSOR[1], 0.0], (step, 1))
        offsets = np.arange(step + 1, dtype=np.int64) * n
        angles = np.tile(ANGLES, step)
        for m in maps.values():
            m.integrate_arrays(poses, offsets, angles, ranges, np.zeros(step),
                               np.full(step, np.inf))
        t_axis.append(k0 + step)
        for name, m in maps.items():
            so = m.layer("static_occupancy")
            series[name].append(float(np.nanmedian(so[face_cells(m, LONG)])))
            short_series[name].append(float(np.nanmedian(so[face_cells(m, SHORT)])))

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from imac.plotting import fig7_recency

    fig, ax = plt.subplots(figsize=(9, 4.2))
    styles = ["-", "--", ":"]
    for (name, ys), ls in zip(series.items(), styles, strict=True):
        ax.plot(t_axis, ys, ls, color="tab:blue", label=f"long pallet, {name}")
    for (name, ys), ls in zip(short_series.items(), styles, strict=True):
        ax.plot(t_axis, ys, ls, color="tab:orange", label=f"short pallet, {name}")
    ax.axhline(0.6, color="k", lw=0.8)
    ax.text(N_SCANS * 0.99, 0.61, "static_threshold 0.6", ha="right", va="bottom", fontsize=8)
    ax.axvline(3000, color="grey", lw=0.6)
    ax.axvspan(6000, 7500, color="tab:orange", alpha=0.1)
    ax.set_xlabel("scans")
    ax.set_ylabel("static occupancy of the pallet face (median)")
    ax.set_ylim(0.0, 1.02)
    ax.set_title("Recency (Fig. 7): a pallet that stands from scan 3,000 on becomes static")
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    args.out.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out / "fig7_pallet_series.png", dpi=110)
    plt.close(fig)
    names = list(maps)
    f7 = fig7_recency(maps[names[0]], maps[names[2]])
    f7.savefig(args.out / "fig7_pallet_maps.png", dpi=110)
    for name in names:
        print(f"{name}: long pallet face static occupancy at the end {series[name][-1]:.3f}, "
              f"first above 0.6 at scan "
              f"{next((t for t, v in zip(t_axis, series[name], strict=True) if v >= 0.6), None)}"
              f"; short pallet at the end {short_series[name][-1]:.3f}")


if __name__ == "__main__":
    main()
