"""Tests of imac.evaluate: a perfect synthetic case, offset windows, and the tiny preset."""

from __future__ import annotations

import json

import numpy as np
import pytest

from imac import IMacMap, MapConfig
from imac.evaluate import align_to_truth, evaluate, evaluate_layers
from imac.sim import simulate, truth_for_window
from imac.sim.truth import Truth


def _synthetic_truth(origin: tuple[int, int] = (0, 0)) -> Truth:
    cls = np.ones((20, 30), np.uint8)
    cls[5, 3:25] = 2
    cls[10:12, 10:12] = 3
    cls[14:16, 20:22] = 4
    cls[18, 5:8] = 5
    obs = np.ones(cls.shape, bool)
    return Truth(origin, 0.1, cls, (cls == 2).astype(np.float32), cls == 2, obs,
                 np.full(cls.shape, 500, np.int64))


def test_perfect_case() -> None:
    t = _synthetic_truth()
    static = np.where(t.classes == 2, 100, 0).astype(np.int8)
    res = evaluate_layers(t, static_map=static, baseline_map=static, classes=t.classes.copy(),
                          occupancy=np.where(t.occupied_end, 0.9, 0.1),
                          observations=np.full(t.shape, 500))
    assert res.static_f1 == 1.0 and res.static_f1_tol == 1.0
    assert res.macro_f1 == 1.0
    assert res.occupancy_accuracy == 1.0
    assert res.ghost_rates == {"dynamic": 0.0, "semi_static": 0.0, "door": 0.0}
    json.dumps(res.to_dict())
    assert "macro-F1" in res.format_table()


def test_tolerance_one_cell_shift() -> None:
    t = _synthetic_truth()
    static = np.zeros(t.shape, np.int8)
    static[6, 3:25] = 100  # shifted one row
    res = evaluate_layers(t, static_map=static, baseline_map=static, classes=t.classes,
                          occupancy=np.full(t.shape, np.nan), observations=np.full(t.shape, 500))
    assert res.static_f1 == 0.0
    assert res.static_f1_tol == 1.0


def test_align_offset_windows() -> None:
    t = _synthetic_truth(origin=(100, 200))
    layer = np.arange(12, dtype=np.int64).reshape(3, 4)  # map origin (102, 199)
    out = align_to_truth(layer, (102, 199), t, -1)
    assert out.shape == t.shape
    assert out[0, 2] == layer[1, 0] and out[1, 5] == layer[2, 3]
    assert out[2, 2] == -1 and out[0, 6] == -1


class _FakeMap:
    """An object with the IMacMap surface evaluate() uses, on a window offset from the truth."""

    def __init__(self, truth: Truth, di: int, dj: int) -> None:
        self.resolution = truth.resolution
        self.origin_cell = (truth.origin_cell[0] + di, truth.origin_cell[1] + dj)
        self.config = MapConfig(resolution=truth.resolution)
        h, w = truth.shape
        big = np.full((h + 10, w + 10), 0, np.int64)
        self._static = big.astype(np.int8)
        self._cls = big.astype(np.uint8)
        # place the truth at offset (-di, -dj) inside the map
        r0, c0 = -dj, -di
        self._static[r0:r0 + h, c0:c0 + w] = np.where(truth.classes == 2, 100, 0)
        self._cls[r0:r0 + h, c0:c0 + w] = truth.classes
        self._obs = np.full(big.shape, 500)

    def layer(self, name: str) -> np.ndarray:
        return {"static_map": self._static, "baseline_map": self._static, "classes": self._cls,
                "occupancy": np.full(self._obs.shape, np.nan), "observations": self._obs}[name]


def test_evaluate_aligns_by_origin_cell() -> None:
    t = _synthetic_truth(origin=(50, 60))
    res = evaluate(_FakeMap(t, -3, -4), t)
    assert res.static_f1 == 1.0 and res.macro_f1 == 1.0


def test_resolution_mismatch() -> None:
    t = _synthetic_truth()
    m = IMacMap(MapConfig(resolution=0.05))
    with pytest.raises(ValueError, match="resolution"):
        evaluate(m, t)


def test_tiny_end_to_end() -> None:
    sim = simulate("tiny", 0)
    m = IMacMap(MapConfig(resolution=0.1, max_range=15.0))
    sim.integrate_into(m)
    truth = truth_for_window(sim, m.window)
    res = evaluate(m, truth)
    assert res.static_f1_tol >= 0.85
    n = res.ghost_cells["dynamic"]
    assert n > 1000
    assert res.ghost_rates["dynamic"] <= res.ghost_rates_baseline["dynamic"]
    assert res.ghost_rates["semi_static"] < res.ghost_rates_baseline["semi_static"]


def test_seen_truth_scores() -> None:
    t = _synthetic_truth()
    seen = t.classes.copy()
    seen[10:12, 10:12] = 1  # the dynamic cells were never seen occupied
    t.classes_seen = seen
    pred = seen.copy()
    res = evaluate_layers(t, static_map=np.where(t.classes == 2, 100, 0).astype(np.int8),
                          baseline_map=np.zeros(t.shape, np.int8), classes=pred,
                          occupancy=np.full(t.shape, np.nan), observations=np.full(t.shape, 500))
    assert res.macro_f1_seen == 1.0  # dynamic absent from the seen truth: four classes scored
    assert res.macro_f1 < 1.0  # the geometric truth still counts them
    assert res.n_class_cells_seen["dynamic"] == 0
    assert "seen truth" in res.format_table()
    assert json.loads(res.to_json())["macro_f1_seen"] == 1.0


def _slot_truth() -> tuple[Truth, np.ndarray]:
    """Slot / dynamic / door cells in known seen states; returns the truth and a static map.

    Semi-static (class 4), one row each of 10 cells, all observed >= 1 time unless said:
    row 2 seen changing, marked occupied (a seen ghost); row 4 seen changing, not marked;
    row 6 only ever seen full (seen truth: static occupied), marked (a geometric ghost only);
    row 8 never hit (seen truth: static free), not marked; row 10 seen changing and marked but
    never observed by the map; row 12 seen changing and marked but not observable.
    Dynamic (class 3): row 14 seen entered twice, 4 of 10 marked; row 16 entered once (seen
    free), all marked. Door (class 5): row 18 seen changing, 1 marked.
    """
    shape = (20, 10)
    cls = np.ones(shape, np.uint8)
    cls[2:13:2] = 4
    cls[14:17:2] = 3
    cls[18] = 5
    hits = np.zeros(shape, np.int64)
    ent = np.zeros(shape, np.int64)
    hits[[2, 4, 6, 10, 12, 14, 16, 18]] = 40
    ent[[2, 4, 10, 12, 18]] = 1  # seen to change (entered once; exits below)
    ent[14], ent[16] = 2, 1
    exi = ent.copy()
    from imac.sim.truth import seen_classes

    seen = seen_classes(cls, ent, exi, hits)
    obs = np.ones(shape, bool)
    obs[12] = False
    t = Truth((0, 0), 0.05, cls, np.zeros(shape, np.float32), np.zeros(shape, bool), obs,
              np.full(shape, 500), 1, hits, ent, exi, seen)
    static = np.zeros(shape, np.int8)
    static[[2, 6, 10, 12, 16]] = 100
    static[14, :4] = 100
    static[18, 0] = 100
    return t, static


def _layers(t: Truth, static: np.ndarray, baseline: np.ndarray | None = None):
    obs = np.full(t.shape, 500)
    obs[10] = 0  # row 10: never observed by the map
    return evaluate_layers(t, static_map=static,
                           baseline_map=static if baseline is None else baseline,
                           classes=t.classes.copy(), occupancy=np.full(t.shape, np.nan),
                           observations=obs)


def test_seen_ghosts_count_only_cells_a_sensor_saw_change() -> None:
    t, static = _slot_truth()
    assert (t.classes_seen[6] == 2).all() and (t.classes_seen[8] == 1).all()
    assert (t.classes_seen[16] == 1).all() and (t.classes_seen[14] == 3).all()
    base = np.zeros(t.shape, np.int8)
    base[[4, 6, 8]] = 100
    res = _layers(t, static, base)
    # geometric (unchanged meaning): rows 2, 4, 6, 8 (10 not observed, 12 not observable)
    assert res.ghost_cells == {"dynamic": 20, "semi_static": 40, "door": 10}
    assert res.ghost_rates["semi_static"] == 20 / 40
    assert res.ghost_rates_baseline["semi_static"] == 30 / 40
    # seen: rows 2 and 4 only; the full-only row 6 is not a ghost, the unhit row 8 not a slot
    assert res.ghost_cells_seen == {"dynamic": 10, "semi_static": 20, "door": 10}
    assert res.ghost_rates_seen["semi_static"] == 10 / 20
    assert res.ghost_rates_baseline_seen["semi_static"] == 10 / 20
    assert res.ghost_rates_seen["dynamic"] == 4 / 10
    assert res.ghost_rates["dynamic"] == 14 / 20
    assert res.ghost_rates_seen["door"] == res.ghost_rates["door"] == 1 / 10
    assert res.ghost_rates_baseline_seen["dynamic"] == 0.0
    u = res.ghost_unseen
    assert u["semi_static"] == {"imac": 10, "imac_total": 20, "baseline": 20,
                                "baseline_total": 30}
    assert u["dynamic"] == {"imac": 10, "imac_total": 14, "baseline": 0, "baseline_total": 0}
    assert u["door"]["imac"] == 0 and u["door"]["imac_total"] == 1
    d = json.loads(res.to_json())
    assert d["ghost_rates_seen"]["semi_static"] == 0.5
    assert d["ghost_unseen"]["semi_static"]["imac"] == 10
    assert d["ghost_rates"]["semi_static"] == 0.5 and d["ghost_cells"]["semi_static"] == 40
    table = res.format_table()
    assert "ghost rate semi_static (seen)" in table and "unseen ghosts 10 of 20" in table


def test_seen_ghost_marking_a_full_only_slot_does_not_count() -> None:
    t, static = _slot_truth()
    static[2] = 0
    a = _layers(t, static)
    static[6] = 0  # row 6 was only ever seen full: the seen rate does not move
    b = _layers(t, static)
    assert a.ghost_rates_seen == b.ghost_rates_seen
    assert a.ghost_rates_seen["semi_static"] == 0.0
    assert a.ghost_rates["semi_static"] > b.ghost_rates["semi_static"] == 0.0
    static[4, :5] = 100  # a seen slot marked: it counts
    c = _layers(t, static)
    assert c.ghost_rates_seen["semi_static"] == 5 / 20
    assert c.ghost_rates["semi_static"] == 5 / 40


def test_seen_ghosts_without_classes_seen_are_empty() -> None:
    t, static = _slot_truth()
    t.classes_seen = None
    res = _layers(t, static)
    assert res.ghost_rates_seen == {} and res.ghost_cells_seen == {} and res.ghost_unseen == {}
    assert res.ghost_rates["semi_static"] == 0.5  # the geometric rates are unchanged
    assert "(seen)" not in res.format_table()
    json.dumps(res.to_dict())
