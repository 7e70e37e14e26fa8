"""Table I archetypes (imac.sim.archetypes): the presets' thresholds must classify them as
Table I does, at every log length."""

from __future__ import annotations

import numpy as np
import pytest

from imac import CellClass, MapConfig
from imac.classes import CLASS_NAMES, ClassThresholds, classify
from imac.sim.archetypes import (
    ARCHETYPE_LENGTHS,
    ARCHETYPES,
    archetype_counters,
    archetype_pattern,
)

PRESETS = {"MapConfig()": MapConfig(), "robust": MapConfig.robust(), "paper": MapConfig.paper()}


@pytest.fixture(scope="module", params=list(PRESETS))
def built(request: pytest.FixtureRequest):
    cfg = PRESETS[request.param]
    return request.param, cfg, archetype_counters(cfg)


def test_presets_classify_the_archetypes_as_table_one(built) -> None:
    name, cfg, (c, obs, expected, names) = built
    got = classify(c["alpha_entry"], c["beta_entry"], c["alpha_exit"], c["beta_exit"], obs,
                   ClassThresholds.from_config(cfg))
    wrong = [f"{n}: {CLASS_NAMES[int(g)]} (Table I: "
             f"{' or '.join(CLASS_NAMES[int(c)] for c in np.flatnonzero(e))})"
             for n, g, e in zip(names, got, expected, strict=True) if not e[g]]
    assert not wrong, f"{name}: " + "; ".join(wrong)


def test_archetype_rates_are_what_the_patterns_say(built) -> None:
    _, _, (c, obs, _, names) = built
    le = c["alpha_entry"] / c["beta_entry"]
    lx = c["alpha_exit"] / c["beta_exit"]
    rates = {n: (float(a), float(b)) for n, a, b in zip(names, le, lx, strict=True)}
    n = 6000  # below recency's n_limit, where the rates are the plain ratios
    assert n in ARCHETYPE_LENGTHS
    assert obs.tolist() == [length for _ in ARCHETYPES for length in ARCHETYPE_LENGTHS]
    # a door shut 280 scans in 300 leaves the closed state once per 280 occupied
    # observations and closes again after 20 open ones
    e, x = rates[f"door ({n})"]
    assert x == pytest.approx(1 / 280, rel=0.05) and e == pytest.approx(1 / 20, rel=0.05)
    e, x = rates[f"person ({n})"]
    assert x == pytest.approx(1 / 3, rel=0.02) and e == pytest.approx(1 / 27, rel=0.02)
    e, x = rates[f"sensor noise ({n})"]
    assert 0.45 < e < 0.55 and 0.45 < x < 0.55
    e, x = rates[f"floor ({n})"]
    assert e == pytest.approx(1 / n, rel=0.01) and x == 1.0


def test_patterns() -> None:
    assert archetype_pattern("door:300:20", 600).sum() == 560
    assert archetype_pattern("period:30:3", 60).tolist()[:4] == [True, True, True, False]
    assert archetype_pattern("blocks:500", 2000).sum() == 1000
    coin = archetype_pattern("coin", 10_000)
    assert 0.48 < coin.mean() < 0.52
    assert np.array_equal(coin, archetype_pattern("coin", 10_000))  # seeded
    with pytest.raises(ValueError, match="unknown archetype"):
        archetype_pattern("wave:3", 10)


def test_short_range_is_refused() -> None:
    with pytest.raises(ValueError, match="max_range"):
        archetype_counters(MapConfig(max_range=0.5))


def test_every_class_but_unknown_has_an_archetype() -> None:
    assert {int(c) for a in ARCHETYPES for c in a.expected} == {int(c) for c in CellClass} - {0}
