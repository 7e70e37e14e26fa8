"""Tests of the simulated world, laser and presets: determinism, geometry, packing, CARMEN."""

from __future__ import annotations

import gzip
import math

import numpy as np
import pytest

from imac.sim import LaserSpec, Rect, TimedRect, Trajectory, World, cast_scans, simulate
from imac.sim.carmen_writer import write_carmen
from imac.sim.laser import compose


def _box_world() -> World:
    return World(10.0, 10.0, (Rect(0, 0, 10, 0.2), Rect(0, 9.8, 10, 10), Rect(0, 0, 0.2, 10),
                              Rect(9.8, 0, 10, 10)))


def test_ray_cast_against_walls() -> None:
    w = _box_world()
    a = np.array([-math.pi / 2, -math.pi / 4, 0.0, math.pi / 4, math.pi / 2])
    r = cast_scans(w, np.array([[5.0, 5.0, 0.0]]), np.array([0.0]), a, 15.0)[0]
    np.testing.assert_allclose(r[[0, 2, 4]], 4.8, rtol=1e-6)
    np.testing.assert_allclose(r[[1, 3]], 4.8 * math.sqrt(2), rtol=1e-6)
    # turned by 90 degrees, from another spot
    r = cast_scans(w, np.array([[2.0, 3.0, math.pi / 2]]), np.array([0.0]), a, 15.0)[0]
    np.testing.assert_allclose(r[[0, 2, 4]], [7.8, 6.8, 1.8], rtol=1e-6)


def test_ray_cast_disc_and_max_range() -> None:
    from imac.sim.world import Agent

    traj = Trajectory(np.array([0.0]), np.array([[3.0, 0.0]]))
    w = World(10, 10, (), (Agent("person", (0.5, 0.5), traj),))
    a = np.array([0.0, math.pi])
    r = cast_scans(w, np.array([[0.0, 0.0, 0.0]]), np.array([0.0]), a, 15.0)[0]
    assert r[0] == pytest.approx(2.5)
    assert math.isinf(r[1])
    r = cast_scans(w, np.array([[0.0, 0.0, 0.0]]), np.array([0.0]), a, 2.0)[0]
    assert math.isinf(r[0])


def test_timed_rect_presence() -> None:
    d = TimedRect((0, 0, 1, 1), "door", np.array([10.0, 12.0]), True)
    assert d.present([0.0, 10.5, 12.5]).tolist() == [True, False, True]


def test_trajectory_pause_and_heading() -> None:
    tr = Trajectory.from_path([[0, 0], [2, 0], [2, 2]], speed=1.0, pauses=[0, 3, 0])
    assert tr.position([1.0])[0].tolist() == [1.0, 0.0]
    assert tr.position([4.0])[0].tolist() == [2.0, 0.0]  # pausing
    assert tr.heading([3.5])[0] == pytest.approx(0.0)
    assert tr.heading([5.5])[0] == pytest.approx(math.pi / 2)


def test_compose_offset() -> None:
    p = compose(np.array([[1.0, 2.0, math.pi / 2]]), (0.5, 0.0, 0.0))
    assert p[0] == pytest.approx([1.0, 2.5, math.pi / 2])


def test_determinism() -> None:
    a = simulate("tiny", 3, n_scans=300)
    b = simulate("tiny", 3, n_scans=300)
    c = simulate("tiny", 4, n_scans=300)
    np.testing.assert_array_equal(a.ranges, b.ranges)
    np.testing.assert_array_equal(a.poses, b.poses)
    assert not np.array_equal(a.ranges, c.ranges)


def test_noise_dropouts_and_packing() -> None:
    s = simulate("tiny", 0, n_scans=200, laser_dropout_nan=0.05, pose_noise_xy=0.05)
    lz = s.laser
    assert np.isnan(s.ranges).mean() == pytest.approx(0.05, abs=0.01)
    fin = s.ranges[np.isfinite(s.ranges)]
    assert fin.max() <= lz.max_range and fin.min() >= lz.range_min
    assert not np.allclose(s.poses, s.true_poses)
    poses, offsets, angles, ranges, rmin, rmax = s.packed()
    assert poses.shape == (200, 3) and offsets[-1] == ranges.size == angles.size
    assert rmin.shape == rmax.shape == (200,)
    scans = list(s.scans())
    assert len(scans) == 200 and scans[5].n_beams == lz.n_beams


def test_laser_spec_angles() -> None:
    lz = LaserSpec(n_beams=541, fov=math.radians(270))
    a = lz.angles()
    assert a[0] == pytest.approx(-3 * math.pi / 4) and a[-1] == pytest.approx(3 * math.pi / 4)


def test_carmen_writer(tmp_path) -> None:
    s = simulate("tiny", 0, n_scans=20)
    path = tmp_path / "log.clf.gz"
    assert write_carmen(path, s) == 20
    with gzip.open(path, "rt") as f:
        lines = [ln for ln in f if ln.startswith("ROBOTLASER1")]
    assert len(lines) == 20
    tok = lines[3].split()
    n = int(tok[8])
    assert n == s.laser.n_beams
    assert float(tok[2]) == pytest.approx(s.angles[0], abs=1e-8)
    assert float(tok[4]) == pytest.approx(s.angles[1] - s.angles[0], abs=1e-8)
    r = np.array([float(v) for v in tok[9:9 + n]])
    np.testing.assert_allclose(r, s.ranges[3], atol=6e-4)
    m = int(tok[9 + n])
    rest = tok[10 + n + m:]
    np.testing.assert_allclose([float(v) for v in rest[:6]],
                               [*s.poses[3], *s.robot_poses[3]], atol=2e-6)
    assert len(rest) == 14  # 6 poses, tv rv, 3 safety/axis, ts host lts


def test_carmen_roundtrip_with_reader(tmp_path) -> None:
    carmen = pytest.importorskip("imac.io.carmen")
    s = simulate("tiny", 0, n_scans=10)
    path = tmp_path / "log.clf"
    write_carmen(path, s)
    reader = getattr(carmen, "CarmenReader", None)
    if reader is None:
        pytest.skip("imac.io.carmen has no CarmenReader")
    scans = list(reader(path))
    assert len(scans) == 10
    np.testing.assert_allclose(scans[2].pose, s.poses[2], atol=1e-5)
