"""Screenshot of the viewer page of a map in headless Chromium (the README's figures).

    python benchmarks/viewer_screenshot.py MAP.npz OUT.png [--layer classes] [--cell X,Y]
        [--zoom PX]

Opens ``imac view MAP --html`` in Debian's chromium (as the tests do), shows ``--layer``,
pins the inspector on the cell at world point ``--cell`` (default: the most dynamic cell) and
writes a 1,400 x 900 screenshot. ``--zoom`` is the cell size in pixels around that cell
(default: the whole map fitted).
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from imac import IMacMap
from imac.viewer import write_viewer

FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("map", type=Path)
    ap.add_argument("out", type=Path)
    ap.add_argument("--layer", default="classes")
    ap.add_argument("--cell", help="X,Y in metres of the cell to pin")
    ap.add_argument("--zoom", type=float, default=0.0)
    ap.add_argument("--title", default=None)
    args = ap.parse_args()
    from playwright.sync_api import sync_playwright

    m = IMacMap.load(args.map)
    if args.cell:
        x, y = (float(v) for v in args.cell.split(","))
        row, col = m.row_col(x, y)
    else:
        cost = m.layer("dynamics_cost").astype(float)
        row, col = (int(v) for v in np.unravel_index(np.argmax(cost), cost.shape))
    with tempfile.TemporaryDirectory() as d, sync_playwright() as p:
        page_path = write_viewer(m, Path(d) / "v.html", title=args.title or args.map.name)
        ctx = p.chromium.launch_persistent_context(
            str(Path(d) / "profile"), executable_path="/usr/bin/chromium", args=FLAGS,
            headless=True, viewport={"width": 1400, "height": 900})
        page = ctx.new_page()
        page.goto(page_path.resolve().as_uri())
        page.wait_for_selector("body[data-cells-ready='1']", timeout=60000)
        page.evaluate(f"imacViewer.setLayer('{args.layer}')")
        if args.zoom:
            page.evaluate(f"imacViewer.zoomToCell({row}, {col}, {args.zoom})")
        page.wait_for_timeout(200)
        cx, cy = page.evaluate(f"imacViewer.cellToClient({row}, {col})")
        page.mouse.click(cx, cy)
        page.wait_for_timeout(200)
        page.screenshot(path=str(args.out))
        ctx.close()
    print(f"{args.out}: layer {args.layer}, cell [row {row}, col {col}]")


if __name__ == "__main__":
    main()
