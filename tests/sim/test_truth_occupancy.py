"""The truth's occupancy rules ("overlap", the default, and "centre"): exact cells per shape."""

from __future__ import annotations

import numpy as np
import pytest

from imac.classes import CellClass
from imac.geometry import GridWindow
from imac.sim import Agent, Rect, TimedRect, Trajectory, World
from imac.sim.truth import Truth, compute_truth

RES = 0.1


def _truth(world: World, occupancy: str | None) -> Truth:
    times = np.arange(0.1, 1.0, 0.1)
    poses = np.tile([2.5, 2.5, 0.0], (times.size, 1))
    angles = np.linspace(-np.pi, np.pi * 0.99, 36)
    kw = {} if occupancy is None else {"occupancy": occupancy}
    return compute_truth(world, times, poses, angles, 5.0, GridWindow(0, 0, 30, 30, RES), **kw)


def _cells(mask: np.ndarray) -> set[tuple[int, int]]:
    """``{(i, j)}`` of the true cells of a ``[j, i]`` array."""
    return {(int(i), int(j)) for j, i in zip(*np.nonzero(mask), strict=True)}


def _box(i_lo: int, i_hi: int, j_lo: int, j_hi: int) -> set[tuple[int, int]]:
    return {(i, j) for i in range(i_lo, i_hi + 1) for j in range(j_lo, j_hi + 1)}


# x faces inside cells 5 (x0 = 0.57: the centre 0.55 is outside) and 12 (x1 = 1.23: the
# centre 1.25 is outside); y faces on cell edges (0.7 / 0.1 = 6.999..., 1.5 / 0.1 = 15.000...2)
RECT = (0.57, 0.7, 1.23, 1.5)
RECT_CELLS = {"overlap": _box(5, 12, 7, 14), "centre": _box(6, 11, 7, 14)}


@pytest.mark.parametrize("occupancy", ["overlap", "centre"])
def test_static_rectangle_cells(occupancy: str) -> None:
    t = _truth(World(3.0, 3.0, (Rect(*RECT, "rack"),), (), ()), occupancy)
    assert t.occupancy == occupancy
    assert _cells(t.classes == CellClass.STATIC_OCCUPIED) == RECT_CELLS[occupancy]
    assert _cells(t.classes != CellClass.STATIC_FREE) == RECT_CELLS[occupancy]


def test_overlap_is_the_default() -> None:
    t = _truth(World(3.0, 3.0, (Rect(*RECT, "rack"),), (), ()), None)
    assert t.occupancy == "overlap"
    assert _cells(t.classes == CellClass.STATIC_OCCUPIED) == RECT_CELLS["overlap"]


@pytest.mark.parametrize("occupancy", ["overlap", "centre"])
def test_timed_rectangle_cells(occupancy: str) -> None:
    slot = TimedRect(RECT, "pallet", np.array([0.45]), True)
    door = TimedRect((2.0, 2.0, 2.3, 2.05), "door", np.array([0.45]), True)
    t = _truth(World(3.0, 3.0, (), (), (slot, door)), occupancy)
    assert _cells(t.classes == CellClass.SEMI_STATIC) == RECT_CELLS[occupancy]
    # a door 0.05 m thick with its faces on a cell edge (y0 = 2.0) and inside a cell (2.05):
    # overlap gives the cells x 20..22, y 20; its centres (y 2.05) lie on the face: the closed
    # rectangle contains them, so the centre rule gives the same row
    assert _cells(t.classes == CellClass.SEMI_STATIC_OCCUPIED) == _box(20, 22, 20, 20)


DISC = (1.52, 1.04, 0.13)
DISC_CELLS = {
    # every cell whose square comes closer than 0.13 m to (1.52, 1.04); (13, 11) is at
    # 0.134 m, outside
    "overlap": {(13, 9), (14, 9), (15, 9), (16, 9), (13, 10), (14, 10), (15, 10), (16, 10),
                (14, 11), (15, 11), (16, 11)},
    # every cell whose centre is within 0.13 m ((16, 10) at 0.1304 m is not)
    "centre": {(14, 9), (15, 9), (14, 10), (15, 10), (15, 11)},
}


@pytest.mark.parametrize("occupancy", ["overlap", "centre"])
def test_disc_cells(occupancy: str) -> None:
    cx, cy, r = DISC
    still = Trajectory(np.array([0.0]), np.array([[cx, cy]]))
    t = _truth(World(3.0, 3.0, (), (Agent("person", (r, r), still),), ()), occupancy)
    assert _cells(t.classes == CellClass.DYNAMIC) == DISC_CELLS[occupancy]


@pytest.mark.parametrize("occupancy", ["overlap", "centre"])
def test_vehicle_rectangle_cells(occupancy: str) -> None:
    # heading +y (first segment), then parked at (1.03, 1.0): a 0.6 x 0.3 m footprint with
    # its long side along y, [0.88, 1.18] x [0.7, 1.3]
    traj = Trajectory(np.array([0.0, 0.05, 10.0]), np.array([[1.03, 0.98], [1.03, 1.0],
                                                              [1.03, 1.0]]))
    t = _truth(World(3.0, 3.0, (), (Agent("vehicle", (0.6, 0.3), traj),), ()), occupancy)
    want = {"overlap": _box(8, 11, 7, 12), "centre": _box(9, 11, 7, 12)}[occupancy]
    assert _cells(t.classes == CellClass.DYNAMIC) == want
    assert _cells(t.occupied_end) == want
    np.testing.assert_array_equal(t.occupied_fraction[t.classes == CellClass.DYNAMIC], 1.0)


def test_overlap_contains_centre_and_precedence() -> None:
    # a person standing in front of a wall face: the wall wins where both occupy a cell
    wall = Rect(0.0, 0.0, 0.53, 3.0, "wall")
    still = Trajectory(np.array([0.0]), np.array([[0.7, 1.5]]))
    w = World(3.0, 3.0, (wall,), (Agent("person", (0.2, 0.2), still),), ())
    ov, ce = _truth(w, "overlap"), _truth(w, "centre")
    assert ov.classes[15, 5] == CellClass.STATIC_OCCUPIED  # x 0.5..0.6 holds the face
    assert ce.classes[15, 5] == CellClass.DYNAMIC  # centre 0.55 is outside the wall
    assert (ov.classes[ce.classes != CellClass.STATIC_FREE] != CellClass.STATIC_FREE).all()


def test_rule_in_file_and_old_files(tmp_path) -> None:
    t = _truth(World(3.0, 3.0, (Rect(*RECT, "rack"),), (), ()), "centre")
    path = tmp_path / "t.npz"
    t.save(path)
    assert Truth.load(path).occupancy == "centre"
    with np.load(path, allow_pickle=False) as z:
        old = {k: z[k] for k in z.files if k != "occupancy"}
    np.savez_compressed(tmp_path / "old.npz", **old)
    assert Truth.load(tmp_path / "old.npz").occupancy == "centre"  # written before the rule
    t2 = _truth(World(3.0, 3.0, (Rect(*RECT, "rack"),), (), ()), "overlap")
    t2.save(path)
    back = Truth.load(path)
    assert back.occupancy == "overlap"
    np.testing.assert_array_equal(back.classes, t2.classes)


def test_unknown_rule() -> None:
    with pytest.raises(ValueError, match="occupancy"):
        _truth(World(3.0, 3.0, (), (), ()), "corner")
