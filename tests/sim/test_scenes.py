"""The hospital scenes (``imac.sim.scenes``): determinism, geometry, traffic and truth."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from imac.classes import CellClass
from imac.sim import PRESETS, get_preset, simulate, truth_for_window
from imac.sim.presets import build_world
from imac.sim.scenes import OBJECT_SIZES, SCENE_LAYOUTS, hospital
from imac.sim.world import TimedRect, World

VARIANTS = tuple(SCENE_LAYOUTS)


@functools.cache
def _world(variant: str, seed: int):
    return build_world(get_preset(variant), seed)


def _box_dist(p: np.ndarray, box: tuple[float, float, float, float]) -> np.ndarray:
    """Distance (m) from points ``p`` (N, 2) to an axis-aligned box (0 inside)."""
    dx = np.maximum.reduce([box[0] - p[:, 0], np.zeros(len(p)), p[:, 0] - box[2]])
    dy = np.maximum.reduce([box[1] - p[:, 1], np.zeros(len(p)), p[:, 1] - box[3]])
    return np.hypot(dx, dy)


def _fingerprint(world: World, robot) -> list[np.ndarray]:
    tt = np.linspace(0.0, 600.0, 301)
    out = [world.static_boxes(), world.timed_boxes(), robot.position(tt)]
    out += [t.toggles for t in world.timed]
    out += [a.trajectory.position(tt) for a in world.agents]
    return out


def test_registered_like_the_warehouse_presets():
    for v in VARIANTS:
        assert PRESETS[v].layout == v
    assert PRESETS["warehouse"].layout == "warehouse"
    with pytest.raises(ValueError, match="unknown layout"):
        build_world(get_preset("hospital").replace(layout="nowhere"), 0)


@pytest.mark.parametrize("variant", VARIANTS)
def test_deterministic_per_seed(variant):
    a = _fingerprint(*build_world(get_preset(variant), 3))
    b = _fingerprint(*build_world(get_preset(variant), 3))
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    c = _fingerprint(*build_world(get_preset(variant), 4))
    assert len(a) != len(c) or any(x.shape != y.shape or not np.array_equal(x, y)
                                   for x, y in zip(a, c, strict=True))


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("seed", [0, 1])
def test_shapes_inside_the_floor_and_the_mix_asked_for(variant, seed):
    world, _ = _world(variant, seed)
    lo, hi = -0.01, max(world.width, world.height) + 0.1
    for boxes in (world.static_boxes(), world.timed_boxes()):
        assert boxes.min() >= lo
        assert np.all(boxes[:, 2] <= world.width + 0.1)
        assert np.all(boxes[:, 3] <= world.height + 0.1) and boxes.max() <= hi
    doors = [t for t in world.doors]
    widths = {round(max(d.box[2] - d.box[0], d.box[3] - d.box[1]), 2) for d in doors
              if d.box[3] - d.box[1] > 0.1}  # the leaves in the wall (not the parked panels)
    assert min(widths) >= 0.8 - 1e-9 and max(widths) <= 1.6 + 1e-9 and len(widths) >= 3
    # some doors mostly open, some mostly shut, some toggling often
    dur = get_preset(variant).duration
    tt = np.linspace(0.0, dur, 4001)
    shut = np.array([d.present(tt).mean() for d in doors])
    n_toggles = np.array([d.toggles.size for d in doors])
    assert (shut < 0.3).any() and (shut > 0.7).any() and (n_toggles >= 20).any()
    kinds = {t.kind for t in world.slots}
    assert {"bed", "box", "pallet"} <= kinds
    for t in world.slots:  # sizes as named, placed and removed at rare times
        side = sorted((t.box[2] - t.box[0], t.box[3] - t.box[1]))
        np.testing.assert_allclose(side, sorted(OBJECT_SIZES[t.kind]), atol=1e-9)
        assert t.toggles.size <= 6
    stays = [t.present(tt).mean() for t in world.slots]
    assert min(stays) < 0.4 and max(stays) > 0.7
    speeds = [a.trajectory.velocity(tt)[a.trajectory.velocity(tt) > 0].max()
              for a in world.agents if a.kind == "person"]
    assert min(speeds) >= 0.5 - 1e-9 and max(speeds) <= 1.6 + 1e-9
    assert max(speeds) - min(speeds) > 0.3
    assert any(a.kind == "vehicle" for a in world.agents)


def _check_mover(xy: np.ndarray, t: np.ndarray, radius: float, world: World) -> None:
    """A mover never overlaps a wall, crosses a door only while it is open, never runs into a
    semi-static object that is there."""
    inside = (xy[:, 0] > 0) & (xy[:, 0] < world.width) & (xy[:, 1] > 0) & (xy[:, 1] < world.height)
    assert inside.all()
    for s in world.statics:
        assert _box_dist(xy, s.box).min() >= radius - 1e-6, s
    for d in world.timed:
        near = _box_dist(xy, d.box) < radius - 0.02
        if near.any():
            assert not d.present(t[near]).any(), (d.kind, d.box)


@pytest.mark.parametrize("variant", VARIANTS)
def test_people_walk_through_open_doors_only(variant):
    world, robot = _world(variant, 0)
    t = np.arange(0.0, get_preset(variant).duration, 0.1)
    n_rooms_entered = 0
    for a in world.agents:
        r = a.size[0] if a.kind == "person" else 0.0  # vehicles stay in the corridors
        xy = a.trajectory.position(t)
        _check_mover(xy, t, r, world)
        if a.kind == "person":
            in_door = np.zeros(t.size, bool)
            for d in world.doors:
                in_door |= _box_dist(xy, d.box) == 0
            n_rooms_entered += int(in_door.any())
    assert n_rooms_entered >= 3
    _check_mover(robot.position(t), t, 0.0, world)
    in_room = np.zeros(t.size, bool)
    for d in world.doors:
        in_room |= _box_dist(robot.position(t), d.box) == 0
    assert in_room.any()  # the robot enters some rooms


def test_vehicle_footprint_never_crosses_a_wall():
    world, _ = _world("hospital", 0)
    t = np.arange(0.0, 900.0, 0.1)
    _, rects = world.agent_shapes(t)
    for s in world.statics:
        for q in range(rects.shape[1]):
            r = rects[:, q]
            overlap = ((r[:, 0] < s.x1) & (s.x0 < r[:, 2]) & (r[:, 1] < s.y1) & (s.y0 < r[:, 3]))
            assert not overlap.any()


def test_truth_has_doors_objects_and_people_the_robot_sees():
    sim = hospital(0, n_scans=2000, laser_n_beams=181)
    assert sim.angles.size == 181 and sim.laser.max_range == 20.0
    truth = truth_for_window(sim, resolution=0.1)
    seen = truth.classes_seen
    for c in (CellClass.SEMI_STATIC_OCCUPIED, CellClass.SEMI_STATIC, CellClass.DYNAMIC,
              CellClass.STATIC_OCCUPIED):
        assert (seen == c).sum() >= 20, c
    # the same run through simulate() and a replaced SimConfig, scan for scan
    again = simulate(get_preset("hospital").replace(n_scans=2000, laser_n_beams=181), 0)
    np.testing.assert_array_equal(again.ranges, sim.ranges)


def test_simulate_to_files(tmp_path):
    from imac.sim.files import simulate_to

    logp, truthp = simulate_to("hospital_b", tmp_path, seed=1, scans=120, resolution=0.2)
    assert logp.stat().st_size > 0 and truthp.stat().st_size > 0


def test_every_timed_shape_is_a_door_or_a_named_object():
    # every timed rectangle is a door or one of the named objects (the truth's two causes)
    world, _ = _world("hospital_b", 1)
    assert all(isinstance(t, TimedRect) and (t.is_door or t.kind in OBJECT_SIZES)
               for t in world.timed)
