"""The online path (one scan per ``integrate`` call): the very state of the batch path and of
the reference, whenever it is read, however calls of one scan and batches are mixed."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest

from _scenes import random_scans, static_room_scans
from imac import IMacMap, MapConfig, Scan
from imac.reference import ReferenceMap
from test_kernel_reference import CONFIGS, assert_same


def revisits(n: int, t0: float = 100.0) -> list[Scan]:
    """Scans from one place whose beams change state every few scans (events, n_limit)."""
    return [Scan(time=t0 + k, pose=(0.5, 0.5, 0.0), angles=np.linspace(-3, 3, 30),
                 ranges=np.where(np.arange(30) % (2 + k % 3) == 0, 1.0, 1.7))
            for k in range(n)]


@pytest.mark.parametrize("name", ["basic", "recency_every_update", "effective_recency"])
def test_online_equals_reference_read_at_random_times(name: str) -> None:
    rng = np.random.default_rng(11)
    res = 0.1
    cfg = MapConfig(resolution=res, max_range=4.0, **CONFIGS[name])
    # random scenes (the window grows), revisits (events, recency's limit), then 150 scans
    # of a static room: more than 126 free observations of a cell pending between reads
    scans = (random_scans(rng, 12, 30, res=res) + revisits(30)
             + static_room_scans(135, res=res, n_beams=16))
    m = IMacMap(cfg)
    ref = ReferenceMap(cfg)
    reads = set(rng.choice(42, 6, replace=False).tolist())  # none in the last 135 scans
    for k, s in enumerate(scans):
        m.integrate(s)
        ref.integrate(s)
        if k in reads:
            assert_same(m, ref)  # reading the state applies what is pending
    assert m.n_scans == len(scans)
    assert_same(m, ref)


def test_online_and_batches_mixed_equal_one_batch(tmp_path: Path) -> None:
    rng = np.random.default_rng(12)
    cfg = MapConfig(resolution=0.1, max_range=4.0, recency=True, n_limit=6.0, eta=0.9,
                    effective_events=True)
    scans = random_scans(rng, 15, 30, res=0.1) + revisits(30) + static_room_scans(
        60, res=0.1, n_beams=40)
    whole = IMacMap(cfg)
    whole.integrate_many(scans)
    mixed = IMacMap(cfg)
    for s in scans[:20]:
        mixed.integrate(s)
    mixed.integrate_many(scans[20:60])  # a batch after pending one-scan calls
    for s in scans[60:]:
        mixed.integrate(s)
    mixed.save(tmp_path / "m.npz")  # saving applies what is pending
    back = IMacMap.load(tmp_path / "m.npz")
    # windows depend on how the map grew, cells do not: compare the observed boxes
    want = whole.cropped(0)
    for m in (mixed.cropped(0), back.cropped(0)):
        assert m.origin_cell == want.origin_cell and m.shape == want.shape
        for name in (*m.state.arrays(), "classes", "baseline_map"):
            np.testing.assert_array_equal(m.layer(name) if name in ("classes", "baseline_map")
                                          else m.state.arrays()[name],
                                          want.layer(name) if name in ("classes", "baseline_map")
                                          else want.state.arrays()[name], err_msg=name)


def test_state_read_through_the_property_never_shows_pending_values() -> None:
    m = IMacMap(MapConfig(resolution=0.1))
    for s in static_room_scans(40, res=0.1, n_beams=60):
        m.integrate(s)
    # inside, free cells seen free again count themselves in last_state (2..126)
    assert (m._state.last_state >= 2).any()
    assert set(np.unique(m.state.last_state).tolist()) <= {-1, 0, 1}


def test_one_scan_per_call_on_a_real_log_equals_one_batch(laser_data: Path) -> None:
    # a robot that leaves places and comes back: calls whose pending rows differ, so what an
    # earlier call deferred must be kept until it is applied
    from imac.io import open_scans

    scans = list(itertools.islice(open_scans(laser_data / "intel_corrected.log.gz"), 400))
    cfg = MapConfig(resolution=0.1)
    whole = IMacMap(cfg)
    whole.integrate_many(scans)
    online = IMacMap(cfg)
    for s in scans:
        online.integrate(s)
    want, got = whole.cropped(0), online.cropped(0)
    assert got.origin_cell == want.origin_cell and got.shape == want.shape
    for name, arr in want.state.arrays().items():
        np.testing.assert_array_equal(got.state.arrays()[name], arr, err_msg=name)

def test_windowed_layer_between_calls_sees_what_is_pending() -> None:
    cfg = MapConfig(resolution=0.1, max_range=5.0)
    m = IMacMap(cfg)
    box = (-3.5, -3.5, 3.5, 3.5)
    for k, s in enumerate(static_room_scans(60, res=0.1, n_beams=48)):
        m.integrate(s)
        if k % 7 == 6:
            windowed = m.layer("observations", window=box)
            r0, c0 = m.row_col(box[0] + 0.05, box[1] + 0.05)
            full = m.layer("observations")  # reads through the state property
            np.testing.assert_array_equal(windowed, full[r0:r0 + windowed.shape[0],
                                                          c0:c0 + windowed.shape[1]])
