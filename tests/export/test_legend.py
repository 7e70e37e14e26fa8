"""Quick-look PNGs come with a legend, and unknown cells never share a colour with data."""

from __future__ import annotations

import numpy as np
from PIL import Image

from imac.cli import main
from imac.export.layers import render_layer


def test_dynamics_cost_unknown_is_apart_from_every_cost():
    costs = render_layer(np.arange(0, 101, dtype=np.int8)[None], kind="cost")[0]
    unknown = render_layer(np.array([[-1]], np.int8), kind="cost")[0, 0]
    # farther from every cost colour than neighbouring costs are from each other
    d = np.abs(costs.astype(int) - unknown.astype(int)).sum(axis=1)
    assert d.min() > 60
    # free (cost 0) is light and the highest cost dark, as nav2 draws costs
    assert costs[0].astype(int).sum() > 600 and costs[100].astype(int).sum() < 60


def test_png_export_writes_its_legend(small_map, tmp_path, capsys):
    small_map.save(tmp_path / "m.npz")
    for layer in ("dynamics_cost", "classes", "lambda_entry", "static_map"):
        prefix = tmp_path / layer
        assert main(["export", str(tmp_path / "m.npz"), "--layer", layer, "--format", "png",
                     "-o", str(prefix)]) == 0
        legend = tmp_path / f"{layer}.legend.png"
        assert str(legend) in capsys.readouterr().out
        with Image.open(legend) as img:
            px = np.asarray(img.convert("RGB"))
        # the legend shows the layer's own colours: every colour of the quick look's data
        # appears in it (classes / trinary swatches, or the colour bar's ends)
        with Image.open(tmp_path / f"{layer}.png") as img:
            ql = np.asarray(img.convert("RGB"))
        legend_colours = {tuple(c) for c in px.reshape(-1, 3)}
        if layer in ("classes", "static_map"):
            assert {tuple(c) for c in np.unique(ql.reshape(-1, 3), axis=0)} <= legend_colours
        else:
            assert len(legend_colours) > 50  # a colour bar
        # the quick look itself stays one pixel per cell
        assert ql.shape[:2] == small_map.shape


def test_activity_png_and_legend_use_the_viewers_colour_map(small_map, tmp_path):
    """activity_N: the quick look, its legend, the viewer and Fig. 8 share one colour map."""
    from matplotlib import colormaps

    from imac.viewer.page import _encode

    small_map.save(tmp_path / "m.npz")
    layer = "activity_8"
    assert main(["export", str(tmp_path / "m.npz"), "--layer", layer, "--format", "png",
                 "-o", str(tmp_path / layer)]) == 0
    a = np.asarray(small_map.layer(layer), dtype=float)
    with Image.open(tmp_path / f"{layer}.png") as img:
        ql = np.asarray(img.convert("RGB"))[::-1]  # north up in the file
    idx, desc = _encode(layer, a, small_map.config.min_observations)
    rows, cols = np.nonzero(np.isfinite(a))
    assert rows.size > 20
    ref = (np.asarray(colormaps["RdBu_r"](a[rows, cols]))[:, :3] * 255).astype(int)
    viewer = np.array([desc["palette"][int(i)] for i in idx[rows, cols]])
    assert np.abs(ql[rows, cols].astype(int) - ref).max() <= 8  # 255 vs 256 levels
    assert np.abs(ql[rows, cols].astype(int) - viewer).max() <= 8
    with Image.open(tmp_path / f"{layer}.legend.png") as img:
        legend = {tuple(c) for c in np.asarray(img.convert("RGB")).reshape(-1, 3)}
    mid = tuple(int(v) for v in render_layer(np.array([[0.5]]), kind="probability",
                                             cmap="RdBu_r")[0, 0])
    assert mid in legend  # the bar runs through RdBu's white middle, not a grey ramp
