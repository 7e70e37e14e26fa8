"""The simulated 2-D world: static geometry, moving agents and timed (semi-static) objects.

Everything is in metres, seconds and radians, in the map frame. Shapes are axis-aligned
rectangles ``(x0, y0, x1, y1)`` (``x0 < x1``, ``y0 < y1``) and discs ``(cx, cy, r)``:

- static walls and racks: :class:`Rect`, present for the whole run;
- dynamic agents (people: discs, vehicles: rectangles whose long side follows the direction of
  travel): :class:`Agent`, moving along a :class:`Trajectory` (a polyline with pauses);
- timed rectangles (:class:`TimedRect`): pallet / roller-cage *slots* and doors. Presence
  toggles at the sorted times ``toggles``; ``present_at_start`` gives the state before the
  first toggle. A slot being emptied and another being filled is how a pallet "moves"; a
  door is *present* (an obstacle) while closed.

The world is a pure function of its parameters and a seed (:mod:`imac.sim.presets` builds
them with ``numpy.random.default_rng(seed)``); nothing here draws random numbers.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

__all__ = [
    "Agent",
    "Rect",
    "TimedRect",
    "Trajectory",
    "World",
    "alternating_toggles",
]


@dataclass(frozen=True)
class Rect:
    """A static axis-aligned rectangle (m) of a given kind (``"wall"`` or ``"rack"``)."""

    x0: float
    y0: float
    x1: float
    y1: float
    kind: str = "wall"

    def __post_init__(self) -> None:
        if not (self.x0 < self.x1 and self.y0 < self.y1):
            raise ValueError(f"degenerate rectangle {self}")

    @property
    def box(self) -> tuple[float, float, float, float]:
        """``(x0, y0, x1, y1)`` in metres."""
        return (self.x0, self.y0, self.x1, self.y1)


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A piecewise-linear motion: position ``xy[m]`` at time ``t[m]`` (s), linear in between.

    A pause is two consecutive knots at the same position. Before ``t[0]`` and after ``t[-1]``
    the position is held. ``heading`` (rad) is the direction of the segment being travelled,
    kept through pauses.
    """

    t: npt.NDArray[np.float64]
    xy: npt.NDArray[np.float64]

    def __post_init__(self) -> None:
        t = np.ascontiguousarray(self.t, np.float64)
        xy = np.ascontiguousarray(self.xy, np.float64).reshape(-1, 2)
        if t.shape[0] != xy.shape[0] or t.shape[0] < 1:
            raise ValueError("trajectory needs as many times as positions (>= 1)")
        if np.any(np.diff(t) < 0):
            raise ValueError("trajectory times must not decrease")
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "xy", xy)

    @classmethod
    def from_path(cls, path: npt.ArrayLike, speed: float, pauses: npt.ArrayLike | None = None,
                  t0: float = 0.0) -> Trajectory:
        """Travel the polyline ``path`` (N, 2) at ``speed`` (m/s), pausing ``pauses[n]`` s at
        vertex ``n`` (length N, zeros for no pause), starting at time ``t0`` (s)."""
        p = np.asarray(path, np.float64).reshape(-1, 2)
        n = p.shape[0]
        wait = np.zeros(n) if pauses is None else np.asarray(pauses, np.float64)
        seg = np.hypot(*np.diff(p, axis=0).T) / float(speed)
        ts: list[float] = []
        xs: list[np.ndarray] = []
        t = t0
        for k in range(n):
            ts.append(t)
            xs.append(p[k])
            if wait[k] > 0:
                t += float(wait[k])
                ts.append(t)
                xs.append(p[k])
            if k < n - 1:
                t += float(seg[k])
        return cls(np.array(ts), np.array(xs))

    @property
    def duration(self) -> float:
        """Time (s) of the last knot."""
        return float(self.t[-1])

    def position(self, times: npt.ArrayLike) -> np.ndarray:
        """Positions ``(K, 2)`` (m) at ``times`` (s)."""
        tt = np.asarray(times, np.float64)
        x = np.interp(tt, self.t, self.xy[:, 0])
        return np.stack([x, np.interp(tt, self.t, self.xy[:, 1])], axis=-1)

    def _segment_headings(self) -> np.ndarray:
        d = np.diff(self.xy, axis=0)
        moving = np.hypot(d[:, 0], d[:, 1]) > 1e-12
        h = np.arctan2(d[:, 1], d[:, 0])
        # carry the last moving heading through pauses (and back-fill leading pauses)
        idx = np.where(moving, np.arange(h.size), -1)
        np.maximum.accumulate(idx, out=idx)
        first = int(np.argmax(moving)) if moving.any() else 0
        idx[idx < 0] = first
        return h[idx] if h.size else np.zeros(0)

    def heading(self, times: npt.ArrayLike) -> np.ndarray:
        """Heading (rad) of the segment being travelled at ``times`` (s)."""
        tt = np.asarray(times, np.float64)
        if self.t.size < 2:
            return np.zeros(tt.shape)
        h = self._segment_headings()
        seg = np.clip(np.searchsorted(self.t, tt, side="right") - 1, 0, h.size - 1)
        return h[seg]

    def velocity(self, times: npt.ArrayLike) -> np.ndarray:
        """Speed (m/s) along the path at ``times`` (s)."""
        tt = np.asarray(times, np.float64)
        if self.t.size < 2:
            return np.zeros(tt.shape)
        dt = np.diff(self.t)
        dist = np.hypot(*np.diff(self.xy, axis=0).T)
        v = np.where(dt > 0, dist / np.where(dt > 0, dt, 1.0), 0.0)
        seg = np.clip(np.searchsorted(self.t, tt, side="right") - 1, 0, v.size - 1)
        return v[seg]


@dataclass(frozen=True, eq=False)
class Agent:
    """A moving obstacle.

    Attributes:
        kind: ``"person"`` (a disc of radius ``size[0]``) or ``"vehicle"`` (a rectangle of
            length ``size[0]`` along the direction of travel and width ``size[1]``; travel is
            along the axes in the presets, so the footprint stays axis-aligned: the long side
            follows the dominant axis of the heading).
        size: metres.
        trajectory: where it is when.
    """

    kind: str
    size: tuple[float, float]
    trajectory: Trajectory

    @property
    def is_disc(self) -> bool:
        """Whether the footprint is a disc (people)."""
        return self.kind == "person"


@dataclass(frozen=True, eq=False)
class TimedRect:
    """A rectangle present only part of the time (pallet / cage slot, or a door while closed).

    Attributes:
        box: ``(x0, y0, x1, y1)`` in metres.
        kind: ``"pallet"``, ``"cage"`` or ``"door"``.
        toggles: sorted times (s) at which presence flips.
        present_at_start: presence before the first toggle.
    """

    box: tuple[float, float, float, float]
    kind: str
    toggles: npt.NDArray[np.float64]
    present_at_start: bool

    def __post_init__(self) -> None:
        t = np.ascontiguousarray(self.toggles, np.float64)
        if np.any(np.diff(t) < 0):
            raise ValueError("toggle times must be sorted")
        object.__setattr__(self, "toggles", t)

    def present(self, times: npt.ArrayLike) -> np.ndarray:
        """Presence (bool) at ``times`` (s): ``present_at_start`` xor an odd number of toggles."""
        n = np.searchsorted(self.toggles, np.asarray(times, np.float64), side="right")
        return (n % 2 == 1) ^ bool(self.present_at_start)

    @property
    def is_door(self) -> bool:
        """Whether this is a door (present = closed)."""
        return self.kind == "door"


def alternating_toggles(rng: np.random.Generator, duration: float, mean_on: float,
                        mean_off: float, *, start_on: bool, min_on: float = 0.0,
                        min_off: float = 0.0) -> np.ndarray:
    """Toggle times (s) of an alternating renewal process over ``[0, duration]``.

    On and off periods are exponential with means ``mean_on`` / ``mean_off`` (s) plus the
    minima ``min_on`` / ``min_off`` (s).
    """
    out: list[float] = []
    t = 0.0
    on = start_on
    while True:
        t += (min_on + rng.exponential(mean_on)) if on else (min_off + rng.exponential(mean_off))
        if t >= duration:
            break
        out.append(t)
        on = not on
    return np.array(out, np.float64)


@dataclass(frozen=True, eq=False)
class World:
    """The world: bounds, static rectangles, agents and timed rectangles (m, s)."""

    width: float
    height: float
    statics: tuple[Rect, ...]
    agents: tuple[Agent, ...] = ()
    timed: tuple[TimedRect, ...] = ()
    name: str = "world"
    meta: dict[str, object] = field(default_factory=dict)

    # ------------------------------------------------------------------ packing
    def static_boxes(self) -> np.ndarray:
        """``(S, 4)`` float64 boxes of the static rectangles."""
        if not self.statics:
            return np.zeros((0, 4))
        return np.array([r.box for r in self.statics], np.float64)

    def timed_boxes(self) -> np.ndarray:
        """``(T, 4)`` float64 boxes of the timed rectangles."""
        if not self.timed:
            return np.zeros((0, 4))
        return np.array([r.box for r in self.timed], np.float64)

    def timed_presence(self, times: npt.ArrayLike) -> np.ndarray:
        """``(K, T)`` uint8 presence of every timed rectangle at ``times`` (s)."""
        tt = np.asarray(times, np.float64)
        out = np.zeros((tt.size, len(self.timed)), np.uint8)
        for n, r in enumerate(self.timed):
            out[:, n] = r.present(tt)
        return out

    def agent_shapes(self, times: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Agent footprints at ``times`` (s): discs ``(K, D, 3)`` and rectangles ``(K, R, 4)``."""
        tt = np.asarray(times, np.float64)
        discs = [a for a in self.agents if a.is_disc]
        rects = [a for a in self.agents if not a.is_disc]
        d = np.zeros((tt.size, len(discs), 3))
        for n, a in enumerate(discs):
            d[:, n, :2] = a.trajectory.position(tt)
            d[:, n, 2] = a.size[0]
        r = np.zeros((tt.size, len(rects), 4))
        for n, a in enumerate(rects):
            c = a.trajectory.position(tt)
            h = a.trajectory.heading(tt)
            along_x = np.abs(np.cos(h)) >= np.abs(np.sin(h))
            hl, hw = 0.5 * a.size[0], 0.5 * a.size[1]
            hx = np.where(along_x, hl, hw)
            hy = np.where(along_x, hw, hl)
            r[:, n, 0] = c[:, 0] - hx
            r[:, n, 1] = c[:, 1] - hy
            r[:, n, 2] = c[:, 0] + hx
            r[:, n, 3] = c[:, 1] + hy
        return d, r

    @property
    def doors(self) -> tuple[TimedRect, ...]:
        """The timed rectangles that are doors."""
        return tuple(r for r in self.timed if r.is_door)

    @property
    def slots(self) -> tuple[TimedRect, ...]:
        """The timed rectangles that are pallet / cage slots."""
        return tuple(r for r in self.timed if not r.is_door)
