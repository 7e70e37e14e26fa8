"""The viewer page: every layer of a map as colour indices, the cell state for the inspector.

Each layer is sent as one byte per cell (an index into a 256-entry palette; 255 is
"unknown / below the evidence gate"), north up, gzip-compressed and base64-encoded in its own
``<script type="application/x-imac-b64">`` element, decoded only when the layer is first
shown. The inspector reads the cell state itself (the four counters, observations, last state
and class code), so the numbers it shows are computed from the map's own counters with the
same float64 formulas as :class:`imac.map.CellChain`.
"""

from __future__ import annotations

import base64
import gzip
import html
import json
import os
import threading
import time
from collections.abc import Callable
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..classes import CLASS_COLORS, CLASS_NAMES
from ..errors import ImacError
from ..mapfile import atomic_write

if TYPE_CHECKING:
    from ..map import IMacMap

__all__ = ["DEFAULT_PREDICT_SCANS", "serve_viewer", "viewer_html", "viewer_layers",
           "write_viewer"]

DEFAULT_PREDICT_SCANS = 200
"""Scans ahead in the inspector's predicted-occupancy plot."""

ACTIVITY_HORIZONS = (8, 16, 32)
"""The ``activity_<N>`` layers offered (Fig. 8's horizons)."""

UNKNOWN = 255
_UNKNOWN_ON_GREY = (110, 160, 220)   # light blue: not a grey level
_UNKNOWN_ON_COLOUR = (150, 150, 150)  # mid grey: on no colour map used here
_DEFAULT_LAYER = "classes"
_FIRST = ("classes", "static_map", "lambda_entry", "lambda_exit", "stationary_occupied",
          "static_occupancy", "occupancy", "dynamics_cost", "baseline_map",
          "log_odds_occupancy", "observations")


def viewer_layers(m: IMacMap) -> list[str]:
    """The layer names the viewer offers for ``m``, from the map's own list of layers.

    A map that lists its layers (``m.layer_names()``, e.g. with time bins or objects) is
    asked; otherwise :data:`imac.map.LAYER_NAMES`, with ``activity_<N>`` as Fig. 8's
    horizons. The commonest layers come first.
    """
    lister = getattr(m, "layer_names", None)
    if callable(lister):
        names = [str(n) for n in lister()]
    else:
        from ..map import LAYER_NAMES

        names = []
        for n in LAYER_NAMES:
            if n == "activity_<N>":
                names += [f"activity_{h}" for h in ACTIVITY_HORIZONS]
            elif "<" not in n:
                names.append(n)
    first = [n for n in _FIRST if n in names]
    return first + [n for n in names if n not in first]


def _spec(name: str) -> Any:
    """The registry's entry of a layer (:data:`imac.layers.LAYERS`), None if it has none."""
    try:
        from ..layers import layer_spec
    except ImportError:  # pragma: no cover - a map package without the registry
        return None
    try:
        return layer_spec(name)
    except Exception:  # a layer the map computes that the registry does not list
        return None


def _kind(name: str, a: np.ndarray) -> str:
    if a.dtype == np.bool_:
        return "boolean"
    if name == "last_state":
        return "last_state"
    if name.startswith("activity_"):
        return "activity"
    spec = _spec(name)
    k = spec.kind if spec is not None else "probability"
    if k == "probability" and not np.issubdtype(a.dtype, np.floating):
        from ..export.layers import _auto_kind

        return _auto_kind(a)
    return k


def _lut(cmap: str, n: int = 255) -> list[tuple[int, int, int]]:
    from matplotlib import colormaps

    rgba = colormaps[cmap](np.linspace(0.0, 1.0, n))
    return [tuple(int(v) for v in np.rint(c[:3] * 255.0)) for c in rgba]


def _hex(c: str) -> tuple[int, int, int]:
    c = c.lstrip("#")
    return int(c[0:2], 16), int(c[2:4], 16), int(c[4:6], 16)


def _continuous(t: np.ndarray, known: np.ndarray) -> np.ndarray:
    """Index 0..254 for ``t`` in 0..1, 255 where not ``known``."""
    idx = np.rint(np.clip(np.where(known, t, 0.0), 0.0, 1.0) * 254.0).astype(np.uint8)
    idx[~known] = UNKNOWN
    return idx


def _encode(name: str, a: np.ndarray, gate: int, observations: np.ndarray | None = None
            ) -> tuple[np.ndarray, dict[str, Any]]:
    """``(uint8 indices, layer description)``: palette, legend, what unknown means.

    ``observations`` (per cell) greys out the rates (``lambda_*``) of cells below the
    evidence ``gate``, as activity and occupancy are: their rates are mostly the prior."""
    kind = _kind(name, a)
    below_gate = f"fewer than {gate} observations"
    unknown_text = "never observed"
    if kind == "classes":
        codes = a.astype(np.int64)
        idx = np.where((codes >= 0) & (codes < UNKNOWN), codes, UNKNOWN).astype(np.uint8)
        palette = [(255, 0, 255)] * 256
        counts = np.bincount(idx.ravel(), minlength=256)
        items = []
        for code, colour in CLASS_COLORS.items():
            palette[code] = _hex(colour)
            items.append({"index": code, "label": CLASS_NAMES[code],
                          "count": int(counts[code])})
        return idx, {"kind": kind, "palette": palette, "legend": {"type": "categories",
                                                                   "items": items}}
    if kind in ("trinary", "last_state", "boolean"):
        v = a.astype(np.int64)
        idx = np.full(a.shape, UNKNOWN, np.uint8)
        if kind == "boolean":
            idx[v == 0], idx[v == 1] = 0, 1
            labels = ["no", "yes"]
        else:
            occ = 1 if kind == "last_state" else 100
            idx[v == 0], idx[v == occ] = 0, 1
            labels = ["free", "occupied"]
        palette = [_UNKNOWN_ON_COLOUR] * 256
        palette[0], palette[1] = (255, 255, 255), (0, 0, 0)
        counts = np.bincount(idx.ravel(), minlength=256)
        items = [{"index": i, "label": labels[i], "count": int(counts[i])} for i in (0, 1)]
        if kind != "boolean":
            items.append({"index": UNKNOWN, "label": unknown_text,
                          "count": int(counts[UNKNOWN])})
        return idx, {"kind": kind, "palette": palette, "legend": {"type": "categories",
                                                                   "items": items}}
    f = a.astype(np.float64)
    if kind == "cost":
        known = f >= 0
        t = f / 100.0
        cmap, lo, hi, log = "magma_r", 0.0, 100.0, False
        unit = "cost 0..100: state changes per scan, 1e-4..1e-1 on a log scale"
        unknown_text = below_gate
        colour_unknown = _UNKNOWN_ON_GREY  # magma runs from black to near white: blue apart
    elif kind == "rate":
        known = np.isfinite(f)
        if observations is not None:
            known &= observations >= gate
            unknown_text = f"{below_gate} (the rate is mostly the prior)"
        lo, hi = 1e-4, 1.0
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (np.log10(np.maximum(f, lo)) - np.log10(lo)) / (np.log10(hi) - np.log10(lo))
        cmap, log, unit = "viridis", True, "per scan (log scale)"
        colour_unknown = _UNKNOWN_ON_COLOUR
    elif kind == "count":
        known = np.isfinite(f) & (f > 0)
        lo = 1.0
        hi = max(float(f[known].max()) if known.any() else 10.0, 10.0)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (np.log10(np.maximum(f, lo)) - np.log10(lo)) / (np.log10(hi) - np.log10(lo))
        cmap, log, unit = "viridis", True, "count (log scale)"
        colour_unknown = _UNKNOWN_ON_COLOUR
    elif kind == "activity":
        known = np.isfinite(f)
        lo, hi, t = 0.0, 1.0, f
        from ..export.layers import ACTIVITY_CMAP

        cmap, log, unit = ACTIVITY_CMAP, False, "1 keeps state, 0.5 converged, 0 alternates"
        unknown_text = below_gate
        colour_unknown = _UNKNOWN_ON_COLOUR
    else:  # probability
        known = np.isfinite(f)
        lo, hi, t = 0.0, 1.0, f
        cmap, log, unit = "gray_r", False, "P(occupied)"
        if name == "occupancy":
            unknown_text = below_gate
        colour_unknown = _UNKNOWN_ON_GREY
    idx = _continuous(t, known)
    palette = [*_lut(cmap), colour_unknown]
    n_unknown = int((idx == UNKNOWN).sum())
    return idx, {"kind": kind, "palette": palette,
                 "legend": {"type": "colourbar", "min": lo, "max": hi, "log": log,
                            "unit": unit, "unknown": unknown_text,
                            "unknown_count": n_unknown}}


def _blob(a: np.ndarray) -> str:
    data = np.ascontiguousarray(a).tobytes()
    packed = gzip.compress(data, compresslevel=1, mtime=0)  # 4x faster than 6, ~15 % larger
    return base64.b64encode(packed).decode("ascii")


def viewer_html(m: IMacMap, *, title: str | None = None,
                predict_scans: int = DEFAULT_PREDICT_SCANS,
                layers: list[str] | None = None) -> str:
    """The viewer page of ``m`` as one self-contained HTML string (loads nothing else).

    ``layers`` defaults to :func:`viewer_layers`; ``predict_scans`` is the horizon of the
    inspector's predicted-occupancy plot (scans).
    """
    h, w = m.shape
    gate = max(int(m.config.min_observations), 1)
    names = viewer_layers(m) if layers is None else list(layers)
    blobs: list[str] = []

    def add(a: np.ndarray) -> str:
        blobs.append(_blob(a))
        return f"blob{len(blobs) - 1}"

    layer_meta = []
    for name in names:
        a = np.asarray(m.layer(name))
        if a.shape != (h, w):
            continue  # not a grid layer
        idx, desc = _encode(name, a, gate, np.asarray(m.state.observations))
        desc["palette"] = base64.b64encode(
            bytes(v for c in desc["palette"] for v in c)).decode("ascii")
        spec = _spec(name)
        if spec is not None:
            desc["description"] = f"{spec.description} [{spec.unit}]"
        layer_meta.append({"name": name, "blob": add(idx[::-1]), **desc})
    st = m.state
    counter = st.alpha_entry.dtype.name
    cells = {
        "alpha_entry": {"blob": add(st.alpha_entry[::-1]), "dtype": counter},
        "beta_entry": {"blob": add(st.beta_entry[::-1]), "dtype": counter},
        "alpha_exit": {"blob": add(st.alpha_exit[::-1]), "dtype": counter},
        "beta_exit": {"blob": add(st.beta_exit[::-1]), "dtype": counter},
        "observations": {"blob": add(st.observations[::-1].astype(np.uint32)),
                         "dtype": "uint32"},
        "last_state": {"blob": add(st.last_state[::-1].astype(np.int8)), "dtype": "int8"},
        "classes": {"blob": add(np.asarray(m.layer("classes"))[::-1].astype(np.uint8)),
                    "dtype": "uint8"},
    }
    meta = {
        "title": title or "imac map",
        "width": int(w), "height": int(h), "resolution": float(m.resolution),
        "origin": [float(m.origin[0]), float(m.origin[1])],
        "origin_cell": [int(m.origin_cell[0]), int(m.origin_cell[1])],
        "n_scans": int(m.n_scans), "min_observations": gate,
        "converge_eps": 0.01, "predict_scans": int(predict_scans),
        "class_names": {str(k): v for k, v in CLASS_NAMES.items()},
        "default_layer": _DEFAULT_LAYER if _DEFAULT_LAYER in names else
        (layer_meta[0]["name"] if layer_meta else None),
        "layers": layer_meta, "cells": cells,
    }
    pkg = resources.files("imac.viewer")
    template = pkg.joinpath("viewer.html").read_text(encoding="utf-8")
    script = pkg.joinpath("viewer.js").read_text(encoding="utf-8")
    meta_json = json.dumps(meta, separators=(",", ":")).replace("</", "<\\/")
    blob_tags = "\n".join(f'<script type="application/x-imac-b64" id="blob{i}">{b}</script>'
                          for i, b in enumerate(blobs))
    page = template.replace("{{TITLE}}", html.escape(meta["title"]))
    page = page.replace("{{META}}", meta_json)
    page = page.replace("{{BLOBS}}", blob_tags)
    return page.replace("{{SCRIPT}}", script.replace("</script", "<\\/script"))


def write_viewer(m: IMacMap, path: str | os.PathLike[str], **kwargs: Any) -> Path:
    """Write the viewer page of ``m`` to ``path`` atomically; return the path."""
    text = viewer_html(m, **kwargs)
    path = Path(path)
    with atomic_write(path, "w") as fh:
        fh.write(text)
    return path


def serve_viewer(page: str, *, port: int = 0, open_browser: bool = True,
                 ready: Callable[[str], None] | None = None,
                 stop: threading.Event | None = None) -> None:
    """Serve ``page`` on ``http://127.0.0.1:PORT/`` until ``stop`` is set or Ctrl-C.

    ``port`` 0 picks a free port; ``ready`` is called with the URL once it listens, and the
    default browser is opened there when ``open_browser``.
    """
    from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

    body = page.encode("utf-8")

    class Handler(BaseHTTPRequestHandler):
        def do_GET(self) -> None:  # http.server calls it by this name
            if self.path.split("?")[0] not in ("/", "/index.html"):
                self.send_error(404)
                return
            self.send_response(200)
            self.send_header("Content-Type", "text/html; charset=utf-8")
            self.send_header("Content-Length", str(len(body)))
            self.send_header("Cache-Control", "no-store")
            self.end_headers()
            self.wfile.write(body)

        def log_message(self, *args: Any) -> None:
            pass

    try:
        server = ThreadingHTTPServer(("127.0.0.1", port), Handler)
    except OSError as exc:  # busy, or a privileged port: name it
        raise ImacError(f"cannot serve on 127.0.0.1:{port}: {exc.strerror or exc} (pick "
                        "another --port, or 0 for a free one)") from None
    url = f"http://127.0.0.1:{server.server_address[1]}/"
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        if ready is not None:
            ready(url)
        if open_browser:
            import webbrowser

            webbrowser.open(url)
        while stop is None or not stop.is_set():
            time.sleep(0.2)
    finally:
        server.shutdown()
        server.server_close()
