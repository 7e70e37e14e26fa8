"""Viewer page size and load time in headless Chromium (``make bench`` runs it after run.py).

Maps: the ``demo`` preset's map (simulated and built here unless a map is given with
``--demo MAP.npz``), FR079 when ``--fr079 MAP.npz`` is given, and maps tiled from the demo
map's cell state to 1,200 x 850 cells (the issue's target: open in under 2 s) and to
10^7 cells (3,163 x 3,163). For each: the page's size, the time to write it (Python), and in
Chromium (Debian's, /usr/bin/chromium, launched as the tests do) the time from navigation to
the first rendered layer (``data-load-ms``: parsing the page included) and to the inspector's
cell data being decoded; medians of ``--repeat`` loads, each in a fresh page.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from imac import IMacMap, MapConfig
from imac.geometry import GridWindow
from imac.state import CellState
from imac.viewer import write_viewer

FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync"]


def tiled(m: IMacMap, height: int, width: int) -> IMacMap:
    """A map of ``height x width`` cells whose state repeats ``m``'s (a stand-in of that size)."""
    st = m.state
    reps = (-(-height // st.window.height), -(-width // st.window.width))

    def tile(a: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(np.tile(a, reps)[:height, :width])

    win = GridWindow(0, 0, width, height, m.resolution)
    out = IMacMap(m.config)
    out._state = CellState(win, *(tile(getattr(st, f)) for f in (
        "alpha_entry", "beta_entry", "alpha_exit", "beta_exit", "last_state", "observations",
        "log_odds")))
    out._mark = np.zeros(win.n_cells, np.uint8)
    out.n_scans = m.n_scans
    return out


def demo_map(tmp: Path) -> IMacMap:
    from imac.build import build_map
    from imac.sim.files import simulate_to

    log, _ = simulate_to("demo", tmp / "sim", seed=7, resolution=0.05)
    return build_map([log], tmp / "demo.npz", MapConfig.robust(resolution=0.05),
                     reader_options={})


def load_times(page_path: Path, repeat: int) -> tuple[float, float]:
    from playwright.sync_api import sync_playwright

    first, cells = [], []
    with sync_playwright() as p, tempfile.TemporaryDirectory() as profile:
        ctx = p.chromium.launch_persistent_context(
            profile, executable_path="/usr/bin/chromium", args=FLAGS, headless=True,
            viewport={"width": 1400, "height": 900})
        for _ in range(repeat):
            page = ctx.new_page()
            t0 = time.perf_counter()
            page.goto(page_path.resolve().as_uri(), timeout=120000)
            page.wait_for_selector("body[data-ready='1']", timeout=120000)
            first.append(float(page.evaluate("document.body.dataset.loadMs")) / 1e3)
            page.wait_for_selector("body[data-cells-ready='1']", timeout=120000)
            cells.append(time.perf_counter() - t0)
            page.close()
        ctx.close()
    return statistics.median(first), statistics.median(cells)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--demo", type=Path, help="the demo map (default: simulate and build)")
    ap.add_argument("--fr079", type=Path, help="a map of FR079 to measure as well")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="skip the 10^7-cell map")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        demo = IMacMap.load(args.demo) if args.demo else demo_map(tmp)
        maps = [("demo", demo)]
        if args.fr079:
            maps.append(("FR079", IMacMap.load(args.fr079)))
        maps.append(("1,200 x 850", tiled(demo, 850, 1200)))
        if not args.quick:
            maps.append(("10^7 cells", tiled(demo, 3163, 3163)))
        print(f"{'map':<14} {'cells':>12} {'page MB':>8} {'write s':>8} {'first layer s':>14} "
              f"{'inspector ready s':>18}")
        for name, m in maps:
            path = tmp / f"{name.replace(' ', '_').replace(',', '')}.html"
            t0 = time.perf_counter()
            write_viewer(m, path)
            wt = time.perf_counter() - t0
            first, cells = load_times(path, args.repeat)
            h, w = m.shape
            print(f"{name:<14} {h * w:>12,} {path.stat().st_size / 1e6:>8.1f} {wt:>8.2f} "
                  f"{first:>14.2f} {cells:>18.2f}", flush=True)


if __name__ == "__main__":
    main()
