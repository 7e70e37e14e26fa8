"""imac: Independent Markov Chain occupancy grid maps (Saarinen et al., IROS 2012).

Every grid cell is a two-state Markov chain whose transition rates are learned online by
counting. The public contract::

    from imac import IMacMap, MapConfig, Scan
    m = IMacMap(MapConfig.paper())
    m.integrate(Scan(time=t, pose=(x, y, theta), angles=angles_rad, ranges=ranges_m))
    m.layer("static_map"); m.save("map.npz"); IMacMap.load("map.npz")

Names are imported lazily (PEP 562) so that ``imac --help`` does not pay for numpy and numba.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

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

_WHERE = {
    "CLASS_NAMES": "classes",
    "CellClass": "classes",
    "MapConfig": "config",
    "ConfigError": "errors",
    "ImacError": "errors",
    "InputError": "errors",
    "MapFileError": "errors",
    "MapSizeError": "errors",
    "LAYER_NAMES": "map",
    "CellChain": "map",
    "IMacMap": "map",
    "Scan": "scan",
}

if TYPE_CHECKING:
    from .classes import CLASS_NAMES, CellClass
    from .config import MapConfig
    from .errors import ConfigError, ImacError, InputError, MapFileError, MapSizeError
    from .map import LAYER_NAMES, CellChain, IMacMap
    from .scan import Scan


def __getattr__(name: str) -> Any:
    if name in _WHERE:
        value = getattr(importlib.import_module(f".{_WHERE[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'imac' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *__all__])
