"""The Zarr map store: the map as chunked arrays on disk, one chunk per tile of the lattice.

A store ``MAP.zarr`` (a Zarr v3 group, JSON metadata, no pickle) holds the seven cell arrays
of :class:`imac.state.CellState` (``alpha_entry, beta_entry, alpha_exit, beta_exit``,
``last_state``, ``observations``, ``log_odds``), each shaped ``(rows, cols)`` over a window of
the world-anchored lattice whose origin and size are whole tiles, chunked ``(tile, tile)``
(zstd-compressed by Zarr's default codec). A chunk never written holds the never-observed
state (the arrays' fill values: counters 1, ``last_state`` -1, the rest 0), so a sparse map
costs only the tiles it observed. Group attributes:

=================  ==========================================================================
``imac_format``    :data:`STORE_FORMAT_VERSION`
``origin_cell``    ``[i0, j0]``: lattice cell of array ``[0, 0]`` (multiples of ``tile``)
``resolution``     cell size (m)
``tile``           tile side (cells) = chunk side
``n_scans``        scans integrated
``last_time``      timestamp (s) of the last scan integrated (``null`` if unknown)
``observed_box``   inclusive lattice box ``[imin, imax, jmin, jmax]`` of observed cells, or null
``config``         the :class:`imac.config.MapConfig` as JSON text
``count_dtype``    dtype of the counters
=================  ==========================================================================

An optional array ``events`` (int32 ``[E, 3]``: lattice ``i, j`` and scan of each change of a
cell, the map's event record, :meth:`imac.map.IMacMap.events`) is written when the map has
one (a one-machine build or export); the tiled engine records no events, and an ``--update``
leaves a store without a record (its objects then need a one-machine build).

Writes are atomic at the level of the store: everything is written into a temporary folder
beside the target (tile by tile, possibly by many processes, each chunk by one) and renamed
over it when complete (:func:`commit_store`). xarray and dask read the arrays lazily as they
are (``dask.array.from_zarr("MAP.zarr", component="observations")``).
"""

from __future__ import annotations

import math
import os
import shutil
import socket
from collections.abc import Iterator
from dataclasses import fields
from pathlib import Path
from typing import Any

from .config import MapConfig
from .errors import MapFileError, MapSizeError
from .geometry import GridWindow, window_for_cells
from .mapfile import _config_of_file, fsync_dir
from .state import CellState

__all__ = ["STORE_FORMAT_VERSION", "ZarrStore", "commit_store", "create_store", "is_store",
           "save_store", "temp_store_path", "tile_window", "union_box"]

STORE_FORMAT_VERSION = 1



def is_store(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` names a Zarr map store (a ``.zarr`` name or a folder with zarr.json)."""
    p = Path(path)
    return p.suffix == ".zarr" or (p.is_dir() and (p / "zarr.json").exists())


def tile_window(box: tuple[int, int, int, int], tile: int, resolution: float) -> GridWindow:
    """The smallest window of whole tiles holding the inclusive lattice box ``box``."""
    imin, imax, jmin, jmax = box
    ti0, ti1 = imin // tile, imax // tile
    tj0, tj1 = jmin // tile, jmax // tile
    return GridWindow(ti0 * tile, tj0 * tile, (ti1 - ti0 + 1) * tile, (tj1 - tj0 + 1) * tile,
                      resolution)


def temp_store_path(target: str | os.PathLike[str]) -> Path:
    """A temporary store path beside ``target`` (``.NAME.HOST.PID.tmp``)."""
    t = Path(target)
    return t.with_name(f".{t.name}.{socket.gethostname()}.{os.getpid()}.tmp")


def create_store(path: str | os.PathLike[str], window: GridWindow, tile: int,
                 config: MapConfig, *, n_scans: int = 0, last_time: float | None = None,
                 observed_box: tuple[int, int, int, int] | None = None) -> None:
    """Create an empty store (every cell never observed) over a tile-aligned window."""
    import zarr

    if window.i0 % tile or window.j0 % tile or window.width % tile or window.height % tile:
        raise ValueError(f"window {window} is not made of whole {tile}-cell tiles")
    g = zarr.open_group(str(path), mode="w", zarr_format=3)
    shape = window.shape
    fills = {f.name: f.metadata["fill"] for f in fields(CellState) if "fill" in f.metadata}
    for name, dt in CellState.array_dtypes(config.count_dtype).items():
        g.create_array(name, shape=shape, chunks=(tile, tile), dtype=dt,
                       fill_value=fills[name], dimension_names=("row", "col"))
    g.attrs.update({
        "imac_format": STORE_FORMAT_VERSION,
        "origin_cell": [window.i0, window.j0],
        "resolution": window.resolution,
        "tile": tile,
        "n_scans": int(n_scans),
        "last_time": _json_time(last_time),
        "observed_box": list(observed_box) if observed_box is not None else None,
        "config": config.to_json(),
        "count_dtype": config.count_dtype,
    })


def _json_time(t: float | None) -> float | None:
    return None if t is None or not math.isfinite(t) else float(t)


def commit_store(tmp: str | os.PathLike[str], target: str | os.PathLike[str]) -> None:
    """Rename a completed temporary store over ``target`` (an old store is removed after)."""
    tmp, target = Path(tmp), Path(target)
    old = None
    if target.exists():
        if not is_store(target) and not target.is_dir():
            raise MapFileError(f"{target}: exists and is not a map store; not overwritten")
        old = target.with_name(f".{target.name}.{os.getpid()}.old")
        os.replace(target, old)
    os.replace(tmp, target)
    fsync_dir(target.parent if str(target.parent) else Path("."))
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def save_store(path: str | os.PathLike[str], state: CellState, config: MapConfig,
               n_scans: int, *, tile: int, last_time: float | None = None,
               events: Any = None, scan_origins: Any = None, event_obs: Any = None) -> None:
    """Write a whole in-memory map as a store atomically (what ``-o MAP.zarr`` writes from one
    machine, and ``imac export --format zarr``); ``scan_origins`` (the sensor's ``(x, y)`` of
    every scan, beside ``events``) as the array ``scan_origins``."""
    box = state.observed_box()
    ref = box if box is not None else (0, 0, 0, 0)
    win = tile_window(ref, tile, state.window.resolution)
    tmp = temp_store_path(path)
    shutil.rmtree(tmp, ignore_errors=True)
    try:
        create_store(tmp, win, tile, config, n_scans=n_scans, last_time=last_time,
                     observed_box=box)
        store = ZarrStore(tmp, mode="r+")
        for ti, tj in store.tiles():
            tw = store.tile_window(ti, tj)
            part = state.moved_to(tw)
            if (part.observations > 0).any():
                store.write_tile(ti, tj, part)
        if events is not None:
            import numpy as np

            ev = np.ascontiguousarray(events, np.int32).reshape(-1, 3)
            arr = store._group.create_array("events", shape=ev.shape, dtype="int32",
                                            chunks=(max(1, min(len(ev), 1 << 20)), 3),
                                            fill_value=0)
            if len(ev):
                arr[:] = ev
            if scan_origins is not None:
                org = np.ascontiguousarray(scan_origins, np.float64).reshape(-1, 2)
                arr = store._group.create_array("scan_origins", shape=org.shape,
                                                dtype="float64",
                                                chunks=(max(1, min(len(org), 1 << 20)), 2),
                                                fill_value=0.0)
                if len(org):
                    arr[:] = org
            if event_obs is not None:
                eo = np.ascontiguousarray(event_obs, np.uint32).reshape(-1)
                arr = store._group.create_array("event_observations", shape=eo.shape,
                                                dtype="uint32",
                                                chunks=(max(1, min(len(eo), 1 << 20)),),
                                                fill_value=0)
                if len(eo):
                    arr[:] = eo
        commit_store(tmp, path)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


class ZarrStore:
    """An open map store: its window, config, counts, and windowed reads and tile writes.

    Args:
        path: the store folder.
        mode: ``"r"`` (read) or ``"r+"`` (tiles may be written).

    Raises:
        MapFileError: not a store, of an unknown version, or inconsistent.
    """

    def __init__(self, path: str | os.PathLike[str], mode: str = "r") -> None:
        import zarr

        self.path = Path(path)
        if not (self.path / "zarr.json").exists():
            raise MapFileError(f"{self.path}: no such map store (no zarr.json)")
        try:
            g = zarr.open_group(str(self.path), mode=mode)
            attrs = dict(g.attrs)
        except Exception as exc:  # zarr raises many types for damaged metadata
            raise MapFileError(f"{self.path}: not a readable Zarr store ({exc})") from None
        version = attrs.get("imac_format")
        if version != STORE_FORMAT_VERSION:
            raise MapFileError(f"{self.path}: map store format {version!r} "
                               f"(this imac reads version {STORE_FORMAT_VERSION})")
        self._group = g
        try:
            i0, j0 = (int(v) for v in attrs["origin_cell"])
            self.tile = int(attrs["tile"])
            self.n_scans = int(attrs["n_scans"])
            t = attrs.get("last_time")
            self.last_time: float | None = None if t is None else float(t)
            ob = attrs.get("observed_box")
            self.observed_box = None if ob is None else tuple(int(v) for v in ob)
            self.config = _config_of_file(attrs["config"])
            arr = g["observations"]
            rows, cols = arr.shape
            self.arrays = {name: g[name] for name in CellState.ARRAY_NAMES}
            self._events = g["events"] if "events" in g else None  # noqa: SIM401 (zarr Group)
            self._origins = g["scan_origins"] if "scan_origins" in g else None  # noqa: SIM401
            self._event_obs = (g["event_observations"] if "event_observations" in g  # noqa: SIM401
                               else None)
        except (KeyError, TypeError, ValueError) as exc:
            raise MapFileError(f"{self.path}: damaged map store ({exc})") from None
        for name, a in self.arrays.items():
            if a.shape != (rows, cols):
                raise MapFileError(f"{self.path}: array {name} is {a.shape}, not {(rows, cols)}")
        if self.arrays["alpha_entry"].dtype.name != self.config.count_dtype:
            self.config = self.config.replace(count_dtype=self.arrays["alpha_entry"].dtype.name)
        self.window = GridWindow(i0, j0, cols, rows, float(attrs["resolution"]))

    def events(self) -> Any:
        """The event record (int32 ``[E, 3]``), or None when the store holds none."""
        if self._events is None:
            return None
        import numpy as np

        ev = np.asarray(self._events[:], np.int32)
        if ev.ndim != 2 or ev.shape[1] != 3:
            raise MapFileError(f"{self.path}: damaged event record (shape {ev.shape})")
        return ev

    def scan_origins(self) -> Any:
        """The sensor's ``(x, y)`` of every scan (float64 ``[n_scans, 2]``) kept beside the
        event record, or None when the store holds none."""
        if self._origins is None or self._events is None:
            return None
        import numpy as np

        org = np.asarray(self._origins[:], np.float64)
        if org.shape != (self.n_scans, 2) or not np.isfinite(org).all():
            raise MapFileError(f"{self.path}: damaged scan_origins (shape {org.shape})")
        return org

    def event_observations(self, n_events: int) -> Any:
        """The event record's observation counts (uint32 ``[E]``), or None when the store
        holds none (written before them)."""
        if self._event_obs is None:
            return None
        import numpy as np

        eo = np.asarray(self._event_obs[:])
        if eo.dtype != np.uint32 or eo.shape != (n_events,):
            raise MapFileError(f"{self.path}: damaged event record (observations "
                               f"{eo.dtype} {eo.shape}, {n_events} events)")
        return eo

    # ------------------------------------------------------------------ geometry
    def tiles(self) -> Iterator[tuple[int, int]]:
        """Tile indices ``(ti, tj)`` of the store (lattice tile ``ti * tile <= i < ...``)."""
        w, t = self.window, self.tile
        for tj in range(w.j0 // t, (w.j0 + w.height) // t):
            for ti in range(w.i0 // t, (w.i0 + w.width) // t):
                yield ti, tj

    def tile_window(self, ti: int, tj: int) -> GridWindow:
        """The window of lattice tile ``(ti, tj)``."""
        t = self.tile
        return GridWindow(ti * t, tj * t, t, t, self.window.resolution)

    # --------------------------------------------------------------------- reads
    def loaded_window(self) -> GridWindow:
        """The window :meth:`read_state` reads by default (observed box plus one cell)."""
        ob = self.observed_box
        if ob is None:
            return GridWindow(0, 0, 0, 0, self.window.resolution)
        return window_for_cells(ob[0] - 1, ob[1] + 1, ob[2] - 1, ob[3] + 1,
                                self.window.resolution)

    def read_state(self, box: tuple[int, int, int, int] | None = None) -> CellState:
        """The cell state of an inclusive lattice box (default: the observed box plus one cell,
        the window a cropped ``.npz`` holds); cells outside the store are never observed."""
        if box is None:
            ob = self.observed_box
            if ob is None:
                return CellState.empty(GridWindow(0, 0, 0, 0, self.window.resolution),
                                       self.config.count_dtype)
            box = (ob[0] - 1, ob[1] + 1, ob[2] - 1, ob[3] + 1)
        want = window_for_cells(*box, self.window.resolution)
        if want.n_cells > self.config.max_cells:
            raise MapSizeError(f"{self.path}: reading {want.width} x {want.height} cells at once "
                               f"exceeds max_cells={self.config.max_cells:,}; read windows "
                               "(layer(name, window=...))")
        out = CellState.empty(want, self.config.count_dtype)
        w = self.window
        i_lo, i_hi = max(want.i0, w.i0), min(want.i0 + want.width, w.i0 + w.width)
        j_lo, j_hi = max(want.j0, w.j0), min(want.j0 + want.height, w.j0 + w.height)
        if i_lo < i_hi and j_lo < j_hi:
            src = (slice(j_lo - w.j0, j_hi - w.j0), slice(i_lo - w.i0, i_hi - w.i0))
            dst = (slice(j_lo - want.j0, j_hi - want.j0), slice(i_lo - want.i0, i_hi - want.i0))
            names = list(self.arrays)
            got = _gather([self.arrays[n]._async_array.getitem(src) for n in names])
            for name, a in zip(names, got):
                getattr(out, name)[dst] = a
        return out

    # -------------------------------------------------------------------- writes
    def write_tile(self, ti: int, tj: int, state: CellState) -> None:
        """Write one tile's cells (``state`` is moved to the tile's window first)."""
        tw = self.tile_window(ti, tj)
        part = state if state.window == tw else state.moved_to(tw)
        w = self.window
        r0, c0 = tw.j0 - w.j0, tw.i0 - w.i0
        if not (0 <= r0 <= w.height - tw.height and 0 <= c0 <= w.width - tw.width):
            raise ValueError(f"tile {(ti, tj)} lies outside the store's window {w}")
        sel = (slice(r0, r0 + tw.height), slice(c0, c0 + tw.width))
        _gather([a._async_array.setitem(sel, getattr(part, name))
                 for name, a in self.arrays.items()])

    def copy_tile_from(self, other: ZarrStore, ti: int, tj: int) -> None:
        """Copy one tile's cells from another store of the same lattice and tile size."""
        tw = self.tile_window(ti, tj)
        box = (tw.i0, tw.i0 + tw.width - 1, tw.j0, tw.j0 + tw.height - 1)
        st = other.read_state(box)
        if (st.observations > 0).any():
            self.write_tile(ti, tj, st)

    def set_attrs(self, **attrs: Any) -> None:
        """Update group attributes (``n_scans``, ``last_time``, ``observed_box``)."""
        if "last_time" in attrs:
            attrs["last_time"] = _json_time(attrs["last_time"])
        if attrs.get("observed_box") is not None:
            attrs["observed_box"] = [int(v) for v in attrs["observed_box"]]
        self._group.attrs.update(attrs)
        for k, v in attrs.items():
            if k == "observed_box":
                self.observed_box = None if v is None else tuple(v)
            elif k in ("n_scans", "last_time"):
                setattr(self, k, v)


def _gather(coros: list[Any]) -> list[Any]:
    """Run the seven arrays' reads or writes of a window at once (one round trip through
    zarr's event loop instead of seven)."""
    import asyncio

    from zarr.core.sync import sync

    async def all_of() -> list[Any]:
        return list(await asyncio.gather(*coros))

    return sync(all_of())


def union_box(a: tuple[int, int, int, int] | None, b: tuple[int, int, int, int] | None
              ) -> tuple[int, int, int, int] | None:
    """The inclusive box holding two boxes (either may be None)."""
    if a is None:
        return b
    if b is None:
        return a
    return (min(a[0], b[0]), max(a[1], b[1]), min(a[2], b[2]), max(a[3], b[3]))
