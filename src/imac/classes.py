"""Functional classes of cells (SPEC 7, paper Table I), with the "revealed" rule.

What is implemented of Table I: its six rows, as a decision on four tests of the two rates
(lambda_exit "-> 0" / "low", lambda_entry "-> 0" / "high"), every row reachable with every
preset's thresholds (the door row too: ``exit_static_occupied`` lies below ``exit_low``).
The paper names the rows but gives no thresholds; they are this project's, calibrated on
simulated ground truth among those that classify Table I's textbook cells
(:mod:`imac.sim.archetypes`) as the table does (docs/EVALUATION.md). Codes:

====  =========================================  ===========  ============
code  class                                      lambda_exit  lambda_entry
====  =========================================  ===========  ============
0     unknown (fewer than min_observations)
1     static free                                high         -> 0
2     static occupied                            -> 0         high
3     dynamic                                    high         low
4     semi-static                                low          low
5     semi-static occupied (door-like)           low          high
6     sensor noise                               high         high
====  =========================================  ===========  ============

The tests: lambda_exit below ``exit_static_occupied`` is "-> 0", below ``exit_low`` "low",
else "high"; lambda_entry below ``entry_static_free`` is "-> 0", at or above ``entry_high``
"high", else "low". Where the table is silent the decision is the project's:

- "-> 0" also holds for a state observed, revealed, with fewer than ``min_events`` changes
  out of it, and counts as "low" where the table asks for "low"; lambda_exit "-> 0" with
  lambda_entry not "high" is semi-static (both rates small), lambda_entry "-> 0" with
  lambda_exit "low" semi-static;
- a rate whose state was observed fewer than ``min_observations`` times (``beta - 1`` below
  it) is still the prior, not a measurement: it counts as *high* (the prior is 1);
- cells observed fewer than ``min_observations`` times are unknown (0).

Door rule (beyond Table I, off unless ``door_occupancy < 1``): a door that is closed for
minutes and open for tens of seconds has *both* rates low, like a pallet slot, so Table I
calls it semi-static (4). Among the cells Table I calls semi-static, those whose chain is
mostly occupied, i.e. whose stationary occupancy ``lambda_entry / (lambda_entry +
lambda_exit)`` is at or above ``door_occupancy``, are called door-like (5) instead.

Rates alone cannot tell a door from a pallet slot, a flickering wall face from noise, or a
floor cell a person crossed once from a stray hit: :mod:`imac.objects` refines these classes
from the cells that change together: a map that recorded its events gives the refined
classes in its ``classes`` layer and Table I's alone in ``table_one``.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np
import numpy.typing as npt

__all__ = ["CLASS_COLORS", "CLASS_NAMES", "CellClass", "ClassThresholds", "classify",
           "door_rule", "revealed_rates", "table_one"]


class CellClass(IntEnum):
    """Integer codes of the functional classes."""

    UNKNOWN = 0
    STATIC_FREE = 1
    STATIC_OCCUPIED = 2
    DYNAMIC = 3
    SEMI_STATIC = 4
    SEMI_STATIC_OCCUPIED = 5
    SENSOR_NOISE = 6


CLASS_NAMES: dict[int, str] = {
    0: "unknown",
    1: "static free",
    2: "static occupied",
    3: "dynamic",
    4: "semi-static",
    5: "semi-static occupied (door)",
    6: "sensor noise",
}

CLASS_COLORS: dict[int, str] = {
    0: "#bdbdbd",
    1: "#ffffff",
    2: "#000000",
    3: "#e41a1c",
    4: "#377eb8",
    5: "#984ea3",
    6: "#ff7f00",
}


@dataclass(frozen=True)
class ClassThresholds:
    """Rate thresholds of the classes (dimensionless rates per observation) and the evidence gate.

    ``door_occupancy`` (dimensionless, 0..1) is the stationary-occupancy threshold of the door
    rule (see the module docstring); 1.0 disables it (plain Table I). The defaults are
    :class:`imac.MapConfig`'s (a test holds them equal).
    """

    entry_static_free: float
    entry_high: float
    exit_low: float
    exit_static_occupied: float
    min_observations: int
    min_events: float = 2.0
    door_occupancy: float = 0.7

    @classmethod
    def from_config(cls, config: object) -> ClassThresholds:
        """Take the thresholds from a :class:`imac.MapConfig`."""
        return cls(
            entry_static_free=config.entry_static_free,  # type: ignore[attr-defined]
            entry_high=config.entry_high,  # type: ignore[attr-defined]
            exit_low=config.exit_low,  # type: ignore[attr-defined]
            exit_static_occupied=config.exit_static_occupied,  # type: ignore[attr-defined]
            min_observations=config.min_observations,  # type: ignore[attr-defined]
            min_events=config.min_events,  # type: ignore[attr-defined]
            door_occupancy=config.door_occupancy,  # type: ignore[attr-defined]
        )


def classify(alpha_entry: npt.ArrayLike, beta_entry: npt.ArrayLike, alpha_exit: npt.ArrayLike,
             beta_exit: npt.ArrayLike, observations: npt.ArrayLike,
             t: ClassThresholds) -> npt.NDArray[np.uint8]:
    """Class codes (uint8) of cells from their counters and observation counts."""
    ae, be = np.asarray(alpha_entry, np.float64), np.asarray(beta_entry, np.float64)
    ax, bx = np.asarray(alpha_exit, np.float64), np.asarray(beta_exit, np.float64)
    obs = np.asarray(observations)
    gate = float(t.min_observations)
    free_seen = be - 1.0 >= gate
    occ_seen = bx - 1.0 >= gate
    le, lx = revealed_rates(ae, be, ax, bx, gate)
    # "-> 0": a small rate, or fewer than min_events (weighted) events in a revealed state, so
    # that a state seen only a few hundred times without any change is not taken for "low"
    entry_zero = free_seen & ((le < t.entry_static_free) | (ae - 1.0 < t.min_events))
    entry_high = le >= t.entry_high
    exit_zero = occ_seen & ((lx < t.exit_static_occupied) | (ax - 1.0 < t.min_events))
    exit_low = lx < t.exit_low
    out = table_one(entry_zero, entry_high, exit_zero, exit_low)
    if t.door_occupancy < 1.0:
        door_rule(out, le, lx, t.door_occupancy)
    out[obs < max(gate, 1.0)] = CellClass.UNKNOWN
    return out


def revealed_rates(alpha_entry: npt.ArrayLike, beta_entry: npt.ArrayLike,
                   alpha_exit: npt.ArrayLike, beta_exit: npt.ArrayLike, gate: float
                   ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """``(lambda_entry, lambda_exit)`` as the classes read them (1/observation): a state
    observed fewer than ``gate`` times (``beta - 1 < gate``) keeps the prior rate 1 ("high")."""
    ae, be = np.asarray(alpha_entry, np.float64), np.asarray(beta_entry, np.float64)
    ax, bx = np.asarray(alpha_exit, np.float64), np.asarray(beta_exit, np.float64)
    return (np.where(be - 1.0 >= gate, ae / be, 1.0), np.where(bx - 1.0 >= gate, ax / bx, 1.0))


def door_rule(classes: np.ndarray, lambda_entry: np.ndarray, lambda_exit: np.ndarray,
              door_occupancy: float) -> np.ndarray:
    """In place: semi-static cells (4) whose stationary occupancy ``le / (le + lx)`` is at or
    above ``door_occupancy`` become door-like (5). Returns ``classes``."""
    with np.errstate(invalid="ignore", divide="ignore"):
        q = lambda_entry / (lambda_entry + lambda_exit)
    classes[(classes == CellClass.SEMI_STATIC) & (q >= door_occupancy)] = \
        CellClass.SEMI_STATIC_OCCUPIED
    return classes


def table_one(entry_zero: np.ndarray, entry_high: np.ndarray, exit_zero: np.ndarray,
              exit_low: np.ndarray) -> npt.NDArray[np.uint8]:
    """Table I as a decision on four boolean rate tests ("-> 0", "high", "-> 0", "low")."""
    out = np.full(np.shape(entry_zero), CellClass.SEMI_STATIC, np.uint8)
    high_exit = ~exit_low
    out[high_exit & entry_high] = CellClass.SENSOR_NOISE
    out[high_exit & ~entry_high] = CellClass.DYNAMIC
    out[high_exit & entry_zero] = CellClass.STATIC_FREE
    out[exit_low & entry_high] = CellClass.SEMI_STATIC_OCCUPIED
    out[exit_zero & entry_high] = CellClass.STATIC_OCCUPIED
    return out
