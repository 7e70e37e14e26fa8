"""The paper's figures (SPEC 8) as matplotlib figures, and :func:`write_figures` to save them.

Every function returns a :class:`matplotlib.figure.Figure` built without :mod:`matplotlib.pyplot`
(so no global figure registry fills up and no GUI backend is needed); save it with
``fig.savefig(...)`` or let :func:`write_figures` do it. Maps follow the project conventions:
``imshow(grid, origin="lower", extent=m.extent)``, equal aspect, axes ``x [m]`` / ``y [m]``, a
labelled colour bar, rates (per scan) on a logarithmic scale, cells never observed masked in
a pale blue (:data:`UNKNOWN_COLOR`) rather than clipped.

=====================  ===========================================================
function               figure
=====================  ===========================================================
:func:`fig4_rates`     lambda_entry / lambda_exit at several points of a run (Fig. 4)
:func:`fig5_histogram` 2-D histogram of (lambda_entry, lambda_exit), Table I regions (Fig. 5)
:func:`fig6_occupancy` current occupancy / log-odds grid / static map (Fig. 6)
:func:`fig7_recency`   static map with and without recency weighting (Fig. 7)
:func:`fig8_activity`  timescale activity ``A_N`` (Fig. 8)
:func:`class_map`      functional classes of Table I
=====================  ===========================================================

Example:
    >>> from imac.plotting import write_figures
    >>> write_figures(m, "figures")  # doctest: +SKIP
    {'fig4_rates': PosixPath('figures/fig4_rates.png'), ...}
"""

from __future__ import annotations

import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib
import numpy as np

if "matplotlib.pyplot" not in sys.modules:  # never switch the backend under a running pyplot
    matplotlib.use("Agg")

from matplotlib import colormaps
from matplotlib.colors import BoundaryNorm, ListedColormap, LogNorm, Normalize
from matplotlib.figure import Figure
from matplotlib.patches import Patch, Rectangle

from .classes import CLASS_COLORS, CLASS_NAMES, revealed_rates

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.colors import Colormap
    from matplotlib.image import AxesImage

    from .map import IMacMap

__all__ = [
    "FIGURE_NAMES",
    "UNKNOWN_COLOR",
    "UNREVEALED_COLOR",
    "class_map",
    "fig4_rates",
    "fig5_histogram",
    "fig6_occupancy",
    "fig7_recency",
    "fig8_activity",
    "object_map",
    "trajectory_figure",
    "write_figures",
    "write_trajectory_figure",
]

UNKNOWN_COLOR = "#b9d7ee"
"""Colour of cells never observed (pale blue, outside every data colour map used here)."""

UNREVEALED_COLOR = "#8c8c8c"
"""Colour of cells whose state was observed fewer than ``min_observations`` times (Fig. 4)."""

FIGURE_NAMES = ("fig4_rates", "fig5_histogram", "fig6_occupancy", "fig7_recency",
                "fig8_activity", "classes", "objects")
"""Stems of the files :func:`write_figures` may write (``<stem>.png``)."""

_RATE_FLOOR = 1e-6
_ACTIVITY_BAD = "#9a9a9a"
_PANEL_W = 5.0  # inches per map panel (before its colour bar)
_PANEL_H_MAX = 7.0
_WIDE_ASPECT = 0.6  # height / width below which panels are stacked
_Box = tuple[float, float, float, float]


# ----------------------------------------------------------------------------- helpers
def _cmap(name: str, bad: str = UNKNOWN_COLOR) -> Colormap:
    return colormaps[name].with_extremes(bad=bad)  # a copy: the registered map is untouched


def _observed_box(m: IMacMap, margin: float | None = None) -> _Box | None:
    """``(x0, x1, y0, y1)`` (m) around the observed cells plus a margin, inside the extent.

    The box holds the cells with at least ``min_observations`` observations when there are
    any (stray beams through doors and gaps, each seen a few times, would otherwise make the
    box mostly empty), else every observed cell.
    """
    box = m.state.observed_box(m.config.min_observations) or m.state.observed_box()
    if box is None:
        return None
    x0, _, y0, _ = m.extent
    i0, j0 = m.origin_cell
    r = m.resolution
    bx0, bx1 = x0 + (box[0] - i0) * r, x0 + (box[1] + 1 - i0) * r
    by0, by1 = y0 + (box[2] - j0) * r, y0 + (box[3] + 1 - j0) * r
    if margin is None:
        margin = max(0.03 * max(bx1 - bx0, by1 - by0), 2 * r)
    ex = m.extent
    return (max(bx0 - margin, ex[0]), min(bx1 + margin, ex[1]),
            max(by0 - margin, ex[2]), min(by1 + margin, ex[3]))


def _union(boxes: Sequence[_Box | None]) -> _Box | None:
    real = [b for b in boxes if b is not None]
    if not real:
        return None
    return (min(b[0] for b in real), max(b[1] for b in real), min(b[2] for b in real),
            max(b[3] for b in real))


def _view(maps: Sequence[IMacMap], crop: bool) -> _Box | None:
    """The x/y limits shared by panels of these maps (None: the full extents)."""
    if crop:
        return _union([_observed_box(m) for m in maps])
    return _union([m.extent if m.shape[0] and m.shape[1] else None for m in maps])


def _panel_size(view: _Box | None) -> tuple[float, float]:
    """``(width, height)`` in inches of one map panel that fits the view's aspect."""
    if view is None or view[1] <= view[0] or view[3] <= view[2]:
        return _PANEL_W, _PANEL_W
    aspect = (view[3] - view[2]) / (view[1] - view[0])
    w, h = _PANEL_W, _PANEL_W * aspect
    if h > _PANEL_H_MAX:  # tall: narrower panels instead of white space
        w, h = max(_PANEL_H_MAX / aspect, 2.8), _PANEL_H_MAX
    return w, max(h, 2.6)


def _is_wide(view: _Box | None) -> bool:
    """Whether panels of this view should be stacked in a column rather than side by side."""
    if view is None or view[1] <= view[0]:
        return False
    return (view[3] - view[2]) / (view[1] - view[0]) < _WIDE_ASPECT


def _map_figure(view: _Box | None, rows: int, cols: int, extra_w: float,
                extra_h: float = 1.5) -> Figure:
    w, h = _panel_size(view)
    if _is_wide(view):  # wide maps get wider panels so that one-cell walls stay visible
        w, h = 2 * w, 2 * h
    return Figure(figsize=(w * cols + extra_w, h * rows + extra_h), layout="constrained")


def _panel_row(fig: Figure, view: _Box | None, k: int) -> list[Axes]:
    """``k`` map axes sharing x and y: one row, or one column for a wide view."""
    shape = (k, 1) if _is_wide(view) else (1, k)
    return list(fig.subplots(*shape, squeeze=False, sharex=True, sharey=True).ravel())


def _map_axes(ax: Axes, title: str, view: _Box | None) -> None:
    ax.set_title(title)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal")
    if view is not None:
        ax.set_xlim(view[0], view[1])
        ax.set_ylim(view[2], view[3])


def _imshow(ax: Axes, grid: np.ndarray, m: IMacMap, cmap: Colormap, norm: Normalize,
            zorder: float = 1.0) -> AxesImage:
    data = np.ma.masked_invalid(np.asarray(grid, dtype=np.float64))
    extent = m.extent
    if data.size == 0:  # an empty map: one masked cell so that the axes stay valid
        data = np.ma.masked_all((1, 1))
        extent = (extent[0], extent[0] + m.resolution, extent[2], extent[2] + m.resolution)
    return ax.imshow(data, origin="lower", extent=extent, cmap=cmap, norm=norm,
                     interpolation="antialiased", interpolation_stage="rgba", zorder=zorder)


def _empty_note(ax: Axes, m: IMacMap) -> None:
    if not (m.state.observations > 0).any():
        ax.text(0.5, 0.5, "no observed cells", transform=ax.transAxes, ha="center",
                va="center", color="0.3")


def _rate_vmin(values: Sequence[np.ndarray]) -> float:
    """A LogNorm lower limit: the smallest positive finite rate, floored, as a power of ten."""
    lows = [float(np.min(v[np.isfinite(v) & (v > 0)])) for v in values
            if np.any(np.isfinite(v) & (v > 0))]
    if not lows:
        return 1e-4
    lo = max(min(lows), _RATE_FLOOR)
    return float(min(10.0 ** np.floor(np.log10(lo)), 1e-2))


def _probability_panel(fig: Figure, ax: Axes, grid: np.ndarray, m: IMacMap, title: str,
                       label: str, view: _Box | None) -> None:
    im = _imshow(ax, grid, m, _cmap("gray_r"), Normalize(0.0, 1.0))
    _map_axes(ax, title, view)
    _empty_note(ax, m)
    fig.colorbar(im, ax=ax, label=label, shrink=0.9)


def _static_panel(fig: Figure, ax: Axes, m: IMacMap, title: str, view: _Box | None) -> None:
    """A trinary map (int8 0 free / 100 occupied / -1 unknown) as two colours plus mask."""
    sm = m.layer("static_map")
    grid = np.where(sm < 0, np.nan, (sm == 100).astype(np.float64))
    cmap = ListedColormap(["#ffffff", "#000000"]).with_extremes(bad=UNKNOWN_COLOR)
    im = _imshow(ax, grid, m, cmap, BoundaryNorm([-0.5, 0.5, 1.5], 2))
    _map_axes(ax, title, view)
    _empty_note(ax, m)
    cb = fig.colorbar(im, ax=ax, ticks=[0, 1], shrink=0.6,
                      label=f"static occupancy >= {m.config.static_threshold:g}")
    cb.ax.set_yticklabels(["free", "occupied"])
    cb.outline.set_edgecolor("0.3")


def _unknown_handle(label: str = "never observed") -> Patch:
    return Patch(facecolor=UNKNOWN_COLOR, edgecolor="0.4", label=label)


def _figure_legend(fig: Figure, handles: list[Patch]) -> None:
    fig.legend(handles=handles, loc="outside lower center", ncol=len(handles),
               fontsize="small", frameon=False, handlelength=1.2)


# ----------------------------------------------------------------------------- figures
def fig4_rates(maps: Sequence[IMacMap], labels: Sequence[str] | None = None, *,
               crop: bool = True) -> Figure:
    """Fig. 4: ``lambda_entry`` (top) and ``lambda_exit`` (bottom) maps, one column per map.

    Rates are per scan on a shared logarithmic scale per row (vmax 1). A cell whose
    state was observed fewer than ``config.min_observations`` times (layer ``revealed_free``
    for ``lambda_entry``, ``revealed_occupied`` for ``lambda_exit`` is False) still holds the
    prior and is drawn grey (:data:`UNREVEALED_COLOR`); never-observed cells are pale blue.

    Args:
        maps: maps at several points of a run (e.g. after a third, two thirds, all scans).
        labels: a caption per map (default ``"<n> scans"``).
        crop: zoom to the observed cells of all maps.
    """
    maps = list(maps)
    if not maps:
        raise ValueError("fig4_rates needs at least one map")
    if labels is None:
        labels = [f"{m.n_scans} scans" for m in maps]
    labels = list(labels)
    if len(labels) != len(maps):
        raise ValueError(f"{len(maps)} maps but {len(labels)} labels")
    view = _view(maps, crop)
    rows = (("lambda_entry", "revealed_free", "free -> occupied"),
            ("lambda_exit", "revealed_occupied", "occupied -> free"))
    n = len(maps)
    wide = _is_wide(view)
    fig = _map_figure(view, n, 2, 2.4, 2.0) if wide else _map_figure(view, 2, n, 1.6, 2.0)
    axes = fig.subplots(n, 2, squeeze=False, sharex=True, sharey=True).T if wide else \
        fig.subplots(2, n, squeeze=False, sharex=True, sharey=True)
    status_cmap = ListedColormap([UNKNOWN_COLOR, UNREVEALED_COLOR]).with_extremes(bad="none")
    gate = maps[0].config.min_observations
    for r, (layer, revealed, change) in enumerate(rows):
        grids = []
        for m in maps:
            rate = m.layer(layer)
            grids.append(np.where(m.layer(revealed), rate, np.nan))
        norm = LogNorm(vmin=_rate_vmin(grids), vmax=1.0)
        cmap = _cmap("viridis", bad="none")
        im = None
        for c, (m, g, label) in enumerate(zip(maps, grids, labels, strict=True)):
            ax = axes[r, c]
            seen = m.state.observations > 0
            status = np.where(np.isfinite(g), np.nan, np.where(seen, 1.0, 0.0))
            _imshow(ax, status, m, status_cmap, BoundaryNorm([-0.5, 0.5, 1.5], 2), zorder=0.5)
            im = _imshow(ax, g, m, cmap, norm)
            _map_axes(ax, f"{layer} ({label})", view)
            _empty_note(ax, m)
        fig.colorbar(im, ax=list(axes[r, :]), label=f"{layer} [1/scan] ({change})", shrink=0.9)
    _figure_legend(fig, [
        _unknown_handle(),
        Patch(facecolor=UNREVEALED_COLOR, edgecolor="0.4",
              label=f"state seen < {gate} times (rate is the prior)"),
    ])
    fig.suptitle("Fig. 4: transition rates per scan, log scale")
    return fig


def _region_boxes(m: IMacMap, lo: float) -> list[tuple[int, tuple[float, float, float, float]]]:
    """Table I regions as ``(class code, (x0, x1, y0, y1))`` in (lambda_entry, lambda_exit)."""
    c = m.config
    esf, eh, xl, xso = c.entry_static_free, c.entry_high, c.exit_low, c.exit_static_occupied
    # "-> 0" is also "fewer than min_events events": drawn as the rate of a state seen
    # min_observations times with min_events events (the bound at the evidence gate)
    esf = min(max(esf, c.min_events / max(c.min_observations + 1, 1)), eh)
    return [
        (1, (lo, esf, xl, 1.0)),   # static free: exit high, entry -> 0
        (3, (esf, eh, xl, 1.0)),   # dynamic: exit high, entry low
        (6, (eh, 1.0, xl, 1.0)),   # sensor noise: both high
        (4, (lo, eh, lo, xl)),     # semi-static: exit low, entry low
        (5, (eh, 1.0, xso, xl)),   # semi-static occupied (door): exit low, entry high
        (2, (eh, 1.0, lo, xso)),   # static occupied: exit -> 0, entry high
    ]


def fig5_histogram(m: IMacMap, *, bins: int = 60) -> Figure:
    """Fig. 5: 2-D histogram of ``(lambda_entry, lambda_exit)`` with the Table I regions.

    Cells with at least ``config.min_observations`` observations count, at the rates the
    classes read (:func:`imac.classes.revealed_rates`: a state observed fewer than
    ``min_observations`` times keeps the prior rate 1, so each cell lies in the box of its
    class, but for the ``min_events`` rule). Both axes are logarithmic, counts on a log colour
    scale; the regions of the classes, from the config's thresholds (``entry_static_free``,
    ``entry_high``, ``exit_low``, ``exit_static_occupied``), are drawn as labelled boxes (the
    ``min_events`` rule of :func:`imac.classify` is not drawn).
    """
    gate = max(m.config.min_observations, 1)
    use = m.state.observations >= gate
    st = m.state
    # the rates the classes read: an unrevealed state at its prior 1 (top row, right column)
    le, lx = revealed_rates(st.alpha_entry, st.beta_entry, st.alpha_exit, st.beta_exit,
                            m.config.min_observations)
    le, lx = le[use], lx[use]
    ok = np.isfinite(le) & np.isfinite(lx) & (le > 0) & (lx > 0)
    le, lx = le[ok], lx[ok]
    lo = _rate_vmin([le, lx])
    lo = min(lo, 10 ** (np.floor(np.log10(min(m.config.entry_static_free,
                                                m.config.exit_static_occupied) or 1e-4)) - 1))
    edges = np.logspace(np.log10(lo), 0.0, bins + 1)
    edges[-1] = 1.0
    counts, _, _ = np.histogram2d(le, lx, bins=(edges, edges))
    fig = Figure(figsize=(8.6, 6.8), layout="constrained")
    ax = fig.subplots()
    ax.set_facecolor("#ffffff")
    cmap = _cmap("magma_r", bad="#ffffff")
    vmax = max(float(counts.max()), 1.0)
    mesh = ax.pcolormesh(edges, edges, np.ma.masked_equal(counts.T, 0.0), cmap=cmap,
                         norm=LogNorm(vmin=1.0, vmax=vmax if vmax > 1 else 10.0))
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlim(lo, 1.0)
    ax.set_ylim(lo, 1.0)
    ax.set_xlabel("lambda_entry [1/scan] (free -> occupied)")
    ax.set_ylabel("lambda_exit [1/scan] (occupied -> free)")
    ax.set_title(f"Fig. 5: rates of {int(use.sum()):,} cells with >= {gate} observations\n"
                 "(a state never revealed keeps the prior rate 1: top row, right column)",
                 fontsize="medium")
    fig.colorbar(mesh, ax=ax, label="cells per bin (log scale)")
    for code, (x0, x1, y0, y1) in _region_boxes(m, lo):
        x0, y0 = max(x0, lo), max(y0, lo)
        if x1 <= x0 or y1 <= y0:
            continue
        color = CLASS_COLORS[code]
        edge = "0.25" if color.lower() in ("#ffffff", "#000000") else color
        ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, edgecolor=edge,
                               linewidth=1.8, linestyle="--", zorder=3))
        ax.text(np.sqrt(x0 * x1), np.sqrt(y0 * y1), CLASS_NAMES[code], ha="center",
                va="center", fontsize="small", color=edge, zorder=4,
                bbox={"boxstyle": "round,pad=0.2", "facecolor": "white", "alpha": 0.75,
                      "edgecolor": "none"})
    if not len(le):
        ax.text(0.5, 0.5, f"no cell has >= {gate} observations", transform=ax.transAxes,
                ha="center", va="center", color="0.3")
    return fig


def fig6_occupancy(m: IMacMap, *, crop: bool = True) -> Figure:
    """Fig. 6: current occupancy (SPEC 6) / a standard log-odds occupancy grid / static map.

    Current occupancy (layer ``occupancy``) is unknown below ``min_observations``
    observations; the log-odds grid (``log_odds_occupancy``) and the static map
    (``static_map``, ``static_occupancy >= static_threshold``) wherever a cell was observed.
    """
    view = _view([m], crop)
    fig = _map_figure(view, 3, 1, 2.0, 1.5) if _is_wide(view) else _map_figure(view, 1, 3, 3.0)
    axes = _panel_row(fig, view, 3)
    gate = m.config.min_observations
    _probability_panel(fig, axes[0], m.layer("occupancy"), m,
                       f"current occupancy (>= {gate} observations)",
                       "P(occupied now)", view)
    _probability_panel(fig, axes[1], m.layer("log_odds_occupancy"), m,
                       "standard occupancy grid (log-odds)", "P(occupied)", view)
    _static_panel(fig, axes[2], m, f"static map (threshold {m.config.static_threshold:g})",
                  view)
    _figure_legend(fig, [_unknown_handle("unknown")])
    fig.suptitle(f"Fig. 6: occupancy after {m.n_scans} scans")
    return fig


def fig7_recency(with_recency: IMacMap, without_recency: IMacMap, *,
                 crop: bool = True) -> Figure:
    """Fig. 7: the static maps of two runs over the same scans, with and without recency."""
    view = _view([with_recency, without_recency], crop)
    fig = _map_figure(view, 2, 1, 2.0, 1.5) if _is_wide(view) else _map_figure(view, 1, 2, 2.6)
    axes = _panel_row(fig, view, 2)
    for ax, m, what in ((axes[0], with_recency, "with"), (axes[1], without_recency, "without")):
        _static_panel(fig, ax, m, f"static map {what} recency weighting "
                      f"(threshold {m.config.static_threshold:g})", view)
    _figure_legend(fig, [_unknown_handle()])
    fig.suptitle("Fig. 7: recency weighting")
    return fig


def fig8_activity(m: IMacMap, horizons: Sequence[int] = (8, 16, 32), *,
                  crop: bool = True) -> Figure:
    """Fig. 8: timescale activity ``A_N`` (layers ``activity_<N>``) for each horizon ``N``.

    On a diverging scale 0..1: near 1 the cell keeps its state over ``N`` scans, 0.5 its
    chain has converged (the state ``N`` scans ahead says nothing), below 0.5 it alternates.
    With ``config.activity_power_of_two`` the horizon is ``2**N`` scans.
    """
    horizons = [int(n) for n in horizons]
    if not horizons:
        raise ValueError("fig8_activity needs at least one horizon")
    view = _view([m], crop)
    k = len(horizons)
    fig = _map_figure(view, k, 1, 1.8, 1.5) if _is_wide(view) else _map_figure(view, 1, k, 1.6)
    axes = _panel_row(fig, view, k)
    from .export.layers import ACTIVITY_CMAP

    cmap = _cmap(ACTIVITY_CMAP, bad=_ACTIVITY_BAD)  # pale blue would read as data here
    norm = Normalize(0.0, 1.0)
    im = None
    for ax, n in zip(axes, horizons, strict=True):
        steps = f"2^{n}" if m.config.activity_power_of_two else f"{n}"
        im = _imshow(ax, m.layer(f"activity_{n}"), m, cmap, norm)
        _map_axes(ax, f"activity A_{n} (horizon {steps} scans)", view)
        _empty_note(ax, m)
    cb = fig.colorbar(im, ax=list(axes), shrink=0.9,
                      label="activity (1 keeps state, 0.5 converged, 0 alternates)")
    cb.set_ticks([0.0, 0.25, 0.5, 0.75, 1.0])
    gate = m.config.min_observations
    _figure_legend(fig, [Patch(facecolor=_ACTIVITY_BAD, edgecolor="0.4",
                               label=f"fewer than {gate} observations (rates are the prior)")])
    fig.suptitle(f"Fig. 8: timescale activity after {m.n_scans} scans")
    return fig


def class_map(m: IMacMap, *, crop: bool = True) -> Figure:
    """The functional classes (layer ``classes``: Table I, refined by the objects where the map
    recorded its events) with a legend of their colours.

    Class 0 (unknown: fewer than ``min_observations`` observations) is drawn in its own grey;
    cells never observed at all are masked in pale blue. The legend gives cell counts.
    """
    view = _view([m], crop)
    fig = _map_figure(view, 1, 1, 3.2, 1.0)
    ax = fig.subplots()
    codes = sorted(CLASS_NAMES)
    cmap = ListedColormap([CLASS_COLORS[c] for c in codes]).with_extremes(bad=UNKNOWN_COLOR)
    norm = BoundaryNorm(np.arange(len(codes) + 1) - 0.5, len(codes))
    classes = m.layer("classes")
    seen = m.state.observations > 0
    grid = np.where(seen, classes.astype(np.float64), np.nan)
    _imshow(ax, grid, m, cmap, norm)
    _map_axes(ax, f"functional classes after {m.n_scans} scans", view)
    _empty_note(ax, m)
    counts = np.bincount(classes[seen].ravel(), minlength=len(codes))
    gate = m.config.min_observations
    names = dict(CLASS_NAMES)
    names[0] = f"{CLASS_NAMES[0]} (< {gate} observations)"
    handles = [Patch(facecolor=CLASS_COLORS[c], edgecolor="0.4",
                     label=f"{names[c]}: {counts[c]:,}") for c in codes]
    handles.append(_unknown_handle(f"never observed: {int((~seen).sum()):,}"))
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.03, 1.0),
              fontsize="small", frameon=False, title="class: cells", borderaxespad=0.0)
    return fig


OBJECT_COLORS: dict[int, str] = {1: "#984ea3", 2: "#377eb8", 3: "#e41a1c", 4: "#ff7f00",
                                 5: "#4d4d4d"}


def object_map(m: IMacMap, *, crop: bool = True) -> Figure:
    """The objects grouped from the cells that change together (layer ``object_class``): doors,
    pallets, moving (the paths of people and vehicles), noise (a change with no partner) and
    flicker (surfaces whose cells change a few at a time), with counts of objects and cells."""
    from .objects import OBJECT_CLASS_NAMES

    view = _view([m], crop)
    fig = _map_figure(view, 1, 1, 3.2, 1.0)
    ax = fig.subplots()
    codes = sorted(OBJECT_COLORS)
    seen = m.state.observations > 0
    oc = m.layer("object_class")
    colors = ["#ffffff"] + [OBJECT_COLORS[c] for c in codes]
    cmap = ListedColormap(colors).with_extremes(bad=UNKNOWN_COLOR)
    norm = BoundaryNorm(np.arange(len(colors) + 1) - 0.5, len(colors))
    grid = np.where(seen, oc.astype(np.float64), np.nan)
    _imshow(ax, grid, m, cmap, norm)
    _map_axes(ax, f"objects from cells that change together, {m.n_scans} scans", view)
    _empty_note(ax, m)
    objs = m.objects()
    n_obj = np.bincount([o.object_class for o in objs], minlength=len(colors))
    n_cell = np.bincount(oc[seen].ravel(), minlength=len(colors))
    handles = [Patch(facecolor=OBJECT_COLORS[c], edgecolor="0.4",
                     label=f"{OBJECT_CLASS_NAMES[c]}: {n_obj[c]:,} ({n_cell[c]:,} cells)")
               for c in codes]
    handles.append(Patch(facecolor="#ffffff", edgecolor="0.4", label="in no object"))
    handles.append(_unknown_handle(f"never observed: {int((~seen).sum()):,}"))
    title = "object: objects (cells)" if m.has_events else "no event record in this map"
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.03, 1.0),
              fontsize="small", frameon=False, title=title, borderaxespad=0.0)
    return fig


# ----------------------------------------------------------------------------- writing
def _save_atomic(fig: Figure, path: Path, dpi: float) -> None:
    from .mapfile import atomic_write

    with atomic_write(path) as fh:
        fig.savefig(fh, format="png", dpi=dpi, bbox_inches="tight", pad_inches=0.15)


#: the file stems :func:`write_figures` may write (``STEM.png`` in its folder)
FIGURE_STEMS = ("fig4_rates", "fig5_histogram", "fig6_occupancy", "fig7_recency",
                "fig8_activity", "classes")


def write_figures(m: IMacMap, out_dir: str | os.PathLike[str], *,
                  snapshots: Sequence[IMacMap] | None = None,
                  snapshot_labels: Sequence[str] | None = None,
                  without_recency: IMacMap | None = None, dpi: float = 150,
                  crop: bool = True) -> dict[str, Path]:
    """Render the figures of ``m`` to PNG files in ``out_dir`` (created if missing).

    Writes ``fig4_rates.png`` (the ``snapshots`` if given, else ``[m]``),
    ``fig5_histogram.png``, ``fig6_occupancy.png``, ``fig7_recency.png`` (only when
    ``without_recency``, the same scans integrated without recency weighting, is given),
    ``fig8_activity.png``, ``classes.png`` and, for a map with an event record,
    ``objects.png``. Each file is written to a temporary file in
    ``out_dir`` and moved into place, so a reader never sees a partial PNG.

    Args:
        crop: zoom every map to the bounding box of its observed cells plus a small margin.

    Returns:
        ``{stem: path}`` of the files written, in the order above.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    jobs: list[tuple[str, object]] = [
        ("fig4_rates", lambda: fig4_rates(list(snapshots) if snapshots else [m],
                                          snapshot_labels if snapshots else None, crop=crop)),
        ("fig5_histogram", lambda: fig5_histogram(m)),
        ("fig6_occupancy", lambda: fig6_occupancy(m, crop=crop)),
    ]
    if without_recency is not None:
        jobs.append(("fig7_recency", lambda: fig7_recency(m, without_recency, crop=crop)))
    jobs += [("fig8_activity", lambda: fig8_activity(m, crop=crop)),
             ("classes", lambda: class_map(m, crop=crop))]
    if m.has_events:
        jobs.append(("objects", lambda: object_map(m, crop=crop)))
    written: dict[str, Path] = {}
    for stem, make in jobs:
        fig = make()  # type: ignore[operator]
        try:
            path = out / f"{stem}.png"
            _save_atomic(fig, path, dpi)
            written[stem] = path
        finally:
            fig.clear()
    return written


# --------------------------------------------------------------------------- time of day
def _bin_times(m: IMacMap) -> tuple[np.ndarray, np.ndarray]:
    """A Unix time inside each time bin (its middle, on the day of the map's first scan) and
    the bins' start hours (h) in the period."""
    bins = m.time_bins
    assert bins is not None
    width = bins.period / bins.bins
    first = bins.first_time if np.isfinite(bins.first_time) else 0.0
    start = np.floor((first + bins.utc_offset) / bins.period) * bins.period - bins.utc_offset
    return start + (np.arange(bins.bins) + 0.5) * width, np.arange(bins.bins) * width / 3600.0


def hourly_layer(m: IMacMap, name: str = "stationary_occupied", *, crop: bool = True,
                 cols: int = 6) -> Figure:
    """A layer bin by bin (24 small multiples for hourly bins), one colour scale."""
    times, hours = _bin_times(m)
    grids = [np.asarray(m.layer(name, time=t), np.float64) for t in times]
    view = _view([m], crop)
    rows = int(np.ceil(len(grids) / cols))
    w, h = _panel_size(view)
    fig = Figure(figsize=(0.45 * w * cols + 1.2, 0.45 * h * rows + 0.8), layout="constrained")
    axes = fig.subplots(rows, cols, squeeze=False, sharex=True, sharey=True).ravel()
    finite = [g[np.isfinite(g)] for g in grids]
    lo = min((float(f.min()) for f in finite if f.size), default=0.0)
    hi = max((float(f.max()) for f in finite if f.size), default=1.0)
    if name in ("stationary_occupied", "static_occupancy", "occupancy"):
        lo, hi = 0.0, 1.0
    norm = Normalize(lo, hi if hi > lo else lo + 1.0)
    im = None
    for ax, g, hr in zip(axes, grids, hours, strict=False):
        im = _imshow(ax, g, m, _cmap("viridis"), norm)
        ax.set_title(f"{hr:05.2f} h".replace(".00 h", ":00"), fontsize=8)
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
        if view is not None:
            ax.set_xlim(view[0], view[1])
            ax.set_ylim(view[2], view[3])
    for ax in axes[len(grids):]:
        ax.set_axis_off()
    if im is not None:
        fig.colorbar(im, ax=list(axes), shrink=0.6, label=name)
    fig.suptitle(f"{name} by time of day (local, {len(grids)} bins)")
    return fig


def hourly_curve(m: IMacMap, box: tuple[float, float, float, float],
                 name: str = "stationary_occupied") -> Figure:
    """The per-bin value of a layer at one cell, or its mean over a region
    ``(x0, y0, x1, y1)`` (m), beside the whole-day value."""
    times, hours = _bin_times(m)
    x0, y0, x1, y1 = box
    r0, c0 = m.row_col(x0, y0)
    r1, c1 = m.row_col(x1, y1)
    hgt, wid = m.shape
    if not (0 <= r0 <= r1 < hgt and 0 <= c0 <= c1 < wid):
        raise ValueError(f"region {box} m lies outside the map extent {m.extent}")
    sl = (slice(r0, r1 + 1), slice(c0, c1 + 1))

    def mean(g: np.ndarray) -> float:
        v = np.asarray(g, np.float64)[sl]
        v = v[np.isfinite(v)]
        return float(v.mean()) if v.size else float("nan")

    vals = [mean(m.layer(name, time=t)) for t in times]
    whole = mean(m.layer(name))
    fig = Figure(figsize=(7.0, 3.2), layout="constrained")
    ax = fig.subplots()
    width = hours[1] - hours[0] if len(hours) > 1 else 1.0
    ax.step(np.append(hours, hours[-1] + width), np.append(vals, vals[-1]), where="post",
            label="per time bin")
    ax.axhline(whole, color="0.4", ls="--", label="whole day")
    what = (f"cell ({x0:.2f}, {y0:.2f}) m" if box[:2] == box[2:]
            else f"region ({x0:.2f}, {y0:.2f})-({x1:.2f}, {y1:.2f}) m")
    ax.set_title(f"{name} at {what}")
    ax.set_xlabel("local time [h]")
    ax.set_ylabel(name)
    ax.set_xlim(0, hours[-1] + width)
    ax.legend(loc="best", fontsize=8)
    return fig


def write_hourly_figures(m: IMacMap, name: str, out_dir: str | os.PathLike[str], *,
                         box: tuple[float, float, float, float] | None = None,
                         dpi: float = 150) -> list[Path]:
    """Write ``hourly_<name>.png`` (the layer bin by bin) and, with ``box``,
    ``hourly_<name>_curve.png`` (its per-bin curve there); return the paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    m.layer(name, time=_bin_times(m)[0][0])  # an unknown name fails before drawing
    jobs = [(f"hourly_{name}", lambda: hourly_layer(m, name))]
    if box is not None:
        jobs.append((f"hourly_{name}_curve", lambda: hourly_curve(m, box, name)))
    written = []
    for stem, make in jobs:
        fig = make()
        try:
            path = out / f"{stem}.png"
            _save_atomic(fig, path, dpi)
            written.append(path)
        finally:
            fig.clear()
    return written
# ----------------------------------------------------------------------------- localisation
def trajectory_figure(m: IMacMap, trajectories: dict[str, np.ndarray], *, title: str = "",
                      crop: bool = True) -> Figure:
    """Trajectories ``{label: (K, 2+) x, y in m}`` drawn over ``m``'s static map.

    The first trajectory is drawn as the reference (thick, grey-green), the others thin on
    top; the static map is black (occupied) / white (free) / light blue (never observed).
    """
    view = _view([m], crop)
    if view is not None and trajectories:  # keep every trajectory in view, 1 m around it
        xy = np.vstack([np.asarray(t, np.float64)[:, :2] for t in trajectories.values()])
        lo, hi = np.nanmin(xy, axis=0) - 1.0, np.nanmax(xy, axis=0) + 1.0
        view = _union([view, (float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1]))])
    fig = _map_figure(view, 1, 1, extra_w=1.0)
    (ax,) = _panel_row(fig, view, 1)
    sm = m.layer("static_map")
    grid = np.where(sm < 0, np.nan, (sm == 100).astype(np.float64))
    cmap = ListedColormap(["#ffffff", "#000000"]).with_extremes(bad=UNKNOWN_COLOR)
    _imshow(ax, grid, m, cmap, BoundaryNorm([-0.5, 0.5, 1.5], 2))
    colours = ["#4daf4a", "#e41a1c", "#377eb8", "#ff7f00", "#984ea3"]
    for k, (label, tr) in enumerate(trajectories.items()):
        t = np.asarray(tr, np.float64)
        ax.plot(t[:, 0], t[:, 1], color=colours[k % len(colours)], lw=3.0 if k == 0 else 0.9,
                alpha=0.6 if k == 0 else 0.95, label=label, zorder=3 + k)
    _map_axes(ax, title or "trajectory over the static map", view)
    ax.legend(loc="upper right", fontsize="small", framealpha=0.85)
    return fig


def write_trajectory_figure(m: IMacMap, trajectories: dict[str, np.ndarray],
                            path: str | os.PathLike[str], *, title: str = "",
                            dpi: float = 150) -> Path:
    """:func:`trajectory_figure` written atomically as PNG to ``path``."""
    fig = trajectory_figure(m, trajectories, title=title)
    try:
        _save_atomic(fig, Path(path), dpi)
    finally:
        fig.clear()
    return Path(path)
