"""Table I archetypes: one-cell observation patterns whose class is not in doubt.

The class thresholds are calibrated on simulated warehouses (``benchmarks/calibrate_classes.py``),
and a calibration on one simulator can learn its quirks: in session 3 the optimum called any
cell with a revealed occupied state "low exit", so that a cell observed occupied half the time
at random came out *static occupied*, and a person pausing 3 scans in 30 *semi-static* once
the log was long enough to reveal its occupied state. These archetypes pin Table I's textbook
cases down independently of any simulator, as patterns of free / occupied observations of a
single cell, each at three log lengths (a class must not change because the log got longer;
the last is beyond recency's default ``n_limit`` of 10,000):

===================  ==========================================  ===========================
archetype            pattern (observations of the cell)          class (Table I)
===================  ==========================================  ===========================
floor                always free                                 static free
wall                 always occupied                             static occupied
sensor noise         occupied with probability 1/2, independent  sensor noise
person               occupied 3 of every 30, in one run          dynamic
person, brief        occupied 1 of every 15                      dynamic
pallet               occupied 500, free 500, alternating         semi-static
door                 shut 280 of every 300, open 20              semi-static or door-like
===================  ==========================================  ===========================

The door is the one case Table I leaves open: its lambda_exit is low (1/280) and its
lambda_entry (1/20) is "high" only next to a slot's; by rates alone a door that opens for
seconds is a slot that empties for seconds (docs/EVALUATION.md), so either of Table I's two
long-stay classes is accepted, and none of the others. A cell shut 37 scans in 40 and open 3
(lambda_entry 1/3, lambda_exit 1/37) is not a door but a flickering surface, and is left out.

:func:`archetype_counters` builds each pattern through the real map and returns the counters
:func:`imac.classes.classify` reads. The scene is one beam, so the cell has no occupied
neighbour: effective events weigh every change 1 and the archetypes are the same counts for
every preset (only the thresholds differ). Next to a wall they are not: with exits-only
effective events (the robust preset) an exit beside a cell hit in the same scan is discounted
(``w = 1 - exp(-d^2 / sigma^2)``, 0.22 at one 5 cm cell and sigma 0.1 m), which is what keeps
flickering wall faces static; a coin-flip cell or a pausing person *beside a wall* then shows
lambda_exit 0.11 / 0.075 and comes out static occupied / semi-static. That is the robust
preset's deliberate trade (docs/EVALUATION.md), and not among these archetypes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..classes import CellClass
from ..config import MapConfig

__all__ = ["ARCHETYPES", "ARCHETYPE_LENGTHS", "Archetype", "archetype_counters",
           "archetype_pattern"]

#: the log lengths (observations of the cell) every archetype is built at
ARCHETYPE_LENGTHS: tuple[int, ...] = (1500, 6000, 30000)


@dataclass(frozen=True)
class Archetype:
    """One Table I case: ``name``, the class codes Table I allows (``expected``, the first
    one the textbook answer) and its pattern's kind."""

    name: str
    expected: tuple[int, ...]
    kind: str


ARCHETYPES: tuple[Archetype, ...] = (
    Archetype("floor", (CellClass.STATIC_FREE,), "free"),
    Archetype("wall", (CellClass.STATIC_OCCUPIED,), "occupied"),
    Archetype("sensor noise", (CellClass.SENSOR_NOISE,), "coin"),
    Archetype("person", (CellClass.DYNAMIC,), "period:30:3"),
    Archetype("person, brief", (CellClass.DYNAMIC,), "period:15:1"),
    Archetype("pallet", (CellClass.SEMI_STATIC,), "blocks:500"),
    Archetype("door", (CellClass.SEMI_STATIC_OCCUPIED, CellClass.SEMI_STATIC), "door:300:20"),
)


def archetype_pattern(kind: str, n: int, seed: int = 0) -> np.ndarray:
    """The pattern ``kind`` as ``n`` booleans (True: the cell is observed occupied)."""
    k = np.arange(n)
    if kind == "free":
        return np.zeros(n, bool)
    if kind == "occupied":
        return np.ones(n, bool)
    if kind == "coin":
        return np.random.default_rng(seed).random(n) < 0.5
    name, *args = kind.split(":")
    if name == "period":  # occupied ``run`` of every ``period``
        period, run = int(args[0]), int(args[1])
        return k % period < run
    if name == "door":  # shut, open ``run`` of every ``period``
        period, run = int(args[0]), int(args[1])
        return k % period >= run
    if name == "blocks":  # occupied ``length``, free ``length``, ...
        return (k // int(args[0])) % 2 == 0
    raise ValueError(f"unknown archetype pattern {kind!r}")


def archetype_counters(config: MapConfig, lengths: tuple[int, ...] = ARCHETYPE_LENGTHS
                       ) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray, list[str]]:
    """Every archetype at every length, through a map built with ``config``.

    One beam along +x from a laser at a cell centre; the cell 20 cells ahead is the
    archetype's: a hit ends the beam in it (occupied), a no-hit (cleared to 40 cells, or the
    map's range if shorter) observes it free. ``config.max_range`` must exceed 20 cells.

    Returns:
        ``(counters, observations, expected, names)``: ``counters`` maps ``alpha_entry``,
        ``beta_entry``, ``alpha_exit``, ``beta_exit`` to float64 arrays with one entry per
        (archetype, length), ``observations`` the cells' observation counts, ``expected``
        the class codes Table I allows, a boolean ``(cells, 7)`` array (row ``i``, column
        ``c``: class ``c`` is right for cell ``i``), ``names`` ``"<archetype> (<length>)"``.
    """
    from ..map import IMacMap  # deferred: keeps ``imac.sim`` importable without the kernel

    res = config.resolution
    if config.max_range <= 20 * res:
        raise ValueError(f"archetypes need max_range > 20 cells ({20 * res:g} m), "
                         f"got {config.max_range:g} m")
    x0 = 0.5 * res  # the laser at a cell centre, the archetype's cell 20 cells ahead
    y = 0.5 * res
    x = x0 + 20 * res
    far = min(config.max_range, 40 * res)
    out: dict[str, list[float]] = {k: [] for k in ("alpha_entry", "beta_entry", "alpha_exit",
                                                   "beta_exit")}
    obs: list[int] = []
    expected: list[list[bool]] = []
    names: list[str] = []
    for a in ARCHETYPES:
        for n in lengths:
            occ = archetype_pattern(a.kind, n)
            m = IMacMap(config)
            ranges = np.where(occ, x - x0, np.inf)
            m.integrate_arrays(np.tile([x0, y, 0.0], (n, 1)), np.arange(n + 1, dtype=np.int64),
                               np.zeros(n), ranges, np.zeros(n), np.full(n, far))
            row, col = m.row_col(x, y)
            for k, values in out.items():
                values.append(float(m.layer(k)[row, col]))
            obs.append(int(m.layer("observations")[row, col]))
            expected.append([c in a.expected for c in range(len(CellClass))])
            names.append(f"{a.name} ({n})")
    return ({k: np.asarray(v, np.float64) for k, v in out.items()}, np.asarray(obs),
            np.asarray(expected, bool), names)
