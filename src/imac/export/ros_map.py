"""ROS ``map_server`` / ``nav2_map_server`` maps: a YAML file beside an 8-bit image.

Writing follows what ``map_saver`` writes: ``trinary`` maps use ``occupied_thresh: 0.65``,
``free_thresh: 0.196`` and the pixels 0 (occupied), 254 (free), 205 (unknown); ``raw`` stores
a 0..100 grid losslessly (pixel = cell value, unknown = 255); ``scale`` stores grey levels
``(100 - v) / 100`` with transparent unknown cells (so it is a PNG, as ``map_saver`` picks).
The image is flipped vertically: image row 0 is the TOP of the map, grid row 0 the bottom.

Reading (:func:`read_ros_map`) follows ``nav2_map_server``'s ``loadMapFromFile``:
``shade = mean(R, G, B) / 255`` (trinary also averages in the alpha channel when there is
one), ``n = shade`` if ``negate`` else ``1 - shade``; trinary: ``n > occupied_thresh`` -> 100,
``n < free_thresh`` -> 0, else -1; scale: alpha below 255 -> -1, then as trinary but with
``rint((n - free) / (occ - free) * 100)`` in between; raw: ``round(shade * 255)``, outside
0..100 -> -1 (raw ignores ``negate``). The comparisons are strict, as in nav2's source; with
8-bit pixels and the saver's thresholds a pixel never lands exactly on a threshold, so the
strict and non-strict readings agree on every image this module writes.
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

from ..errors import ConfigError, MapFileError
from ..layers import FREE_THRESH, OCCUPIED_THRESH, layer_spec
from ..mapfile import atomic_write

if TYPE_CHECKING:
    from ..map import IMacMap

__all__ = [
    "FREE_THRESH",
    "OCCUPIED_THRESH",
    "PIXEL_FREE",
    "PIXEL_OCCUPIED",
    "PIXEL_UNKNOWN",
    "TIME_KEY",
    "grid_to_image",
    "read_ros_map",
    "time_metadata",
    "to_percent",
    "write_ros_map",
    "write_ros_map_layer",
]

MapMode = Literal["trinary", "raw", "scale"]

PIXEL_OCCUPIED = 0
PIXEL_FREE = 254
PIXEL_UNKNOWN = 205
RAW_UNKNOWN = 255

#: the key under which an export of a map at a time records that time (a mapping in YAML
#: sidecars, a JSON string in bag metadata and PNG text chunks; see :func:`time_metadata`)
TIME_KEY = "imac_time"


def to_percent(grid: npt.ArrayLike) -> np.ndarray:
    """A layer as an OccupancyGrid-style int8 grid: floats (0..1) -> ``round(p*100)``, NaN -> -1.

    Integer grids pass through (values outside -1..100 raise ``ValueError``); boolean grids map
    to 0/100; float grids are probabilities clipped to ``[0, 1]``.
    """
    a = np.asarray(grid)
    if a.ndim != 2:
        raise ValueError(f"a map grid must be 2-D, got shape {a.shape}")
    if a.dtype == np.bool_:
        return np.where(a, 100, 0).astype(np.int8)
    if np.issubdtype(a.dtype, np.floating):
        finite = np.isfinite(a)
        pct = np.rint(np.clip(np.where(finite, a, 0.0), 0.0, 1.0) * 100.0)
        return np.where(finite, pct, -1).astype(np.int8)
    if np.issubdtype(a.dtype, np.integer):
        if a.size and (int(a.min()) < -1 or int(a.max()) > 100):
            raise ValueError("an integer map grid must hold values in -1..100 "
                             f"(got {int(a.min())}..{int(a.max())})")
        return a.astype(np.int8)
    raise ValueError(f"cannot export a grid of dtype {a.dtype}")


def grid_to_image(grid: npt.ArrayLike, mode: MapMode = "trinary", *,
                  occupied_thresh: float = OCCUPIED_THRESH,
                  free_thresh: float = FREE_THRESH) -> np.ndarray:
    """The map_saver pixels (uint8, image row 0 = TOP) of a grid; ``scale`` adds an alpha plane.

    Trinary float layers (probabilities, NaN unknown): ``p >= occupied_thresh`` -> 0,
    ``p <= free_thresh`` -> 254, else 205. Trinary integer layers (0..100, -1 unknown) use
    map_saver's integer rule: ``v <= rint(free*100)`` -> 254, ``v >= rint(occ*100)`` -> 0.
    Returns ``(H, W)`` for trinary/raw, ``(H, W, 2)`` grey+alpha for scale.
    """
    a = np.asarray(grid)
    if a.ndim != 2:
        raise ValueError(f"a map grid must be 2-D, got shape {a.shape}")
    if mode == "trinary":
        out = np.full(a.shape, PIXEL_UNKNOWN, np.uint8)
        if np.issubdtype(a.dtype, np.floating):
            with np.errstate(invalid="ignore"):
                out[a >= occupied_thresh] = PIXEL_OCCUPIED
                out[a <= free_thresh] = PIXEL_FREE
        else:
            v = to_percent(a).astype(np.int16)
            known = v >= 0
            out[known & (v <= round(free_thresh * 100.0))] = PIXEL_FREE
            out[known & (v >= round(occupied_thresh * 100.0))] = PIXEL_OCCUPIED
    elif mode == "raw":
        v = to_percent(a)
        out = np.where(v >= 0, v, RAW_UNKNOWN).astype(np.uint8)
    elif mode == "scale":
        v = to_percent(a).astype(np.float64)
        known = v >= 0
        grey = np.where(known, np.rint((100.0 - v) / 100.0 * 255.0), 128).astype(np.uint8)
        alpha = np.where(known, 255, 0).astype(np.uint8)
        out = np.stack([grey, alpha], axis=-1)
    else:
        raise ValueError(f"unknown map mode {mode!r} (trinary, raw or scale)")
    return np.ascontiguousarray(out[::-1])


def _pgm_bytes(pixels: np.ndarray) -> bytes:
    h, w = pixels.shape
    return b"P5\n%d %d\n255\n" % (w, h) + np.ascontiguousarray(pixels, np.uint8).tobytes()


def _png_bytes(pixels: np.ndarray) -> bytes:
    buf = io.BytesIO()
    Image.fromarray(pixels, "LA" if pixels.ndim == 3 else "L").save(buf, format="PNG")
    return buf.getvalue()


def _check_origin(origin: Sequence[float]) -> tuple[float, float]:
    if len(origin) not in (2, 3):
        raise ValueError(f"origin must be (x, y) or (x, y, yaw) in metres, got {origin!r}")
    if len(origin) == 3 and float(origin[2]) != 0.0:
        raise ValueError("nav2 ignores the origin's yaw: only yaw 0 is written")
    return float(origin[0]), float(origin[1])


def yaml_metres(v: float, resolution: float) -> float:
    """A position (m) as written to a YAML: a lattice corner (exactly ``i * resolution`` in
    floating point, as :attr:`imac.IMacMap.origin` is) is rounded to the nanometre, so it
    reads ``-4.35``, not ``-4.3500000000000005``; any other value is kept exactly."""
    v = float(v)
    if resolution > 0 and round(v / resolution) * resolution == v:
        return float(round(v, 9)) + 0.0  # + 0.0: no "-0.0"
    return v


def write_ros_map(grid: npt.ArrayLike, prefix: str | os.PathLike[str], *, resolution: float,
                  origin: Sequence[float], mode: MapMode = "trinary",
                  occupied_thresh: float = OCCUPIED_THRESH, free_thresh: float = FREE_THRESH,
                  image_format: Literal["pgm", "png"] | None = None,
                  time: Mapping[str, Any] | None = None) -> Path:
    """Write ``PREFIX.yaml`` + ``PREFIX.pgm`` (scale: ``.png``) atomically; resolution m, origin m.

    ``grid`` is ``[row, col]`` with row 0 at the bottom; ``origin`` is the world position (m) of
    the lower-left corner of cell ``[0, 0]``. ``time`` (the map of a time:
    :func:`time_metadata`) is written under the extra key :data:`TIME_KEY` after the map
    keys: nav2's ``map_io`` (``loadMapYaml``) and ROS 1's map_server read the keys they know
    by name and ignore others. Returns the YAML path.
    """
    if not (resolution > 0 and np.isfinite(resolution)):
        raise ValueError(f"resolution must be a positive number of metres, got {resolution!r}")
    if not 0.0 <= free_thresh < occupied_thresh <= 1.0:
        raise ValueError("need 0 <= free_thresh < occupied_thresh <= 1")
    x0, y0 = (yaml_metres(v, float(resolution)) for v in _check_origin(origin))
    pixels = grid_to_image(grid, mode, occupied_thresh=occupied_thresh, free_thresh=free_thresh)
    fmt = image_format or ("png" if mode == "scale" else "pgm")
    if mode == "scale" and fmt != "png":
        raise ValueError("scale mode needs transparency for unknown cells: use image_format='png'")
    prefix = Path(prefix)
    image_path = prefix.with_name(prefix.name + "." + fmt)
    yaml_path = prefix.with_name(prefix.name + ".yaml")
    data = _pgm_bytes(pixels) if fmt == "pgm" else _png_bytes(pixels)
    with atomic_write(image_path) as fh:
        fh.write(data)
    meta = {
        "image": image_path.name,
        "mode": mode,
        "resolution": float(resolution),
        "origin": [x0, y0, 0.0],
        "negate": 0,
        "occupied_thresh": float(occupied_thresh),
        "free_thresh": float(free_thresh),
    }
    if time is not None:
        meta[TIME_KEY] = dict(time)
    text = yaml.safe_dump(meta, sort_keys=False, default_flow_style=None)
    with atomic_write(yaml_path, "w") as fh:
        fh.write(text)
    return yaml_path


def write_ros_map_layer(m: IMacMap, layer: str, prefix: str | os.PathLike[str], *,
                        mode: MapMode | None = None, **kwargs: float) -> Path:
    """Write one layer of an :class:`~imac.IMacMap` as a map_server map (metres from the map).

    The exporter obeys the layer's ``ros_mode`` in :data:`imac.layers.LAYERS`: ``mode``
    defaults to it (``raw`` for ``dynamics_cost``, ``trinary`` for occupancies, thresholded
    with map_saver's 0.65 / 0.196). A layer without one is no occupancy: it is written in
    ``raw`` mode, its values kept (class codes 0..6, probabilities as percent, flags 0/100,
    ``last_state`` -1/0/1), and any other mode is refused; rates and counts are refused
    (percent would erase them: use the npy export). Returns the YAML path.

    Raises:
        ConfigError: the layer has no ROS mode and ``mode`` is not raw, or it is a rate or
            a count.
    """
    spec = layer_spec(layer)
    if spec.ros_mode is None:
        if spec.kind in ("rate", "count"):
            raise ConfigError(f"layer {layer} ({spec.unit}) is not an occupancy: a ROS map "
                              "would round it to percent; export it with --format npy")
        if mode not in (None, "raw"):
            raise ConfigError(f"layer {layer} ({spec.unit}) is not an occupancy: --mode "
                              f"{mode} would threshold it; it exports in raw mode (values "
                              "kept)")
        mode = "raw"
    elif mode is None:
        mode = spec.ros_mode
    return write_ros_map(m.layer(layer), prefix, resolution=m.resolution, origin=m.origin,
                         mode=mode, time=time_metadata(m), **kwargs)  # type: ignore[arg-type]


def time_metadata(m: object) -> dict[str, Any] | None:
    """What an export records of the time a map is of: ``m.time_info`` of a map at a time
    (:meth:`imac.IMacMap.at`, ``imac export --time``), None for a whole-day map."""
    info = getattr(m, "time_info", None)
    return dict(info) if info is not None else None


def _flag(value: object) -> bool:
    if isinstance(value, str):
        return value.strip().lower() in ("1", "true", "yes", "on")
    return bool(value)


def read_ros_map(yaml_path: str | os.PathLike[str]
                 ) -> tuple[np.ndarray, float, tuple[float, float]]:
    """Load a map_server map as nav2 does: ``(grid int8 [row 0 = bottom], resolution m, origin m)``.

    The image path resolves against the YAML's folder. Raises :class:`~imac.MapFileError`.
    """
    yp = Path(yaml_path)
    try:
        meta = yaml.safe_load(yp.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise MapFileError(f"{yp}: cannot read map YAML ({exc})") from None
    if not isinstance(meta, dict):
        raise MapFileError(f"{yp}: not a map YAML (expected a mapping)")
    try:
        image = Path(str(meta["image"]))
        resolution = float(meta["resolution"])
        origin = [float(v) for v in meta["origin"]]
        occ_th = float(meta["occupied_thresh"])
        free_th = float(meta["free_thresh"])
    except (KeyError, TypeError, ValueError) as exc:
        raise MapFileError(f"{yp}: missing or bad key in map YAML ({exc})") from None
    if len(origin) != 3:
        raise MapFileError(f"{yp}: origin must hold exactly 3 numbers [x, y, yaw]")
    negate = _flag(meta.get("negate", 0))
    mode = str(meta.get("mode", "trinary")).strip().lower()
    if mode not in ("trinary", "scale", "raw"):
        raise MapFileError(f"{yp}: unknown map mode {mode!r}")
    if not image.is_absolute():
        image = yp.parent / image
    try:
        with Image.open(image) as img:
            img.load()
            rgb, alpha = _channels(img)
    except OSError as exc:
        raise MapFileError(f"{image}: cannot read map image ({exc})") from None

    if mode == "trinary" and alpha is not None:
        shade = (rgb.sum(axis=-1) + alpha) / 4.0 / 255.0
    else:
        shade = rgb.mean(axis=-1) / 255.0
    occ = shade if negate else 1.0 - shade
    if mode == "raw":
        value = np.floor(shade * 255.0 + 0.5)
        grid = np.where((value >= 0) & (value <= 100), value, -1)
    else:
        grid = np.full(shade.shape, -1.0)
        between = (occ <= occ_th) & (occ >= free_th)
        if mode == "scale":
            grid[between] = np.rint((occ[between] - free_th) / (occ_th - free_th) * 100.0)
        grid[occ > occ_th] = 100
        grid[occ < free_th] = 0
        if mode == "scale" and alpha is not None:
            grid[alpha != 255] = -1
    out = np.ascontiguousarray(grid[::-1].astype(np.int8))
    return out, resolution, (origin[0], origin[1])


def _channels(img: Image.Image) -> tuple[np.ndarray, np.ndarray | None]:
    """``(rgb float64 (H, W, 3) on 0..255, alpha float64 (H, W) or None)`` of an image."""
    if img.mode in ("1", "P") or img.mode.startswith("I") or img.mode == "F":
        has_alpha = img.mode == "P" and "transparency" in img.info
        if img.mode.startswith("I") or img.mode == "F":
            a = np.asarray(img, np.float64)
            a = np.clip(a / 257.0 if a.max(initial=0) > 255 else a, 0, 255)
            return np.repeat(a[..., None], 3, axis=-1), None
        img = img.convert("RGBA" if has_alpha else "RGB")
    a = np.asarray(img, np.float64)
    if img.mode == "L":
        return np.repeat(a[..., None], 3, axis=-1), None
    if img.mode == "LA":
        return np.repeat(a[..., :1], 3, axis=-1), a[..., 1]
    if img.mode == "RGB":
        return a, None
    if img.mode == "RGBA":
        return a[..., :3], a[..., 3]
    conv = np.asarray(img.convert("RGB"), np.float64)
    return conv, None
