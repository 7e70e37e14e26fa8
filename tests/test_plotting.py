"""Tests of :mod:`imac.plotting`: every figure's structure, and atomic PNG writing."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from matplotlib.image import AxesImage

from _scenes import static_room_scans
from imac import (
    IMacMap,
    MapConfig,
    plotting,
)
from imac.plotting import (
    class_map,
    fig4_rates,
    fig5_histogram,
    fig6_occupancy,
    fig7_recency,
    fig8_activity,
    write_figures,
)

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def door_maps() -> tuple[IMacMap, IMacMap, IMacMap]:
    """A room with a door: a snapshot half-way, the end, and the end without recency."""
    scans = static_room_scans(300, res=0.1, n_beams=120, door=True, seed=1)
    cfg = MapConfig(resolution=0.1, max_range=8.0, min_observations=20)
    half = IMacMap(cfg)
    half.integrate_many(scans[:150])
    full = IMacMap(cfg)
    full.integrate_many(scans)
    plain = IMacMap(cfg.replace(recency=False))
    plain.integrate_many(scans)
    return half, full, plain


def _map_axes(fig):
    """Axes holding a map image (colour bars excluded), in creation order."""
    return [ax for ax in fig.axes if ax.get_xlabel() == "x [m]"]


def _colorbar_labels(fig) -> list[str]:
    return [ax.get_ylabel() for ax in fig.axes if ax.get_xlabel() != "x [m]"
            and ax.get_ylabel() and not ax.get_title()]


def _check_map_axes(ax, m: IMacMap) -> None:
    assert ax.get_xlabel() == "x [m]"
    assert ax.get_ylabel() == "y [m]"
    assert ax.get_title()
    assert ax.get_aspect() == 1.0
    images = [im for im in ax.get_images() if isinstance(im, AxesImage)]
    assert images
    for im in images:
        assert im.origin == "lower"
        assert tuple(im.get_extent()) == pytest.approx(m.extent)
        assert im.cmap.get_bad()[3] in (0.0, 1.0)
    # every cell is painted: by an image's data, or by a bad (unknown) colour set on purpose
    # (matplotlib's default bad colour is transparent: the axes' white would show through)
    covered = np.zeros(np.shape(images[0].get_array()), bool)
    for im in images:
        if im.cmap.get_bad()[3] == 1.0:
            covered[:] = True
        else:
            covered |= ~np.ma.getmaskarray(im.get_array())
    assert covered.all()
    # cropped to the observed cells, never beyond the map
    x0, x1 = ax.get_xlim()
    y0, y1 = ax.get_ylim()
    ex = m.extent
    assert ex[0] - 1e-9 <= x0 < x1 <= ex[1] + 1e-9
    assert ex[2] - 1e-9 <= y0 < y1 <= ex[3] + 1e-9


def test_fig4_rates_structure(door_maps) -> None:
    half, full, _ = door_maps
    fig = fig4_rates([half, full], ["half", "end"])
    axes = _map_axes(fig)
    assert len(axes) == 4  # 2 rows x 2 maps
    titles = [ax.get_title() for ax in axes]
    assert sum("lambda_entry" in t for t in titles) == 2
    assert sum("lambda_exit" in t for t in titles) == 2
    assert any("half" in t for t in titles) and any("end" in t for t in titles)
    for ax, m in zip(axes, [half, full, half, full], strict=True):
        _check_map_axes(ax, m)
    labels = _colorbar_labels(fig)
    assert any(lab.startswith("lambda_entry [1/scan]") for lab in labels)
    assert any(lab.startswith("lambda_exit [1/scan]") for lab in labels)
    # rates on a log scale up to 1; the data image is the top one
    from matplotlib.colors import LogNorm

    data = axes[0].get_images()[-1]
    assert isinstance(data.norm, LogNorm)
    assert data.norm.vmax == 1.0 and 0 < data.norm.vmin < 1.0
    # the unrevealed / unknown status layer is beneath it
    assert len(axes[0].get_images()) == 2
    fig.clear()


def test_fig4_rates_default_labels_and_errors(door_maps) -> None:
    _, full, _ = door_maps
    fig = fig4_rates([full])
    assert f"{full.n_scans} scans" in _map_axes(fig)[0].get_title()
    with pytest.raises(ValueError):
        fig4_rates([])
    with pytest.raises(ValueError):
        fig4_rates([full], ["a", "b"])


def test_fig4_grey_marks_unrevealed_cells(door_maps) -> None:
    _, full, _ = door_maps
    fig = fig4_rates([full], crop=False)
    exit_ax = _map_axes(fig)[1]
    status, data = exit_ax.get_images()
    revealed = full.layer("revealed_occupied")
    shown = ~np.ma.getmaskarray(data.get_array())
    assert np.array_equal(shown, revealed)
    grey = ~np.ma.getmaskarray(status.get_array())
    seen = full.state.observations > 0
    assert np.array_equal(grey, ~revealed)  # every cell is either data or status
    assert np.array_equal(np.asarray(status.get_array())[grey] > 0.5, (seen & ~revealed)[grey])


def test_fig5_histogram(door_maps) -> None:
    _, full, _ = door_maps
    fig = fig5_histogram(full)
    ax = fig.axes[0]
    assert ax.get_xscale() == "log" and ax.get_yscale() == "log"
    assert "lambda_entry" in ax.get_xlabel() and "lambda_exit" in ax.get_ylabel()
    assert ">= 20 observations" in ax.get_title()
    texts = {t.get_text() for t in ax.texts}
    for name in ("static free", "static occupied", "dynamic", "semi-static", "sensor noise"):
        assert name in texts
    # one box per class region of non-zero area (the door box is empty when the calibrated
    # exit_static_occupied equals exit_low)
    c = full.config
    assert len(ax.patches) == 5 + (c.exit_static_occupied < c.exit_low)
    assert any("cells per bin" in a.get_ylabel() for a in fig.axes[1:])
    mesh = ax.collections[0]
    assert int(np.ma.sum(mesh.get_array())) == int((full.state.observations >= 20).sum())


def test_fig6_occupancy(door_maps) -> None:
    _, full, _ = door_maps
    fig = fig6_occupancy(full)
    axes = _map_axes(fig)
    assert len(axes) == 3
    assert "current occupancy" in axes[0].get_title()
    assert "occupancy grid" in axes[1].get_title()
    assert "static map" in axes[2].get_title()
    for ax in axes:
        _check_map_axes(ax, full)
    labels = _colorbar_labels(fig)
    assert len(labels) == 3 and all(labels)


def test_fig7_recency(door_maps) -> None:
    _, full, plain = door_maps
    fig = fig7_recency(full, plain)
    axes = _map_axes(fig)
    assert len(axes) == 2
    assert "with recency" in axes[0].get_title()
    assert "without recency" in axes[1].get_title()
    for ax, m in zip(axes, (full, plain), strict=True):
        _check_map_axes(ax, m)
    assert len(_colorbar_labels(fig)) == 2


def test_fig8_activity(door_maps) -> None:
    _, full, _ = door_maps
    fig = fig8_activity(full, horizons=(4, 8))
    axes = _map_axes(fig)
    assert len(axes) == 2
    assert "A_4" in axes[0].get_title() and "A_8" in axes[1].get_title()
    for ax in axes:
        _check_map_axes(ax, full)
        im = ax.get_images()[0]
        assert (im.norm.vmin, im.norm.vmax) == (0.0, 1.0)
    assert any("activity" in lab for lab in _colorbar_labels(fig))
    assert len(_map_axes(fig8_activity(full))) == 3


def test_class_map(door_maps) -> None:
    _, full, _ = door_maps
    fig = class_map(full)
    axes = _map_axes(fig)
    assert len(axes) == 1
    _check_map_axes(axes[0], full)
    legend = axes[0].get_legend()
    assert legend is not None
    texts = [t.get_text() for t in legend.get_texts()]
    assert len(texts) == 8  # seven classes and "never observed"
    assert any(t.startswith("static free") for t in texts)
    assert any(t.startswith("never observed") for t in texts)


def test_empty_map_does_not_fail() -> None:
    m = IMacMap(MapConfig(resolution=0.1))
    for fig in (fig5_histogram(m), class_map(m), fig6_occupancy(m)):
        assert fig.axes


def test_no_crop_shows_full_extent(door_maps) -> None:
    _, full, _ = door_maps
    ax = _map_axes(fig6_occupancy(full, crop=False))[0]
    ex = full.extent
    assert ax.get_xlim() == pytest.approx(ex[:2])
    assert ax.get_ylim() == pytest.approx(ex[2:])


def _is_png(path: Path) -> bool:
    return path.stat().st_size > 1000 and path.read_bytes()[:8] == PNG_MAGIC


def test_write_figures(door_maps, tmp_path: Path) -> None:
    half, full, plain = door_maps
    out = tmp_path / "figs"
    written = write_figures(full, out, snapshots=[half, full], snapshot_labels=["a", "b"],
                            without_recency=plain, dpi=40)
    assert full.has_events  # so it draws the objects too
    assert list(written) == list(plotting.FIGURE_NAMES)
    for stem, path in written.items():
        assert path == out / f"{stem}.png"
        assert _is_png(path)
    assert sorted(p.name for p in out.iterdir()) == sorted(f"{s}.png" for s in written)


def test_write_figures_without_recency_map_skips_fig7(door_maps, tmp_path: Path) -> None:
    _, full, _ = door_maps
    written = write_figures(full, tmp_path, dpi=30, crop=False)
    assert "fig7_recency" not in written
    assert set(written) == set(plotting.FIGURE_NAMES) - {"fig7_recency"}
    assert all(_is_png(p) for p in written.values())
    assert not [p for p in tmp_path.iterdir() if not p.name.endswith(".png")]
    # a map without an event record has no objects figure
    old = IMacMap(full.config.replace(record_events=False))
    old.integrate_many(static_room_scans(30, res=0.1, n_beams=60, door=True, seed=2))
    assert "objects" not in write_figures(old, tmp_path / "old", dpi=30)


def test_write_figures_failure_leaves_no_temp_file(door_maps, tmp_path: Path,
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    _, full, _ = door_maps
    from matplotlib.figure import Figure

    def boom(self, *args, **kwargs):
        raise RuntimeError("disk full")

    monkeypatch.setattr(Figure, "savefig", boom)
    with pytest.raises(RuntimeError):
        write_figures(full, tmp_path, dpi=30)
    assert list(tmp_path.iterdir()) == []
