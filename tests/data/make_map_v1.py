"""How tests/data/map_v1.npz was made, with the code of format version 1 (before time bins;
run from the repository root with that code: `python tests/data/make_map_v1.py`)."""
import numpy as np

from imac import IMacMap, MapConfig
from imac.sim import simulate

sim = simulate("tiny", seed=3, n_scans=300)
m = IMacMap(MapConfig(resolution=0.25))
sim.integrate_into(m)
m = m.cropped()
m.save("tests/data/map_v1.npz")
# expected layers, to check the loaded map reads as it did
np.savez_compressed("tests/data/map_v1_expected.npz",
    static_occupancy=m.layer("static_occupancy"), classes=m.layer("classes"),
    observations=m.layer("observations"))
print(m, m.n_scans)
