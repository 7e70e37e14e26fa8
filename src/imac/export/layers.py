"""Float layers as ``.npy`` + YAML sidecar, and pixel-exact PNG quick looks of any layer.

A layer ``PREFIX.npy`` (``np.save``, no pickle) holds the grid ``[row, col]`` with row 0 at
the bottom (south), NaN for unknown; ``PREFIX.yaml`` says where it lies (``origin`` of the
lower-left corner of cell ``[0, 0]`` in metres, ``resolution`` in m/cell) and what it means.

The PNG quick look is one pixel per cell (optionally upscaled by a whole factor), flipped so
that north is up, drawn with Pillow alone: no axes, no interpolation.
"""

from __future__ import annotations

import io
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
import numpy.typing as npt
import yaml
from PIL import Image

from ..classes import CLASS_COLORS
from ..errors import MapFileError
from ..layers import layer_spec
from ..mapfile import atomic_write
from .ros_map import TIME_KEY

if TYPE_CHECKING:
    from ..map import IMacMap

__all__ = [
    "LAYER_KINDS",
    "ROW_ORDER",
    "layer_kind",
    "read_npy_layer",
    "render_layer",
    "write_npy_layer",
    "write_png_layer",
    "write_png_map_layer",
]

Kind = Literal["auto", "rate", "probability", "classes", "trinary", "cost", "count"]
LAYER_KINDS = ("rate", "probability", "classes", "trinary", "cost", "count")
ROW_ORDER = "row 0 is the bottom (south)"

UNKNOWN_GREY_CMAP = (110, 160, 220)
"""Unknown cells on grey renders (light blue: not a grey level)."""
UNKNOWN_COLOUR_CMAP = (255, 255, 255)
"""Unknown cells on colour-map renders (white: not on viridis / magma)."""
TRINARY_COLOURS = {100: (0, 0, 0), 0: (255, 255, 255), -1: (160, 160, 160)}
COST_CMAP = "magma_r"
"""Dynamics cost 0..100: 0 (static) near white, 100 black, as nav2 draws cost; unknown blue."""


def write_npy_layer(array: npt.ArrayLike, prefix: str | os.PathLike[str], *, resolution: float,
                    origin: Sequence[float], layer_name: str, units: str,
                    description: str = "", time: Mapping[str, Any] | None = None
                    ) -> tuple[Path, Path]:
    """Write ``PREFIX.npy`` and its ``PREFIX.yaml`` sidecar atomically (resolution m, origin m;
    ``time``: the time a map at a time is of, under ``imac_time``, see
    :func:`imac.export.ros_map.time_metadata`)."""
    a = np.ascontiguousarray(array)
    if a.ndim != 2:
        raise ValueError(f"a layer must be 2-D, got shape {a.shape}")
    if a.dtype == object:
        raise ValueError("object arrays cannot be written without pickle")
    prefix = Path(prefix)
    npy = prefix.with_name(prefix.name + ".npy")
    side = prefix.with_name(prefix.name + ".yaml")
    from .ros_map import yaml_metres

    with atomic_write(npy) as fh:
        np.save(fh, a, allow_pickle=False)
    meta: dict[str, Any] = {
        "layer": layer_name,
        "description": description,
        "units": units,
        "file": npy.name,
        "shape": [int(a.shape[0]), int(a.shape[1])],
        "dtype": a.dtype.name,
        "resolution": float(resolution),
        "origin": [yaml_metres(origin[0], float(resolution)),
                   yaml_metres(origin[1], float(resolution)), 0.0],
        "row_order": ROW_ORDER,
        "indexing": "[row, col]; cell [r, c] covers x in origin_x + [c, c+1) * resolution, "
                    "y in origin_y + [r, r+1) * resolution",
        "unknown": "NaN" if np.issubdtype(a.dtype, np.floating) else "-1 (or 0 for class codes)",
        "nan": "NaN means unknown (not enough observations)",
    }
    if time is not None:
        meta[TIME_KEY] = dict(time)
    with atomic_write(side, "w") as fh:
        fh.write(yaml.safe_dump(meta, sort_keys=False, default_flow_style=None))
    return npy, side


def read_npy_layer(prefix: str | os.PathLike[str]) -> tuple[np.ndarray, dict[str, Any]]:
    """Read ``PREFIX.npy`` and its sidecar: ``(array [row 0 = bottom], metadata dict)`` (m)."""
    prefix = Path(prefix)
    if prefix.suffix in (".npy", ".yaml"):
        prefix = prefix.with_suffix("")
    npy = prefix.with_name(prefix.name + ".npy")
    side = prefix.with_name(prefix.name + ".yaml")
    try:
        meta = yaml.safe_load(side.read_text())
        a = np.load(npy, allow_pickle=False)
    except (OSError, ValueError, yaml.YAMLError) as exc:
        raise MapFileError(f"{prefix}: cannot read layer ({exc})") from None
    if not isinstance(meta, dict):
        raise MapFileError(f"{side}: not a layer sidecar")
    if list(a.shape) != list(meta.get("shape", a.shape)):
        raise MapFileError(f"{npy}: shape {a.shape} disagrees with its sidecar {meta['shape']}")
    return a, meta


def layer_kind(name: str) -> str:
    """The render kind of a layer name (``rate``, ``probability``, ``classes``, ...), from
    :data:`imac.layers.LAYERS`."""
    return layer_spec(name).kind


#: the colour map of the timescale activity layers ``activity_N``: the viewer's and Fig. 8's
ACTIVITY_CMAP = "RdBu_r"


def layer_cmap(name: str) -> str | None:
    """The colour map a layer is drawn with when it is not its kind's default (None)."""
    return ACTIVITY_CMAP if name.startswith("activity_") else None


def _hex(c: str) -> tuple[int, int, int]:
    c = c.lstrip("#")
    return int(c[0:2], 16), int(c[2:4], 16), int(c[4:6], 16)


def _lut(cmap: str) -> np.ndarray:
    """A 256 x 3 uint8 colour table (``gray`` built in; others from matplotlib's tables)."""
    if cmap in ("gray", "grey"):
        v = np.arange(256, dtype=np.uint8)
        return np.stack([v, v, v], axis=1)
    if cmap in ("gray_r", "grey_r"):
        v = np.arange(255, -1, -1, dtype=np.int16).astype(np.uint8)
        return np.stack([v, v, v], axis=1)
    from matplotlib import colormaps  # colour table only: no figure, no axes

    rgba = colormaps[cmap](np.linspace(0.0, 1.0, 256))
    return np.rint(rgba[:, :3] * 255.0).astype(np.uint8)


def _auto_kind(a: np.ndarray) -> str:
    if a.dtype == np.uint8:
        return "classes"
    if np.issubdtype(a.dtype, np.integer) or a.dtype == np.bool_:
        vals = np.unique(a)
        return "trinary" if set(vals.tolist()) <= {-1, 0, 100} else "cost"
    return "probability"


def render_layer(array: npt.ArrayLike, *, kind: Kind = "auto", cmap: str | None = None,
                 vmin: float | None = None, vmax: float | None = None,
                 unknown_colour: tuple[int, int, int] | None = None) -> np.ndarray:
    """The RGB pixels (uint8 ``(H, W, 3)``, image row 0 = NORTH) of a layer, one per cell.

    Kinds: ``rate`` (per scan, log10 colour scale ``vmin..vmax``, default 1e-4..1, viridis),
    ``count`` (log scale 1..max), ``probability`` (0..1, grey by default, or viridis),
    ``classes`` (codes 0..6, :data:`imac.classes.CLASS_COLORS`), ``trinary`` (0 white,
    100 black, -1 grey), ``cost`` (0..100 on reversed magma: 0 near white, 100 black; -1
    unknown light blue). Unknown cells (NaN, -1) get ``unknown_colour`` (default: light
    blue on grey and cost renders, white on the other colour maps).
    """
    a = np.asarray(array)
    if a.ndim != 2:
        raise ValueError(f"a layer must be 2-D, got shape {a.shape}")
    k = _auto_kind(a) if kind == "auto" else kind
    h, w = a.shape
    if k == "classes":
        out = np.zeros((h, w, 3), np.uint8)
        codes = a.astype(np.int64)
        for code, colour in CLASS_COLORS.items():
            out[codes == code] = _hex(colour)
        bad = (codes < 0) | (codes > max(CLASS_COLORS))
        out[bad] = unknown_colour or (255, 0, 255)
        return np.ascontiguousarray(out[::-1])
    if k == "trinary":
        out = np.zeros((h, w, 3), np.uint8)
        v = a.astype(np.int64)
        out[:] = unknown_colour or TRINARY_COLOURS[-1]
        out[v == 0] = TRINARY_COLOURS[0]
        out[v == 100] = TRINARY_COLOURS[100]
        return np.ascontiguousarray(out[::-1])
    f = a.astype(np.float64)
    if k == "cost":
        known = f >= 0
        t = np.clip(f / 100.0, 0.0, 1.0)
        name = cmap or COST_CMAP
        if unknown_colour is None:  # magma runs from black to near white: blue stands apart
            unknown_colour = UNKNOWN_GREY_CMAP
    elif k == "rate":
        known = np.isfinite(f)
        lo = 1e-4 if vmin is None else vmin
        hi = 1.0 if vmax is None else vmax
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (np.log10(np.maximum(f, lo)) - np.log10(lo)) / (np.log10(hi) - np.log10(lo))
        name = cmap or "viridis"
    elif k == "count":
        known = np.isfinite(f) & (f > 0)
        hi = float(np.nanmax(np.where(known, f, np.nan))) if known.any() else 10.0
        hi = max(hi, 10.0) if vmax is None else vmax
        lo = 1.0 if vmin is None else vmin
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (np.log10(np.maximum(f, lo)) - np.log10(lo)) / (np.log10(hi) - np.log10(lo))
        name = cmap or "viridis"
    elif k == "probability":
        known = np.isfinite(f)
        lo = 0.0 if vmin is None else vmin
        hi = 1.0 if vmax is None else vmax
        t = (f - lo) / (hi - lo)
        name = cmap or "gray_r"
    else:
        raise ValueError(f"unknown render kind {kind!r} (one of {', '.join(LAYER_KINDS)})")
    lut = _lut(name)
    idx = np.rint(np.clip(np.where(known, t, 0.0), 0.0, 1.0) * 255.0).astype(np.int64)
    out = lut[idx]
    if unknown_colour is None:
        unknown_colour = UNKNOWN_GREY_CMAP if name.startswith(("gray", "grey")) \
            else UNKNOWN_COLOUR_CMAP
    out[~known] = unknown_colour
    return np.ascontiguousarray(out[::-1])


def write_png_layer(array: npt.ArrayLike, path: str | os.PathLike[str], *, kind: Kind = "auto",
                    scale: int = 1, cmap: str | None = None, vmin: float | None = None,
                    vmax: float | None = None,
                    unknown_colour: tuple[int, int, int] | None = None,
                    text: Mapping[str, str] | None = None) -> Path:
    """Write a pixel-exact PNG quick look (one cell = ``scale`` x ``scale`` pixels, north up;
    ``text``: PNG text chunks, key -> value)."""
    if int(scale) != scale or scale < 1:
        raise ValueError(f"scale must be a whole number >= 1, got {scale!r}")
    rgb = render_layer(array, kind=kind, cmap=cmap, vmin=vmin, vmax=vmax,
                       unknown_colour=unknown_colour)
    s = int(scale)
    if s > 1:
        rgb = np.repeat(np.repeat(rgb, s, axis=0), s, axis=1)
    buf = io.BytesIO()
    info = None
    if text:
        from PIL.PngImagePlugin import PngInfo

        info = PngInfo()
        for k, v in text.items():
            info.add_text(k, v)
    Image.fromarray(rgb, "RGB").save(buf, format="PNG", pnginfo=info)
    path = Path(path)
    with atomic_write(path) as fh:
        fh.write(buf.getvalue())
    return path


def write_png_map_layer(m: IMacMap, layer: str, path: str | os.PathLike[str], *,
                        scale: int = 1, **kwargs: Any) -> Path:
    """Write a quick-look PNG of one layer of an :class:`~imac.IMacMap` (kind from its name;
    a map at a time records it in the text chunk ``imac_time``, JSON)."""
    import json

    from .ros_map import time_metadata

    info = time_metadata(m)
    if info is not None:
        kwargs.setdefault("text", {TIME_KEY: json.dumps(info)})
    kwargs.setdefault("kind", layer_kind(layer))
    kwargs.setdefault("cmap", layer_cmap(layer))
    a = m.layer(layer)
    if layer == "last_state":  # -1 / 0 / 1 -> trinary -1 / 0 / 100
        a = np.where(a > 0, 100, a).astype(np.int8)
        kwargs["kind"] = "trinary"
    return write_png_layer(a, path, scale=scale, **kwargs)
