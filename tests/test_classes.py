"""Functional classes (Table I) with the revealed rule."""

from __future__ import annotations

import numpy as np

from imac import CellClass, IMacMap, MapConfig
from imac.classes import ClassThresholds, classify

T = ClassThresholds(entry_static_free=0.002, entry_high=0.25, exit_low=0.05,
                    exit_static_occupied=0.002, min_observations=100)


def one(ae: float, be: float, ax: float, bx: float, obs: int | None = None) -> int:
    n = int(be + bx - 2) if obs is None else obs
    return int(classify([ae], [be], [ax], [bx], [n], T)[0])


def test_table_one() -> None:
    assert one(1, 5001, 1, 1) == CellClass.STATIC_FREE            # never occupied
    assert one(1, 1, 2, 5001) == CellClass.STATIC_OCCUPIED        # never free, rarely exits
    assert one(60, 5001, 60, 150) == CellClass.DYNAMIC            # occupied briefly, often
    assert one(4, 3001, 4, 3001) == CellClass.SEMI_STATIC         # long stays in both states
    assert one(80, 200, 20, 3001) == CellClass.SEMI_STATIC_OCCUPIED  # door: closed, opens rarely
    assert one(150, 300, 150, 300) == CellClass.SENSOR_NOISE      # flickers
    assert one(1, 50, 1, 1) == CellClass.UNKNOWN                  # fewer than 100 observations


def test_unrevealed_rate_counts_as_prior_high() -> None:
    # 30 occupied observations (not revealed) with 10 exits: lambda_exit is treated as high
    assert one(11, 2001, 11, 31) == CellClass.DYNAMIC
    # free state not revealed: entry is the prior (high), exit ~0 -> static occupied
    assert one(2, 11, 2, 2001) == CellClass.STATIC_OCCUPIED


def test_classes_layer_on_a_room(room_map: IMacMap) -> None:
    classes = room_map.layer("classes")
    r, c = room_map.row_col(0.0, 1.5)
    assert classes[r, c] == CellClass.STATIC_FREE
    r, c = room_map.row_col(-2.95, 0.0)  # the wall x = -3 m lies in cell [-3.0, -2.9)
    # grazing beams make a wall cell exit now and then: never free-like, never dynamic
    assert classes[r, c] in (CellClass.STATIC_OCCUPIED, CellClass.SEMI_STATIC_OCCUPIED,
                             CellClass.SENSOR_NOISE)
    assert room_map.layer("static_map")[r, c] == 100
    assert np.all(classes[room_map.layer("observations") < 100] == 0)


def test_door_becomes_door_like() -> None:
    from _scenes import static_room_scans

    m = IMacMap(MapConfig(resolution=0.1, max_range=8.0, recency=False))
    m.integrate_many(static_room_scans(1200, door=True, seed=1))
    r, c = m.row_col(3.05, 0.0)
    chain = m.cell(3.05, 0.0)
    assert chain.lambda_exit < 0.05 and chain.lambda_entry > 0.01
    assert m.layer("classes")[r, c] in (CellClass.SEMI_STATIC_OCCUPIED, CellClass.SEMI_STATIC)
    MapConfig()  # thresholds come from the config


def test_class_threshold_defaults_are_the_configs() -> None:
    """A ClassThresholds built without the optional fields classifies as the default map."""
    full = ClassThresholds.from_config(MapConfig())
    required = {k: getattr(full, k) for k in ("entry_static_free", "entry_high", "exit_low",
                                              "exit_static_occupied", "min_observations")}
    assert ClassThresholds(**required) == full


def test_door_rule_off_is_table_one() -> None:
    """door_occupancy = 1 (off) reproduces plain Table I on any counters."""
    rng = np.random.default_rng(3)
    n = 20_000
    be = rng.integers(1, 3000, n).astype(np.float64)
    bx = rng.integers(1, 3000, n).astype(np.float64)
    ae = 1 + rng.binomial(be.astype(np.int64), rng.uniform(0, 0.6, n))
    ax = 1 + rng.binomial(bx.astype(np.int64), rng.uniform(0, 0.6, n))
    obs = (be + bx - 2).astype(np.int64)
    kw = {"entry_static_free": 0.0, "entry_high": 0.25, "exit_low": 0.1,
          "exit_static_occupied": 0.05, "min_observations": 100, "min_events": 2.0}
    plain = classify(ae, be, ax, bx, obs, ClassThresholds(**kw, door_occupancy=1.0))
    # the same with a config whose door rule is off
    cfg = MapConfig(door_occupancy=1.0, **{k: v for k, v in kw.items()})
    assert np.array_equal(classify(ae, be, ax, bx, obs, ClassThresholds.from_config(cfg)), plain)
    # on: only semi-static cells change, and only to door-like
    on = classify(ae, be, ax, bx, obs, ClassThresholds(**kw, door_occupancy=0.5))
    changed = on != plain
    assert changed.any()
    assert np.all(plain[changed] == CellClass.SEMI_STATIC)
    assert np.all(on[changed] == CellClass.SEMI_STATIC_OCCUPIED)
    le, lx = ae / be, ax / bx
    assert np.all(le[changed] / (le[changed] + lx[changed]) >= 0.5)


def test_door_rule_mostly_closed_vs_slot() -> None:
    """Both rates low: a mostly-occupied chain is a door, a mostly-free one a slot."""
    t = ClassThresholds(entry_static_free=0.0, entry_high=0.25, exit_low=0.1,
                        exit_static_occupied=0.01, min_observations=100, min_events=2.0,
                        door_occupancy=0.68)
    # door: le 0.15, lx 0.05 -> stationary occupancy 0.75
    door = classify([151], [1001], [51], [1001], [2000], t)[0]
    # slot: le 0.05, lx 0.05 -> 0.5
    slot = classify([51], [1001], [51], [1001], [2000], t)[0]
    assert door == CellClass.SEMI_STATIC_OCCUPIED
    assert slot == CellClass.SEMI_STATIC
    # the rule never touches Table I's other classes
    assert one(1, 5001, 1, 1) == CellClass.STATIC_FREE


def test_door_occupancy_is_a_config_field() -> None:
    c = MapConfig(door_occupancy=0.7)
    assert MapConfig.from_json(c.to_json()) == c
    assert ClassThresholds.from_config(c).door_occupancy == 0.7
    assert ClassThresholds.from_config(MapConfig()).door_occupancy == MapConfig().door_occupancy


def test_door_occupancy_flag_in_build_help(capsys) -> None:  # type: ignore[no-untyped-def]
    from imac.cli import main

    assert main(["build", "--help"]) == 0
    assert "--door-occupancy" in capsys.readouterr().out


def test_revealed_rates_keep_the_prior_below_the_gate() -> None:
    from imac.classes import revealed_rates

    ae = np.array([3.0, 3.0, 2.0, 1.0])
    be = np.array([50.0, 101.0, 200.0, 1.0])
    ax = np.array([2.0, 5.0, 9.0, 1.0])
    bx = np.array([101.0, 100.0, 300.0, 1.0])
    le, lx = revealed_rates(ae, be, ax, bx, 100)
    assert le.tolist() == [1.0, 3.0 / 101.0, 2.0 / 200.0, 1.0]
    assert lx.tolist() == [2.0 / 101.0, 1.0, 9.0 / 300.0, 1.0]


def test_occupied_state_revealed_at_exactly_the_gate() -> None:
    """A cell often entered and never left: static occupied once its occupied state has been
    seen ``min_observations`` times, sensor noise (unrevealed exit: prior rate, high) one
    observation before."""
    t = ClassThresholds(entry_static_free=0.0, entry_high=0.25, exit_low=0.1,
                        exit_static_occupied=0.05, min_observations=100, min_events=2.0,
                        door_occupancy=1.0)
    # free state: 400 observations, 200 entries (lambda_entry 0.5: high)
    at_gate = classify([201], [401], [1], [101], [500], t)[0]
    below = classify([201], [401], [1], [100], [500], t)[0]
    assert at_gate == CellClass.STATIC_OCCUPIED
    assert below == CellClass.SENSOR_NOISE
