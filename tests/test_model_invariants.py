"""Hypothesis invariants of the counting model, run through the compiled kernel."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from imac import IMacMap, MapConfig, Scan
from imac.reference import ReferenceMap

# a 1-beam "sensor" looking at one cell: hit (occupied) or no-hit (free) per scan
sequences = st.lists(st.booleans(), min_size=1, max_size=300)


def single_cell_scans(seq: list[bool]) -> list[Scan]:
    return [Scan(time=float(k), pose=(0.05, 0.05, 0.0), angles=[0.0],
                 ranges=[0.5 if occ else np.inf]) for k, occ in enumerate(seq)]


def cell_counts(m: IMacMap) -> tuple[float, float, float, float]:
    r, c = m.row_col(0.55, 0.05)
    st_ = m.state
    return (float(st_.alpha_entry[r, c]), float(st_.beta_entry[r, c]),
            float(st_.alpha_exit[r, c]), float(st_.beta_exit[r, c]))


@given(sequences)
@settings(max_examples=150, deadline=None)
def test_basic_model_counts(seq: list[bool]) -> None:
    m = IMacMap(MapConfig(resolution=0.1, max_range=2.0, recency=False))
    m.integrate_many(single_cell_scans(seq))
    ae, be, ax, bx = cell_counts(m)
    states = [1 if s else 0 for s in seq]
    pairs = list(zip(states[:-1], states[1:]))
    assert ae == 1 + sum(1 for a, b in pairs if (a, b) == (0, 1))
    assert ax == 1 + sum(1 for a, b in pairs if (a, b) == (1, 0))
    assert be == 1 + sum(1 for a, _ in pairs if a == 0)
    assert bx == 1 + sum(1 for a, _ in pairs if a == 1)
    assert abs(ax - ae) <= 1  # paper III-C: no two entries without an exit between
    le, lx = m.rates()
    seen = m.layer("observations") > 0
    assert np.all((le[seen] > 0) & (le[seen] <= 1) & (lx[seen] > 0) & (lx[seen] <= 1))


@given(sequences, st.floats(min_value=2.0, max_value=30.0), st.floats(0.5, 1.0),
       st.sampled_from(["at_limit", "every_update"]), st.booleans())
@settings(max_examples=150, deadline=None)
def test_recency_keeps_active_rate_and_bounds(seq: list[bool], n_limit: float, eta: float,
                                              forgetting: str, effective: bool) -> None:
    cfg = MapConfig(resolution=0.1, max_range=2.0, recency=True, n_limit=n_limit, eta=eta,
                    forgetting=forgetting, effective_events=effective, count_dtype="float64")
    ref = ReferenceMap(cfg)
    key = (5, 0)
    for s in single_cell_scans(seq):
        before = ref.cells.get(key)
        prev = None if before is None else (before.alpha_entry, before.beta_entry,
                                            before.alpha_exit, before.beta_exit, before.last_state)
        # the active pair's rate right after the plain update, before scaling
        ref.integrate(s)
        cell = ref.cells[key]
        for a, b in ((cell.alpha_entry, cell.beta_entry), (cell.alpha_exit, cell.beta_exit)):
            assert 0 < a / b <= 1 + 1e-12
            assert b <= max(n_limit, 1.0) + 1e-9
            assert a > 0.0 and b >= 1.0  # scaling may take alpha below its prior 1
        if prev is not None and prev[4] >= 0 and not effective:
            was_occ = prev[4] == 1
            a_prev, b_prev = (prev[2], prev[3]) if was_occ else (prev[0], prev[1])
            event = (s.ranges[0] < 1.0) != was_occ
            a_new, b_new = ((cell.alpha_exit, cell.beta_exit) if was_occ
                            else (cell.alpha_entry, cell.beta_entry))
            want = (a_prev + (1.0 if event else 0.0)) / (b_prev + 1.0)
            assert abs(a_new / b_new - want) < 1e-12  # scaling to n_limit keeps lambda
    m = IMacMap(cfg)
    m.integrate_many(single_cell_scans(seq))
    ae, be, ax, bx = cell_counts(m)
    cell = ref.cells[key]
    assert (ae, be, ax, bx) == (cell.alpha_entry, cell.beta_entry, cell.alpha_exit,
                                cell.beta_exit)


def test_observation_count_not_shrunk_by_recency() -> None:
    seq = [True] * 50 + [False] * 50
    m = IMacMap(MapConfig(resolution=0.1, max_range=2.0, recency=True, n_limit=10.0, eta=0.5))
    m.integrate_many(single_cell_scans(seq))
    r, c = m.row_col(0.55, 0.05)
    assert m.layer("observations")[r, c] == 100
    assert m.state.beta_entry[r, c] <= 10.0


def test_forgetting_at_limit_only_after_limit() -> None:
    seq = [True] * 3 + [False] * 5
    cfg = MapConfig(resolution=0.1, max_range=2.0, recency=True, n_limit=100.0, eta=0.5,
                    forgetting="at_limit")
    m = IMacMap(cfg)
    m.integrate_many(single_cell_scans(seq))
    _, _, ax, bx = cell_counts(m)
    assert (ax, bx) == (2.0, 4.0)  # untouched: the free pair never reached the limit
    m2 = IMacMap(cfg.replace(forgetting="every_update"))
    m2.integrate_many(single_cell_scans(seq))
    _, _, ax2, bx2 = cell_counts(m2)
    assert ax2 < 2.0 and bx2 < 4.0  # forgot towards the prior on every free update
