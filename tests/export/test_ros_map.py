"""map_server YAML + PGM export and the nav2 load rules."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from imac.errors import MapFileError
from imac.export import grid_to_image, read_ros_map, write_ros_map, write_ros_map_layer


def _pgm(path: Path) -> tuple[int, int, np.ndarray]:
    data = path.read_bytes()
    magic, w, h, maxval, rest = data.split(maxsplit=4)
    assert magic == b"P5" and maxval == b"255"
    w, h = int(w), int(h)
    return w, h, np.frombuffer(rest, np.uint8).reshape(h, w)


def test_static_map_trinary_round_trip(small_map, tmp_path):
    grid = small_map.layer("static_map")
    y = write_ros_map_layer(small_map, "static_map", tmp_path / "static")
    assert y == tmp_path / "static.yaml"
    meta = yaml.safe_load(y.read_text())
    assert meta == {"image": "static.pgm", "mode": "trinary", "resolution": 0.1,
                    "origin": [small_map.origin[0], small_map.origin[1], 0.0], "negate": 0,
                    "occupied_thresh": 0.65, "free_thresh": 0.196}
    w, h, pix = _pgm(tmp_path / "static.pgm")
    assert (h, w) == grid.shape
    assert set(np.unique(pix).tolist()) <= {0, 205, 254}
    # image row 0 is the top of the map
    np.testing.assert_array_equal(pix[-1] == 0, grid[0] == 100)
    back, res, origin = read_ros_map(y)
    assert back.dtype == np.int8
    np.testing.assert_array_equal(back, grid)
    assert res == small_map.resolution
    assert origin == small_map.origin


def test_dynamics_cost_raw_round_trip(small_map, tmp_path):
    grid = small_map.layer("dynamics_cost")
    y = write_ros_map_layer(small_map, "dynamics_cost", tmp_path / "cost")
    assert yaml.safe_load(y.read_text())["mode"] == "raw"
    back, res, origin = read_ros_map(y)
    np.testing.assert_array_equal(back, grid)
    assert (res, origin) == (small_map.resolution, small_map.origin)
    _, _, pix = _pgm(tmp_path / "cost.pgm")
    assert pix[grid[::-1] < 0].min() == 255


def test_float_probability_trinary(tmp_path):
    p = np.array([[0.0, 0.196, 0.1961, 0.5], [0.6499, 0.65, 1.0, np.nan]])
    pix = grid_to_image(p, "trinary")[::-1]
    np.testing.assert_array_equal(pix, [[254, 254, 205, 205], [205, 0, 0, 205]])
    y = write_ros_map(p, tmp_path / "p", resolution=0.05, origin=(1.5, -2.25))
    back, res, origin = read_ros_map(y)
    np.testing.assert_array_equal(back, [[0, 0, -1, -1], [-1, 100, 100, -1]])
    assert (res, origin) == (0.05, (1.5, -2.25))


def test_integer_trinary_follows_map_saver():
    v = np.array([[-1, 0, 20, 21, 64, 65, 100]], np.int8)
    np.testing.assert_array_equal(grid_to_image(v), [[205, 254, 254, 205, 205, 0, 0]])


@settings(max_examples=40, deadline=None)
@given(arrays(np.int8, st.tuples(st.integers(1, 12), st.integers(1, 12)),
              elements=st.integers(-1, 100)),
       st.floats(-1e4, 1e4, allow_nan=False), st.floats(-1e4, 1e4, allow_nan=False),
       st.floats(1e-3, 10.0))
def test_raw_round_trip_any_grid(tmp_path_factory, grid, x0, y0, res):
    d = tmp_path_factory.mktemp("raw")
    y = write_ros_map(grid, d / "g", resolution=res, origin=(x0, y0), mode="raw")
    back, r, origin = read_ros_map(y)
    np.testing.assert_array_equal(back, grid)
    # exact, but for a lattice corner i * res, which is written rounded to the nanometre
    assert r == res and origin == pytest.approx((x0, y0), rel=0, abs=1e-9)


def test_scale_mode_png_with_alpha(tmp_path):
    g = np.array([[-1, 0, 40, 100]], np.int8)
    y = write_ros_map(g, tmp_path / "s", resolution=0.1, origin=(0, 0), mode="scale")
    meta = yaml.safe_load(y.read_text())
    assert meta["image"] == "s.png" and meta["mode"] == "scale"
    back, _, _ = read_ros_map(y)
    # n = v/100 (approx.); unknown transparent -> -1; 0.4 -> rint((0.4-0.196)/0.454*100) = 45
    np.testing.assert_array_equal(back, [[-1, 0, 45, 100]])


def test_hand_written_negate_and_scale(tmp_path):
    # image rows top to bottom; with negate, white (255) is occupied
    pix = np.array([[0, 255, 128], [200, 60, 166]], np.uint8)
    (tmp_path / "img").mkdir()
    (tmp_path / "img" / "hand.pgm").write_bytes(b"P5\n3 2\n255\n" + pix.tobytes())
    (tmp_path / "hand.yaml").write_text(
        "image: img/hand.pgm\nresolution: 0.25\norigin: [-1.0, 2.0, 0.0]\nnegate: 1\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.196\nmode: scale\n")
    grid, res, origin = read_ros_map(tmp_path / "hand.yaml")
    n = pix / 255.0  # negate: n = shade
    expect = np.where(n > 0.65, 100, np.where(
        n < 0.196, 0, np.rint((n - 0.196) / (0.65 - 0.196) * 100))).astype(np.int8)
    np.testing.assert_array_equal(grid, expect[::-1])
    assert grid[0].tolist() == [100, 9, 100]  # bottom row = last image row
    assert grid[1].tolist() == [0, 100, 67]
    assert (res, origin) == (0.25, (-1.0, 2.0))
    # the same image in trinary without negate: black occupied
    (tmp_path / "hand2.yaml").write_text(
        "image: img/hand.pgm\nresolution: 0.25\norigin: [0, 0, 0]\nnegate: 0\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.196\n")
    grid2, _, _ = read_ros_map(tmp_path / "hand2.yaml")
    assert grid2[::-1].tolist() == [[100, 0, -1], [-1, 100, -1]]  # 200: n = 0.216


def test_bad_yaml(tmp_path):
    (tmp_path / "x.yaml").write_text("image: nope.pgm\n")
    with pytest.raises(MapFileError):
        read_ros_map(tmp_path / "x.yaml")
    with pytest.raises(ValueError):
        write_ros_map(np.zeros((2, 2), np.int8), tmp_path / "y", resolution=0.1,
                      origin=(0, 0, 0.3))
