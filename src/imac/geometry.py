"""Grid geometry (SPEC 0): a window of a lattice anchored at the world origin.

Cell ``(i, j)`` covers ``[i*res, (i+1)*res) x [j*res, (j+1)*res)`` metres, ``i = floor(x/res)``.
A map holds the window of cells ``i0 <= i < i0 + width``, ``j0 <= j < j0 + height``; arrays
are indexed ``[row, col] = [j - j0, i - i0]`` (row 0 at the bottom, as nav_msgs/OccupancyGrid).
Windows only grow, and growth never moves a cell: two maps of one resolution always align.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

__all__ = ["GridWindow", "cell_of", "grown_window"]


def cell_of(x: npt.ArrayLike, y: npt.ArrayLike, resolution: float) -> tuple[np.ndarray, np.ndarray]:
    """Lattice cell indices ``(i, j)`` (int64) of world points ``x, y`` in metres."""
    i = np.floor(np.asarray(x, dtype=np.float64) / resolution).astype(np.int64)
    j = np.floor(np.asarray(y, dtype=np.float64) / resolution).astype(np.int64)
    return i, j


@dataclass(frozen=True)
class GridWindow:
    """A rectangular window of the lattice: origin cell ``(i0, j0)``, size in cells."""

    i0: int
    j0: int
    width: int
    height: int
    resolution: float

    @property
    def shape(self) -> tuple[int, int]:
        """Array shape ``(rows, cols) = (height, width)``."""
        return (self.height, self.width)

    @property
    def n_cells(self) -> int:
        """Number of cells in the window."""
        return self.width * self.height

    @property
    def origin(self) -> tuple[float, float]:
        """World position (m) of the lower-left corner of cell ``[0, 0]``."""
        return (self.i0 * self.resolution, self.j0 * self.resolution)

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """``(x_min, x_max, y_min, y_max)`` in metres, as matplotlib's ``imshow`` wants it."""
        x0, y0 = self.origin
        return (x0, x0 + self.width * self.resolution, y0, y0 + self.height * self.resolution)

    def contains_cells(self, imin: int, imax: int, jmin: int, jmax: int) -> bool:
        """Whether the inclusive cell box ``[imin, imax] x [jmin, jmax]`` lies inside."""
        return (
            self.width > 0
            and imin >= self.i0
            and jmin >= self.j0
            and imax < self.i0 + self.width
            and jmax < self.j0 + self.height
        )

    def row_col(self, x: npt.ArrayLike, y: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Array indices ``(row, col)`` of world points (may lie outside the window)."""
        i, j = cell_of(x, y, self.resolution)
        return j - self.j0, i - self.i0


def grown_window(window: GridWindow, imin: int, imax: int, jmin: int, jmax: int) -> GridWindow:
    """The window grown to hold the inclusive cell box, with amortising slack.

    A side that must grow is pushed out past the box by a margin of half the window's current
    size along that axis (at least 32 cells), so that a map growing steadily reallocates only
    O(log n) times. Sides that need not grow stay where they are.
    """
    if window.width == 0:
        pad = 32
        return GridWindow(imin - pad, jmin - pad, imax - imin + 1 + 2 * pad,
                          jmax - jmin + 1 + 2 * pad, window.resolution)
    mx = max(32, window.width // 2)
    my = max(32, window.height // 2)
    i0, j0 = window.i0, window.j0
    i1, j1 = window.i0 + window.width, window.j0 + window.height  # exclusive
    if imin < i0:
        i0 = imin - mx
    if imax >= i1:
        i1 = imax + 1 + mx
    if jmin < j0:
        j0 = jmin - my
    if jmax >= j1:
        j1 = jmax + 1 + my
    return GridWindow(i0, j0, i1 - i0, j1 - j0, window.resolution)


def window_for_cells(imin: int, imax: int, jmin: int, jmax: int, resolution: float) -> GridWindow:
    """The exact window holding an inclusive cell box (no slack)."""
    return GridWindow(imin, jmin, imax - imin + 1, jmax - jmin + 1, resolution)
