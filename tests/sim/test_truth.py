"""Tests of the ground truth: classes on a hand-built world, laser independence, file format."""

from __future__ import annotations

import numpy as np
import pytest

from imac.classes import CellClass
from imac.geometry import GridWindow
from imac.sim import Agent, Rect, TimedRect, Trajectory, World, simulate, truth_for_window
from imac.sim.truth import Truth, compute_truth


def _hand_world() -> World:
    walk = Trajectory.from_path([[2.05, 1.05], [2.05, 4.05]], speed=1.0)
    return World(
        6.0, 6.0,
        (Rect(0.0, 0.0, 0.5, 6.0, "wall"),),
        (Agent("person", (0.2, 0.2), walk),),
        (TimedRect((4.0, 1.0, 5.0, 2.0), "pallet", np.array([3.0]), True),
         TimedRect((4.0, 4.0, 5.0, 4.2), "door", np.array([1.0, 1.5]), True)),
    )


def _truth(world: World, res: float = 0.1) -> Truth:
    times = np.arange(0, 6.0, 0.1)
    poses = np.tile([3.0, 3.0, 0.0], (times.size, 1))
    angles = np.linspace(-np.pi, np.pi * 0.99, 360)
    win = GridWindow(0, 0, 60, 60, res)
    return compute_truth(world, times, poses, angles, 10.0, win)


def test_hand_world_classes() -> None:
    t = _truth(_hand_world())

    def cls(x: float, y: float) -> int:
        return int(t.classes[int(y / 0.1), int(x / 0.1)])

    assert cls(0.25, 3.0) == CellClass.STATIC_OCCUPIED
    assert cls(2.05, 2.5) == CellClass.DYNAMIC
    assert cls(4.5, 1.5) == CellClass.SEMI_STATIC
    assert cls(4.5, 4.1) == CellClass.SEMI_STATIC_OCCUPIED
    assert cls(3.5, 5.5) == CellClass.STATIC_FREE
    assert not (t.classes == CellClass.SENSOR_NOISE).any()
    # the pallet left at t = 3 s of 6 s: half the time, gone at the end
    assert t.occupied_fraction[15, 45] == np.float32(0.5)
    assert not t.occupied_end[15, 45]
    assert t.occupied_end[41, 45]
    # the sensor sees the near wall face, not the inside of the wall
    assert t.observable[30, 4] and not t.observable[30, 1]
    assert t.observable[30, 30] and t.observations_possible[30, 30] == 60


def test_constant_timed_rect_is_static() -> None:
    w = World(6, 6, (), (), (TimedRect((4.0, 1.0, 5.0, 2.0), "pallet", np.zeros(0), True),))
    t = _truth(w)
    assert t.classes[15, 45] == CellClass.STATIC_OCCUPIED


@pytest.mark.parametrize("occupancy", ["overlap", "centre"])
def test_truth_never_reads_the_laser(occupancy: str) -> None:
    a = simulate("tiny", 1, n_scans=400)
    b = simulate("tiny", 1, n_scans=400, laser_range_noise=0.2, laser_dropout_nan=0.3,
                 pose_noise_xy=0.3)
    b.ranges[:] = np.nan  # the measured ranges are not an input
    ta = truth_for_window(a, resolution=0.1, occupancy=occupancy)
    tb = truth_for_window(b, resolution=0.1, occupancy=occupancy)
    assert ta.occupancy == tb.occupancy == occupancy
    for name in ("classes", "occupied_fraction", "occupied_end", "observable",
                 "observations_possible", "hits_possible", "entries_seen", "exits_seen",
                 "classes_seen"):
        np.testing.assert_array_equal(getattr(ta, name), getattr(tb, name))


def test_window_alignment_and_file(tmp_path) -> None:
    s = simulate("tiny", 0, n_scans=200)
    big = truth_for_window(s, ((-10, -10), (180, 230)), resolution=0.1)
    sub = truth_for_window(s, ((5, 7), (40, 50)), resolution=0.1)
    np.testing.assert_array_equal(sub.classes, big.classes[17:57, 15:65])
    np.testing.assert_array_equal(sub.observable, big.observable[17:57, 15:65])
    path = tmp_path / "truth.npz"
    sub.save(path)
    with np.load(path, allow_pickle=False) as z:
        assert {"origin_cell", "resolution", "class", "occupied_fraction", "occupied_end",
                "observable", "observations_possible"} <= set(z.files)
    back = Truth.load(path)
    assert back.origin_cell == (5, 7) and back.resolution == 0.1
    np.testing.assert_array_equal(back.classes, sub.classes)
    np.testing.assert_array_equal(back.classes_seen, sub.classes_seen)
    np.testing.assert_array_equal(back.exits_seen, sub.exits_seen)


def test_seen_events_and_classes() -> None:
    t = _truth(_hand_world())

    def at(a: np.ndarray, x: float, y: float) -> int:
        return int(a[int(y / 0.1), int(x / 0.1)])

    # the door (y 4.0..4.2) opened at 1 s and closed at 1.5 s, in full view of the sensor
    assert at(t.exits_seen, 4.5, 4.05) == 1 and at(t.entries_seen, 4.5, 4.05) == 1
    assert at(t.classes_seen, 4.5, 4.05) == CellClass.SEMI_STATIC_OCCUPIED
    # the pallet face was seen leave once; its interior was never seen occupied
    assert at(t.exits_seen, 4.05, 1.5) == 1
    assert at(t.classes_seen, 4.05, 1.5) == CellClass.SEMI_STATIC
    assert at(t.hits_possible, 4.55, 1.5) == 0
    assert at(t.classes_seen, 4.55, 1.5) == CellClass.STATIC_FREE
    assert at(t.classes, 4.55, 1.5) == CellClass.SEMI_STATIC  # the geometric class is kept
    # static cells keep their class; no event on the free floor
    np.testing.assert_array_equal(t.classes_seen[t.classes <= 2], t.classes[t.classes <= 2])
    assert at(t.entries_seen, 3.5, 5.5) == 0
    # dynamic needs two seen entries
    dyn = t.classes == CellClass.DYNAMIC
    np.testing.assert_array_equal(
        t.classes_seen[dyn] == CellClass.DYNAMIC, t.entries_seen[dyn] >= 2)


def test_seen_classes_rules() -> None:
    from imac.sim.truth import seen_classes

    cls = np.array([1, 2, 3, 3, 4, 4, 4, 5, 5], np.uint8)
    ent = np.array([5, 5, 1, 2, 0, 0, 1, 0, 0])
    exi = np.array([5, 5, 1, 0, 0, 0, 0, 0, 1])
    hits = np.array([9, 9, 9, 9, 0, 9, 9, 9, 9])
    np.testing.assert_array_equal(seen_classes(cls, ent, exi, hits),
                                  [1, 2, 1, 3, 1, 2, 4, 2, 5])
