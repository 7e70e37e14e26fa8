"""The surface-cell diagnostic of imac.evaluate (seen-free cells a perfect sensor saw change)."""

from __future__ import annotations

import numpy as np

from imac.classes import CLASS_NAMES
from imac.evaluate import evaluate_layers
from imac.sim.truth import Truth


def test_surface_free_seen_counts_by_predicted_class() -> None:
    shape = (20, 20)
    cls = np.ones(shape, np.uint8)
    cls[5, :] = 2  # a wall row
    hits = np.zeros(shape, np.int64)
    hits[4:6, :] = 50  # row 4: free by its centre, but true rays end in it
    ent = np.zeros(shape, np.int64)
    ent[4, :] = 30  # ... and a perfect sensor saw it change
    t = Truth((0, 0), 0.05, cls, np.zeros(shape), np.zeros(shape, bool), np.ones(shape, bool),
              np.full(shape, 500), 1, hits, ent, ent.copy(), cls.copy())
    pred = cls.copy()
    pred[4, :10] = 2
    pred[4, 10:12] = 6
    res = evaluate_layers(t, static_map=np.where(cls == 2, 100, 0).astype(np.int8),
                          baseline_map=np.zeros(shape, np.int8), classes=pred,
                          occupancy=np.full(shape, np.nan), observations=np.full(shape, 500))
    s = res.surface_free_seen
    assert sum(s.values()) == 20
    assert s[CLASS_NAMES[2]] == 10 and s[CLASS_NAMES[6]] == 2 and s[CLASS_NAMES[1]] == 8
    assert "seen-free surface cells" in res.format_table()
    assert res.to_dict()["surface_free_seen"][CLASS_NAMES[2]] == 10


def test_surface_cells_vanish_under_the_overlap_truth() -> None:
    """Under the default "overlap" truth a face cell is occupied: the diagnostic is ~0."""
    from imac import IMacMap, MapConfig
    from imac.evaluate import evaluate
    from imac.sim import simulate, truth_for_window

    sim = simulate("tiny", 0, n_scans=600)
    m = IMacMap(MapConfig(resolution=0.05))
    sim.integrate_into(m)
    n = {}
    for occ in ("overlap", "centre"):
        res = evaluate(m, truth_for_window(sim, m.window, occupancy=occ))
        n[occ] = sum(res.surface_free_seen.values())
    assert n["centre"] > 100
    assert n["overlap"] <= 0.01 * n["centre"]
