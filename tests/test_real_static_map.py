"""The FR079 static map against a plain hit-count map of the same log (real data)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from imac import IMacMap, MapConfig, queries
from imac.io import iter_batches, open_scans

#: the static map's wall recall (measured 0.979 / 0.954 on FR079 at 0.05 / 0.1 m, 0.990 /
#: 0.976 on Intel with the wall-line rule; docs/REAL_DATA.md): the issue's 0.9 everywhere
RECALL_MIN = {("fr079", 0.05): 0.9, ("fr079", 0.1): 0.9, ("intel", 0.05): 0.9,
              ("intel", 0.1): 0.9}


def test_fr079_static_walls_agree_with_hit_counts(laser_data: Path) -> None:
    m = IMacMap(MapConfig(resolution=0.05, max_range=15.0))
    hits = {}
    src = open_scans(laser_data / "fr079_corrected.log.gz")
    for b in iter_batches(src):
        m.integrate_arrays(*b.arrays())
        k = np.repeat(np.arange(b.n_scans), np.diff(b.offsets))
        ok = np.isfinite(b.ranges) & (b.ranges < 15.0) & (b.ranges >= 0)
        th = b.poses[k, 2] + b.angles
        x = b.poses[k, 0] + b.ranges * np.cos(th)
        y = b.poses[k, 1] + b.ranges * np.sin(th)
        i = np.floor(x[ok] / 0.05).astype(np.int64)
        j = np.floor(y[ok] / 0.05).astype(np.int64)
        cells, counts = np.unique(np.stack([i, j], axis=1), axis=0, return_counts=True)
        for (ci, cj), n in zip(cells.tolist(), counts.tolist(), strict=True):
            hits[(ci, cj)] = hits.get((ci, cj), 0) + n
    static = m.layer("static_map")
    obs = m.layer("observations")
    rows, cols = np.nonzero(static == 100)
    assert rows.size > 500
    i0, j0 = m.origin_cell
    frac = np.array([hits.get((c + i0, r + j0), 0) / obs[r, c] for r, c in zip(rows, cols,
                                                                                strict=True)])
    # every static-occupied cell is a cell the laser really hits often: sharp, no smear
    assert np.mean(frac >= 0.2) > 0.9
    # ... and the static free cells seen as often as the gate asks are ones it rarely hits
    rows, cols = np.nonzero((static == 0) & (obs >= 100))
    assert rows.size > 5000
    free_frac = np.array([hits.get((c + i0, r + j0), 0) / obs[r, c]
                          for r, c in zip(rows, cols, strict=True)])
    # (measured: 94.5 % of them below 0.2 and a median of 0, against a median of 1.3 hits
    # per observation on the static-occupied cells; people and doors make the rest)
    assert np.mean(free_frac < 0.2) > 0.9
    assert np.median(free_frac) < 0.01


@pytest.mark.parametrize("log", ["fr079_corrected.log.gz", "intel_corrected.log.gz"])
def test_real_walls_survive_real_poses(laser_data: Path, log: str) -> None:
    """`imac build`'s preset (robust) against a plain hit/miss map of the same log, at 0.05 and
    0.1 m: the static map finds the walls (recall), keeps to them (F1), and beats the log-odds
    grid of the same build (docs/REAL_DATA.md has the table)."""
    import warnings

    from imac.cli import DEFAULT_PRESET
    from imac.walls import embed, hit_miss_walls, wall_scores

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # Intel's backward timestamps
        batches = list(iter_batches(open_scans(laser_data / log)))
    for res in (0.05, 0.1):
        walls, origin = hit_miss_walls(batches, res)
        assert walls.sum() > 2000
        m = IMacMap(MapConfig.preset(DEFAULT_PRESET, resolution=res))
        for b in batches:
            m.integrate_arrays(*b.arrays())
        w = embed(walls, origin, m.shape, m.origin_cell)
        s = wall_scores(m.layer("static_map") == 100, w)
        g = wall_scores(m.layer("baseline_map") == 100, w)
        assert s["recall"] >= RECALL_MIN[log.split("_", 1)[0], res], (log, res, s)
        assert s["f1"] >= 0.9, (log, res, s)
        assert s["f1"] > g["f1"], (log, res, s, g)
        # the contract's basic model (Eq. 11 alone) is what the rule repairs: below on FR079
        if log.startswith("fr079"):
            plain = wall_scores(queries.static_occupancy(*m.rates()) >= m.config.static_threshold,
                                w)
            assert plain["recall"] < s["recall"] - 0.1
