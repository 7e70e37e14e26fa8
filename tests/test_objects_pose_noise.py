"""Classes under pose noise (issue #20): the structure's fringe (``noise_band``) in
:func:`imac.objects.group_objects` and :func:`imac.objects.refine_noise`, and the ``classes``
layer of a simulated run with 3 cm / 0.3 deg of pose noise per scan."""

from __future__ import annotations

import numpy as np

from imac import CellClass, IMacMap, MapConfig
from imac.evaluate import align_to_truth
from imac.objects import (
    ObjectClass,
    ObjectParams,
    Objects,
    group_objects,
    refine_noise,
    structure_fringe,
)
from imac.sim import simulate, truth_for_window

H, W = 60, 80
RES = 0.05


def _wall_and_person() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A wall (rows 10..12) whose hits land on the floor row in front of it (row 13) in every
    scan whose pose is off (a 2 m line of cells entered and left the next scan), and a person
    walking along the wall 0.2 m in front of it (row 17, two cells a scan) at the same time."""
    cells: list[int] = []
    scans: list[int] = []
    for s in range(100, 140, 2):
        for c in range(0, 40):
            cells += [13 * W + c, 13 * W + c]
            scans += [s, s + 1]
    for k in range(20):
        c = 2 * k
        cells += [17 * W + c, 17 * W + c]
        scans += [100 + 2 * k, 101 + 2 * k]
    structure = np.zeros((H, W), bool)
    structure[10:13, :] = True
    return np.asarray(cells), np.asarray(scans), structure


def test_the_fringe_of_a_wall_does_not_swallow_a_person_walking_beside_it() -> None:
    cells, scans, structure = _wall_and_person()
    floor = ~structure
    path = np.zeros((H, W), bool)
    path[17, 0:40:2] = True
    before = group_objects(cells, scans, (H, W), RES, floor=floor, structure=structure)
    # without the band the wall's noise and the person are one group that changed a 2 m
    # burst in one scan and did not travel: a pallet put down, the person is not crossed
    assert not before.crossed[path].any()
    after = group_objects(cells, scans, (H, W), RES, ObjectParams(noise_band=0.15),
                          floor=floor, structure=structure)
    assert after.crossed[path].all()
    assert not after.crossed[13, :].any()  # the fringe itself is never crossed


def test_structure_fringe_is_the_band_around_structure() -> None:
    st = np.zeros((20, 20), bool)
    st[10, 5:15] = True
    f = structure_fringe(st, 0.05, 0.15)
    assert not (f & st).any()
    assert f[7:10, 5:15].all() and f[11:14, 5:15].all()
    assert not f[6, :].any() and not f[14, :].any()
    # at least one cell whatever the resolution
    assert structure_fringe(st, 0.1, 0.05)[9, 8] and not structure_fringe(st, 0.1, 0.05)[8, 8]


def test_refine_noise_decides_the_wall_and_its_fringe() -> None:
    st = np.zeros((10, 10), bool)
    st[5, :] = True
    fringe = structure_fringe(st, 0.05, 0.05)
    cls = np.full((10, 10), CellClass.DYNAMIC, np.uint8)
    occ = np.full((10, 10), 0.1)
    occ[4, 0] = 0.5  # a face cell hit half of the time
    empty = np.zeros((10, 10), bool)
    oclass = np.zeros((10, 10), np.uint8)
    oclass[6, 9] = ObjectClass.PALLET
    crossed = empty.copy()
    crossed[4, 9] = True
    objs = Objects(np.zeros((10, 10), np.int32), oclass, crossed, [])
    out = refine_noise(cls, objs, st, fringe, occ, 0.4)
    assert np.all(out[5, :] == CellClass.STATIC_OCCUPIED)
    assert out[4, 0] == CellClass.STATIC_OCCUPIED
    assert np.all(out[4, 1:9] == CellClass.STATIC_FREE)
    assert np.all(out[6, :9] == CellClass.STATIC_FREE)
    assert out[6, 9] == CellClass.DYNAMIC and out[4, 9] == CellClass.DYNAMIC  # objects keep it
    assert np.all(out[0:3, :] == CellClass.DYNAMIC)  # beyond the band: untouched
    line = empty.copy()
    line[5, :5] = True  # only part of the structure on a long line
    out = refine_noise(cls, objs, st, fringe, occ, 0.4, line)
    assert np.all(out[5, :5] == CellClass.STATIC_OCCUPIED)
    assert np.all(out[5, 5:] == CellClass.DYNAMIC)


def test_wall_fringe_under_pose_noise_is_not_dynamic() -> None:
    sim = simulate("tiny", 3, n_scans=3000, pose_noise_xy=0.03,
                   pose_noise_theta=float(np.deg2rad(0.3)))
    m = IMacMap(MapConfig.robust(noise_band=0.0))
    sim.integrate_into(m)
    truth = truth_for_window(sim, m.window, stride=1, occupancy="overlap")
    wall = truth.classes_seen == CellClass.STATIC_OCCUPIED
    sm = m.layer("static_map") == 100
    near = align_to_truth(structure_fringe(sm, m.resolution, 0.15), m.origin_cell, truth, False)
    fringe_free = near & (truth.classes_seen == CellClass.STATIC_FREE)

    def scored(band: float) -> tuple[int, int, int]:
        m.config = m.config.replace(noise_band=band)
        m._objects = None
        c = align_to_truth(m.layer("classes"), m.origin_cell, truth, np.uint8(0))
        return (int((fringe_free & (c == CellClass.DYNAMIC)).sum()),
                int((fringe_free & (c == CellClass.STATIC_FREE)).sum()),
                int((wall & (c == CellClass.STATIC_OCCUPIED)).sum()))

    dyn_off, free_off, wall_off = scored(0.0)
    dyn_on, free_on, wall_on = scored(0.15)
    assert dyn_off > 200  # the wall's noise on the floor in front of it is called dynamic
    assert dyn_on < 0.2 * dyn_off
    assert free_on > free_off + 0.8 * (dyn_off - dyn_on)
    assert wall_on >= wall_off
    assert MapConfig.robust().noise_band == 0.15 and MapConfig().noise_band == 0.0


def test_a_person_whose_hits_reach_into_the_fringe_is_crossed_there() -> None:
    # findings F1: a passer-by close to a wall with exact poses. The wall in rows 10..12,
    # its fringe rows 13..15 (0.15 m); a person's arc of hits spans rows 15..18 and moves two
    # columns a scan; a line of the wall's noise in row 13 at the same scans
    cells: list[int] = []
    scans: list[int] = []
    for k in range(20):
        s = 100 + k
        for r in range(15, 19):
            cells += [r * W + 2 * k, r * W + 2 * k + 1]
            scans += [s, s]
            cells += [r * W + 2 * k, r * W + 2 * k + 1]
            scans += [s + 1, s + 1]
        for c in range(0, 40):
            cells.append(13 * W + c)
            scans.append(s)
    structure = np.zeros((H, W), bool)
    structure[10:13, :] = True
    objs = group_objects(np.asarray(cells), np.asarray(scans), (H, W), RES,
                         ObjectParams(noise_band=0.15), floor=~structure, structure=structure)
    assert objs.crossed[16:19, 0:40].all()
    assert objs.crossed[15, 0:40].all()  # in the fringe, beside the person's other hits
    assert not objs.crossed[13, :].any()  # the wall's noise is not


def test_replacing_the_config_regroups_the_objects() -> None:
    # findings F4: the cached objects follow the map's noise_band
    sim = simulate("tiny", 1, n_scans=1500, pose_noise_xy=0.03,
                   pose_noise_theta=float(np.deg2rad(0.3)))
    m = IMacMap(MapConfig.robust())
    sim.integrate_into(m)
    with_band = m.layer("classes").copy()
    m.config = m.config.replace(noise_band=0.0)
    without = m.layer("classes").copy()
    fresh = IMacMap(MapConfig.robust(noise_band=0.0))
    sim.integrate_into(fresh)
    assert np.array_equal(without, fresh.layer("classes"))
    assert not np.array_equal(with_band, without)
