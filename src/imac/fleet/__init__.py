"""Fleet scale: the tiled build on Dask into a Zarr map store (``imac build --engine dask``).

:mod:`imac.fleet.tiles` says which scans and beams reach a tile (and why a tile built from them
equals the one-machine build there), :mod:`imac.fleet.spool` holds the scans parsed once as
packed binary chunks, :mod:`imac.fleet.engine` runs the first pass, the tile tasks (in this
process or on a Dask cluster) and commits the store (:mod:`imac.zarrstore`).
"""

from .engine import DEFAULT_TILE, DaskExecutor, SerialExecutor, TiledResult, build_tiled

__all__ = ["DEFAULT_TILE", "DaskExecutor", "SerialExecutor", "TiledResult", "build_tiled"]
