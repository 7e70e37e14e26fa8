"""The cell state: the iMac counters and the project's additions, as arrays over a window.

Per cell (SPEC 1): ``alpha_entry, beta_entry, alpha_exit, beta_exit`` (float32 by default,
initial 1), ``last_state`` (int8: -1 unknown, 0 free, 1 occupied). The project adds
``observations`` (uint32: observations of the cell, never shrunk by recency; the evidence gate
reads it) and ``log_odds`` (int16 fixed point, 1/1000 nat: the baseline occupancy grid fed the
very same observations). 16 + 1 + 4 + 2 = 23 bytes per cell, plus one scratch byte in the
integrator. The state is plain data: the kernel writes it, the queries read it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .geometry import GridWindow

__all__ = ["COUNTER_NAMES", "LOG_ODDS_SCALE", "CellState"]

LOG_ODDS_SCALE = 1000.0
"""Fixed-point scale of the baseline log-odds array: stored value = nats * LOG_ODDS_SCALE."""

COUNTER_NAMES = ("alpha_entry", "beta_entry", "alpha_exit", "beta_exit")


@dataclass
class CellState:
    """All per-cell arrays of one map window, each shaped ``window.shape`` (C order)."""

    window: GridWindow
    alpha_entry: np.ndarray
    beta_entry: np.ndarray
    alpha_exit: np.ndarray
    beta_exit: np.ndarray
    last_state: np.ndarray
    observations: np.ndarray
    log_odds: np.ndarray

    ARRAY_NAMES = (*COUNTER_NAMES, "last_state", "observations", "log_odds")

    @classmethod
    def empty(cls, window: GridWindow, count_dtype: str = "float32") -> CellState:
        """A window of never-observed cells (counters at the prior 1, state unknown)."""
        shape = window.shape
        dt = np.dtype(count_dtype)
        return cls(
            window,
            np.ones(shape, dt), np.ones(shape, dt), np.ones(shape, dt), np.ones(shape, dt),
            np.full(shape, -1, np.int8),
            np.zeros(shape, np.uint32),
            np.zeros(shape, np.int16),
        )

    def arrays(self) -> dict[str, np.ndarray]:
        """The arrays by name."""
        return {name: getattr(self, name) for name in self.ARRAY_NAMES}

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

    def observed_box(self) -> tuple[int, int, int, int] | None:
        """Inclusive lattice box ``(imin, imax, jmin, jmax)`` of observed cells, or None."""
        seen = self.observations > 0
        if not seen.any():
            return None
        rows = np.flatnonzero(seen.any(axis=1))
        cols = np.flatnonzero(seen.any(axis=0))
        w = self.window
        return (w.i0 + int(cols[0]), w.i0 + int(cols[-1]), w.j0 + int(rows[0]),
                w.j0 + int(rows[-1]))
