"""A Python user's path: read a log, build a map, query one cell's chain, plot a layer.

Run:  .venv/bin/python examples/python_api.py [LOG] [OUT.png]
Without arguments it reads ../shared/data/laser/leg_tracker_stationary_people.bag (people
walking in front of a fixed laser) if present, else a small simulated warehouse.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from imac import IMacMap, MapConfig
from imac.io import iter_batches, open_scans

HERE = Path(__file__).resolve().parent
BAG = HERE.parent.parent / "shared" / "data" / "laser" / "leg_tracker_stationary_people.bag"


def build(path: Path | None) -> IMacMap:
    """Build a map from a log (or a simulated run when no log is at hand)."""
    m = IMacMap(MapConfig(resolution=0.05, max_range=15.0))
    if path is None and BAG.exists():
        path = BAG
    if path is None:
        from imac.sim import simulate

        simulate("tiny", seed=0).integrate_into(m)
        return m
    options = {"pose": (0.0, 0.0, 0.0)} if path.suffix == ".bag" else {}
    for batch in iter_batches(open_scans(path, **options)):
        m.integrate_arrays(*batch.arrays())
    return m


def main(argv: list[str]) -> None:
    log = Path(argv[1]) if len(argv) > 1 else None
    out = Path(argv[2]) if len(argv) > 2 else Path("lambda_entry.png")
    m = build(log)
    print(m)

    # the busiest dynamic cell: the one classed dynamic whose state changes most often
    from imac import CellClass

    le, lx = m.rates()
    dynamic = m.layer("classes") == CellClass.DYNAMIC
    if not dynamic.any():
        dynamic = m.layer("observations") >= m.config.min_observations
    changes = np.where(dynamic, 2 * le * lx / (le + lx), 0.0)
    row, col = np.unravel_index(np.argmax(changes), changes.shape)
    x = m.origin[0] + (col + 0.5) * m.resolution
    y = m.origin[1] + (row + 0.5) * m.resolution
    chain = m.cell(x, y)
    print(f"cell at ({x:.2f}, {y:.2f}) m: {chain.class_name}, "
          f"lambda_entry={chain.lambda_entry:.4f}/scan, lambda_exit={chain.lambda_exit:.4f}/scan, "
          f"{chain.observations} observations")
    print("transition matrix:\n", chain.transition_matrix())
    print("stationary (free, occupied):", chain.stationary())
    print("P(occupied) 10 scans after a free observation:", chain.predict(10, [1.0, 0.0])[1])
    print("scans to converge within 0.01:", chain.steps_to_converge(0.01))

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm

    fig, ax = plt.subplots(figsize=(6, 5))
    cmap = matplotlib.colormaps["viridis"].with_extremes(bad="#d9d9d9")
    im = ax.imshow(np.ma.masked_invalid(m.layer("lambda_entry")), origin="lower",
                   extent=m.extent, cmap=cmap, norm=LogNorm(1e-4, 1.0))
    ax.set(xlabel="x [m]", ylabel="y [m]", title="lambda_entry", aspect="equal")
    fig.colorbar(im, ax=ax, label="lambda_entry [1/scan]")
    fig.savefig(out, dpi=120)
    print(f"wrote {out}")


if __name__ == "__main__":
    main(sys.argv)
