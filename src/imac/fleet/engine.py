"""The tiled build: parse once, assign scans to tiles, integrate tiles in parallel, write Zarr.

``imac build LOG... -o MAP.zarr --engine dask`` runs :func:`build_tiled` with a Dask
executor (:class:`DaskExecutor`: a ``LocalCluster`` of N single-threaded worker processes, or
a running scheduler joined by address); the same pipeline runs in-process with
:class:`SerialExecutor` (``--update`` without ``--engine dask``, and the tests).

1. **First pass** (the driver): the logs are parsed once, in the order given (as the
   one-machine build reads them), into packed chunks on disk (:mod:`imac.fleet.spool`), with
   every scan's cell box (:func:`imac.fleet.tiles.scan_boxes`) and so the tiles it reaches.
2. **Tiles** (the workers): each tile with scans reads the chunks' boxes, memory-maps the
   chunks holding its scans, keeps the beams that can reach the tile plus its halo
   (:func:`imac.fleet.tiles.select_beams`), integrates them in time order into an
   :class:`imac.IMacMap` (from the old store's tile with ``--update``), and writes its tile
   (one Zarr chunk per array) into the temporary store. A task is idempotent (it writes the
   same chunk again), so the scheduler may rerun it after a worker died.
3. **Commit**: the store's attributes (scans, last time, observed box) are written and the
   temporary store is renamed over the output.

The result equals the one-machine build cell by cell (see :mod:`imac.fleet.tiles`).
"""

from __future__ import annotations

import contextlib
import functools
import os
import time
import uuid
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..config import MapConfig
from ..errors import ImacError, MapSizeError
from ..zarrstore import (
    ZarrStore,
    commit_store,
    create_store,
    temp_store_path,
    tile_window,
    union_box,
)
from .spool import ScanSpool
from .tiles import halo_cells, scan_boxes, select_beams, tile_counts, tiles_of_boxes

__all__ = ["DEFAULT_TILE", "DaskExecutor", "SerialExecutor", "TiledResult", "build_tiled",
           "integrate_tile"]

DEFAULT_TILE = 512
"""Default tile side in cells (25.6 m at 5 cm): see docs/PERFORMANCE.md, duplication factor."""

#: a test hook: a worker whose task finds this file missing creates it and dies (os._exit)
_KILL_ONCE_ENV = "IMAC_FLEET_TEST_KILL_ONCE"


@dataclass
class TiledResult:
    """What a tiled build did (counts; seconds of wall time)."""

    n_scans: int
    tiles: int
    tile_scans: int  # sum over tiles of the scans each integrated
    parse_seconds: float
    tile_seconds: float
    worker_read_seconds: float  # CPU seconds, summed over the tile tasks
    worker_integrate_seconds: float  # CPU seconds (beam selection + integration), summed
    observed_box: tuple[int, int, int, int] | None
    dashboard: str | None = None
    copied_tiles: int = 0
    per_tile: list[dict[str, Any]] = field(default_factory=list)

    @property
    def duplication(self) -> float:
        """Scans integrated over all tiles per scan of the inputs (1.0: no scan twice)."""
        return self.tile_scans / max(self.n_scans, 1)


# ----------------------------------------------------------------------------- tile task
@functools.lru_cache(maxsize=8)
def _store(path: str, mode: str, build: str) -> ZarrStore:
    """A store opened once per process and build (opening costs more than a tile's write)."""
    return ZarrStore(path, mode=mode)


def integrate_tile(spool_dir: str, parts: list[tuple[int, int]], ti: int, tj: int, tile: int,
                   config_json: str, out_store: str, base_store: str | None,
                   build: str = "") -> dict[str, Any]:
    """Integrate one tile from the spool and write it into ``out_store`` (a worker's task).

    ``parts`` lists ``(log index, chunks)`` in the order the logs are read.

    With ``base_store`` the tile starts from that store's cells (an incremental build).
    ``build`` names the build (stores are opened once per process and build). Returns counts
    and timings (s) and the tile's observed box.
    """
    _maybe_die()
    from ..map import IMacMap

    t0 = time.perf_counter()
    config = MapConfig.from_json(config_json)
    halo = halo_cells(config)
    box = (ti * tile - halo, (ti + 1) * tile - 1 + halo, tj * tile - halo,
           (tj + 1) * tile - 1 + halo)
    m = IMacMap(config)
    tw_box = (ti * tile, (ti + 1) * tile - 1, tj * tile, (tj + 1) * tile - 1)
    if base_store is not None:
        base = _store(base_store, "r", build)
        m._set_state(base.read_state(tw_box))
    scans = beams = 0
    t_read = t_int = 0.0  # CPU seconds of this thread (robust to other load on the machine)
    chunks = [(ScanSpool(Path(spool_dir) / f"l{i:04d}"), n) for i, nc in parts
              for n in range(nc)]
    for spool, n in chunks:
        tr = time.thread_time()
        b = spool.read(n, "boxes", mmap=False)
        reach = ((b[:, 0] <= b[:, 1]) & (b[:, 1] >= box[0]) & (b[:, 0] <= box[1])
                 & (b[:, 3] >= box[2]) & (b[:, 2] <= box[3]))
        idx = np.flatnonzero(reach)
        if idx.size == 0:
            t_read += time.thread_time() - tr
            continue
        off = spool.read(n, "offsets")
        starts, ends = off[idx], off[idx + 1]
        lens = ends - starts
        first = np.zeros(idx.size + 1, np.int64)
        np.cumsum(lens, out=first[1:])
        beam_idx = np.repeat(starts - first[:-1], lens) + np.arange(int(first[-1]))
        poses = np.asarray(spool.read(n, "poses")[idx])
        angles = np.asarray(spool.read(n, "angles")[beam_idx])
        ranges = np.asarray(spool.read(n, "ranges")[beam_idx])
        rmin = np.asarray(spool.read(n, "range_min")[idx])
        rmax = np.asarray(spool.read(n, "range_max")[idx])
        t_read += time.thread_time() - tr
        ti0 = time.thread_time()
        p, o, a, r, lo, hi, _ = select_beams(poses, first, angles, ranges, rmin, rmax, config, box)
        if p.shape[0]:
            m.integrate_arrays(p, o, a, r, lo, hi)
            scans += int(p.shape[0])
            beams += int(a.size)
        t_int += time.thread_time() - ti0
    st = m.state.moved_to(tile_window(tw_box, tile, config.resolution))
    observed = st.observed_box()
    if observed is not None:
        _store(out_store, "r+", build).write_tile(ti, tj, st)
    return {"tile": (ti, tj), "scans": scans, "beams": beams, "read_s": t_read,
            "integrate_s": t_int, "seconds": time.perf_counter() - t0,
            "observed_box": observed}


def parse_log(path: str, fmt: str | None, index: int, build: str, spool_dir: str,
              reader_options: dict[str, Any], config_json: str, tile: int, halo: int
              ) -> dict[str, Any]:
    """Parse one log into the spool's folder ``l{index}`` (a task of the first pass): packed
    chunks with every scan's cell box; returns the scans, chunks, first and last time, the
    box of every cell reached, the scans per tile and the reader's warnings."""
    import warnings

    from ..io import iter_batches, open_scans

    config = MapConfig.from_json(config_json)
    spool = ScanSpool(Path(spool_dir) / f"l{index:04d}").create()
    counts: dict[tuple[int, int], int] = {}
    box: tuple[int, int, int, int] | None = None
    n_chunks = n_scans = 0
    first = last = None
    t0 = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for batch in iter_batches(open_scans(path, format=fmt, **reader_options)):
            if batch.n_scans == 0:
                continue
            boxes = scan_boxes(*batch.arrays(), config)
            spool.write(n_chunks, {**batch._asdict(), "boxes": boxes})
            for k, v in tile_counts(tiles_of_boxes(boxes, tile, halo)).items():
                counts[k] = counts.get(k, 0) + v
            live = boxes[boxes[:, 0] <= boxes[:, 1]]
            if live.size:
                box = union_box(box, (int(live[:, 0].min()), int(live[:, 1].max()),
                                      int(live[:, 2].min()), int(live[:, 3].max())))
            if first is None:
                first = float(batch.times[0])
            last = float(batch.times[-1])
            n_chunks += 1
            n_scans += batch.n_scans
    return {"index": index, "n_chunks": n_chunks, "n_scans": n_scans, "first_time": first,
            "last_time": last, "box": box, "seconds": time.perf_counter() - t0,
            "counts": [(ti, tj, c) for (ti, tj), c in counts.items()],
            "warnings": [str(w.message) for w in caught]}


def copy_tile(base_store: str, out_store: str, ti: int, tj: int, build: str = ""
              ) -> dict[str, Any]:
    """Copy a tile that no new scan reaches from the old store into the new one."""
    base = _store(base_store, "r", build)
    out = _store(out_store, "r+", build)
    out.copy_tile_from(base, ti, tj)
    t = base.tile
    st = base.read_state((ti * t, (ti + 1) * t - 1, tj * t, (tj + 1) * t - 1))
    return {"tile": (ti, tj), "scans": 0, "beams": 0, "read_s": 0.0, "integrate_s": 0.0,
            "seconds": 0.0, "observed_box": st.observed_box(), "copied": True}


def _maybe_die() -> None:
    marker = os.environ.get(_KILL_ONCE_ENV)
    if marker and not os.path.exists(marker):
        Path(marker).write_text("killed once\n")
        os._exit(1)


# ----------------------------------------------------------------------------- executors
class SerialExecutor:
    """Runs the tile tasks one after the other in this process."""

    dashboard: str | None = None

    def __enter__(self) -> SerialExecutor:
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    def run(self, tasks: Sequence[tuple[Callable[..., Any], tuple[Any, ...]]]
            ) -> Iterator[dict[str, Any]]:
        """Yield each task's result as it completes."""
        for fn, args in tasks:
            yield fn(*args)


class DaskExecutor:
    """Runs the tile tasks on Dask: a LocalCluster of ``workers`` processes (one thread each),
    or the running scheduler at ``scheduler`` (``tcp://HOST:PORT``). A task whose worker dies is
    rerun by the scheduler; a task that fails is retried ``retries`` times."""

    def __init__(self, workers: int | None = None, scheduler: str | None = None,
                 retries: int = 2, dashboard: bool = True) -> None:
        if workers is not None and scheduler is not None:
            raise ImacError("give --workers or --scheduler, not both")
        if workers is not None and workers < 1:
            raise ImacError(f"--workers must be >= 1, got {workers}")
        self.workers = workers or (None if scheduler else 2)
        self.scheduler = scheduler
        self.retries = retries
        self._dashboard = dashboard
        self.client: Any = None
        self.cluster: Any = None
        self.dashboard: str | None = None

    def __enter__(self) -> DaskExecutor:
        import logging

        from dask.distributed import Client, LocalCluster

        try:
            if self.scheduler is None:
                self.cluster = LocalCluster(
                    n_workers=self.workers, threads_per_worker=1, processes=True,
                    host="127.0.0.1",
                    dashboard_address="127.0.0.1:0" if self._dashboard else None,
                    silence_logs=logging.CRITICAL)
                self.client = Client(self.cluster)
            else:
                self.client = Client(self.scheduler, timeout="10s")
        except (OSError, ValueError) as exc:  # unreachable, or an address Dask cannot parse
            self.__exit__(None, None, None)
            raise ImacError(f"cannot reach the Dask scheduler {self.scheduler}: {exc}") from None
        with contextlib.suppress(Exception):
            self.dashboard = self.client.dashboard_link
        return self

    def __exit__(self, *exc: object) -> None:
        if self.client is not None:
            with contextlib.suppress(Exception):
                self.client.close(timeout=10)
        if self.cluster is not None:
            with contextlib.suppress(Exception):
                self.cluster.close(timeout=10)
        self.client = self.cluster = None

    def run(self, tasks: Sequence[tuple[Callable[..., Any], tuple[Any, ...]]]
            ) -> Iterator[dict[str, Any]]:
        """Submit every task and yield results as they complete (failures raise)."""
        from dask.distributed import as_completed

        # one key per tile and call (the tile tasks take ti, tj as their third and fourth
        # argument; a log's parse task its index)
        token = uuid.uuid4().hex[:8]
        futures = [self.client.submit(fn, *args, key=f"imac-{fn.__name__}-{args[2]}-"
                                      f"{args[3] if fn is not parse_log else 0}-{token}",
                                      retries=self.retries, pure=False)
                   for fn, args in tasks]
        try:
            for fut in as_completed(futures):
                yield fut.result()
        finally:
            with contextlib.suppress(Exception):
                self.client.cancel(futures)


# ------------------------------------------------------------------------------- driver
def build_tiled(paths: Sequence[Path], output: Path, config: MapConfig, *,
                reader_options: dict[str, Any], fmt: str | None = None,
                tile: int | None = None, executor: Any = None, update: bool = False,
                progress: Callable[[int, int, int, float], None] | None = None,
                echo: Callable[[str], None] | None = None,
                warn: Callable[[str], None] | None = None) -> TiledResult:
    """Build (or, with ``update``, extend) the Zarr store ``output`` tile by tile.

    ``progress(tiles_done, tiles_total, tile_scans_done, seconds)`` is called as tiles
    complete. With ``update`` the store's config and tile size are used (``config`` must equal
    the store's) and the new scans must be later than the store's last scan.
    """


    echo = echo or (lambda s: None)
    warn = warn or echo
    executor = executor if executor is not None else SerialExecutor()
    base: ZarrStore | None = None
    if update:
        base = ZarrStore(output)
        if base.config != config:
            raise ImacError(f"{output}: the store was built with another config; update it "
                            "with the same options (preset, resolution, ...)")
        if tile is not None and tile != base.tile:
            raise ImacError(f"{output}: the store's tiles are {base.tile} cells, not {tile}")
        tile = base.tile
    tile = int(tile or DEFAULT_TILE)
    if tile < 1:
        raise ImacError(f"--tile must be >= 1 cell, got {tile}")
    halo = halo_cells(config)
    output.parent.mkdir(parents=True, exist_ok=True)
    spool = ScanSpool(output.with_name(f".{output.name}.scans.{os.getpid()}")).create()
    tmp = temp_store_path(output)
    build = uuid.uuid4().hex  # stores are cached per process and build (see _store)
    t0 = time.perf_counter()
    results: list[dict[str, Any]] = []
    try:
        with executor as ex:
            dashboard = getattr(ex, "dashboard", None)
            if dashboard:
                echo(f"dask dashboard: {dashboard}")
            # the first pass: every log parsed once, by a task of its own (logs in parallel)
            parse = [(parse_log, (str(p), fmt, i, build, str(spool.folder), reader_options,
                                  config.to_json(), tile, halo)) for i, p in enumerate(paths)]
            logs = sorted(ex.run(parse), key=lambda r: r["index"])
            counts: dict[tuple[int, int], int] = {}
            box: tuple[int, int, int, int] | None = None
            n_scans = 0
            last_time: float | None = None
            for r in logs:
                for w in r["warnings"]:
                    warn(f"imac: warning: {w}")
                if r["n_scans"] == 0:
                    continue
                # an update takes only later scans: every new log after the store's last scan
                # and after the new logs before it
                prev = None if base is None else (
                    base.last_time if n_scans == 0 or last_time is None else last_time)
                if prev is not None and not r["first_time"] > prev:
                    what = ("the store's last scan" if n_scans == 0
                            else "the previous log's last scan")
                    raise ImacError(
                        f"{paths[r['index']]}: its first scan (t={r['first_time']:.6f} s) is "
                        f"not later than {what} (t={prev:.6f} s); "
                        f"build all logs at once instead of updating {output}")
                for ti, tj, c in r["counts"]:
                    counts[(ti, tj)] = counts.get((ti, tj), 0) + c
                box = union_box(box, None if r["box"] is None else tuple(r["box"]))
                n_scans += r["n_scans"]
                last_time = r["last_time"]
            if n_scans == 0:
                raise ImacError(f"{', '.join(map(str, paths))}: no usable scan")
            parts = [(r["index"], r["n_chunks"]) for r in logs if r["n_chunks"]]
            t_parse = time.perf_counter() - t0
            # the store's window: whole tiles around every cell a scan reaches (and the old
            # store's)
            win_box = box
            if base is not None:
                w = base.window
                if w.width:
                    win_box = union_box(win_box, (w.i0, w.i0 + w.width - 1, w.j0,
                                                  w.j0 + w.height - 1))
            if win_box is None:
                win_box = (0, 0, 0, 0)
            win = tile_window(win_box, tile, config.resolution)
            if win.n_cells > config.max_cells * 64:
                raise MapSizeError(f"{paths[0]}: the store would span {win.width} x "
                                   f"{win.height} cells; check the poses "
                                   f"(max_cells={config.max_cells:,})")
            create_store(tmp, win, tile, config)
            out = ZarrStore(tmp, mode="r+")
            in_window = set(out.tiles())
            work = sorted(((c, t) for t, c in counts.items() if t in in_window), reverse=True)
            tasks: list[tuple[Callable[..., Any], tuple[Any, ...]]] = [
                (integrate_tile, (str(spool.folder), parts, ti, tj, tile, config.to_json(),
                                  str(tmp), str(output) if base is not None else None, build))
                for _, (ti, tj) in work]
            copied = 0
            if base is not None:
                for ti, tj in base.tiles():
                    if (ti, tj) not in counts:
                        tasks.append((copy_tile, (str(output), str(tmp), ti, tj, build)))
                        copied += 1
            echo(f"first pass: {n_scans:,} scans of {len(paths)} log(s) parsed in "
                 f"{t_parse:.1f} s; {len(work)} tiles of {tile} cells with scans "
                 f"({sum(counts.values()) / n_scans:.2f} tiles per scan)"
                 + (f", {copied} unchanged tiles copied" if copied else ""))
            t1 = time.perf_counter()
            observed = base.observed_box if base is not None else None
            done_scans = 0
            for r in ex.run(tasks):
                results.append(r)
                done_scans += int(r["scans"])
                if r["observed_box"] is not None:
                    observed = union_box(observed, tuple(r["observed_box"]))
                if progress is not None:
                    progress(len(results), len(tasks), done_scans, time.perf_counter() - t1)
        t_tiles = time.perf_counter() - t1
        out.set_attrs(n_scans=(base.n_scans if base is not None else 0) + n_scans,
                      last_time=last_time, observed_box=observed)
        commit_store(tmp, output)
    except BaseException:
        import shutil

        shutil.rmtree(tmp, ignore_errors=True)
        raise
    finally:
        spool.remove()
    tile_scans = sum(int(r["scans"]) for r in results)
    return TiledResult(
        n_scans=n_scans, tiles=len(work), tile_scans=tile_scans, parse_seconds=t_parse,
        tile_seconds=t_tiles, worker_read_seconds=sum(r["read_s"] for r in results),
        worker_integrate_seconds=sum(r["integrate_s"] for r in results),
        observed_box=observed, dashboard=dashboard, copied_tiles=copied, per_tile=results)
