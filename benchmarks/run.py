"""Benchmark of the integration kernel (``make bench``; ``--quick`` for a short run).

Workload: seeded scans of the simulated warehouse (:func:`imac.sim.simulate`, preset
``warehouse``: walls and racks a few metres away, some beams open to the 15 m maximum, NaN
dropouts), with 541 and 1,081 beams over 270 degrees, 5 cm cells.

Contenders, timed on the same scans in the same process, interleaved, medians of repetitions:

* imac ``basic`` (no recency), ``recency`` (recency, no effective events), ``effective``
  (recency plus effective events on exits: the default config):
  :meth:`imac.IMacMap.integrate_arrays` on a map whose window already holds
  the scans (steady state: the first pass grows the window and is not timed);
* ``online``: the ``recency`` config fed one scan per :meth:`imac.IMacMap.integrate` call
  (a robot's use), the same scans, and its rate over the batch path's (``online / batch``);
* ``traverse``: :func:`imac.kernel.traverse_only`, the same traversal beam by beam, writing
  one byte per traversed cell and nothing else; ``trav-dda``: the accumulating walk of the
  earlier sessions doing the same (:mod:`dda_ceiling`, the same cells). The faster of the two
  is the ceiling;
* ``reference``: the plain-Python :class:`imac.reference.ReferenceMap` on a few scans;
* ``octomap``: ``pyoctomap.OcTree(0.05).insertPointCloud`` per scan (2-D points at the voxel
  centre height z = 0.025 m, max range 15 m, lazy inner-node update, one
  ``updateInnerOccupancy`` at the end), on every 10th scan of the run (OctoMap is slow), with
  imac timed on the very same scans (``recency*``): the comparison of the issue. The other
  rows' ratios divide by OctoMap's rate on that sample.

Then: integration with 24 time bins against without (the same scans, side by side), end to
end (write a simulated CARMEN log, read it with :mod:`imac.io`, integrate),
linearity in the number of scans, bytes per cell, first-call time in a fresh process with a warm
numba cache, and peak RSS of a 100-million-cell map. Prints compact tables.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable

import numpy as np
from dda_ceiling import traverse_dda  # beside this script (its folder is on sys.path)

from imac import IMacMap, MapConfig, kernel
from imac.reference import ReferenceMap
from imac.sim import simulate, write_carmen

CONFIGS = {
    "basic": dict(recency=False, effective_events=False),
    "recency": dict(recency=True, effective_events=False),
    "effective": dict(recency=True, effective_events=True),  # the default config
}


def packed_sim(n_scans: int, n_beams: int, seed: int = 0):
    sim = simulate("warehouse", seed=seed, n_scans=n_scans, laser_n_beams=n_beams)
    return sim, sim.packed()


def subset(args, a: int, b: int):
    poses, offsets, angles, ranges, rmin, rmax = args
    lo, hi = int(offsets[a]), int(offsets[b])
    return (poses[a:b], offsets[a:b + 1] - lo, angles[lo:hi], ranges[lo:hi], rmin[a:b],
            rmax[a:b])


def every(args, step: int):
    """Every ``step``-th scan of a packed batch, as a packed batch."""
    poses, offsets, angles, ranges, rmin, rmax = args
    keep = np.arange(0, poses.shape[0], step)
    beams = [np.arange(offsets[k], offsets[k + 1]) for k in keep]
    sizes = np.array([b.size for b in beams], np.int64)
    idx = np.concatenate(beams)
    return (poses[keep], np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64),
            angles[idx], ranges[idx], rmin[keep], rmax[keep])


def median_time(fns: dict[str, Callable[[], float]], reps: int) -> dict[str, float]:
    """Run the contenders interleaved ``reps`` times; median seconds of each."""
    times: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(reps):
        for k, f in fns.items():
            times[k].append(f())
    return {k: statistics.median(v) for k, v in times.items()}


# ------------------------------------------------------------------------ contenders
def imac_timer(cfg: MapConfig, args) -> tuple[Callable[[], float], IMacMap, int]:
    m = IMacMap(cfg)
    m.integrate_arrays(*args)  # grows the window (not timed)
    obs0 = int(m.state.observations.sum(dtype=np.int64))

    def run() -> float:
        t = time.perf_counter()
        m.integrate_arrays(*args)
        return time.perf_counter() - t

    return run, m, obs0  # obs0: distinct cell observations of one pass


def online_timer(cfg: MapConfig, args) -> Callable[[], float]:
    """One scan per :meth:`imac.IMacMap.integrate` call (a robot's use), on a map whose
    window already holds the scans; the state is read once at the end of each pass."""
    from imac.io.sources import Batch

    scans = Batch(*args, times=np.arange(args[0].shape[0], dtype=np.float64)).scans()
    m = IMacMap(cfg)
    m.integrate_arrays(*args)  # grows the window (not timed)

    def run() -> float:
        t = time.perf_counter()
        for s in scans:
            m.integrate(s)
        _ = m.state  # applies what the one-scan calls left pending
        return time.perf_counter() - t

    return run


def traverse_timer(m: IMacMap, args, walk=kernel.traverse_only
                   ) -> tuple[Callable[[], float], int]:
    cfg = m.config
    poses, offsets, angles, ranges, rmin, rmax = args
    limit = np.minimum(rmax, cfg.max_range)
    nb = ranges.size
    ex, ey, kind = np.empty(nb), np.empty(nb), np.empty(nb, np.int8)
    w = m.window
    touched = np.zeros(w.n_cells, np.uint8)
    live = np.empty(int(np.diff(offsets).max()), np.int64)
    count = [0]

    def run() -> float:
        t = time.perf_counter()
        # the ceiling pays for the beam rules too, as integrate_arrays does
        kernel.prepare_beams(poses, offsets, angles, ranges, rmin, limit, cfg.resolution, ex,
                             ey, kind)
        count[0] = walk(touched, live, w.i0, w.j0, w.width, cfg.resolution, poses, offsets, ex,
                        ey, kind)
        return time.perf_counter() - t

    run()
    return run, count[0]


def octomap_points(args, z: float = 0.025):
    """Per scan: (points (N, 3), origin (3,)); no-hits placed beyond 15 m so OctoMap clears
    exactly to its max range and marks no endpoint; NaN / below range_min dropped."""
    poses, offsets, angles, ranges, rmin, rmax = args
    out = []
    for k in range(poses.shape[0]):
        a, b = int(offsets[k]), int(offsets[k + 1])
        r = ranges[a:b]
        keep = np.isfinite(r) & (r >= rmin[k])
        r = np.where(r >= min(rmax[k], 15.0), 16.0, r)[keep]
        th = poses[k, 2] + angles[a:b][keep]
        pts = np.column_stack([poses[k, 0] + r * np.cos(th), poses[k, 1] + r * np.sin(th),
                               np.full(r.size, z)])
        out.append((np.ascontiguousarray(pts), np.array([poses[k, 0], poses[k, 1], z])))
    return out


def octomap_timer(clouds) -> Callable[[], float] | None:
    try:
        import pyoctomap
    except ImportError:
        return None

    def run() -> float:
        tree = pyoctomap.OcTree(0.05)
        t = time.perf_counter()
        for pts, origin in clouds:
            tree.insertPointCloud(pts, origin, max_range=15.0, lazy_eval=True)
        tree.updateInnerOccupancy()
        return time.perf_counter() - t

    return run


# --------------------------------------------------------------------------- sections
def section_kernel(n_scans: int, reps: int, oct_step: int, ref_scans: int) -> list[str]:
    rows = []
    hdr = (f"{'beams':>5} {'contender':<10} {'scans/s':>9} {'Mcells/s':>9} "
           f"{'vs ceiling':>10} {'vs octomap':>10}")
    rows.append(hdr)
    for n_beams in (541, 1081):
        _, args = packed_sim(n_scans, n_beams)
        K = n_scans
        fns, cells, maps = {}, {}, {}
        for name, kw in CONFIGS.items():
            fns[name], maps[name], cells[name] = imac_timer(MapConfig(**kw), args)
        fns["online"] = online_timer(MapConfig(), args)
        cells["online"] = cells["recency"]
        fns["traverse"], cells["traverse"] = traverse_timer(maps["recency"], args)
        fns["trav-dda"], cells["trav-dda"] = traverse_timer(maps["recency"], args,
                                                            traverse_dda)
        # the OctoMap sample (every oct_step-th scan), with imac on the very same scans
        sub = every(args, oct_step)
        oct_scans = sub[0].shape[0]
        clouds = octomap_points(sub)
        oct_fn = octomap_timer(clouds)
        fns["recency_sub"], _, _ = imac_timer(MapConfig(), sub)
        if oct_fn is not None:
            fns["octomap"] = oct_fn
        med = median_time(fns, reps)
        ceiling = K / min(med["traverse"], med["trav-dda"])
        sub_rate = oct_scans / med["recency_sub"]
        oct_rate = oct_scans / med["octomap"] if "octomap" in med else float("nan")
        for name in (*CONFIGS, "online", "traverse", "trav-dda"):
            rate = K / med[name]
            mcells = cells[name] / med[name] / 1e6
            rows.append(f"{n_beams:>5} {name:<10} {rate:>9.0f} {mcells:>9.1f} "
                        f"{rate / ceiling:>10.2f} {rate / oct_rate:>10.1f}")
        rows.append(f"{n_beams:>5} online / batch (recency): "
                    f"{med['recency'] / med['online']:.2f}")
        rows.append(f"{n_beams:>5} {'recency*':<10} {sub_rate:>9.0f} {'':>9} {'':>10} "
                    f"{sub_rate / oct_rate:>10.1f}")
        rows.append(f"{n_beams:>5} {'octomap*':<10} {oct_rate:>9.1f} {'':>9} {'':>10} {1.0:>10.1f}")
        # plain-Python reference
        ref_args = subset(args, 0, ref_scans)
        from imac.io.sources import Batch
        b = Batch(*ref_args, times=np.zeros(ref_scans))
        ref = ReferenceMap(MapConfig())
        t = time.perf_counter()
        ref.integrate_many(b.scans())
        ref_rate = ref_scans / (time.perf_counter() - t)
        rows.append(f"{n_beams:>5} {'reference':<10} {ref_rate:>9.2f} {'':>9} "
                    f"{ref_rate / ceiling:>10.4f} {ref_rate / oct_rate:>10.2f}")
        print(f"  {n_beams} beams: {cells['recency'] / K:.0f} distinct cells / scan, "
              f"{cells['traverse'] / K:.0f} traversed / scan, window {maps['recency'].shape}",
              flush=True)
    rows.append(f"(* = on every {oct_step}th scan only: the OctoMap sample; reference on "
                f"{ref_scans} scans, once)")
    return rows


def section_events(n_scans: int, reps: int) -> list[str]:
    """The event record's cost: the default build (which records every change of a cell)
    against the same build with ``record_events=False`` (the kernel compiled without the
    record, as before it existed), interleaved on the same scans; and the grouping of the
    record into objects (once, at the end or when a layer first asks)."""
    rows = [f"{'beams':>5} {'record':<8} {'scans/s':>9} {'ratio':>6} {'events/scan':>11} "
            f"{'grouping s':>10}"]
    for n_beams in (541,):
        _, args = packed_sim(n_scans, n_beams)
        fns = {}
        maps = {}
        for name, rec in (("off", False), ("on", True)):
            fns[name], maps[name], _ = imac_timer(MapConfig(record_events=rec), args)
        med = median_time(fns, reps)
        m = maps["on"]
        n_ev = m.events().shape[0]
        t = time.perf_counter()
        m.grouped_objects()
        t_group = time.perf_counter() - t
        passes = reps + 1  # the window-growing pass and the timed ones
        for name in ("off", "on"):
            rate = n_scans / med[name]
            ratio = med["off"] / med[name]
            per = f"{n_ev / (passes * n_scans):>11.1f}" if name == "on" else f"{'':>11}"
            grp = f"{t_group:>10.2f}" if name == "on" else f"{'':>10}"
            rows.append(f"{n_beams:>5} {name:<8} {rate:>9.0f} {ratio:>6.3f} {per} {grp}")
    rows.append("(ratio: the speed relative to record off; grouping of every event of the "
                "timed passes, the same scans integrated again each pass)")
    return rows


def section_time_bins(n_scans: int, reps: int) -> list[str]:
    """Integration with 24 time bins against without, side by side on the same scans (the
    default config), at the log's own rate (12.5 Hz from 23:59:00: each pass continues the log,
    so a bin boundary every 3,600 s of scans) and stretched so that every pass covers a whole
    day (the batches cut 24 times per pass and the bins wrap once: the worst case)."""
    sim, args = packed_sim(n_scans, 541)
    t0 = 1772495940.0  # 2026-03-02 23:59:00 UTC
    real = t0 + sim.times
    day = t0 + np.arange(sim.n_scans) * (86400.0 / sim.n_scans)
    cfg = MapConfig()
    fns = {}
    ms = {}
    for name, c, times in (("no bins", cfg, None), ("24 bins", cfg.replace(time_bins=24), real),
                           ("24 bins/day", cfg.replace(time_bins=24), day)):
        m = IMacMap(c)
        m.integrate_arrays(*args, times=times)  # grows the window (not timed)
        ms[name] = m

        passes = [0]

        def run(m=m, times=times, passes=passes) -> float:
            # each pass continues the log where the last one ended, as a long log would
            passes[0] += 1
            shift = None if times is None else times + passes[0] * (
                times[-1] - times[0] + (times[1] - times[0]))
            t = time.perf_counter()
            m.integrate_arrays(*args, times=shift)
            return time.perf_counter() - t

        fns[name] = run
    med = median_time(fns, reps)
    base = med["no bins"]
    rows = [f"  {'':14s} {'scans/s':>9s} {'vs no bins':>11s} {'bytes/cell':>11s}"]
    for name, t in med.items():
        m = ms[name]
        cells = m.shape[0] * m.shape[1]
        rows.append(f"  {name:14s} {n_scans / t:9.0f} {base / t:10.2f}x "
                    f"{m.nbytes() / cells:11.1f}")
    return rows


def section_memory(m: IMacMap) -> list[str]:
    st = m.state
    n = st.window.n_cells
    state_bytes = sum(a.nbytes for a in st.arrays().values())
    scratch = m._mark.nbytes  # per-cell scratch of the integrator
    per_scan = m._touched.nbytes + m._live.nbytes  # sized by a scan, not by the map
    return [f"bytes per cell: state {state_bytes / n:.2f} + per-cell scratch {scratch / n:.2f} "
            f"= {(state_bytes + scratch) / n:.2f}  (per-scan scratch {per_scan / 1e6:.2f} MB, "
            f"independent of the map size; window {m.shape})"]


def section_linear(sizes: list[int], reps: int) -> list[str]:
    _, args = packed_sim(max(sizes), 541, seed=1)
    rows = []
    for n in sizes:
        sub = subset(args, 0, n)

        def fresh(sub=sub) -> float:  # from an empty map: growth included
            m = IMacMap(MapConfig())
            t = time.perf_counter()
            for a in range(0, sub[0].shape[0], 500):
                m.integrate_arrays(*subset(sub, a, min(a + 500, sub[0].shape[0])))
            return time.perf_counter() - t

        med = median_time({"f": fresh}, reps)["f"]
        rows.append(f"  {n:>6} scans from empty (window growth included): {med:.3f} s, "
                    f"{med / n * 1e6:.0f} us/scan")
    return rows


def section_end_to_end(n_scans: int) -> list[str]:
    from imac.io import iter_batches, open_scans

    rows = []
    t = time.perf_counter()
    sim = simulate("warehouse", seed=2, n_scans=n_scans)
    t_sim = time.perf_counter() - t
    with tempfile.TemporaryDirectory() as d:
        path = os.path.join(d, "sim.log")
        t = time.perf_counter()
        write_carmen(path, sim)
        t_write = time.perf_counter() - t
        size = os.path.getsize(path)
        t = time.perf_counter()
        batches = [b.arrays() for b in iter_batches(open_scans(path))]
        t_read = time.perf_counter() - t
        n_read = sum(b[0].shape[0] for b in batches)
        m = IMacMap(MapConfig())
        t = time.perf_counter()
        for b in batches:
            m.integrate_arrays(*b)
        t_int = time.perf_counter() - t
    paper = 570_000
    total = t_read + t_int
    rows.append(f"  {n_read} scans x 541 beams (log {size / 1e6:.0f} MB; sim {t_sim:.1f} s, "
                f"write {t_write:.1f} s, not counted)")
    rows.append(f"  read {t_read:.2f} s ({n_read / t_read:.0f} scans/s), integrate {t_int:.2f} s "
                f"({n_read / t_int:.0f} scans/s), both {total:.2f} s")
    rows.append(f"  extrapolated to {paper:,} scans: read {t_read / n_read * paper:.0f} s + "
                f"integrate {t_int / n_read * paper:.0f} s = {total / n_read * paper:.0f} s "
                f"(target <= 300 s)")
    return rows


_FIRST_CALL = """
import time
t0 = time.perf_counter()
import numpy as np
from imac import IMacMap, MapConfig, Scan
t1 = time.perf_counter()
m = IMacMap(MapConfig())
m.integrate(Scan(time=0.0, pose=(0.0, 0.0, 0.0), angles=np.linspace(-2, 2, 541),
                 ranges=np.full(541, 3.0)))
t2 = time.perf_counter()
print(f"{t1 - t0:.3f} {t2 - t1:.3f}")
"""


def section_cache() -> list[str]:
    out = []
    for label in ("run 1", "run 2"):
        env = dict(os.environ, NUMBA_DEBUG_CACHE="1")
        r = subprocess.run([sys.executable, "-c", _FIRST_CALL], capture_output=True, text=True,
                           check=True, env=env)
        lines = r.stdout.splitlines()
        imp, first = lines[-1].split()
        compiled = sum("data saved" in ln for ln in lines)  # a compile writes the cache
        loaded = sum("data loaded" in ln for ln in lines)
        out.append(f"  fresh process, {label}: import {float(imp):.2f} s, first integrate "
                   f"{float(first):.3f} s; kernels compiled {compiled}, loaded from cache "
                   f"{loaded}")
    return out


_BIG_MAP = """
import resource, time
import numpy as np
from imac import IMacMap, MapConfig, Scan
m = IMacMap(MapConfig())
ang = np.linspace(-2.35, 2.35, 541)
t = time.perf_counter()
for k, (x, y) in enumerate([(1.0, 1.0), (%(far)s, %(far)s)]):
    m.integrate(Scan(time=float(k), pose=(x, y, 0.0), angles=ang, ranges=np.full(541, 3.0)))
dt = time.perf_counter() - t
rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
print(m.state.window.n_cells, rss, dt)
"""


def section_big_map(far: float) -> list[str]:
    r = subprocess.run([sys.executable, "-c", _BIG_MAP % {"far": far}], capture_output=True,
                       text=True, check=True)
    n, rss, dt = r.stdout.split()
    n, rss = int(n), int(rss)
    return [f"  {n / 1e6:.0f} M cells ({m_shape(far)}): peak RSS {rss / 1e9:.2f} GB = "
            f"{rss / n:.1f} bytes/cell, built in {float(dt):.1f} s"]


def m_shape(far: float) -> str:
    return f"two scans {far:.0f} m apart in x and y"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small sizes (about a minute)")
    ap.add_argument("--time-bins-only", action="store_true",
                    help="only the time-bins section")
    opt = ap.parse_args()
    q = opt.quick
    import numba

    if opt.time_bins_only:
        print("time bins (steady state, medians of interleaved repetitions):", flush=True)
        print("\n".join(section_time_bins(600 if q else 1500, 3 if q else 5)), flush=True)
        return

    print(f"imac benchmark: numba {numba.__version__}, {os.cpu_count()} cpus, "
          f"{'quick' if q else 'full'} run", flush=True)
    print("kernel (steady state, medians of interleaved repetitions):", flush=True)
    rows = section_kernel(n_scans=600 if q else 1500, reps=3 if q else 5,
                          oct_step=30 if q else 10, ref_scans=2 if q else 4)
    print("\n".join(rows), flush=True)
    print("event record (default build vs record_events=False, interleaved):", flush=True)
    print("\n".join(section_events(n_scans=600 if q else 1500, reps=3 if q else 5)),
          flush=True)
    print("time bins (steady state, medians of interleaved repetitions):", flush=True)
    print("\n".join(section_time_bins(600 if q else 1500, 3 if q else 5)), flush=True)
    m = IMacMap(MapConfig())
    _, args = packed_sim(200, 541)
    m.integrate_arrays(*args)
    print("\n".join(section_memory(m)), flush=True)
    print("linearity:", flush=True)
    sizes = [1000, 2000, 4000] if q else [2000, 4000, 8000]
    print("\n".join(section_linear(sizes, reps=1 if q else 2)), flush=True)
    print("end to end (CARMEN log):", flush=True)
    print("\n".join(section_end_to_end(5000 if q else 30000)), flush=True)
    print("numba cache:", flush=True)
    print("\n".join(section_cache()), flush=True)
    print("big map:", flush=True)
    print("\n".join(section_big_map(100.0 if q else 500.0)), flush=True)


if __name__ == "__main__":
    main()
