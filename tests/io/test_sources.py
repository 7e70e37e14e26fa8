"""Format detection, open_scans / open_many, and the packed batch path."""

from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from imac import IMacMap, InputError, MapConfig, Scan
from imac.io import (
    CarmenReader,
    ChainedSource,
    RosbagReader,
    ScanSource,
    detect_format,
    iter_batches,
    open_many,
    open_scans,
    pack_scans,
)


def _log(path: Path, n: int, t0: float = 0.0) -> Path:
    lines = [f"FLASER 3 {1 + k % 3}.5 2.25 {k % 5 + 1}.75 {k * 0.1} 0 0 0 0 0 {t0 + k} h {t0 + k}"
             for k in range(n)]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_detect_format(tmp_path: Path) -> None:
    for name in ("a.log", "a.clf", "a.log.gz", "a.clf.gz", "a.gz"):
        (tmp_path / name).write_text("")
        assert detect_format(tmp_path / name) == "carmen"
    for name in ("a.bag", "a.mcap", "a.db3"):
        (tmp_path / name).write_text("")
        assert detect_format(tmp_path / name) == "rosbag"
    bag = tmp_path / "ros2"
    bag.mkdir()
    (bag / "metadata.yaml").write_text("")
    assert detect_format(bag) == "rosbag"
    (tmp_path / "plain").mkdir()
    with pytest.raises(InputError, match="not a ROS2 bag"):
        detect_format(tmp_path / "plain")
    (tmp_path / "a.csv").write_text("")
    with pytest.raises(InputError, match="format="):
        detect_format(tmp_path / "a.csv")
    with pytest.raises(InputError, match="no such"):
        detect_format(tmp_path / "nope.log")


def test_open_scans_dispatch_and_options(tmp_path: Path) -> None:
    p = _log(tmp_path / "x.log", 4)
    src = open_scans(p)
    assert isinstance(src, CarmenReader) and isinstance(src, ScanSource)
    forced = _log(tmp_path / "x.data", 4)
    assert len(list(open_scans(forced, format="carmen"))) == 4
    with pytest.raises(InputError, match="unknown CARMEN reader option"):
        open_scans(p, topic="/scan")
    with pytest.raises(InputError, match="unknown format"):
        open_scans(p, format="csv")
    assert len(list(open_scans(p, nohit_range=math.inf, fov=1.0, start=-0.5))) == 4


def test_open_many_chains_in_order(tmp_path: Path) -> None:
    a, b = _log(tmp_path / "a.log", 5), _log(tmp_path / "b.log", 3, t0=100.0)
    src = open_many([a, b], nohit_range=math.inf)
    assert isinstance(src, ChainedSource)
    times = [s.time for s in src]
    assert times == [0, 1, 2, 3, 4, 100, 101, 102]
    assert src.stats.scans == 8 and src.stats.last_time == 102.0
    batches = list(src.batches(max_beams=6))
    assert [b.n_scans for b in batches] == [2, 2, 1, 2, 1]  # never spans two files
    np.testing.assert_array_equal(np.concatenate([b.times for b in batches]), times)
    with pytest.raises(InputError, match="no input"):
        open_many([])


def test_open_scans_rosbag(ros2: SimpleNamespace, tmp_path: Path) -> None:
    gt = ros2.write(tmp_path / "bag")
    src = open_scans(gt.path)
    assert isinstance(src, RosbagReader)
    with pytest.raises(InputError, match="unknown rosbag reader option"):
        open_scans(gt.path, nohit_range=3.0)
    both = open_many([gt.path, gt.path])
    assert len(list(both)) == 100 and both.stats.skipped["no pose"] == 2


def test_batches_generic_and_round_trip() -> None:
    rng = np.random.default_rng(3)
    scans = [Scan(time=float(k), pose=(k * 0.1, 0.0, 0.2), angles=np.linspace(-1, 1, 7),
                  ranges=rng.uniform(0.5, 3, 7), range_min=0.1, range_max=4.0)
             for k in range(10)]
    batches = list(iter_batches(scans, max_beams=20))
    assert [b.n_scans for b in batches] == [3, 3, 3, 1]
    back = [s for b in batches for s in b.scans()]
    for s, t in zip(scans, back, strict=True):
        assert s.pose == t.pose and s.time == t.time and s.range_max == t.range_max
        np.testing.assert_array_equal(s.ranges, t.ranges)
    packed = pack_scans(scans)
    assert packed.offsets[-1] == 70 and packed.poses.shape == (10, 3)
    assert pack_scans([]).n_scans == 0


@pytest.mark.data
def test_batches_build_the_same_map(laser_data: Path) -> None:
    cfg = MapConfig(resolution=0.2)
    src = open_scans(laser_data / "intel_corrected.log.gz")
    with pytest.warns(UserWarning):
        by_scan = IMacMap(cfg)
        by_scan.integrate_many(src)
    by_batch = IMacMap(cfg)
    with pytest.warns(UserWarning):
        for b in iter_batches(src):
            by_batch.integrate_arrays(*b.arrays())
    assert by_scan.n_scans == by_batch.n_scans == 910
    assert by_scan.window == by_batch.window
    for name in ("alpha_entry", "beta_entry", "alpha_exit", "beta_exit", "observations"):
        np.testing.assert_array_equal(by_scan.layer(name), by_batch.layer(name))
