"""A plain-Python reference of the integration (SPEC 0, 3, 4, 5), slow and obvious.

It mirrors :mod:`imac.kernel` operation for operation (float64 arithmetic, results stored in
the state's dtype) so that tests can demand bit-for-bit agreement, and the benchmark can show
what the compiled kernel buys. It mirrors its structure too: a :class:`ReferenceCell` has the
fields of :class:`imac.state.CellState` (one value each), and the parameters are the kernel's
:class:`imac.kernel.Params`. It works on a dict-of-cells and never grows a window: the cell
of world point ``(x, y)`` is simply ``(floor(x / res), floor(y / res))``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

from .config import MapConfig
from .kernel import Params
from .scan import Scan

__all__ = ["ReferenceCell", "ReferenceMap", "reference_beam_cells"]


def reference_beam_cells(x0: float, y0: float, x1: float, y1: float,
                         res: float) -> list[tuple[int, int]]:
    """Lattice cells ``(i, j)`` of the segment, sensor cell first (Amanatides and Woo's cells,
    y first at an exact corner).

    Along its minor axis the segment crosses line after line (rows if it is x-major,
    ``|du| >= |dv|``, else columns); in each line its cells are a run from where it entered
    to where it leaves, and each leaving point is computed from the segment itself, as
    :func:`imac.kernel.trace_beam` does, operation for operation.
    """
    u0, v0, u1, v1 = x0 / res, y0 / res, x1 / res, y1 / res
    ci, cj = math.floor(u0), math.floor(v0)
    ei, ej = math.floor(u1), math.floor(v1)
    du, dv = u1 - u0, v1 - v0
    xmajor = abs(du) >= abs(dv)
    if xmajor:
        cp, ep, cq, eq, pz, q0, dp, dq, neg = ci, ei, cj, ej, u0, v0, du, dv, du > 0.0
    else:
        cp, ep, cq, eq, pz, q0, dp, dq, neg = cj, ej, ci, ei, v0, u0, dv, du, dv < 0.0
    nq = abs(eq - cq)
    sq = 1 if eq > cq else -1
    qb = float(cq + (1 if sq > 0 else 0))
    k = dp / dq if nq > 0 else 0.0
    if not abs(k) < 1e300:
        k = 1e300 if k > 0.0 else -1e300
    # where a corner is crossed y first, the crossing is ceil(P) - 1 = -floor(-P) - 1
    fs, fo = (-1, -1) if neg else (1, 0)
    if neg:
        pz, k = -pz, -k
    lo, hi = min(cp, ep), max(cp, ep)
    cells: list[tuple[int, int]] = []
    start, q = cp, cq
    for m in range(nq + 1):
        if m == nq:
            c = ep
        else:
            c = min(max(math.floor(pz + ((qb + m * sq) - q0) * k) * fs + fo, lo), hi)
        step = 1 if c >= start else -1
        for p in range(start, c + step, step):
            cells.append((p, q) if xmajor else (q, p))
        start = c
        q += sq
    return cells


@dataclass
class ReferenceCell:
    """One cell's state (SPEC 1) plus the project's observation count and baseline: the fields
    of :class:`imac.state.CellState`, with its never-observed values."""

    alpha_entry: float = 1.0
    beta_entry: float = 1.0
    alpha_exit: float = 1.0
    beta_exit: float = 1.0
    last_state: int = -1
    observations: int = 0
    log_odds: int = 0

    @property
    def last(self) -> int:
        """``last_state`` (-1 unknown, 0 free, 1 occupied)."""
        return self.last_state


@dataclass
class ReferenceMap:
    """The reference integrator: ``cells[(i, j)]`` for every observed lattice cell."""

    config: MapConfig
    cells: dict[tuple[int, int], ReferenceCell] = field(default_factory=dict)

    def _store(self, value: float) -> float:
        return float(np.dtype(self.config.count_dtype).type(value))

    def observations_of(self, scan: Scan) -> dict[tuple[int, int], int]:
        """This scan's observation of each cell: 0 free, 1 occupied (occupied wins)."""
        cfg = self.config
        res = cfg.resolution
        x, y, th = scan.pose
        limit = min(cfg.max_range, scan.range_max)
        obs: dict[tuple[int, int], int] = {}
        for a, r in zip(scan.angles.tolist(), scan.ranges.tolist(), strict=True):
            if not (r >= scan.range_min) or r < 0.0:
                continue
            hit = r < limit
            if not hit:
                r = limit
            ex = x + r * math.cos(th + a)
            ey = y + r * math.sin(th + a)
            cells = reference_beam_cells(x, y, ex, ey, res)
            for c in cells[:-1]:
                obs.setdefault(c, 0)
            end = cells[-1]
            obs[end] = max(obs.get(end, 0), 1 if hit else 0)
        return obs

    def integrate(self, scan: Scan) -> None:
        """Apply one scan (one Markov step for every cell it observes)."""
        par = Params.from_config(self.config)
        obs = self.observations_of(scan)
        radius = par.radius
        for key, o in obs.items():
            cell = self.cells.setdefault(key, ReferenceCell())
            s = cell.last_state
            cell.observations += 1
            cell.log_odds = min(max(cell.log_odds + (par.lo_hit if o == 1 else par.lo_miss),
                                    par.lo_min), par.lo_max)
            if s >= 0:
                w = 1.0
                if par.effective and o != s and (s == 1 or not par.effective_exits_only):
                    best = None
                    for di in range(-radius, radius + 1):
                        for dj in range(-radius, radius + 1):
                            d2 = di * di + dj * dj
                            if d2 == 0 or d2 > radius * radius:
                                continue
                            if obs.get((key[0] + dj, key[1] + di)) == s and (
                                    best is None or d2 < best):
                                best = d2
                    if best is not None:
                        res2 = self.config.resolution * self.config.resolution
                        sig2 = par.sigma * par.sigma
                        w = 1.0 - math.exp(-(best * res2) / sig2)
                active = ("alpha_entry", "beta_entry") if s == 0 else ("alpha_exit", "beta_exit")
                other = ("alpha_exit", "beta_exit") if s == 0 else ("alpha_entry", "beta_entry")
                a = getattr(cell, active[0])
                b = getattr(cell, active[1]) + 1.0
                if o != s:
                    a = a + w
                forget = par.recency and par.forget_every_update
                if par.recency and b > par.n_limit:
                    a = a * par.n_limit / b
                    b = par.n_limit
                    forget = True
                setattr(cell, active[0], self._store(a))
                setattr(cell, active[1], self._store(b))
                if forget:
                    for name in other:
                        setattr(cell, name, self._store(1.0 + (getattr(cell, name) - 1.0)
                                                        * par.eta))
            cell.last_state = o

    def integrate_many(self, scans: Iterable[Scan]) -> None:
        """Apply scans in order."""
        for s in scans:
            self.integrate(s)
