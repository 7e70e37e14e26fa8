"""Float layers as .npy + sidecar, and the PNG quick looks."""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from PIL import Image

from imac.classes import CLASS_COLORS
from imac.export import (
    read_npy_layer,
    render_layer,
    write_npy_layer,
    write_png_layer,
    write_png_map_layer,
)
from imac.export.layers import UNKNOWN_COLOUR_CMAP, UNKNOWN_GREY_CMAP


def test_npy_round_trip(small_map, tmp_path):
    a = small_map.layer("lambda_exit")
    npy, side = write_npy_layer(a, tmp_path / "lx", resolution=small_map.resolution,
                                origin=small_map.origin, layer_name="lambda_exit",
                                units="1/scan", description="exit rate")
    assert (npy.name, side.name) == ("lx.npy", "lx.yaml")
    back, meta = read_npy_layer(tmp_path / "lx")
    np.testing.assert_array_equal(back, a)  # NaN positions included
    assert back.dtype == np.float64
    assert meta["origin"] == [*small_map.origin, 0.0]
    assert meta["resolution"] == small_map.resolution
    assert meta["shape"] == list(a.shape) and meta["dtype"] == "float64"
    assert meta["row_order"] == "row 0 is the bottom (south)"
    assert meta["units"] == "1/scan" and meta["layer"] == "lambda_exit"
    assert "unknown" in meta["nan"]
    assert yaml.safe_load(side.read_text()) == meta
    np.load(npy, allow_pickle=False)  # no pickle needed


def _hex(c):
    return tuple(int(c[i:i + 2], 16) for i in (1, 3, 5))


def test_render_orientation_and_unknown():
    p = np.array([[0.0, 1.0], [np.nan, 0.5]])  # row 0 bottom
    rgb = render_layer(p, kind="probability")
    assert rgb.shape == (2, 2, 3) and rgb.dtype == np.uint8
    # north up: the top image row is grid row 1; grey_r: 0 white, 1 black
    assert tuple(rgb[0, 0]) == UNKNOWN_GREY_CMAP
    assert tuple(rgb[1, 0]) == (255, 255, 255) and tuple(rgb[1, 1]) == (0, 0, 0)
    v = render_layer(p, kind="probability", cmap="viridis")
    assert tuple(v[0, 0]) == UNKNOWN_COLOUR_CMAP
    t = render_layer(np.array([[0, 100, -1]], np.int8))  # auto: trinary
    assert [tuple(c) for c in t[0]] == [(255, 255, 255), (0, 0, 0), (160, 160, 160)]


def test_render_classes_and_rates():
    codes = np.arange(7, dtype=np.uint8).reshape(1, 7)
    rgb = render_layer(codes)
    assert [tuple(c) for c in rgb[0]] == [_hex(CLASS_COLORS[k]) for k in range(7)]
    rates = np.array([[1e-4, 1e-2, 1.0, np.nan]])
    r = render_layer(rates, kind="rate")
    lut = render_layer(np.linspace(0, 1, 256)[None], kind="probability", cmap="viridis")[0]
    assert tuple(r[0, 0]) == tuple(lut[0]) and tuple(r[0, 2]) == tuple(lut[255])
    assert tuple(r[0, 1]) == tuple(lut[128])  # 1e-2 is half way on log10 1e-4..1
    assert tuple(r[0, 3]) == UNKNOWN_COLOUR_CMAP


def test_png_pixel_exact(small_map, tmp_path):
    h, w = small_map.shape
    for name in ("static_map", "classes", "lambda_exit", "occupancy", "dynamics_cost"):
        path = write_png_map_layer(small_map, name, tmp_path / f"{name}.png", scale=2)
        with Image.open(path) as img:
            assert img.mode == "RGB" and img.size == (2 * w, 2 * h)
            a = np.asarray(img)
        np.testing.assert_array_equal(a[::2, ::2], a[1::2, 1::2])
    classes = np.asarray(Image.open(tmp_path / "classes.png"))[::2, ::2]
    np.testing.assert_array_equal(classes, render_layer(small_map.layer("classes")))
    with pytest.raises(ValueError):
        write_png_layer(np.zeros((2, 2)), tmp_path / "x.png", scale=0)
