"""The legend of a quick-look PNG: a colour bar (or the class colours) as ``PREFIX.legend.png``.

The quick look itself stays pixel exact (one cell per pixel, no axes); its legend is a small
image beside it with the same colours: the colour bar with its scale (log for rates and
counts) and units, or one swatch per category with its cell count, and the colour of unknown
cells with what unknown means for that layer.
"""

from __future__ import annotations

import io
import os
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..classes import CLASS_COLORS, CLASS_NAMES
from ..mapfile import atomic_write

if TYPE_CHECKING:
    from ..map import IMacMap

__all__ = ["legend_path", "write_png_legend"]


def legend_path(png: str | os.PathLike[str]) -> Path:
    """``X.legend.png`` beside the quick look ``X.png``."""
    p = Path(png)
    return p.with_name(p.stem + ".legend.png")


def write_png_legend(m: IMacMap, layer: str, png: str | os.PathLike[str]) -> Path:
    """Write the legend of the quick look ``png`` of ``layer`` (colours as
    :func:`imac.export.layers.render_layer` draws them); return its path."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.colors import ListedColormap, LogNorm, Normalize
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch

    from .layers import layer_cmap, layer_kind, render_layer

    kind = "trinary" if layer == "last_state" else layer_kind(layer)
    a = m.layer(layer)
    gate = m.config.min_observations
    below = {"occupancy": f"fewer than {gate} observations",
             "dynamics_cost": f"fewer than {gate} observations"}.get(
        layer, f"fewer than {gate} observations" if layer.startswith("activity_")
        else "never observed")

    def swatch(value: float | int, dtype: type = float) -> str:
        rgb = render_layer(np.array([[value]], dtype=dtype), kind=kind,
                           cmap=layer_cmap(layer))[0, 0]
        return "#{:02x}{:02x}{:02x}".format(*tuple(int(v) for v in rgb))

    fig = Figure(figsize=(4.2, 1.5), dpi=100)
    if kind in ("classes", "trinary"):
        if kind == "classes":
            counts = np.bincount(a.ravel().astype(np.int64), minlength=len(CLASS_NAMES))
            items = [(CLASS_COLORS[c], f"{CLASS_NAMES[c]} ({counts[c]:,})") for c in CLASS_NAMES]
        else:
            v = np.where(a > 0, 100, a) if layer == "last_state" else a
            items = [(swatch(0, np.int8), f"free ({int((v == 0).sum()):,})"),
                     (swatch(100, np.int8), f"occupied ({int((v == 100).sum()):,})"),
                     (swatch(-1, np.int8), f"{below} ({int((v < 0).sum()):,})")]
        fig.set_size_inches(4.2, 0.3 + 0.22 * len(items))
        fig.legend(handles=[Patch(facecolor=c, edgecolor="0.4", label=t) for c, t in items],
                   loc="center", frameon=False, fontsize=8, title=layer, title_fontsize=9)
    else:
        ax = fig.add_axes((0.05, 0.55, 0.9, 0.18))
        if kind == "rate":
            norm, unit, grid = LogNorm(1e-4, 1.0), "per scan (log scale)", np.logspace(-4, 0, 256)
        elif kind == "count":
            f = a.astype(float)
            hi = max(float(np.nanmax(f)) if np.isfinite(f).any() else 10.0, 10.0)
            norm, unit, grid = LogNorm(1.0, hi), "count (log scale)", np.logspace(0, np.log10(hi),
                                                                                   256)
        elif kind == "cost":
            norm, unit = Normalize(0, 100), "cost 0..100 (state changes per scan, log)"
            grid = np.linspace(0, 100, 256)
        else:
            norm, unit, grid = Normalize(0, 1), "P(occupied)" if "occup" in layer \
                else "0..1", np.linspace(0, 1, 256)
        colours = render_layer(grid[None], kind=kind, cmap=layer_cmap(layer))[0] / 255.0
        cmap = ListedColormap(colours)
        from matplotlib.cm import ScalarMappable

        fig.colorbar(ScalarMappable(norm=norm, cmap=cmap), cax=ax, orientation="horizontal",
                     label=f"{layer}: {unit}")
        unknown = swatch(np.nan if kind not in ("cost",) else -1,
                         float if kind != "cost" else np.int8)
        fig.legend(handles=[Patch(facecolor=unknown, edgecolor="0.4", label=below)],
                   loc="lower center", frameon=False, fontsize=8)
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    out = legend_path(png)
    with atomic_write(out) as fh:
        fh.write(buf.getvalue())
    return out
