"""Table I archetypes: one-cell observation patterns whose class is not in doubt.

The class thresholds are calibrated on simulated warehouses (``benchmarks/calibrate_classes.py``),
and a calibration on one simulator can learn its quirks: in session 3 the optimum called any
cell with a revealed occupied state "low exit", so that a cell observed occupied half the time
at random came out *static occupied*, and a person pausing 3 scans in 30 *semi-static* once
the log was long enough to reveal its occupied state. These archetypes pin Table I's textbook
cases down independently of any simulator, as patterns of free / occupied observations of a
single cell, each at three log lengths (a class must not change because the log got longer;
the last is beyond recency's default ``n_limit`` of 10,000), for both readings of recency's
forgetting:

=====================  ==========================================  =========================
archetype              pattern (observations of the cell)          class (Table I)
=====================  ==========================================  =========================
floor                  always free                                 static free
floor, stray hits      free, 3 stray hits spread over the log      static free
wall                   always occupied                             static occupied
wall face, pose noise  hit with probability 0.8, else the hit      static occupied or
                       falls one cell behind it                    sensor noise
sensor noise           occupied with probability 1/2, independent  sensor noise
person                 occupied 3 of every 30, in one run          dynamic
person, brief          occupied 1 of every 15                      dynamic
pallet                 occupied 500, free 500, alternating         semi-static
door                   shut 280 of every 300, open 20              semi-static or door-like
door, opened often     shut 98 of every 100, open 2                door-like
door, opened rarely    shut 2980 of every 3000, open 20            door-like, semi-static or
                                                                   static occupied
=====================  ==========================================  =========================

Table I's rows need two thresholds per rate: "-> 0" below "low". A door opened often
(lambda_entry 0.5, lambda_exit 0.01) is Table I's Low/High row, door-like, and only a
"-> 0" threshold on lambda_exit below 0.01 lets it fire (with the two thresholds equal, as
before session 5, that row was empty and the door static occupied). A floor cell with 3 stray
hits in 1,500 observations has lambda_entry 0.0027 and leaves the occupied state at once
(lambda_exit 1): Table I's High/-> 0 row, static free, which needs a "-> 0" threshold on
lambda_entry above 0.0027 (and below a person's 1/27). A wall face under pose noise is hit
most of the time, the other hits landing one cell behind it: its lambda_exit (0.2, or 0.044
with exits-only effective events, which discount an exit beside a hit of the same scan)
is "high" or "-> 0", never "low": Table I calls it sensor noise or static occupied, never a
door. The other door-like cases are the ones Table I leaves open: a door shut 280 scans in 300
has lambda_exit 1/280 and a lambda_entry (1/20) that is "high" only next to a slot's, so
either long-stay class is accepted; a door opened once in 3,000 scans may read as a wall
(static occupied) too. A cell shut 37 scans in 40 and open 3 (lambda_entry 1/3, lambda_exit
1/37) is a flickering surface as much as a door, and is left out. What rates cannot decide
(a door from a slot, a face that flickers from a door, a floor cell crossed once from a
stray hit) the object grouping (:mod:`imac.objects`) decides from the neighbours.

:func:`archetype_counters` builds each pattern through the real map and returns the counters
:func:`imac.classes.classify` reads. The scene is one beam; the archetype's cell has no
occupied neighbour in the same scan except at the wall face (the hit one cell behind it), so
with effective events an exit weighs 1 there and 0.22 at the face
(``w = 1 - exp(-d^2 / sigma^2)``, one 5 cm cell, sigma 0.1 m), and an entry, whose free
neighbour in front is in the same scan, weighs 0.22 when entries are weighted (``paper()``)
and 1 otherwise. Next to a wall the counts differ more: with exits-only effective events (the
robust preset) a coin-flip cell or a pausing person *beside a wall* shows lambda_exit 0.11 /
0.075; such cells are for :mod:`imac.objects`, not among these archetypes.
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
    Archetype("door, opened often", (CellClass.SEMI_STATIC_OCCUPIED,), "door:100:2"),
    Archetype("door, opened rarely", (CellClass.SEMI_STATIC_OCCUPIED, CellClass.SEMI_STATIC,
                                      CellClass.STATIC_OCCUPIED), "door:3000:20"),
    Archetype("floor, stray hits", (CellClass.STATIC_FREE,), "stray:3"),
    Archetype("wall face, pose noise", (CellClass.STATIC_OCCUPIED, CellClass.SENSOR_NOISE),
              "face:0.8"),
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
    if name == "stray":  # free, with ``hits`` stray hits spread over the log
        hits = int(args[0])
        out = np.zeros(n, bool)
        out[(np.arange(1, hits + 1) * n) // (hits + 1)] = True
        return out
    if name == "face":  # occupied with probability ``p``, independent (seeded)
        return np.random.default_rng(seed).random(n) < float(args[0])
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
            # a wall face's miss is a hit one cell behind it (the beam passes the face cell
            # and ends in the wall); every other miss clears the beam to ``far``
            behind = x - x0 + res if a.kind.startswith("face") else np.inf
            ranges = np.where(occ, x - x0, behind)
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
