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
# both readings of recency's forgetting: the thresholds must hold for either
CASES = {f"{name}, {f}": cfg.replace(forgetting=f) for name, cfg in PRESETS.items()
         for f in ("at_limit", "every_update")}


@pytest.fixture(scope="module", params=list(CASES))
def built(request: pytest.FixtureRequest):
    cfg = CASES[request.param]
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
    _, cfg, (c, obs, _, names) = built
    le = c["alpha_entry"] / c["beta_entry"]
    lx = c["alpha_exit"] / c["beta_exit"]
    rates = {n: (float(a), float(b)) for n, a, b in zip(names, le, lx, strict=True)}
    n = 6000  # below recency's n_limit, where the rates are the plain ratios
    assert n in ARCHETYPE_LENGTHS
    assert obs.tolist() == [length for _ in ARCHETYPES for length in ARCHETYPE_LENGTHS]
    # effective events: an entry (a hit) has the free cell in front of it in the same scan, one
    # cell away, weight 1 - exp(-(0.05 / 0.1)^2) = 0.22 when entries are weighted (paper());
    # an exit has an occupied cell of the same scan near it only at the wall face (the hit
    # one cell behind)
    w = 1 - np.exp(-(cfg.resolution / cfg.effective_sigma) ** 2)
    we = w if cfg.effective_events and not cfg.effective_exits_only else 1.0
    wx = w if cfg.effective_events else 1.0
    # every_update: the inactive pair forgets on every update, so a state left for a long
    # stretch keeps few counts and the prior (1 / 1) weighs in; the rates stay near the ratios
    loose = 0.5 if cfg.forgetting == "every_update" else 0.05
    # a door shut 280 scans in 300 leaves the closed state once per 280 occupied
    # observations and closes again after 20 open ones
    e, x = rates[f"door ({n})"]
    # (20 openings in 400 open observations, the prior's 1 included)
    assert x == pytest.approx(1 / 280, rel=0.05)
    assert e == pytest.approx((1 + 20 * we) / 401, rel=loose)
    e, x = rates[f"person ({n})"]
    assert x == pytest.approx(1 / 3, rel=0.02) and e == pytest.approx(we / 27, rel=0.05)
    e, x = rates[f"sensor noise ({n})"]
    assert 0.45 * we < e < 0.55 * we and 0.45 < x < 0.55
    e, x = rates[f"floor ({n})"]
    assert e == pytest.approx(1 / n, rel=0.01) and x == 1.0
    # a door opened often: shut 98 scans, open 2 (lambda_entry 0.5, lambda_exit ~0.01)
    e, x = rates[f"door, opened often ({n})"]
    assert x == pytest.approx(1 / 98, rel=0.05)
    assert e == pytest.approx((1 + 60 * we) / 121, rel=max(loose, 0.15))
    # 3 stray hits: 3 entries (plus the prior's 1) over the free observations, each left at once
    e, x = rates[f"floor, stray hits ({n})"]
    assert e == pytest.approx((1 + 3 * we) / n, rel=0.01) and x == 1.0
    # a wall face hit 4 times in 5: it leaves the occupied state a fifth of the time, each
    # exit discounted by effective events (the hit one cell behind it is in the same scan)
    e, x = rates[f"wall face, pose noise ({n})"]
    assert e == pytest.approx(0.8 * we, rel=0.05) and x == pytest.approx(0.2 * wx, rel=0.1)


def test_patterns() -> None:
    assert archetype_pattern("door:300:20", 600).sum() == 560
    assert archetype_pattern("period:30:3", 60).tolist()[:4] == [True, True, True, False]
    assert archetype_pattern("blocks:500", 2000).sum() == 1000
    coin = archetype_pattern("coin", 10_000)
    assert 0.48 < coin.mean() < 0.52
    assert np.array_equal(coin, archetype_pattern("coin", 10_000))  # seeded
    stray = archetype_pattern("stray:3", 1500)
    assert stray.sum() == 3 and not stray[0] and not stray[-1]
    assert np.diff(np.flatnonzero(stray)).min() > 300  # spread over the log
    face = archetype_pattern("face:0.8", 10_000)
    assert 0.78 < face.mean() < 0.82
    with pytest.raises(ValueError, match="unknown archetype"):
        archetype_pattern("wave:3", 10)


def test_short_range_is_refused() -> None:
    with pytest.raises(ValueError, match="max_range"):
        archetype_counters(MapConfig(max_range=0.5))


def test_every_class_but_unknown_has_an_archetype() -> None:
    assert {int(c) for a in ARCHETYPES for c in a.expected} == {int(c) for c in CellClass} - {0}
