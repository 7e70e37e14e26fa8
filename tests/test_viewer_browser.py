"""The viewer page in a real browser: Debian's headless Chromium driven by playwright.

The page of a small map with a door is opened from a file with every request recorded (and any
that is not the page itself refused): it must render a non-blank map, offer every layer by
name, change its pixels when the layer changes, and its inspector must show the numbers of
``m.cell(x, y)`` for sampled cells, reached with the mouse at the cells' pixels.
"""

from __future__ import annotations

import io
import math
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pytest

from _scenes import static_room_scans

CHROMIUM = "/usr/bin/chromium"
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync"]


def _browser_missing() -> str | None:
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return "playwright is not installed (make test installs the test extras)"
    if not Path(CHROMIUM).exists() and shutil.which("chromium") is None:
        return ("Debian's chromium is not installed (make test installs it with apt-get when "
                "run as root; run `apt-get install chromium`)")
    return None


pytestmark = pytest.mark.skipif(_browser_missing() is not None,
                                reason=_browser_missing() or "")


@pytest.fixture(scope="module")
def door_map():
    from imac import IMacMap, MapConfig

    m = IMacMap(MapConfig(resolution=0.1, max_range=8.0))
    m.integrate_many(static_room_scans(600, door=True, seed=3))
    return m


@pytest.fixture(scope="module")
def page_file(door_map, tmp_path_factory):
    from imac.viewer import write_viewer

    return write_viewer(door_map, tmp_path_factory.mktemp("view") / "door.html",
                        title="door room")


@pytest.fixture(scope="module")
def browser_page(page_file):
    from playwright.sync_api import sync_playwright

    requests: list[str] = []
    errors: list[str] = []
    with sync_playwright() as p, tempfile.TemporaryDirectory() as profile:
        ctx = p.chromium.launch_persistent_context(
            profile, executable_path=CHROMIUM if Path(CHROMIUM).exists()
            else shutil.which("chromium"), args=FLAGS, headless=True,
            viewport={"width": 1100, "height": 760})
        own = page_file.resolve().as_uri()

        def route(r):  # record everything; only the page itself may load
            requests.append(r.request.url)
            if r.request.url == own:
                r.continue_()
            else:
                r.abort()

        ctx.route("**/*", route)
        page = ctx.pages[0] if ctx.pages else ctx.new_page()
        page.on("request", lambda r: requests.append(r.url))
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.goto(own)
        page.wait_for_selector("body[data-ready='1']", timeout=20000)
        page.wait_for_selector("body[data-cells-ready='1']", timeout=20000)
        yield page, requests, errors, own
        ctx.close()


def _canvas_pixels(page) -> np.ndarray:
    from PIL import Image

    png = page.locator("#map").screenshot()
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))


def test_renders_every_layer_by_name_and_nothing_leaves(browser_page, door_map):
    from imac.viewer import viewer_layers

    page, requests, errors, own = browser_page
    assert errors == []
    offered = page.eval_on_selector_all("#layers input", "els => els.map(e => e.value)")
    assert offered == viewer_layers(door_map)
    assert {"classes", "static_map", "lambda_entry", "dynamics_cost", "baseline_map",
            "occupancy", "activity_8"} <= set(offered)
    px = _canvas_pixels(page)
    colours = np.unique(px.reshape(-1, 3), axis=0)
    assert len(colours) >= 4  # background, unknown, free, occupied at least
    page.locator("#layers input[value='static_map']").check()
    page.wait_for_selector("body[data-layer='static_map']")
    # static map: free white, occupied black, in the proportions of the map's own layer
    sm = door_map.layer("static_map")
    px = _canvas_pixels(page)
    white = (px == 255).all(axis=2).sum()
    black = (px == 0).all(axis=2).sum()
    ratio_page = black / white
    ratio_map = (sm == 100).sum() / (sm == 0).sum()
    assert ratio_page == pytest.approx(ratio_map, rel=0.35)
    assert set(requests) == {own}  # every request was the page itself


def test_switching_layers_changes_pixels(browser_page):
    page = browser_page[0]
    seen = []
    for name in ("classes", "lambda_entry", "dynamics_cost", "observations"):
        page.evaluate(f"imacViewer.setLayer('{name}')")
        page.wait_for_selector(f"body[data-layer='{name}']")
        seen.append(_canvas_pixels(page))
    for a, b in zip(seen, seen[1:]):
        assert (np.abs(a.astype(int) - b.astype(int)).sum(axis=2) > 0).mean() > 0.01


def test_class_legend_counts_equal_the_map(browser_page, door_map):
    from imac.classes import CLASS_NAMES

    page = browser_page[0]
    page.evaluate("imacViewer.setLayer('classes')")
    got = page.eval_on_selector_all(
        "#legend .item", "els => els.map(e => [e.dataset.label, Number(e.dataset.count)])")
    hist = np.bincount(door_map.layer("classes").ravel(), minlength=len(CLASS_NAMES))
    assert dict(got) == {CLASS_NAMES[i]: int(hist[i]) for i in CLASS_NAMES}


def _cells_to_sample(m) -> list[tuple[int, int]]:
    """A wall cell, a floor cell, door cells (changing), a never-observed cell and one
    observed but below the evidence gate."""
    rng = np.random.default_rng(0)
    cls = m.layer("classes")
    obs = np.asarray(m.layer("observations"))
    picks = []
    for mask in [cls == code for code in (1, 2, 3, 4, 5, 6)] + [
            obs == 0, (obs > 0) & (obs < m.config.min_observations)]:
        rr, cc = np.nonzero(mask)
        if rr.size:
            k = rng.integers(rr.size)
            picks.append((int(rr[k]), int(cc[k])))
    return picks


def test_inspector_equals_cell_chain(browser_page, door_map):
    page = browser_page[0]
    m = door_map
    n_pred = int(page.evaluate("imacViewer.meta.predict_scans"))
    assert len(_cells_to_sample(m)) >= 3
    for row, col in _cells_to_sample(m):
        page.evaluate(f"imacViewer.zoomToCell({row}, {col}, 24)")
        page.wait_for_timeout(50)
        x, y = page.evaluate(f"imacViewer.cellToClient({row}, {col})")
        page.mouse.move(x, y)
        page.mouse.click(x, y)  # pin it
        page.wait_for_selector(f"#inspector[data-row='{row}'][data-col='{col}']")
        vals = dict(page.eval_on_selector_all(
            "#inspector tr", "els => els.map(e => [e.dataset.key, "
            "e.querySelector('td').dataset.value])"))
        wx = m.origin[0] + (col + 0.5) * m.resolution
        wy = m.origin[1] + (row + 0.5) * m.resolution
        c = m.cell(wx, wy)
        assert (c.row, c.col) == (row, col)
        assert float(vals["x"]) == pytest.approx(wx, abs=1e-9)
        assert float(vals["y"]) == pytest.approx(wy, abs=1e-9)
        assert int(vals["observations"]) == c.observations
        evidence = page.get_attribute("#inspector", "data-evidence")
        if c.observations == 0:  # no chain: the prior's rates are no evidence
            assert evidence == "never_observed"
            assert "never observed" in page.inner_text("#inspector")
            assert "lambda_entry" not in vals and page.locator("#predict").count() == 0
            page.mouse.click(x, y)
            continue
        gate = m.config.min_observations
        assert evidence == ("below_gate" if c.observations < gate else "gated")
        assert float(vals["observations_free"]) == c.observations_free
        assert float(vals["observations_occupied"]) == c.observations_occupied
        assert float(vals["lambda_entry"]) == c.lambda_entry
        assert float(vals["lambda_exit"]) == c.lambda_exit
        assert vals["class_name"] == c.class_name
        assert int(vals["last_state"]) == c.last_state
        assert float(vals["stationary_occupied"]) == pytest.approx(c.stationary()[1],
                                                                   rel=1e-12)
        steps = c.steps_to_converge(0.01)
        got = float(vals["steps_to_converge"]) if vals["steps_to_converge"] != "Infinity" \
            else math.inf
        assert got == steps
        series = page.evaluate("JSON.parse(document.querySelector('#inspector')"
                               ".dataset.predict)")
        assert len(series) == n_pred + 1
        for n in (0, 1, 7, n_pred):
            assert series[n] == pytest.approx(c.predict(n)[1], rel=1e-9, abs=1e-12)
        page.mouse.click(x, y)  # release the pin


def test_zoom_reaches_single_cells_and_pans(browser_page, door_map):
    page = browser_page[0]
    page.evaluate("imacViewer.fit()")
    page.wait_for_timeout(50)
    box = page.locator("#map").bounding_box()
    cx, cy = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    page.mouse.move(cx, cy)
    for _ in range(12):
        page.mouse.wheel(0, -400)
    page.wait_for_timeout(100)
    view = page.evaluate("imacViewer.view()")
    assert view["scale"] >= 32  # a cell is at least 32 px wide
    ox = view["ox"]
    page.mouse.move(cx, cy)
    page.mouse.down()
    page.mouse.move(cx + 120, cy, steps=4)
    page.mouse.up()
    assert page.evaluate("imacViewer.view()")["ox"] == pytest.approx(ox + 120, abs=1)


def _asymmetric_cells(a: np.ndarray, n: int = 8) -> list[tuple[int, int]]:
    """Cells whose value differs from the cell mirrored north-south and from the one
    mirrored east-west: a page drawn upside down (or mirrored) shows another colour there."""
    r, c = np.nonzero((a != a[::-1, :]) & (a != a[:, ::-1]))
    rng = np.random.default_rng(1)
    k = rng.choice(r.size, size=min(n, r.size), replace=False)
    return [(int(r[i]), int(c[i])) for i in k]


@pytest.mark.parametrize("name", ["classes", "static_map", "lambda_exit"])
def test_cells_are_drawn_right_way_up(browser_page, door_map, name):
    """The colour at a cell's client position is the palette colour of m.layer(L)[row, col]
    (row 0 = south, at the bottom of the screen)."""
    from PIL import Image

    from imac.viewer.page import _encode

    page = browser_page[0]
    idx, desc = _encode(name, np.asarray(door_map.layer(name)),
                        door_map.config.min_observations,
                        np.asarray(door_map.state.observations))
    page.evaluate(f"imacViewer.setLayer('{name}')")
    page.wait_for_selector(f"body[data-layer='{name}']")
    cells = _asymmetric_cells(idx)
    assert len(cells) >= 4
    page.mouse.move(0, 0)  # no hover outline near the sampled cells
    for row, col in cells:
        page.evaluate(f"imacViewer.zoomToCell({row}, {col}, 16)")
        page.wait_for_timeout(60)
        x, y = page.evaluate(f"imacViewer.cellToClient({row}, {col})")
        png = page.screenshot(clip={"x": x - 1, "y": y - 1, "width": 3, "height": 3})
        got = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))[1, 1]
        want = desc["palette"][int(idx[row, col])]
        assert tuple(int(v) for v in got) == tuple(want), (name, row, col)

