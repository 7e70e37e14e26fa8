"""The viewer page of a map with no cells, in Debian's headless Chromium (its own module:
playwright's sync API cannot start while test_viewer_browser's module browser is open)."""

from __future__ import annotations

import math
import shutil
import tempfile
from pathlib import Path

import pytest

from test_viewer_browser import CHROMIUM, FLAGS, _browser_missing

pytestmark = pytest.mark.skipif(_browser_missing() is not None,
                                reason=_browser_missing() or "")


def test_empty_map_page_has_finite_scale(tmp_path):
    """A map with no cells: the page loads without errors and its view has numbers."""
    from playwright.sync_api import sync_playwright

    from imac import IMacMap, MapConfig
    from imac.viewer import write_viewer

    page_file = write_viewer(IMacMap(MapConfig()), tmp_path / "empty.html")
    errors: list[str] = []
    with sync_playwright() as p, tempfile.TemporaryDirectory() as profile:
        ctx = p.chromium.launch_persistent_context(
            profile, executable_path=CHROMIUM if Path(CHROMIUM).exists()
            else shutil.which("chromium"), args=FLAGS, headless=True,
            viewport={"width": 800, "height": 600})
        try:
            page = ctx.pages[0] if ctx.pages else ctx.new_page()
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.goto(page_file.resolve().as_uri())
            page.wait_for_selector("body[data-ready='1']", timeout=20000)
            view = page.evaluate("imacViewer.view()")
            page.mouse.wheel(0, -400)
            page.wait_for_timeout(50)
            after = page.evaluate("imacViewer.view()")
        finally:
            ctx.close()
    assert errors == []
    for v in (view, after):
        assert all(isinstance(v[k], (int, float)) and math.isfinite(v[k])
                   for k in ("scale", "ox", "oy"))
