"""The cell state: the iMac counters and the project's additions, as arrays over a window.

Per cell (SPEC 1): ``alpha_entry, beta_entry, alpha_exit, beta_exit`` (float32 by default,
initial 1), ``last_state`` (int8: -1 unknown, 0 free, 1 occupied). The project adds
``observations`` (uint32: observations of the cell, never shrunk by recency; the evidence gate
reads it) and ``log_odds`` (int16 fixed point, 1/1000 nat: the baseline occupancy grid fed the
very same observations). 16 + 1 + 4 + 2 = 23 bytes per cell, plus one scratch byte in the
integrator. The state is plain data: the kernel writes it, the queries read it.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import ClassVar, NamedTuple

import numpy as np

from .geometry import GridWindow

__all__ = ["COUNTER_NAMES", "LOG_ODDS_SCALE", "CellState", "StateView"]

LOG_ODDS_SCALE = 1000.0
"""Fixed-point scale of the baseline log-odds array: stored value = nats * LOG_ODDS_SCALE."""

COUNTER_NAMES = ("alpha_entry", "beta_entry", "alpha_exit", "beta_exit")

#: ``dtype`` of an array whose dtype is the map's ``count_dtype`` (float32 or float64)
COUNT_DTYPE = "count"


def _cell(dtype: str, fill: float, doc: str) -> dict[str, object]:
    """The field metadata of a per-cell array of :class:`CellState`: its dtype (or
    :data:`COUNT_DTYPE`), the value of a never-observed cell, and what it holds."""
    return {"dtype": dtype, "fill": fill, "doc": doc}


@dataclass
class CellState:
    """All per-cell arrays of one map window, each shaped ``window.shape`` (C order).

    The fields after ``window`` are the per-cell arrays, and the only place they are
    declared: :meth:`empty`, :meth:`moved_to`, the map file (:mod:`imac.mapfile`) and the
    kernel's view (:class:`StateView`, :meth:`kernel_view`) are derived from them.
    """

    window: GridWindow
    # name: dtype, value of a never-observed cell, meaning
    alpha_entry: np.ndarray = field(metadata=_cell(COUNT_DTYPE, 1.0, "entry events + 1 prior"))
    beta_entry: np.ndarray = field(metadata=_cell(COUNT_DTYPE, 1.0, "free observations + 1"))
    alpha_exit: np.ndarray = field(metadata=_cell(COUNT_DTYPE, 1.0, "exit events + 1 prior"))
    beta_exit: np.ndarray = field(metadata=_cell(COUNT_DTYPE, 1.0, "occupied observations + 1"))
    last_state: np.ndarray = field(metadata=_cell("int8", -1, "-1 unknown, 0 free, 1 occupied"))
    observations: np.ndarray = field(metadata=_cell("uint32", 0, "observations, never shrunk"))
    log_odds: np.ndarray = field(metadata=_cell("int16", 0, "baseline, nats * LOG_ODDS_SCALE"))

    ARRAY_NAMES: ClassVar[tuple[str, ...]] = ()  # set below from the fields

    @classmethod
    def array_dtypes(cls, count_dtype: str) -> dict[str, np.dtype]:
        """The dtype of every per-cell array, by name, for a map of ``count_dtype``."""
        return {f.name: np.dtype(count_dtype if f.metadata["dtype"] == COUNT_DTYPE
                                 else f.metadata["dtype"]) for f in _ARRAY_FIELDS}

    @classmethod
    def empty(cls, window: GridWindow, count_dtype: str = "float32") -> CellState:
        """A window of never-observed cells (counters at the prior 1, state unknown)."""
        dtypes = cls.array_dtypes(count_dtype)
        return cls(window, **{f.name: np.full(window.shape, f.metadata["fill"], dtypes[f.name])
                              for f in _ARRAY_FIELDS})

    def arrays(self) -> dict[str, np.ndarray]:
        """The arrays by name."""
        return {name: getattr(self, name) for name in self.ARRAY_NAMES}

    def kernel_view(self) -> StateView:
        """The arrays, flat (views, no copy), as the kernels take them."""
        return StateView(*(getattr(self, name).reshape(-1) for name in self.ARRAY_NAMES))

    def moved_to(self, window: GridWindow) -> CellState:
        """The same cells in another window of the same lattice (grow or crop).

        Cells outside the old window start as never observed; cells outside the new one are
        dropped. No cell moves in the world.
        """
        new = CellState.empty(window, self.alpha_entry.dtype.name)
        old = self.window
        # overlap in lattice cells
        i_lo = max(old.i0, window.i0)
        i_hi = min(old.i0 + old.width, window.i0 + window.width)
        j_lo = max(old.j0, window.j0)
        j_hi = min(old.j0 + old.height, window.j0 + window.height)
        if i_lo < i_hi and j_lo < j_hi:
            src = (slice(j_lo - old.j0, j_hi - old.j0), slice(i_lo - old.i0, i_hi - old.i0))
            dst = (slice(j_lo - window.j0, j_hi - window.j0),
                   slice(i_lo - window.i0, i_hi - window.i0))
            for name in self.ARRAY_NAMES:
                getattr(new, name)[dst] = getattr(self, name)[src]
        return new

    def observed_box(self, min_observations: int = 1) -> tuple[int, int, int, int] | None:
        """Inclusive lattice box ``(imin, imax, jmin, jmax)`` of the cells observed at least
        ``min_observations`` (>= 1) times, or None."""
        seen = self.observations >= max(min_observations, 1)
        if not seen.any():
            return None
        rows = np.flatnonzero(seen.any(axis=1))
        cols = np.flatnonzero(seen.any(axis=0))
        w = self.window
        return (w.i0 + int(cols[0]), w.i0 + int(cols[-1]), w.j0 + int(rows[0]),
                w.j0 + int(rows[-1]))


_ARRAY_FIELDS = tuple(f for f in fields(CellState) if "dtype" in f.metadata)
CellState.ARRAY_NAMES = tuple(f.name for f in _ARRAY_FIELDS)

#: The per-cell arrays of :class:`CellState`, flat, in its field order: the state bundle the
#: numba kernels take (a module-level NamedTuple: nopython mode and the on-disk cache take it).
StateView = NamedTuple("StateView", [(name, np.ndarray) for name in CellState.ARRAY_NAMES])
StateView.__doc__ = "The flat per-cell arrays of a :class:`CellState` (its ``kernel_view()``)."
