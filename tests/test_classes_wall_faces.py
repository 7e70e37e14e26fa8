"""Wall faces under pose noise are static occupied in ``classes`` (issue #20).

A wall face seen from a pose a few centimetres off flickers: its chain enters and leaves fast,
which Table I calls sensor noise. Where the static map's wall-line rule keeps the cell (a
flickering face on structure at least ``wall_length`` across), the ``classes`` layer calls it
static occupied: the neighbourhood decides what the single chain cannot.
"""

from __future__ import annotations

import numpy as np

from imac import IMacMap, MapConfig
from imac.classes import CellClass
from imac.evaluate import align_to_truth
from imac.sim import simulate, truth_for_window


def test_wall_faces_under_pose_noise_are_static_occupied() -> None:
    sim = simulate("tiny", 3, n_scans=3000, pose_noise_xy=0.03,
                   pose_noise_theta=float(np.deg2rad(0.3)))
    m = IMacMap(MapConfig.robust())
    sim.integrate_into(m)
    truth = truth_for_window(sim, m.window, stride=1, occupancy="overlap")
    wall = truth.classes_seen == CellClass.STATIC_OCCUPIED

    def scored(cfg: MapConfig) -> tuple[int, int, int]:
        m.config = cfg
        m._objects = None
        c = align_to_truth(m.layer("classes"), m.origin_cell, truth, np.uint8(0))
        so = c == CellClass.STATIC_OCCUPIED
        return int((so & wall).sum()), int(so.sum()), int(((c == CellClass.SENSOR_NOISE)
                                                           & wall).sum())

    robust = m.config.replace(noise_band=0.0)  # the wall-line rule alone (not the fringe's)
    hit_off, _, noise_off = scored(robust.replace(wall_length=0.0))
    hit_on, marked_on, noise_on = scored(robust)
    assert noise_off > 500  # the faces flicker: Table I and the objects call them noise
    assert noise_on < 0.1 * noise_off
    assert hit_on > 1.5 * hit_off
    assert hit_on / marked_on >= 0.98  # what it adds is wall, not floor or pallets
    # with the structure's fringe too (robust's default, imac.objects.refine_noise)
    hit_band, marked_band, noise_band = scored(MapConfig.robust())
    assert noise_band <= noise_on and hit_band >= hit_on
    # it also calls the face cells in front of the wall hit 40 % of the time or more static
    # occupied (some of them free in the truth): precision a little lower, F1 higher
    n_wall = int(wall.sum())
    assert hit_band / marked_band >= 0.9
    assert 2 * hit_band / (marked_band + n_wall) > 2 * hit_on / (marked_on + n_wall)
