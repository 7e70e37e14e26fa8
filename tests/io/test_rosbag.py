"""ROS bag reader: the real ROS1 bag, synthetic ROS2 bags (MCAP, sqlite3), pose sources."""

from __future__ import annotations

import math
import warnings
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from imac import IMacMap, InputError, MapConfig, Scan
from imac.io import RosbagReader, iter_batches, open_scans

BAG = "leg_tracker_stationary_people.bag"


def _maps_equal(a: IMacMap, b: IMacMap) -> None:
    assert a.window == b.window
    for name in ("alpha_entry", "beta_entry", "alpha_exit", "beta_exit", "observations",
                 "last_state"):
        np.testing.assert_array_equal(a.layer(name), b.layer(name), err_msg=name)


@pytest.mark.data
def test_real_bag_matches_npz(laser_data: Path) -> None:
    src = open_scans(laser_data / BAG, pose=(0.0, 0.0, 0.0))
    assert isinstance(src, RosbagReader) and src.mode == "fixed" and src.topic == "/scan"
    scans = list(src)
    assert len(scans) == 1265 and {s.n_beams for s in scans} == {512}
    ref = np.load(laser_data / BAG.replace(".bag", ".scans.npz"))
    ranges = np.stack([s.ranges for s in scans])
    np.testing.assert_array_equal(ranges, ref["ranges"].astype(np.float64))  # NaN included
    assert np.isnan(ranges).any() and np.isposinf(ranges).any()
    np.testing.assert_array_equal([s.time for s in scans], ref["stamps"])
    assert scans[0].time == pytest.approx(1403201183.699, abs=1e-3)
    assert scans[-1].time == pytest.approx(1403201309.688, abs=1e-3)
    s0 = scans[0]
    assert s0.pose == (0.0, 0.0, 0.0)
    assert s0.angles[0] == pytest.approx(float(ref["angle_min"]))
    np.testing.assert_allclose(np.diff(s0.angles), float(ref["angle_increment"]), rtol=1e-12)
    assert s0.range_min == pytest.approx(0.02) and s0.range_max == pytest.approx(5.6)
    assert src.stats.scans == 1265 and src.stats.complete


@pytest.mark.data
def test_real_bag_needs_a_pose(laser_data: Path) -> None:
    with pytest.raises(InputError, match=r"--pose X,Y,THETA"):
        open_scans(laser_data / BAG)


@pytest.mark.data
def test_real_bag_fixed_pose_with_offset(laser_data: Path) -> None:
    src = open_scans(laser_data / BAG, pose=(1.0, 2.0, math.pi / 2), laser_offset=(0.5, 0, 0))
    s = next(iter(src))
    assert s.pose == pytest.approx((1.0, 2.5, math.pi / 2))


def test_not_a_bag(tmp_path: Path) -> None:
    fake = tmp_path / "fake.bag"
    fake.write_bytes(b"this is not a bag\n" * 10)
    with pytest.raises(InputError, match=r"fake\.bag"):
        open_scans(fake, pose=(0, 0, 0))
    with pytest.raises(InputError, match="no such"):
        open_scans(tmp_path / "missing.bag")


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_tf_poses_and_map(ros2: SimpleNamespace, tmp_path: Path, storage: str) -> None:
    gt = ros2.write(tmp_path / "bag", storage=storage)
    src = open_scans(gt.path)
    assert src.mode == "tf"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        scans = list(src)
    assert len(scans) == len(gt.poses) == 50
    assert src.stats.skipped["no pose"] == gt.n_without_pose == 1
    assert src.used_fixed_frame == "map"
    np.testing.assert_allclose([s.pose for s in scans], gt.poses, atol=1e-9, rtol=0)
    np.testing.assert_array_equal([s.time for s in scans], gt.stamps)
    for s, r in zip(scans, gt.ranges, strict=True):
        np.testing.assert_array_equal(s.ranges, r.astype(np.float64))
        np.testing.assert_allclose(s.angles, -1.0 + np.arange(r.size) * gt.angle_increment,
                                   rtol=0, atol=1e-7)
        assert s.range_min == pytest.approx(0.05) and s.range_max == 10.0
    # a map built from the bag equals one built from the same scans given directly
    direct = [Scan(time=t, pose=p, angles=s.angles, ranges=r, range_min=s.range_min,
                   range_max=s.range_max)
              for t, p, r, s in zip(gt.stamps, gt.poses, gt.ranges, scans, strict=True)]
    cfg = MapConfig(resolution=0.1)
    from_bag, from_batches, reference = IMacMap(cfg), IMacMap(cfg), IMacMap(cfg)
    from_bag.integrate_many(open_scans(gt.path))
    for b in iter_batches(open_scans(gt.path)):
        from_batches.integrate_arrays(*b.arrays())
    reference.integrate_many(direct)
    _maps_equal(from_bag, reference)
    _maps_equal(from_batches, reference)
    assert from_bag.n_scans == 50


def test_bare_mcap_and_fixed_frame_odom(ros2: SimpleNamespace, tmp_path: Path) -> None:
    gt = ros2.write(tmp_path / "bag")
    bare = next(gt.path.glob("*.mcap"))
    src = open_scans(bare, fixed_frame="odom")
    scans = list(src)
    t = [(s.time * 1e9 - 1_700_000_000e9) * 1e-9 for s in scans]
    want = [ros2.compose2d(ros2.odom_base(tt), ros2.BASE_LASER) for tt in t]
    np.testing.assert_allclose([s.pose for s in scans], want, atol=1e-6)


def test_tf_tolerance_keeps_the_late_scan(ros2: SimpleNamespace, tmp_path: Path) -> None:
    gt = ros2.write(tmp_path / "bag")
    assert len(list(open_scans(gt.path, tf_tolerance=1.0))) == 51
    with pytest.raises(InputError, match="no pose"):
        list(open_scans(gt.path, strict=True))


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_odometry_topic(ros2: SimpleNamespace, tmp_path: Path, storage: str) -> None:
    gt = ros2.write(tmp_path / "bag", storage=storage, pose_source="odom")
    auto = open_scans(gt.path)
    assert auto.mode == "odom" and auto.odom_topic == "/odom"
    scans = list(auto)
    np.testing.assert_allclose([s.pose for s in scans], gt.poses, atol=1e-9, rtol=0)
    explicit = list(open_scans(gt.path, odom_topic="/odom"))
    np.testing.assert_array_equal([s.pose for s in explicit], [s.pose for s in scans])
    # a user offset replaces /tf_static
    shifted = list(open_scans(gt.path, odom_topic="/odom", laser_offset=(0.0, 0.0, 0.0)))
    t = [s.time - 1_700_000_000 for s in shifted]
    np.testing.assert_allclose([s.pose for s in shifted], [ros2.odom_base(v) for v in t],
                               atol=1e-6)


def test_topic_choice(ros2: SimpleNamespace, tmp_path: Path) -> None:
    gt = ros2.write(tmp_path / "bag", extra_scan_topic=True)
    with pytest.raises(InputError, match=r"several LaserScan topics.*/scan2"):
        open_scans(gt.path)
    assert len(list(open_scans(gt.path, topic="/scan2"))) == 50
    with pytest.raises(InputError, match="not a LaserScan topic"):
        open_scans(gt.path, topic="/tf")


def test_negative_increment(ros2: SimpleNamespace, tmp_path: Path) -> None:
    gt = ros2.write(tmp_path / "bag", angle_increment=-0.05)
    s = next(iter(open_scans(gt.path)))
    assert s.angles[0] == -1.0
    np.testing.assert_allclose(np.diff(s.angles), -0.05, atol=1e-7)



def test_cli_reader_options(ros2: SimpleNamespace, tmp_path: Path) -> None:
    """--tf-tolerance, --stamp and --laser-offset reach the bag reader from `imac build`."""
    from imac.cli import main

    gt = ros2.write(tmp_path / "bag")
    out = tmp_path / "m.npz"
    assert main(["build", str(gt.path), "-o", str(out), "-q", "--tf-tolerance", "1.0"]) == 0
    assert IMacMap.load(out).n_scans == 51
    assert main(["build", str(gt.path), "-o", str(out), "-q"]) == 0
    assert IMacMap.load(out).n_scans == 50  # the late scan has no pose without tolerance
    assert main(["build", str(gt.path), "-o", str(out), "-q", "--stamp", "receive"]) == 0
    assert IMacMap.load(out).n_scans >= 50
    # a fixed robot pose composed with the laser's mounting = the laser's pose
    a, b = tmp_path / "a.npz", tmp_path / "b.npz"
    assert main(["build", str(gt.path), "-o", str(a), "-q", "--pose", "1,2,0.5",
                 "--laser-offset", "0.2,0,0"]) == 0
    x, y = 1 + 0.2 * math.cos(0.5), 2 + 0.2 * math.sin(0.5)
    assert main(["build", str(gt.path), "-o", str(b), "-q", "--pose", f"{x!r},{y!r},0.5"]) == 0
    _maps_equal(IMacMap.load(a), IMacMap.load(b))
    assert main(["build", str(gt.path), "-o", str(out), "-q", "--stamp", "bogus"]) == 2
    assert main(["build", str(gt.path), "-o", str(out), "-q", "--laser-offset", "1,2"]) == 2
