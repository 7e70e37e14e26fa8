"""``imac view``: one self-contained HTML page that shows every layer of a map.

:func:`viewer_html` renders the page (no network: the script, the styles and every layer are
embedded, gzip-compressed and base64-encoded); :func:`write_viewer` writes it atomically and
:func:`serve_viewer` serves it on 127.0.0.1. The drawing is plain canvas 2-D (``viewer.js``,
package data): see docs/ARCHITECTURE.md for why.
"""

from __future__ import annotations

from .page import DEFAULT_PREDICT_SCANS, serve_viewer, viewer_html, viewer_layers, write_viewer

__all__ = ["DEFAULT_PREDICT_SCANS", "serve_viewer", "viewer_html", "viewer_layers",
           "write_viewer"]
