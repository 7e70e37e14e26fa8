"""The configuration object: validation, presets, JSON round trip."""

from __future__ import annotations

import pytest

from imac import ConfigError, MapConfig
from imac.config import ROBUST


def test_defaults_and_paper() -> None:
    p = MapConfig.paper()
    assert (p.resolution, p.max_range, p.n_limit, p.eta) == (0.05, 15.0, 10000.0, 2000 / 2001)
    assert p.recency and p.static_threshold == 0.6
    # the paper's implementation: effective events within two resolutions, sigma 0.1 m, on
    # every event; forgetting on every update, as the defaults and robust
    assert p.effective_events and not p.effective_exits_only
    assert (p.effective_radius, p.effective_sigma) == (2, 0.1)
    assert MapConfig.preset("paper") == p
    for preset in (MapConfig(), p, MapConfig.robust()):
        assert preset.forgetting == "every_update"
    # field for field MapConfig() but for the effective events
    diff = {k for k, v in p.to_dict().items() if MapConfig().to_dict()[k] != v}
    assert diff == {"effective_events", "effective_exits_only"}
    c = MapConfig(resolution=0.05, max_range=15.0, recency=False, n_limit=10000.0,
                  eta=2000 / 2001, effective_events=False)
    assert not c.recency


def test_json_round_trip() -> None:
    c = MapConfig(resolution=0.1, effective_events=True, forgetting="every_update")
    assert MapConfig.from_json(c.to_json()) == c


@pytest.mark.parametrize(
    "bad",
    [
        {"resolution": 0.0}, {"resolution": -1}, {"max_range": float("nan")},
        {"eta": 1.5}, {"n_limit": 0.5}, {"recency": "yes"}, {"min_observations": 2.5},
        {"forgetting": "sometimes"}, {"count_dtype": "int8"}, {"static_threshold": 0.3},
        {"entry_static_free": 0.5, "entry_high": 0.1}, {"max_cells": 0},
        {"door_occupancy": 1.5}, {"door_occupancy": -0.1},
        {"noise_band": -0.1}, {"noise_band": 2.0}, {"noise_band_occupancy": 0.0},
    ],
)
def test_invalid_values_are_refused(bad: dict) -> None:
    with pytest.raises(ConfigError):
        MapConfig(**bad)


def test_unknown_fields_are_refused() -> None:
    with pytest.raises(ConfigError, match="unknown config field"):
        MapConfig.from_dict({"resolutoin": 0.1})
    with pytest.raises(ConfigError, match="unknown preset"):
        MapConfig.preset("fast")


def test_contract_defaults_and_robust_preset() -> None:
    """MapConfig() is the public contract's basic model; `robust` (the CLI's default) adds
    exits-only effective events with their own calibrated class thresholds."""
    d = MapConfig()
    assert (d.resolution, d.max_range, d.n_limit, d.eta) == (0.05, 15.0, 10000.0, 2000 / 2001)
    assert d.effective_events is False
    r = MapConfig.preset("robust")
    assert r == MapConfig.robust()
    assert r.effective_events and r.effective_exits_only
    assert r.replace(**{k: getattr(d, k) for k in ROBUST}) == d  # nothing else differs
    assert MapConfig.robust(resolution=0.1).resolution == 0.1
    assert MapConfig.preset("basic") == MapConfig.preset("default") == d
    # (the CLI builds with `robust` when no --preset is given: tests/test_cli.py)
