"""``IMacMap.cell``: one cell's chain, from the same counts as the layers."""

from __future__ import annotations

import pytest

from imac import IMacMap, MapConfig, Scan


def test_cell_counts_and_rates_follow_the_observations() -> None:
    # one beam along +x: the cell at 1 m is hit in 4 scans and passed (free) in 3 others
    ranges = [1.0, 1.0, 2.0, 1.0, 2.0, 2.0, 1.0]
    m = IMacMap(MapConfig(resolution=0.1, recency=False))
    m.integrate_many([Scan(time=float(k), pose=(0.05, 0.05, 0.0), angles=[0.0], ranges=[r])
                      for k, r in enumerate(ranges)])
    ch = m.cell(1.05, 0.05)
    # states: occ occ free occ free free occ; the first only sets the state, then each
    # observation counts in the state it leaves: from occupied 3 (occ, free, free), from free
    # 3 (occ, free, occ)
    assert ch.observations == 7 and ch.last_state == 1
    assert ch.observations_occupied == 3.0
    assert ch.observations_free == 3.0
    assert ch.lambda_exit == pytest.approx((1 + 2) / (1 + 3))  # exits: occ->free twice
    assert ch.lambda_entry == pytest.approx((1 + 2) / (1 + 3))  # entries: free->occ twice
    r, c = m.row_col(1.05, 0.05)
    assert ch.class_code == int(m.layer("classes")[r, c])


@pytest.mark.parametrize("where", [(-100.0, 0.05), (100.0, 0.05), (1.05, -100.0),
                                   (1.05, 100.0)])
def test_cell_outside_the_map_is_refused(where: tuple[float, float]) -> None:
    m = IMacMap(MapConfig(resolution=0.1))
    m.integrate(Scan(time=0.0, pose=(0.05, 0.05, 0.0), angles=[0.0], ranges=[1.0]))
    with pytest.raises(IndexError, match="outside the map"):
        m.cell(*where)
