"""imac: Independent Markov Chain occupancy grid maps (Saarinen et al., IROS 2012).

Every grid cell is a two-state Markov chain whose transition rates are learned online by
counting. The public contract::

    from imac import IMacMap, MapConfig, Scan
    m = IMacMap(MapConfig.paper())
    m.integrate(Scan(time=t, pose=(x, y, theta), angles=angles_rad, ranges=ranges_m))
    m.layer("static_map"); m.save("map.npz"); IMacMap.load("map.npz")
"""

from __future__ import annotations

from .classes import CLASS_NAMES, CellClass
from .config import MapConfig
from .errors import ConfigError, ImacError, InputError, MapFileError, MapSizeError
from .map import LAYER_NAMES, CellChain, IMacMap
from .scan import Scan

__all__ = [
    "CLASS_NAMES",
    "LAYER_NAMES",
    "CellChain",
    "CellClass",
    "ConfigError",
    "IMacMap",
    "ImacError",
    "InputError",
    "MapConfig",
    "MapFileError",
    "MapSizeError",
    "Scan",
]

__version__ = "0.1.0"
