"""``IMacMap``: the public face of the model: integrate scans, answer layer queries, save/load.

Data flow: scans -> :func:`imac.kernel.prepare_beams` (beam rules, endpoints, bounding box) ->
window growth (:mod:`imac.geometry`) -> :func:`imac.kernel.integrate_prepared` (traversal and
counting into :class:`imac.state.CellState`) -> :mod:`imac.queries` / :mod:`imac.classes` on
demand, through :meth:`IMacMap.layer`.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from . import kernel, queries
from .classes import CLASS_NAMES
from .config import MapConfig
from .errors import MapFileError, MapSizeError, ScanError
from .geometry import GridWindow, grown_window, window_for_cells
from .layers import layer_names
from .layers import resolve as resolve_layer
from .mapfile import load_map, read_arrays, save_map
from .memory import PEAK_BYTES_PER_CELL, cell_budget
from .objects import ObjectInfo, Objects, group_objects
from .scan import Scan
from .state import CellState

__all__ = ["LAYER_NAMES", "CellChain", "IMacMap"]

LAYER_NAMES = layer_names()
"""Names accepted by :meth:`IMacMap.layer` (``activity_<N>`` for any whole ``N >= 0``); what
each one is: :data:`imac.layers.LAYERS`."""

#: events the kernel's record holds at least, and in scans of cells (the per-scan bound of
#: changes): a call stops early, and goes on with a fresh record, only when it fills
_EVENT_CHUNK = 1 << 16
_EVENT_SCANS = 2
_MAX_COORD_CELLS = 2.0**40  # |x|, |y| of a pose in cells: beyond, float64 loses the grid


@dataclass(frozen=True)
class CellChain:
    """The Markov chain of one cell, with its queries (rates are per scan)."""

    row: int
    col: int
    lambda_entry: float
    lambda_exit: float
    observations: int
    observations_free: float
    observations_occupied: float
    last_state: int
    class_code: int

    @property
    def class_name(self) -> str:
        """Human name of the functional class."""
        return CLASS_NAMES[self.class_code]

    def transition_matrix(self) -> np.ndarray:
        """The 2x2 transition matrix (row 0: from free)."""
        return queries.transition_matrix(self.lambda_entry, self.lambda_exit)

    def stationary(self) -> np.ndarray:
        """Stationary distribution ``(P(free), P(occupied))``."""
        return queries.stationary_distribution(self.lambda_entry, self.lambda_exit)

    def predict(self, n: int, start: npt.ArrayLike | None = None) -> np.ndarray:
        """Distribution after ``n`` scans from ``start`` (default: the last observed state)."""
        if start is None:
            start = [0.0, 1.0] if self.last_state == 1 else [1.0, 0.0]
        return queries.predict(start, self.lambda_entry, self.lambda_exit, n)

    def steps_to_converge(self, eps: float = 0.01) -> float:
        """Scans until ``(1, 0) P^k`` lies within ``eps`` of stationary (inf: never)."""
        return float(queries.steps_to_converge(self.lambda_entry, self.lambda_exit, eps))


class IMacMap:
    """An iMac occupancy grid map: every cell a two-state Markov chain learned by counting.

    Example:
        >>> from imac import IMacMap, MapConfig, Scan
        >>> m = IMacMap(MapConfig(resolution=0.1))
        >>> m.integrate(Scan(time=0.0, pose=(0.0, 0.0, 0.0), angles=[0.0], ranges=[1.0]))
        >>> m.layer("observations").sum()
        11
    """

    def __init__(self, config: MapConfig | None = None) -> None:
        self.config = config if config is not None else MapConfig()
        self._touched = np.zeros(0, np.int64)
        self._live = np.zeros(0, np.int64)  # kept beams of one scan (kernel scratch)
        self._set_state(CellState.empty(GridWindow(0, 0, 0, 0, self.config.resolution),
                                        self.config.count_dtype))
        self.n_scans = 0
        # the event record (config.record_events): chunks of (lattice i, lattice j, scan)
        # int32 rows, one per change of a cell between known states; kernel scratch beside it
        self._events: list[np.ndarray] = []
        self._ev_cell = np.zeros(0, np.int64)
        self._ev_scan = np.zeros(0, np.int32)
        self._objects: Objects | None = None
        self._has_record = True
        self._params_of: tuple[MapConfig, kernel.Params] | None = None

    def _params(self) -> kernel.Params:
        """The kernel's parameters, built once per config (``config`` may be replaced)."""
        if self._params_of is None or self._params_of[0] is not self.config:
            self._params_of = (self.config, kernel.Params.from_config(self.config))
        return self._params_of[1]

    def _set_state(self, state: CellState) -> None:
        """Hold ``state`` (no pending observations), with the integrator's scratch byte per
        cell (all zero)."""
        self._state = state
        self._mark = np.zeros(state.window.n_cells, np.uint8)
        self._pending: tuple[int, int] | None = None
        # the kernel's bundles of this state, made once (views of the same memory)
        w = state.window
        self._view = state.kernel_view()
        self._win = kernel.Window(w.i0, w.j0, w.width, w.height, w.resolution)
        self._scratch = kernel.Scratch(self._mark, self._touched, self._live)

    def _apply_pending(self) -> None:
        """Apply the free observations that one-scan calls left deferred (see
        :meth:`integrate_arrays`), so that the state is the undeferred update's, bit for bit."""
        if self._pending is not None:
            kernel.apply_pending(self._view, self._params(), *self._pending)
            self._pending = None

    # ------------------------------------------------------------------ geometry
    @property
    def state(self) -> CellState:
        """The cell state (arrays are live; treat as read-only). Reading it applies the
        observations a one-scan :meth:`integrate` left pending, so read it again after
        integrating rather than keeping its arrays across calls."""
        self._apply_pending()
        return self._state

    @property
    def window(self) -> GridWindow:
        """The window of the lattice the map holds."""
        return self._state.window

    @property
    def shape(self) -> tuple[int, int]:
        """Grid shape ``(rows, cols)``."""
        return self._state.window.shape

    @property
    def resolution(self) -> float:
        """Cell size in metres."""
        return self.config.resolution

    @property
    def origin_cell(self) -> tuple[int, int]:
        """Lattice cell ``(i0, j0)`` of array index ``[0, 0]``."""
        return (self.window.i0, self.window.j0)

    @property
    def origin(self) -> tuple[float, float]:
        """World position (m) of the lower-left corner of cell ``[0, 0]``."""
        return self.window.origin

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """``(x_min, x_max, y_min, y_max)`` in metres."""
        return self.window.extent

    def row_col(self, x: float, y: float) -> tuple[int, int]:
        """Array index ``(row, col)`` of the cell holding world point ``(x, y)`` (m)."""
        r, c = self.window.row_col(x, y)
        return int(r), int(c)

    # --------------------------------------------------------------- integration
    def integrate(self, scan: Scan) -> None:
        """Integrate one scan: one Markov step for every cell it observes."""
        if not isinstance(scan, Scan):
            self.integrate_many((scan,))
            return
        # one scan: packed here directly (a Scan is validated when made), no batching
        x, y, th = scan.pose
        n = scan.ranges.size
        self._integrate_packed(np.array([[x, y, th]]), np.array([0, n], np.int64),
                               scan.angles, scan.ranges, np.array([float(scan.range_min)]),
                               np.array([min(float(scan.range_max), self.config.max_range)]),
                               n)

    @staticmethod
    def _checked(scans: Iterable[Scan]) -> Iterator[Scan]:
        for s in scans:
            if not isinstance(s, Scan):
                raise ScanError(f"expected an imac.Scan, got {type(s).__name__}")
            yield s

    def integrate_many(self, scans: Iterable[Scan]) -> int:
        """Integrate scans in order (batched for speed); return the number integrated."""
        from .io.base import batches_from_scans

        count = 0
        for batch in batches_from_scans(self._checked(scans)):
            self.integrate_arrays(*batch.arrays())
            count += batch.n_scans
        return count

    def integrate_arrays(self, poses: np.ndarray, offsets: np.ndarray, angles: np.ndarray,
                         ranges: np.ndarray, range_min: np.ndarray,
                         range_max: np.ndarray) -> None:
        """Integrate a packed batch of scans (the fast path that readers may call directly).

        Args:
            poses: ``(K, 3)`` sensor poses (m, m, rad), finite.
            offsets: ``(K + 1,)`` int64 beam offsets; scan ``k`` owns ``offsets[k]:offsets[k+1]``.
            angles, ranges: ``(B,)`` float64 beam bearings (rad) and ranges (m).
            range_min, range_max: ``(K,)`` per-scan sensor limits (m).
        """
        cfg = self.config
        try:
            poses = np.ascontiguousarray(poses, np.float64).reshape(-1, 3)
            offsets = np.ascontiguousarray(offsets, np.int64).reshape(-1)
            angles = np.ascontiguousarray(angles, np.float64).reshape(-1)
            ranges = np.ascontiguousarray(ranges, np.float64).reshape(-1)
            range_min = np.ascontiguousarray(range_min, np.float64).reshape(-1)
            range_max = np.ascontiguousarray(range_max, np.float64).reshape(-1)
        except (TypeError, ValueError) as exc:
            raise ScanError(f"scan {self.n_scans}: batch arrays must hold numbers ({exc})"
                            ) from None
        self._check_batch(poses, offsets, angles, ranges, range_min, range_max)
        if poses.shape[0] == 0:
            return
        if not np.all(np.isfinite(poses)):
            bad = int(np.flatnonzero(~np.isfinite(poses).all(axis=1))[0])
            raise ValueError(f"scan {self.n_scans + bad}: pose is not finite")
        self._integrate_packed(poses, offsets, angles, ranges, range_min,
                               np.minimum(range_max, cfg.max_range),
                               int(np.diff(offsets).max()))

    def _integrate_packed(self, poses: np.ndarray, offsets: np.ndarray, angles: np.ndarray,
                          ranges: np.ndarray, range_min: np.ndarray, limit: np.ndarray,
                          most_beams: int) -> None:
        """Integrate a checked, contiguous batch (``limit``: the no-hit limit of each scan,
        ``most_beams``: the largest beam count of a scan)."""
        cfg = self.config
        k = poses.shape[0]
        if self.n_scans + k > 2**32 - 1:
            raise MapSizeError(f"scan {self.n_scans + k:,}: more than 2**32 - 1 scans would "
                               "overflow the uint32 observation counters")
        far = np.abs(poses[:, :2]).max(axis=1) > _MAX_COORD_CELLS * cfg.resolution
        if far.any():
            self._raise_far(poses, int(np.flatnonzero(far)[0]))
        nb = ranges.shape[0]
        ex = np.empty(nb)
        ey = np.empty(nb)
        kind = np.empty(nb, np.int8)
        imin, imax, jmin, jmax, max_steps = kernel.prepare_beams(
            poses, offsets, angles, ranges, range_min, limit, cfg.resolution, ex, ey, kind)
        if imin > imax:  # nothing kept
            self.n_scans += k
            return
        self._ensure_window(imin, imax, jmin, jmax, poses, offsets, angles, ranges, range_min,
                            limit)
        w = self.window
        # + 1: the branch-free de-duplication writes its candidate one slot ahead
        need_touched = min(int(max_steps), w.n_cells) + 1
        if self._touched.size < need_touched or self._live.size < most_beams:
            if self._touched.size < need_touched:
                self._touched = np.empty(max(need_touched, 2 * self._touched.size), np.int64)
            if self._live.size < most_beams:
                self._live = np.empty(max(most_beams, 2 * self._live.size), np.int64)
            self._scratch = kernel.Scratch(self._mark, self._touched, self._live)
        # Calls of few scans (online use) defer free observations of free cells across calls
        # (the kernel's deferral, left pending in last_state until the state is read or the
        # window moves; later calls handle pending cells as they do within a call): one scan
        # a call then runs about as fast as batches do.
        online = k < kernel.DEFER_MIN_SCANS
        done = 0
        while done < k:
            rec = None
            if cfg.record_events:
                # the event record (imac.objects): the kernel stops at a scan boundary when it
                # fills, and the batch goes on with an empty one (a batch split: no cell
                # changes)
                need = max(_EVENT_CHUNK, _EVENT_SCANS * self._touched.size)
                if self._ev_cell.size < need:
                    self._ev_cell = np.empty(need, np.int64)
                    self._ev_scan = np.empty(need, np.int32)
                rec = kernel.EventRecord(self._ev_cell, self._ev_scan, np.zeros(2, np.int64))
            _, lo, hi = kernel.integrate_prepared(
                self._view, self._scratch, self._win,
                kernel.Beams(poses[done:], offsets[done:], ex, ey, kind), self._params(),
                online, rec)
            if lo <= hi:
                p = self._pending
                self._pending = (lo, hi) if p is None else (min(p[0], lo), max(p[1], hi))
            if rec is None:
                break
            ne = int(rec.state[0])
            if ne:
                c = self._ev_cell[:ne]
                self._events.append(np.column_stack([
                    (c % w.width + w.i0).astype(np.int32),
                    (c // w.width + w.j0).astype(np.int32),
                    self._ev_scan[:ne].astype(np.int32) + np.int32(self.n_scans + done)]))
            done += int(rec.state[1])
        self.n_scans += k
        self._objects = None

    def _check_batch(self, poses: np.ndarray, offsets: np.ndarray, angles: np.ndarray,
                     ranges: np.ndarray, range_min: np.ndarray, range_max: np.ndarray) -> None:
        """Refuse a packed batch the kernel could not integrate safely (it does no bounds
        checks): inconsistent lengths or offsets, non-finite angles, NaN or negative limits."""
        k = poses.shape[0]
        if offsets.shape != (k + 1,) or range_min.shape != (k,) or range_max.shape != (k,):
            raise ValueError(f"batch of {k} poses needs {k + 1} offsets and {k} range_min / "
                             f"range_max, got {offsets.size}, {range_min.size}, "
                             f"{range_max.size}")
        if angles.shape != ranges.shape:
            raise ValueError(f"batch has {angles.size} angles but {ranges.size} ranges")
        if offsets[0] != 0 or offsets[-1] != ranges.size or np.any(np.diff(offsets) < 0):
            raise ValueError(f"batch offsets must rise from 0 to the {ranges.size} beams")
        bad = ~np.isfinite(angles)
        if bad.any():
            b = int(np.flatnonzero(bad)[0])
            s = int(np.searchsorted(offsets, b, side="right")) - 1
            raise ValueError(f"scan {self.n_scans + s}: beam angles must be finite")
        bad = np.isnan(range_min) | np.isnan(range_max) | (range_max < 0)
        if bad.any():
            s = int(np.flatnonzero(bad)[0])
            raise ValueError(f"scan {self.n_scans + s}: range_min {range_min[s]} / range_max "
                             f"{range_max[s]}: NaN or a negative maximum")

    def _ensure_window(self, imin: int, imax: int, jmin: int, jmax: int, *batch: np.ndarray
                       ) -> None:
        w = self.window
        if w.contains_cells(imin, imax, jmin, jmax):
            return
        new = grown_window(w, imin, imax, jmin, jmax)
        budget = self._budget = min(self.config.max_cells, cell_budget(w.n_cells))
        if new.n_cells > budget:
            # trim the slack first; refuse only if the exact box itself is too large
            lo_i, hi_i = min(imin, w.i0) if w.width else imin, max(imax, w.i0 + w.width - 1)
            lo_j, hi_j = min(jmin, w.j0) if w.width else jmin, max(jmax, w.j0 + w.height - 1)
            new = window_for_cells(lo_i, hi_i, lo_j, hi_j, w.resolution)
            if new.n_cells > budget:
                self._raise_budget(*batch)
        self._set_state(self.state.moved_to(new))

    def _raise_budget(self, poses: np.ndarray, offsets: np.ndarray, angles: np.ndarray,
                      ranges: np.ndarray, range_min: np.ndarray, limit: np.ndarray) -> None:
        w = self.window
        box = (w.i0, w.i0 + w.width - 1, w.j0, w.j0 + w.height - 1) if w.width else None
        res = self.config.resolution
        for k in range(poses.shape[0]):
            a, b = int(offsets[k]), int(offsets[k + 1])
            n = b - a
            ex, ey, kind = np.empty(n), np.empty(n), np.empty(n, np.int8)
            i0, i1, j0, j1, _ = kernel.prepare_beams(
                poses[k:k + 1], np.array([0, n], np.int64), angles[a:b], ranges[a:b],
                range_min[k:k + 1], limit[k:k + 1], res, ex, ey, kind)
            if i0 > i1:
                continue
            box = (i0, i1, j0, j1) if box is None else (
                min(box[0], i0), max(box[1], i1), min(box[2], j0), max(box[3], j1))
            cells = (box[1] - box[0] + 1) * (box[3] - box[2] + 1)
            if cells > self._budget:
                x, y, th = poses[k]
                raise MapSizeError(
                    f"scan {self.n_scans + k} (pose x={x:.6g} m, y={y:.6g} m, theta={th:.6g}) "
                    f"would grow the map to {box[1] - box[0] + 1} x {box[3] - box[2] + 1} = "
                    f"{cells:,} cells, over the budget {self._budget_text()}"
                )
        raise MapSizeError(f"map would exceed the budget {self._budget_text()}")

    def _budget_text(self) -> str:
        if self._budget < self.config.max_cells:
            return (f"of {self._budget:,} cells that the available memory holds "
                    f"({PEAK_BYTES_PER_CELL} bytes per cell; max_cells="
                    f"{self.config.max_cells:,})")
        return f"max_cells={self.config.max_cells:,}"

    def _raise_far(self, poses: np.ndarray, k: int) -> None:
        x, y, _ = poses[k]
        lim = _MAX_COORD_CELLS * self.config.resolution
        raise MapSizeError(f"scan {self.n_scans + k} (pose x={x:.6g} m, y={y:.6g} m) lies "
                           f"beyond +-{lim:.3g} m (2**40 cells at {self.config.resolution} m) "
                           "from the origin, where the grid would lose precision")

    def cropped(self, margin: int = 1) -> IMacMap:
        """A copy holding only the bounding box of observed cells plus ``margin`` cells."""
        out = IMacMap(self.config)
        out.n_scans = self.n_scans
        box = self.state.observed_box()
        if box is None:
            return out
        imin, imax, jmin, jmax = box
        win = window_for_cells(imin - margin, imax + margin, jmin - margin, jmax + margin,
                               self.resolution)
        out._set_state(self.state.moved_to(win))
        out._events = [self.events()]  # events lie in observed cells, inside the box
        return out

    # ------------------------------------------------------------------- queries
    def rates(self) -> tuple[np.ndarray, np.ndarray]:
        """``(lambda_entry, lambda_exit)`` of every cell (float64, prior 1 where unobserved)."""
        st = self.state
        return queries.rates(st.alpha_entry, st.beta_entry, st.alpha_exit, st.beta_exit)

    def layer(self, name: str) -> np.ndarray:
        """A grid-shaped layer by name (see :data:`LAYER_NAMES`); unknown float cells are NaN.

        Each layer's dtype, unit and meaning are in :data:`imac.layers.LAYERS`: rates are per
        scan, probabilities dimensionless; ``static_map`` and ``baseline_map`` are int8
        0 free / 100 occupied / -1 unknown; ``classes`` uint8 codes of
        :class:`imac.classes.CellClass`; ``observations`` counts; ``dynamics_cost`` int8
        0..100 (how dynamic a cell is, -1 unknown).
        """
        spec, n = resolve_layer(name)
        return spec.compute(self, n)

    # ------------------------------------------------------------------- objects
    @property
    def has_events(self) -> bool:
        """Whether the map recorded the changes of its cells (``config.record_events``; a map
        loaded from a version-1 file has no record)."""
        return self.config.record_events and self._has_record

    def events(self) -> npt.NDArray[np.int32]:
        """The event record: ``(E, 3)`` int32 rows ``(lattice column i, lattice row j, scan
        index)``, one per change of a cell between free and occupied, in scan order (a
        first observation is no change). Empty without a record."""
        if len(self._events) != 1:
            self._events = [np.concatenate(self._events) if self._events
                            else np.zeros((0, 3), np.int32)]
        return self._events[0]

    def grouped_objects(self) -> Objects:
        """The objects of the whole log (:func:`imac.objects.group_objects`), computed when a
        layer or :meth:`objects` first asks after an integration, then cached."""
        if self._objects is None or self._objects.labels.shape != self.shape:
            ev = self.events()
            h, w = self.shape
            i0, j0 = self.origin_cell
            cells = (ev[:, 1].astype(np.int64) - j0) * w + (ev[:, 0].astype(np.int64) - i0)
            with np.errstate(invalid="ignore"):
                floor = self.layer("stationary_occupied") < 0.5  # NaN (unobserved): False
            self._objects = group_objects(cells, ev[:, 2], (h, w), self.resolution,
                                          floor=floor)
        return self._objects

    def objects(self) -> list[ObjectInfo]:
        """The objects (:class:`imac.objects.ObjectInfo`: id as in the ``objects`` layer,
        class, cells, bounding box in cells of the window and ``bbox_m`` in metres, changes,
        first / last change scan), grouped from the cells that changed together. Empty for
        a map without an event record."""
        if not self.has_events:
            return []
        x0, y0 = self.origin
        r = self.resolution
        return [dataclasses.replace(o, bbox_m=(x0 + o.bbox[1] * r, y0 + o.bbox[0] * r,
                                               x0 + (o.bbox[3] + 1) * r,
                                               y0 + (o.bbox[2] + 1) * r))
                for o in self.grouped_objects().table]

    def summary(self) -> dict[str, Any]:
        """A JSON-able summary: size, extent (m), counts, class histogram, config."""
        obs = self.state.observations
        hist = np.bincount(self.layer("classes").ravel(), minlength=len(CLASS_NAMES))
        h, w = self.shape
        return {
            "width": w, "height": h, "cells": w * h, "resolution": self.resolution,
            "extent_m": list(self.extent), "origin_cell": list(self.origin_cell),
            "scans": self.n_scans,
            "observed_cells": int((obs > 0).sum()),
            "gated_cells": int((obs >= max(self.config.min_observations, 1)).sum()),
            "min_observations": self.config.min_observations,
            "max_observations": int(obs.max()) if obs.size else 0,
            "classes": {CLASS_NAMES[i]: int(hist[i]) for i in range(len(CLASS_NAMES))},
            "config": self.config.to_dict(),
        }

    def cell(self, x: float, y: float) -> CellChain:
        """The chain of the cell holding world point ``(x, y)`` (m)."""
        row, col = self.row_col(x, y)
        h, w = self.shape
        if not (0 <= row < h and 0 <= col < w):
            raise IndexError(f"point ({x}, {y}) m lies outside the map extent {self.extent}")
        st = self.state
        ae, be = float(st.alpha_entry[row, col]), float(st.beta_entry[row, col])
        ax, bx = float(st.alpha_exit[row, col]), float(st.beta_exit[row, col])
        code = int(self.layer("classes")[row, col])
        return CellChain(row, col, ae / be, ax / bx, int(st.observations[row, col]), be - 1.0,
                         bx - 1.0, int(st.last_state[row, col]), code)

    # ---------------------------------------------------------------------- files
    def save(self, path: str | os.PathLike[str], *, compress: bool = True) -> None:
        """Write the map to a ``.npz`` file atomically (see :mod:`imac.mapfile`)."""
        save_map(path, self.state, self.config, self.n_scans, compress=compress,
                 events=self.events() if self.has_events else None)

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> IMacMap:
        """Read a map written by :meth:`save` (validated; no pickle)."""
        state, config, n_scans = load_map(path)
        if state.alpha_entry.dtype.name != config.count_dtype:
            config = config.replace(count_dtype=state.alpha_entry.dtype.name)
        m = cls(config)
        m._set_state(state)
        m.n_scans = n_scans
        ev = read_arrays(path, ("events",)).get("events")
        if ev is None:
            m._has_record = False  # a version-1 file, or a map built without the record
        else:
            _check_events(path, ev, state.window, n_scans)
            m._events = [np.ascontiguousarray(ev)]
        return m

    def __repr__(self) -> str:
        h, w = self.shape
        return (f"IMacMap({w}x{h} cells at {self.resolution} m, origin {self.origin}, "
                f"{self.n_scans} scans)")


def _check_events(path: str | os.PathLike[str], ev: np.ndarray, window: GridWindow,
                  n_scans: int) -> None:
    if ev.dtype != np.int32 or ev.ndim != 2 or ev.shape[1] != 3:
        raise MapFileError(f"{path}: events must be int32 of shape (E, 3), got {ev.dtype} "
                           f"{ev.shape}")
    if ev.shape[0]:
        i, j, s = ev[:, 0], ev[:, 1], ev[:, 2]
        if (i.min() < window.i0 or i.max() >= window.i0 + window.width or j.min() < window.j0
                or j.max() >= window.j0 + window.height):
            raise MapFileError(f"{path}: events lie outside the map's window")
        if s.min() < 0 or s.max() >= max(n_scans, 1):
            raise MapFileError(f"{path}: events name scans outside 0..{n_scans - 1}")
