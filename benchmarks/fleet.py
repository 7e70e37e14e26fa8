"""Benchmark of the tiled build (``make bench`` runs it after run.py; ``--quick`` for a short run).

Workload: a simulated warehouse log (541 beams, 5 cm cells, the ``robust`` preset that
``imac build`` uses), written as a CARMEN log and read back, as a user's build would.

Measured, side by side in one run (medians of ``--reps`` interleaved repetitions):

* ``one machine``: :func:`imac.build.build_map` (parse and integrate, one process, .npz);
* ``dask 1`` / ``dask 2``: :func:`imac.fleet.build_tiled` on a LocalCluster of 1 and 2
  worker processes (cluster start-up not timed; the first pass, the tiles and the commit are);
* the first pass alone (parse once + tile assignment), and per tile task the seconds spent
  reading the binary spool vs integrating (a worker never parses text);
* the duplication factor against the tile size: tile scans per scan of the first pass's
  assignment (each scan counted once per tile its box reaches) and, with in-process tiles, the
  CPU seconds of all tiles' beam selection and integration over the one-machine integration's
  CPU seconds (the real cost of integrating reaching beams again per tile; CPU time, since
  the machine is shared);
* the store: bytes on disk per observed cell.

Prints tables; docs/PERFORMANCE.md quotes them.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

from imac import MapConfig
from imac.build import build_map
from imac.fleet import DaskExecutor, SerialExecutor, build_tiled
from imac.fleet.tiles import halo_cells, scan_boxes, tile_counts, tiles_of_boxes
from imac.io import iter_batches, open_scans
from imac.sim import simulate, write_carmen


def _du(path: Path) -> int:
    return sum(f.stat().st_size for f in path.rglob("*") if f.is_file())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small sizes (about a minute)")
    ap.add_argument("--scans", type=int, default=None)
    ap.add_argument("--reps", type=int, default=None)
    args = ap.parse_args()
    n = args.scans or (3000 if args.quick else 20000)
    reps = args.reps or (1 if args.quick else 3)
    cfg = MapConfig.robust()
    with tempfile.TemporaryDirectory() as tmpd:
        d = Path(tmpd)
        log = d / "wh.log.gz"
        sim = simulate("warehouse", seed=1, n_scans=n, laser_n_beams=541)
        write_carmen(log, sim)
        print(f"fleet benchmark: warehouse, {n:,} scans x 541 beams, 5 cm, robust preset, "
              f"{reps} rep(s)")
        # warm the numba cache and the readers
        build_map([log], d / "warm.npz", cfg, reader_options={})

        # ---- duplication factor vs tile size (first pass only)
        t = time.perf_counter()
        boxes = [scan_boxes(*b.arrays(), cfg) for b in iter_batches(open_scans(log))]
        t_parse = time.perf_counter() - t
        print(f"\nparse + scan boxes (the first pass, one core): {t_parse:.2f} s, "
              f"{n / t_parse:,.0f} scans/s")
        print("\n tile (cells)  tile (m)  tiles  tile scans / scan (assignment)")
        halo = halo_cells(cfg)
        for tile in (64, 128, 256, 512, 1024, 2048):
            counts: dict[tuple[int, int], int] = {}
            for b in boxes:
                for k, v in tile_counts(tiles_of_boxes(b, tile, halo)).items():
                    counts[k] = counts.get(k, 0) + v
            print(f" {tile:>12}  {tile * cfg.resolution:>8.1f}  {len(counts):>5}  "
                  f"{sum(counts.values()) / n:>8.2f}")

        # ---- integration cost per tile size, in-process tiles vs the one machine
        print("\n tile   CPU of all tiles / one machine   read spool CPU s   integrate CPU s")
        from imac import IMacMap

        batches = list(iter_batches(open_scans(log)))
        one = IMacMap(cfg)
        t = time.thread_time()  # CPU seconds, as the tile tasks count theirs
        for b in batches:
            one.integrate_arrays(*b.arrays())
        t_int = time.thread_time() - t
        print(f"(one machine: integration alone {t_int:.2f} CPU s, {n / t_int:,.0f} scans per "
              "CPU s)")
        for tile in (256, 512, 1024, 2048):
            r = build_tiled([log], d / f"s{tile}.zarr", cfg, reader_options={}, tile=tile,
                            executor=SerialExecutor())
            print(f" {tile:>5}  {r.worker_integrate_seconds / t_int:>10.2f}"
                  f"x ({r.duplication:.2f} scans/scan)        {r.worker_read_seconds:>8.2f}"
                  f"      {r.worker_integrate_seconds:>8.2f}")
            if tile == 512:
                mm = IMacMap.load(d / "s512.zarr")
                cells = int((mm.layer("observations") > 0).sum())
                print(f"        store: {_du(d / 's512.zarr') / cells:.2f} bytes per observed "
                      f"cell on disk ({cells:,} observed cells, 23 bytes in memory)")

        # ---- scaling: one machine vs dask 1 vs dask 2, side by side
        times: dict[str, list[float]] = {"one machine": [], "dask 1": [], "dask 2": []}
        detail: dict[str, list] = {"dask 1": [], "dask 2": []}
        ex1 = DaskExecutor(workers=1, dashboard=False)
        ex2 = DaskExecutor(workers=2, dashboard=False)
        small = d / "small.log"
        write_carmen(small, sim, stop=200)
        for _ in range(reps):
            t = time.perf_counter()
            build_map([log], d / "one.npz", cfg, reader_options={})
            times["one machine"].append(time.perf_counter() - t)
            for name, ex in (("dask 1", ex1), ("dask 2", ex2)):
                with ex:  # start the cluster and warm its workers outside the timing
                    build_tiled([small], d / "w.zarr", cfg, reader_options={}, tile=64,
                                executor=_Started(ex))
                    t = time.perf_counter()
                    r = build_tiled([log], d / "f.zarr", cfg, reader_options={},
                                    executor=_Started(ex))
                    times[name].append(time.perf_counter() - t)
                    detail[name].append(r)
        print("\n engine        wall s   scans/s   first pass s   tiles s   worker read CPU s   "
              "worker integrate CPU s")
        for name, v in times.items():
            med = statistics.median(v)
            row = f" {name:<12} {med:>7.2f}  {n / med:>8,.0f}"
            if name in detail:
                r = detail[name][-1]
                row += (f"   {r.parse_seconds:>10.2f}   {r.tile_seconds:>7.2f}   "
                        f"{r.worker_read_seconds:>12.2f}   {r.worker_integrate_seconds:>12.2f}")
            print(row)
        base = statistics.median(times["dask 1"])
        t1, t2 = (detail[k][-1].tile_seconds for k in ("dask 1", "dask 2"))
        print(f" dask 2 / dask 1 speed-up: {base / statistics.median(times['dask 2']):.2f}x; "
              f"tiles phase: {t1 / t2:.2f}x")
        sys.stdout.flush()


class _Started:
    """An executor already entered (its cluster running), so that timing skips start-up."""

    def __init__(self, ex: DaskExecutor) -> None:
        self.ex = ex
        self.dashboard = ex.dashboard

    def __enter__(self) -> _Started:
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    def run(self, tasks):
        return self.ex.run(tasks)


if __name__ == "__main__":
    main()
