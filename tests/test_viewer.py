"""The viewer page without a browser: self-contained, every layer, served on 127.0.0.1, CLI."""

from __future__ import annotations

import base64
import gzip
import json
import re
import threading
import urllib.request

import numpy as np
import pytest

from imac.cli import main


@pytest.fixture(scope="module")
def page(room_map):
    from imac.viewer import viewer_html

    return viewer_html(room_map, title="room")


def _meta(page: str) -> dict:
    text = re.search(r'<script type="application/json" id="imac-meta">(.*?)</script>', page,
                     re.S).group(1)
    return json.loads(text)


def _blob(page: str, blob: str) -> bytes:
    text = re.search(rf'<script type="application/x-imac-b64" id="{blob}">(.*?)</script>',
                     page, re.S).group(1)
    return gzip.decompress(base64.b64decode(text))


def test_page_loads_nothing_from_elsewhere(page):
    # no element points anywhere: no src/href attribute, no url(), no import, and a CSP that
    # forbids any connection
    assert not re.search(r"\b(src|href)\s*=", page)
    assert "url(" not in page
    assert not re.search(r"\bimport\s*\(|\bfetch\s*\(|XMLHttpRequest|WebSocket", page)
    assert "default-src 'none'" in page and "connect-src 'none'" in page


def test_layers_decode_to_the_maps_layers(page, room_map):
    from imac.viewer import viewer_layers

    meta = _meta(page)
    names = [lay["name"] for lay in meta["layers"]]
    assert names == viewer_layers(room_map)
    h, w = room_map.shape
    by = {lay["name"]: lay for lay in meta["layers"]}
    # static_map: index 0 free, 1 occupied, 255 unknown, north up
    idx = np.frombuffer(_blob(page, by["static_map"]["blob"]), np.uint8).reshape(h, w)[::-1]
    sm = room_map.layer("static_map")
    assert np.array_equal(idx == 1, sm == 100)
    assert np.array_equal(idx == 0, sm == 0)
    assert np.array_equal(idx == 255, sm == -1)
    # a rate: unknown exactly where the layer is NaN or the cell is below the evidence
    # gate (its rate is mostly the prior), brighter index for a larger rate
    idx = np.frombuffer(_blob(page, by["lambda_exit"]["blob"]), np.uint8).reshape(h, w)[::-1]
    lx = room_map.layer("lambda_exit")
    below = room_map.state.observations < max(room_map.config.min_observations, 1)
    assert below.any() and (~below).any()
    assert np.array_equal(idx == 255, np.isnan(lx) | below)
    assert "fewer than" in by["lambda_exit"]["legend"]["unknown"]
    known = ~(np.isnan(lx) | below)
    order = np.argsort(lx[known])
    assert np.all(np.diff(idx[known][order].astype(int)) >= 0)
    # the inspector's counters are the map's own, bit for bit
    cells = meta["cells"]
    ae = np.frombuffer(_blob(page, cells["alpha_entry"]["blob"]),
                       cells["alpha_entry"]["dtype"]).reshape(h, w)[::-1]
    assert np.array_equal(ae, room_map.state.alpha_entry)


def test_layer_list_comes_from_the_map(room_map):
    """A map that lists its own layers (later layers: time bins, objects) gets them shown."""
    from imac.viewer import viewer_html, viewer_layers

    class WithBins(type(room_map)):
        def layer_names(self):
            return ["static_map", "time_bin_3"]

        def layer(self, name):
            if name == "time_bin_3":
                return np.where(self.state.observations > 0, 0.25, np.nan)
            return super().layer(name)

    m = WithBins(room_map.config)
    m._state, m.n_scans = room_map.state, room_map.n_scans
    assert viewer_layers(m) == ["static_map", "time_bin_3"]
    names = [lay["name"] for lay in _meta(viewer_html(m))["layers"]]
    assert names == ["static_map", "time_bin_3"]


def test_activity_is_unknown_below_the_evidence_gate(room_map):
    obs = room_map.layer("observations")
    gate = room_map.config.min_observations
    act = room_map.layer("activity_16")
    assert ((obs > 0) & (obs < gate)).any()
    assert np.all(np.isnan(act[obs < gate]))
    assert np.all(np.isfinite(act[obs >= gate]))


def test_serve_viewer_on_loopback():
    from imac.viewer import serve_viewer

    stop = threading.Event()
    urls: list[str] = []
    got = threading.Event()

    def ready(url: str) -> None:
        urls.append(url)
        got.set()

    t = threading.Thread(target=serve_viewer, args=("<html>hello</html>",),
                         kwargs={"open_browser": False, "ready": ready, "stop": stop})
    t.start()
    try:
        assert got.wait(10)
        assert urls[0].startswith("http://127.0.0.1:")
        with urllib.request.urlopen(urls[0], timeout=10) as r:
            assert r.read() == b"<html>hello</html>"
        with pytest.raises(urllib.error.HTTPError):
            urllib.request.urlopen(urls[0] + "other", timeout=10)
    finally:
        stop.set()
        t.join(10)
    assert not t.is_alive()


def test_cli_view_html(tmp_path, room_map, capsys):
    room_map.save(tmp_path / "m.npz")
    out = tmp_path / "v.html"
    assert main(["view", str(tmp_path / "m.npz"), "--html", str(out)]) == 0
    text = out.read_text()
    assert _meta(text)["width"] == room_map.shape[1]
    assert main(["view", str(tmp_path / "missing.npz"), "--html", str(out)]) == 1
    assert "missing.npz" in capsys.readouterr().err
    assert main(["view", str(tmp_path / "m.npz"), "--port", "70000"]) == 2


def test_cli_view_serves_until_ctrl_c(tmp_path, room_map):
    import signal
    import subprocess
    import sys

    room_map.save(tmp_path / "m.npz")
    p = subprocess.Popen([sys.executable, "-c", "import sys; from imac.cli import main; "
                          "sys.exit(main(sys.argv[1:]))", "view", str(tmp_path / "m.npz"),
                          "--no-browser"], stderr=subprocess.PIPE, text=True)
    try:
        line = p.stderr.readline()
        url = re.search(r"http://127\.0\.0\.1:\d+/", line).group(0)
        with urllib.request.urlopen(url, timeout=10) as r:
            assert _meta(r.read().decode())["height"] == room_map.shape[0]
        p.send_signal(signal.SIGINT)
        assert p.wait(20) == 130
    finally:
        if p.poll() is None:
            p.kill()


def test_busy_port_is_named(tmp_path, room_map, capsys):
    import socket

    from imac.cli import main

    room_map.save(tmp_path / "m.npz")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen(1)
        port = s.getsockname()[1]
        assert main(["view", str(tmp_path / "m.npz"), "--port", str(port),
                     "--no-browser"]) == 1
    err = capsys.readouterr().err.strip()
    assert f"127.0.0.1:{port}" in err and len(err.splitlines()) == 1
