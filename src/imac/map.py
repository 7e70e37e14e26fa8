"""``IMacMap``: the public face of the model: integrate scans, answer layer queries, save/load.

Data flow: scans -> :func:`imac.kernel.prepare_beams` (beam rules, endpoints, bounding box) ->
window growth (:mod:`imac.geometry`) -> :func:`imac.kernel.integrate_prepared` (traversal and
counting into :class:`imac.state.CellState`) -> :mod:`imac.queries` / :mod:`imac.classes` on
demand, through :meth:`IMacMap.layer`.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import math
import os
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from . import kernel, queries
from .classes import CLASS_NAMES, revealed_rates
from .config import MapConfig
from .errors import MapSizeError, ScanError
from .geometry import GridWindow, grown_window, window_for_cells
from .layers import layer_names, static_structure
from .layers import resolve as resolve_layer
from .mapfile import load_map, save_map
from .memory import PEAK_BYTES_PER_CELL, cell_budget
from .objects import (
    ObjectInfo,
    ObjectParams,
    Objects,
    discount_occlusions,
    group_objects,
    occluded_events,
)
from .scan import Scan
from .state import CellState
from .timebins import TimeBins, bin_segments

__all__ = ["LAYER_NAMES", "TIME_FALLBACK", "TIME_LAYERS", "CellChain", "IMacMap", "MapAtTime",
           "unix_time"]

LAYER_NAMES = layer_names()
"""Names accepted by :meth:`IMacMap.layer` (``activity_<N>`` for any whole ``N >= 0``); what
each one is: :data:`imac.layers.LAYERS`. At a time, also :data:`TIME_FALLBACK`."""

#: events the kernel's record holds at least, and in scans of cells (the per-scan bound of
#: changes): a call stops early, and goes on with a fresh record, only when it fills
_EVENT_CHUNK = 1 << 16
_EVENT_SCANS = 2
TIME_FALLBACK = "time_fallback"
"""The layer only a time has (a map with bins): bool, True where the whole-day chain answers
at that time (the bin never observed the cell, or the cell's bins do not differ)."""

#: layers that ``layer(name, time=t)`` answers from the bin of ``t`` (the others do not
#: depend on the time of day and are the same at every time)
TIME_LAYERS = ("lambda_entry", "lambda_exit", "stationary_occupied", "surface_occupied",
               "static_occupancy",
               "static_map", "occupancy", "classes", "activity_<N>", "dynamics_cost",
               "observations", "alpha_entry", "beta_entry", "alpha_exit", "beta_exit",
               "revealed_free", "revealed_occupied", "time_fallback")

TimeLike = float | int | _dt.datetime

#: what a map loaded from a Zarr store reads on first use
_LAZY = ("_state", "_mark", "_view", "_win", "_scratch")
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
    #: ``(K, 2)`` rates answering in each time bin (None: a map without bins)
    bin_rates: np.ndarray | None = None
    #: ``(bins, period s, utc_offset s)`` of the map's time bins
    time_spec: tuple[int, float, float] | None = None
    #: Unix time (s) of the map's last scan and its scans per second (for ``predict_at``)
    last_time: float = math.nan
    scans_per_second: float = math.nan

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

    def predict_at(self, t_future: TimeLike, start: npt.ArrayLike | None = None, *,
                   now: TimeLike | None = None, scans_per_second: float | None = None
                   ) -> np.ndarray:
        """Distribution ``(P(free), P(occupied))`` at Unix time ``t_future`` (s, or an aware
        datetime), stepping the chain of each time bin between ``now`` (default: the map's
        last scan) and ``t_future``: ``u P_b1^n1 P_b2^n2 ...`` with ``n`` the scans spent in
        each bin at ``scans_per_second`` (default: the log's mean rate). ``start`` defaults to
        the last observed state. Needs a map built with ``time_bins > 0``."""
        if self.bin_rates is None or self.time_spec is None:
            raise ValueError("predict_at needs a map built with time_bins > 0 "
                             "(MapConfig(time_bins=24) or imac build --time-bins 24)")
        if start is None:
            start = [0.0, 1.0] if self.last_state == 1 else [1.0, 0.0]
        t0 = self.last_time if now is None else unix_time(now)
        t1 = unix_time(t_future)
        rate = self.scans_per_second if scans_per_second is None else float(scans_per_second)
        if not (math.isfinite(t0) and math.isfinite(rate) and rate > 0):
            raise ValueError("predict_at needs now= and scans_per_second= (the map holds "
                             "no scan times)")
        if t1 < t0:
            raise ValueError(f"t_future {t1} lies before now {t0}")
        bins, period, offset = self.time_spec
        segs = bin_segments(t0, t1, bins, period, offset)
        # whole scans: the cumulative count rounded, so the total is the span's
        edges = np.rint(np.cumsum([0.0] + [s for _, s in segs]) * rate).astype(np.int64)
        steps = np.diff(edges)
        rates = self.bin_rates[[b for b, _ in segs]] if segs else np.zeros((0, 2))
        return queries.predict_through(start, rates, steps)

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
        # beside it, per event the cell's observations counted with it (uint32; None: not
        # known, a map file written before the record held them)
        self._event_obs: list[np.ndarray] | None = []
        self._ev_cell = np.zeros(0, np.int64)
        self._ev_scan = np.zeros(0, np.int32)
        # beside it, the sensor's position (x, y in metres) of every scan (the occlusion test
        # of imac.objects: a wall cell hidden behind a passer-by did not change)
        self._origins: list[np.ndarray] = []
        self._ev_obs = np.zeros(0, np.uint32)
        self._objects: Objects | None = None
        self._occl: tuple[float, np.ndarray, np.ndarray] | None = None
        #: the parameters of the object grouping (:class:`imac.objects.ObjectParams`) that
        #: the ``classes`` / ``objects`` layers and :meth:`objects` use
        self.object_params = ObjectParams()
        self._objects_params: ObjectParams | None = None
        self._has_record = True
        cfg = self.config
        self._bins = (TimeBins(cfg.time_bins, cfg.time_period, cfg.time_utc_offset, (0, 0),
                               cfg.count_dtype, recency=cfg.recency, n_limit=cfg.n_limit,
                               eta=_every_update_eta(cfg), limit_eta=float(cfg.eta))
                      if cfg.time_bins > 0 else None)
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
        self._stamp = np.array([2, 2**62, -1], np.int64)  # see kernel.Scratch
        self._scratch = kernel.Scratch(self._mark, self._touched, self._live, self._stamp)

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

    def __getattr__(self, name: str) -> Any:
        # a map loaded from a Zarr store reads its cells on first use (see load)
        if name in _LAZY and "_store" in self.__dict__:
            self._set_state(self.__dict__["_store"].read_state())
            return self.__dict__[name]
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    @property
    def window(self) -> GridWindow:
        """The window of the lattice the map holds."""
        if "_state" not in self.__dict__ and "_store" in self.__dict__:
            return self.__dict__["_store"].loaded_window()
        return self._state.window

    @property
    def shape(self) -> tuple[int, int]:
        """Grid shape ``(rows, cols)``."""
        return self.window.shape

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
                               n, np.array([float(scan.time)]))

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
            self.integrate_arrays(*batch.arrays(), times=batch.times)
            count += batch.n_scans
        return count

    def integrate_arrays(self, poses: np.ndarray, offsets: np.ndarray, angles: np.ndarray,
                         ranges: np.ndarray, range_min: np.ndarray,
                         range_max: np.ndarray, times: np.ndarray | None = None) -> None:
        """Integrate a packed batch of scans (the fast path that readers may call directly).

        Args:
            poses: ``(K, 3)`` sensor poses (m, m, rad), finite.
            offsets: ``(K + 1,)`` int64 beam offsets; scan ``k`` owns ``offsets[k]:offsets[k+1]``.
            angles, ranges: ``(B,)`` float64 beam bearings (rad) and ranges (m).
            range_min, range_max: ``(K,)`` per-scan sensor limits (m).
            times: ``(K,)`` Unix times (s) of the scans; needed (and only read) when the map
                has time bins (``time_bins > 0``): the batch is cut at bin boundaries and
                each part integrated as a batch of its own.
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
                               int(np.diff(offsets).max()), times)

    def _integrate_packed(self, poses: np.ndarray, offsets: np.ndarray, angles: np.ndarray,
                          ranges: np.ndarray, range_min: np.ndarray, limit: np.ndarray,
                          most_beams: int, times: np.ndarray | None = None) -> None:
        """Integrate a checked, contiguous batch (``limit``: the no-hit limit of each scan,
        ``most_beams``: the largest beam count of a scan; ``times``: Unix s, read with time
        bins, which cut the batch at bin boundaries)."""
        cfg = self.config
        k = poses.shape[0]
        if self.n_scans + k > 2**32 - 1:
            raise MapSizeError(f"scan {self.n_scans + k:,}: more than 2**32 - 1 scans would "
                               "overflow the uint32 observation counters")
        far = np.abs(poses[:, :2]).max(axis=1) > _MAX_COORD_CELLS * cfg.resolution
        if far.any():
            self._raise_far(poses, int(np.flatnonzero(far)[0]))
        if self._bins is None:
            self._integrate_checked(poses, offsets, angles, ranges, range_min, limit,
                                    most_beams)
            return
        if times is None:
            raise ValueError("a map with time_bins > 0 needs the scans' times "
                             "(integrate_arrays(..., times=...))")
        times = np.ascontiguousarray(times, np.float64).reshape(-1)
        if times.shape != (k,) or not np.all(np.isfinite(times)):
            raise ValueError(f"batch of {k} scans needs {k} finite times, got {times.size}")
        for lo, hi, b in self._bins.runs(times):
            a, e = int(offsets[lo]), int(offsets[hi])
            # pending deferred work applied first
            self._bins.begin(self.state, b, float(times[lo]))
            self._integrate_checked(poses[lo:hi], offsets[lo:hi + 1] - a, angles[a:e],
                                    ranges[a:e], range_min[lo:hi], limit[lo:hi], most_beams)
            self._bins.count_scans(b, times[lo:hi])

    def _integrate_checked(self, poses: np.ndarray, offsets: np.ndarray, angles: np.ndarray,
                           ranges: np.ndarray, range_min: np.ndarray, limit: np.ndarray,
                           most_beams: int) -> None:
        """Integrate a checked batch (one kernel call; with bins, scans of one bin)."""
        cfg = self.config
        k = poses.shape[0]
        nb = ranges.shape[0]
        ex = np.empty(nb)
        ey = np.empty(nb)
        kind = np.empty(nb, np.int8)
        imin, imax, jmin, jmax, max_steps = kernel.prepare_beams(
            poses, offsets, angles, ranges, range_min, limit, cfg.resolution, ex, ey, kind)
        if cfg.record_events:
            self._origins.append(np.array(poses[:, :2], np.float64))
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
            self._scratch = kernel.Scratch(self._mark, self._touched, self._live, self._stamp)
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
                    self._ev_obs = np.empty(need, np.uint32)
                rec = kernel.EventRecord(self._ev_cell, self._ev_scan, np.zeros(2, np.int64),
                                         self._ev_obs)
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
                if self._event_obs is not None:
                    self._event_obs.append(self._ev_obs[:ne].copy())
            done += int(rec.state[1])
        self.n_scans += k
        self._objects = None
        self._occl = None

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
        if self._bins is not None:  # the slots and the open interval move with the cells
            self._bins.moved_to(self.state, new)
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
        bins = self._closed_bins()
        box = self.state.observed_box()
        if box is None:
            if bins is not None:
                out._bins = bins.copy()
                out._bins.moved_to(self.state, out.window)
            return out
        imin, imax, jmin, jmax = box
        win = window_for_cells(imin - margin, imax + margin, jmin - margin, jmax + margin,
                               self.resolution)
        if bins is not None:
            out._bins = bins.copy()
            out._bins.moved_to(self.state, win)
        out._set_state(self.state.moved_to(win))
        out._events = [self.events()]  # events lie in observed cells, inside the box
        out._origins = [o] if (o := self.scan_origins()) is not None else []
        ev_obs = self.event_observations()
        out._event_obs = None if ev_obs is None else [ev_obs]
        return out

    def _closed_bins(self) -> TimeBins | None:
        """The time bins with the open interval counted, in a copy if one is open (queries and
        saves read them; the live interval goes on)."""
        if self._bins is None:
            return None
        return self._bins.closed(self.state)

    @property
    def time_bins(self) -> TimeBins | None:
        """The per-bin state (:class:`imac.timebins.TimeBins`), None without bins."""
        return self._closed_bins()

    # ------------------------------------------------------------------- queries
    def rates(self) -> tuple[np.ndarray, np.ndarray]:
        """``(lambda_entry, lambda_exit)`` of every cell (float64, prior 1 where unobserved)."""
        st = self.state
        return queries.rates(st.alpha_entry, st.beta_entry, st.alpha_exit, st.beta_exit)

    def layer(self, name: str, window: tuple[float, float, float, float] | None = None,
              time: TimeLike | None = None) -> np.ndarray:
        """A grid-shaped layer by name (see :data:`LAYER_NAMES`); unknown float cells are NaN.

        Each layer's dtype, unit and meaning are in :data:`imac.layers.LAYERS`: rates are per
        scan, probabilities dimensionless; ``static_map`` and ``baseline_map`` are int8
        0 free / 100 occupied / -1 unknown; ``classes`` uint8 codes of
        :class:`imac.classes.CellClass`; ``observations`` counts; ``dynamics_cost`` int8
        0..100 (how dynamic a cell is, -1 unknown).

        ``window=(x0, y0, x1, y1)`` (m, world frame) gives the layer over the cells covering
        that rectangle instead (row 0 at ``y0``; cells outside the map are never observed);
        for a map loaded from a Zarr store only those cells are read (maps bigger than memory).

        ``time`` (a map built with ``time_bins > 0``): a Unix time in seconds or an aware
        ``datetime``; the layers of :data:`TIME_LAYERS` are then computed from the chain of
        the time bin holding it. Where that bin never observed the cell, the cell's bins
        do not differ, or the cell has no bins (it never saw an event, or one bin only ever
        observed it: then the whole day is that bin; see :mod:`imac.timebins`), the
        whole-day chain answers; ``time_fallback`` (bool) marks those cells. The evidence
        gate (``min_observations``) of ``occupancy`` and ``classes`` counts the bin's
        observations where the bin answers.
        Without ``time`` every layer is the whole-day one, as on a map without bins.
        ``time`` and ``window`` together are refused (ValueError).
        """
        if time is not None:
            if window is not None:
                raise ValueError("layer(): give either time= or window=, not both")
            return self._layer_at(name, time)
        if name == TIME_FALLBACK:
            raise ValueError("layer 'time_fallback' needs a time (layer(name, time=t))")
        spec, n = resolve_layer(name)
        if window is None:
            return spec.compute(self, n)
        view = IMacMap(self.config)
        view._set_state(self._window_state(window))
        return spec.compute(view, n)

    def _window_state(self, window: tuple[float, float, float, float]) -> CellState:
        """The cells covering the world rectangle ``(x0, y0, x1, y1)`` (m)."""
        x0, y0, x1, y1 = (float(v) for v in window)
        if not (x1 > x0 and y1 > y0):
            raise ValueError(f"window {window}: need x0 < x1 and y0 < y1 (m)")
        res = self.config.resolution
        box = (math.floor(x0 / res), math.ceil(x1 / res) - 1,
               math.floor(y0 / res), math.ceil(y1 / res) - 1)
        if (box[1] - box[0] + 1) * (box[3] - box[2] + 1) > self.config.max_cells:
            raise MapSizeError(f"window {window} spans more than max_cells="
                               f"{self.config.max_cells:,} cells")
        if "_state" not in self.__dict__ and "_store" in self.__dict__:
            return self.__dict__["_store"].read_state(box)
        return self.state.moved_to(window_for_cells(*box, res))  # the property applies pending

    def time_bin(self, time: TimeLike) -> int:
        """The time bin (0..K-1) holding ``time`` (Unix s or an aware datetime)."""
        bins = self._need_bins()
        return int(bins.bin_of(unix_time(time)))

    def at(self, time: TimeLike) -> MapAtTime:
        """A read-only view whose ``layer(name)`` is ``self.layer(name, time=time)`` (for code
        that takes a map, such as the exporters); other attributes are the map's."""
        self._need_bins()
        return MapAtTime(self, unix_time(time))

    def _need_bins(self) -> TimeBins:
        bins = self._closed_bins()
        if bins is None:
            raise ValueError("this map was built without time bins (time_bins=0): a layer at "
                             "a time needs MapConfig(time_bins=24) or imac build --time-bins 24")
        return bins

    def _layer_at(self, name: str, time: TimeLike) -> np.ndarray:
        spec, n = resolve_layer(name) if name != TIME_FALLBACK else (None, 0)
        bins = self._need_bins()
        b = int(bins.bin_of(unix_time(time)))
        if spec is not None and spec.name not in TIME_LAYERS:
            # not time-dependent (objects, the baseline grid, ...): the whole-day layer
            return spec.compute(self, n)
        c = bins.counters_at(self.state, b, self.config.time_split_p)
        if spec is None:
            return c.fallback.copy()
        st = self.state
        view = _StateView(c.alpha_entry, c.beta_entry, c.alpha_exit, c.beta_exit,
                          st.last_state, c.observations.astype(st.observations.dtype),
                          st.log_odds)
        return spec.compute(_MapAtBin(view, self.config), n)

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

    def scan_origins(self) -> npt.NDArray[np.float64] | None:
        """The sensor's position of every scan, ``(n_scans, 2)`` float64 ``(x, y)`` in metres,
        kept beside the event record (None for a map without one, or from a file that does
        not hold them: the occlusion test of :func:`imac.objects.occluded_events` is then
        skipped)."""
        if not self.has_events:
            return None
        if len(self._origins) != 1:
            self._origins = [np.concatenate(self._origins) if self._origins
                             else np.zeros((0, 2), np.float64)]
        o = self._origins[0]
        return o if o.shape[0] == self.n_scans else None

    def _event_cells(self) -> npt.NDArray[np.int64]:
        """Flat window index of every recorded event."""
        ev = self.events()
        w = self.shape[1]
        i0, j0 = self.origin_cell
        return (ev[:, 1].astype(np.int64) - j0) * w + (ev[:, 0].astype(np.int64) - i0)

    def occlusions(self) -> tuple[npt.NDArray[np.bool_], npt.NDArray[np.int8]] | None:
        """Which recorded events are a passer-by hiding a cell rather than a change of it, and
        the state each event led to (:func:`imac.objects.occluded_events` with
        ``object_params.occlusion_margin``), or None when the map holds no sensor positions
        (a map without a record, or loaded from a file without them) or the margin is 0.
        Cached until the next integration."""
        margin = float(self.object_params.occlusion_margin)
        org = self.scan_origins()
        if org is None or margin <= 0:
            return None
        if self._occl is not None and self._occl[0] == margin \
                and self._occl[1].size == self.events().shape[0]:
            return self._occl[1], self._occl[2]
        with np.errstate(invalid="ignore"):
            floor = self.layer("stationary_occupied") < 0.5  # NaN (unobserved): False
        i0, j0 = self.origin_cell
        oc = np.column_stack([org[:, 0] / self.resolution - i0,
                              org[:, 1] / self.resolution - j0])
        occ, dest = occluded_events(self._event_cells(), self.events()[:, 2], self.shape,
                                    self.resolution, oc, self.state.last_state, floor, margin,
                                    structure=self.layer("static_map") == 100)
        self._occl = (margin, occ, dest)
        return occ, dest

    def class_counters(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``alpha_entry, beta_entry, alpha_exit, beta_exit`` as the ``classes`` layer reads
        them: the map's, with the changes that were occlusions (:meth:`occlusions`) taken
        out of each cell's entries and exits (:func:`imac.objects.discount_occlusions`)."""
        st = self.state
        occ = self.occlusions() if self.has_events else None
        if occ is None or not occ[0].any():
            return st.alpha_entry, st.beta_entry, st.alpha_exit, st.beta_exit
        ae, ax = discount_occlusions(st.alpha_entry, st.alpha_exit, self._event_cells(),
                                     occ[1], occ[0])
        return ae, st.beta_entry, ax, st.beta_exit

    def event_observations(self) -> npt.NDArray[np.uint32] | None:
        """Per row of :meth:`events`, the cell's observations counted with that change's own
        (uint32 ``(E,)``): the differences of one cell's successive values are the lengths,
        in observations, of its stays in one state (:func:`imac.structure.longest_stays`).
        None where not known (a map file written before the record held them)."""
        if self._event_obs is None:
            return None
        if len(self._event_obs) != 1:
            self._event_obs = [np.concatenate(self._event_obs) if self._event_obs
                               else np.zeros(0, np.uint32)]
        return self._event_obs[0]

    def grouped_objects(self) -> Objects:
        """The objects of the whole log (:func:`imac.objects.group_objects` with
        ``object_params``), computed when a layer or :meth:`objects` first asks after an
        integration, then cached. The events that were occlusions (:meth:`occlusions`) are
        no changes of their cells: they are left out, and the rates the solids are judged
        by are the :meth:`class_counters`'."""
        # the config's fringe (noise_band) over the grouping's own parameters
        p = dataclasses.replace(self.object_params, noise_band=float(self.config.noise_band))
        if self._objects is None or self._objects.labels.shape != self.shape \
                or self._objects_params != p:
            ev = self.events()
            h, w = self.shape
            cells, scans = self._event_cells(), ev[:, 2]
            occ = self.occlusions()
            if occ is not None:
                cells, scans = cells[~occ[0]], scans[~occ[0]]
            with np.errstate(invalid="ignore"):
                floor = self.layer("stationary_occupied") < 0.5  # NaN (unobserved): False
            st = self.state
            gate = float(self.config.min_observations)
            ae, be, ax, bx = self.class_counters()
            le, lx = revealed_rates(ae, be, ax, bx, gate)
            known = st.observations >= max(gate, 1.0)
            le, lx = np.where(known, le, np.nan), np.where(known, lx, np.nan)
            self._objects = group_objects(cells, scans, (h, w), self.resolution, p,
                                          floor=floor, rates=(le, lx),
                                          structure=static_structure(self))
            self._objects_params = p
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
            "bytes_per_cell": self.nbytes() / max(w * h, 1),
            "time_bins": self._time_summary(),
            "config": self.config.to_dict(),
        }

    def nbytes(self) -> int:
        """Bytes of the map's state (cell arrays and per-bin state; no scratch)."""
        st = self.state
        n = sum(a.nbytes for a in st.arrays().values())
        return n + (self._bins.nbytes() if self._bins is not None else 0)

    def _time_summary(self) -> dict[str, Any] | None:
        bins = self._closed_bins()
        if bins is None:
            return None
        split = bins.split_cells(self.config.time_split_p)
        return {"bins": bins.bins, "period_s": bins.period, "utc_offset_s": bins.utc_offset,
                "scans_per_bin": bins.scans.tolist(), "cells_with_bins": bins.n_slots,
                "cells_whose_bins_differ": int(split.sum()),
                "bin_bytes": bins.nbytes(), "first_time": bins.first_time,
                "last_time": bins.last_time}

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
        extra: dict[str, Any] = {}
        bins = self._closed_bins()
        if bins is not None:
            span = bins.last_time - bins.first_time
            extra = dict(
                bin_rates=bins.cell_rates(st, row, col, self.config.time_split_p),
                time_spec=(bins.bins, bins.period, bins.utc_offset), last_time=bins.last_time,
                scans_per_second=(self.n_scans - 1) / span if span > 0 else math.nan)
        return CellChain(row, col, ae / be, ax / bx, int(st.observations[row, col]), be - 1.0,
                         bx - 1.0, int(st.last_state[row, col]), code, **extra)

    # ---------------------------------------------------------------------- files
    def save(self, path: str | os.PathLike[str], *, compress: bool = True,
             tile: int | None = None) -> None:
        """Write the map atomically: a ``.npz`` file (see :mod:`imac.mapfile`), or a Zarr map
        store of ``tile``-cell chunks (default 512) when ``path`` ends in ``.zarr`` (see
        :mod:`imac.zarrstore`, with the event record; a map with time bins is written as
        ``.npz`` only)."""
        from .zarrstore import is_store

        bins = self._closed_bins()
        events = self.events() if self.has_events else None
        event_obs = self.event_observations() if self.has_events else None
        if is_store(path):
            if bins is not None:
                raise ValueError(f"{os.fspath(path)}: a map with time bins is saved as .npz "
                                 "(the Zarr store holds no time bins)")
            from .fleet.engine import DEFAULT_TILE
            from .zarrstore import save_store

            save_store(path, self.state, self.config, self.n_scans, tile=tile or DEFAULT_TILE,
                       last_time=getattr(self, "last_time", None), events=events,
                       scan_origins=self.scan_origins(), event_obs=event_obs)
            return
        save_map(path, self.state, self.config, self.n_scans, compress=compress, bins=bins,
                 events=events, scan_origins=self.scan_origins(), event_obs=event_obs)

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> IMacMap:
        """Read a map written by :meth:`save` (validated; no pickle): a ``.npz`` file, or a
        Zarr map store (``MAP.zarr``), whose cells are read only when first needed (the
        observed box, as a cropped ``.npz`` holds it) or window by window
        (``layer(name, window=...)``)."""
        from .zarrstore import ZarrStore, is_store

        if is_store(path):
            store = ZarrStore(path)
            m = cls(store.config)
            for name in _LAZY:  # read on first use (__getattr__)
                del m.__dict__[name]
            m._store = store
            m.n_scans = store.n_scans
            m.last_time = store.last_time
            ev = store.events()
            if ev is None:
                m._has_record = False  # no record (a tiled build): classes, but no objects
            else:
                m._events = [ev]
                org = store.scan_origins()
                m._origins = [org] if org is not None else []
                eo = store.event_observations(ev.shape[0])
                m._event_obs = None if eo is None else [eo]
            return m
        state, config, n_scans, bins, ev, eo, org = load_map(
            path, with_bins=True, with_events=True, with_origins=True)
        if state.alpha_entry.dtype.name != config.count_dtype:
            config = config.replace(count_dtype=state.alpha_entry.dtype.name)
        m = cls(config)
        m._set_state(state)
        m._bins = bins
        m.n_scans = n_scans
        if ev is None:
            m._has_record = False  # a version-1 file, or a map built without the record
        else:
            m._events = [ev]
            m._origins = [org] if org is not None else []
            m._event_obs = None if eo is None else [eo]
        return m

    def __repr__(self) -> str:
        h, w = self.shape
        return (f"IMacMap({w}x{h} cells at {self.resolution} m, origin {self.origin}, "
                f"{self.n_scans} scans)")


class MapAtTime:
    """A map seen at one time (see :meth:`IMacMap.at`)."""

    def __init__(self, m: IMacMap, time: float) -> None:
        self._map = m
        self.time = time

    def layer(self, name: str) -> np.ndarray:
        """The layer at this view's time."""
        return self._map.layer(name, time=self.time)

    @property
    def time_info(self) -> dict[str, Any]:
        """What an export of this view records of its time (JSON-able): ``time_unix`` (s),
        ``time_utc`` and ``time_local`` (ISO 8601; local: at the map's ``time_utc_offset``),
        ``bin`` of ``bins``, the bin's span ``bin_start_s`` .. ``bin_end_s`` (s into the
        period, local), ``bin_scans`` (scans the bin holds: 0, every cell answered by the
        whole day), ``period_s``, ``utc_offset_s``."""
        bins = self._map._need_bins()
        b = int(bins.bin_of(self.time))
        width = bins.period / bins.bins
        out: dict[str, Any] = {"time_unix": float(self.time)}
        try:  # a time outside years 1..9999 has no ISO form: its Unix seconds say it
            utc = _dt.datetime.fromtimestamp(self.time, _dt.UTC)
            out["time_utc"] = utc.isoformat().replace("+00:00", "Z")
            if abs(bins.utc_offset) < 86400.0:
                tz = _dt.timezone(_dt.timedelta(seconds=bins.utc_offset))
                out["time_local"] = utc.astimezone(tz).isoformat().replace("+00:00", "Z")
        except (OverflowError, ValueError, OSError):
            pass
        out.update(bin=b, bins=bins.bins, bin_start_s=b * width, bin_end_s=(b + 1) * width,
                   bin_scans=int(bins.scans[b]), period_s=bins.period,
                   utc_offset_s=bins.utc_offset)
        return out

    def __getattr__(self, name: str) -> Any:
        return getattr(self._map, name)


class _MapAtBin:
    """What a layer's compute function reads, for one time bin."""

    #: the object refinement of ``classes`` is of the whole log: at a time, ``classes`` are
    #: Table I's from the bin's counters
    has_events = False

    def __init__(self, state: _StateView, config: MapConfig) -> None:
        self.state = state
        self.config = config

    def rates(self) -> tuple[np.ndarray, np.ndarray]:
        st = self.state
        return queries.rates(st.alpha_entry, st.beta_entry, st.alpha_exit, st.beta_exit)


@dataclass(frozen=True)
class _StateView:
    """The arrays a layer reads, for one time bin (counters of the bin, the rest shared)."""

    alpha_entry: np.ndarray
    beta_entry: np.ndarray
    alpha_exit: np.ndarray
    beta_exit: np.ndarray
    last_state: np.ndarray
    observations: np.ndarray
    log_odds: np.ndarray


def _every_update_eta(cfg: MapConfig) -> float:
    """The forgetting factor the kernel applies to the inactive pair on every update (1.0:
    none, as without recency or with ``forgetting="at_limit"``)."""
    return float(cfg.eta) if cfg.recency and cfg.forgetting == "every_update" else 1.0


def unix_time(t: TimeLike) -> float:
    """Unix seconds of ``t``: a number (s) or a timezone-aware ``datetime``."""
    if isinstance(t, _dt.datetime):
        if t.tzinfo is None or t.utcoffset() is None:
            raise ValueError(f"time {t.isoformat()} has no time zone; give an aware datetime "
                             "(e.g. tzinfo=datetime.timezone.utc) or Unix seconds")
        return t.timestamp()
    if isinstance(t, bool) or not isinstance(t, (int, float, np.integer, np.floating)):
        raise TypeError(f"time must be Unix seconds or an aware datetime, got {t!r}")
    v = float(t)
    if not math.isfinite(v):
        raise ValueError(f"time {t!r} is not finite")
    return v
