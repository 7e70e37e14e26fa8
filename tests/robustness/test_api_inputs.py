"""Python API inputs that must be refused with a clear ValueError, never crash the kernel or
give a silently wrong map (found by an independent audit of the contract)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from imac import IMacMap, MapConfig, Scan


@pytest.mark.parametrize("rmax", [-1.0, -0.5, -math.inf])
def test_negative_range_max_is_refused(rmax: float) -> None:
    with pytest.raises(ValueError, match=r"range_max .* is negative"):
        Scan(time=0, pose=(0.05, 0.05, 0.0), angles=[0.0], ranges=[math.inf], range_max=rmax)


def test_zero_range_max_is_a_zero_length_no_hit() -> None:
    m = IMacMap(MapConfig(resolution=0.1))
    m.integrate(Scan(time=0, pose=(0.05, 0.05, 0.0), angles=[0.0], ranges=[1.0],
                     range_max=0.0))
    assert int(m.layer("observations").sum()) == 1  # the sensor's cell, observed free


@pytest.mark.parametrize("bad", [dict(time=None), dict(range_max=None), dict(range_min="x")])
def test_non_numbers_are_a_value_error(bad: dict) -> None:
    kw = dict(time=0.0, pose=(0.0, 0.0, 0.0), angles=[0.0], ranges=[1.0]) | bad
    with pytest.raises(ValueError):
        Scan(**kw)


def _batch(**changes: object) -> dict:
    b = dict(poses=np.array([[0.05, 0.05, 0.0], [0.1, 0.0, 0.3]]), offsets=np.array([0, 2, 3]),
             angles=np.array([0.0, 1.0, -1.0]), ranges=np.array([1.0, 2.0, 0.5]),
             range_min=np.zeros(2), range_max=np.full(2, np.inf))
    b.update(changes)
    return b


@pytest.mark.parametrize("changes, message", [
    (dict(offsets=np.array([0, 5, 3])), "offsets"),
    (dict(offsets=np.array([0, 2, 7])), "offsets"),
    (dict(offsets=np.array([1, 2, 3])), "offsets"),
    (dict(offsets=np.array([0, 3])), "offsets"),
    (dict(angles=np.array([0.0, np.nan, 1.0])), "scan 0: beam angles"),
    (dict(angles=np.array([0.0, 1.0, np.inf])), "scan 1: beam angles"),
    (dict(range_max=np.array([np.inf, np.nan])), "scan 1"),
    (dict(range_max=np.array([-1.0, np.inf])), "scan 0"),
    (dict(range_min=np.array([np.nan, 0.0])), "scan 0"),
    (dict(ranges=np.array([1.0, 2.0])), "angles but"),
])
def test_integrate_arrays_refuses_inconsistent_batches(changes: dict, message: str) -> None:
    m = IMacMap(MapConfig(resolution=0.1))
    with pytest.raises(ValueError, match=message):
        m.integrate_arrays(**_batch(**changes))
    assert m.n_scans == 0
    m.integrate_arrays(**_batch())  # the map is still usable
    assert m.n_scans == 2


def test_tiny_n_limit_map_saves_and_loads(tmp_path: Path) -> None:
    # with n_limit 1 a cell held at the limit halves its alpha on every update (SPEC 4): in
    # float32 it reaches 0 after ~150 observations; the file must still load
    m = IMacMap(MapConfig(resolution=0.1, n_limit=1.0))
    for t in range(200):
        m.integrate(Scan(time=t, pose=(0.05, 0.05, 0.0), angles=[0.0], ranges=[1.0]))
    assert float(m.state.alpha_entry.min()) == 0.0
    m.save(tmp_path / "f3.npz")
    back = IMacMap.load(tmp_path / "f3.npz")
    np.testing.assert_array_equal(back.layer("alpha_entry"), m.layer("alpha_entry"))
    assert np.isfinite(back.layer("stationary_occupied")[back.layer("observations") > 0]).all()
