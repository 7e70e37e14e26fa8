"""A deterministic simulator of a dynamic warehouse with ground truth (for evaluation).

Example:
    >>> from imac.sim import simulate, truth_for_window
    >>> sim = simulate("tiny", seed=0)
    >>> poses, offsets, angles, ranges, rmin, rmax = sim.packed()

See :mod:`imac.sim.presets` (presets, :func:`simulate`), :mod:`imac.sim.world` (geometry and
schedules), :mod:`imac.sim.laser` (ray casting), :mod:`imac.sim.truth` (per-cell truth from
geometry), :mod:`imac.sim.carmen_writer` (CARMEN ``ROBOTLASER1`` logs), :mod:`imac.sim.odometry`
(drifting odometry from true poses), :mod:`imac.sim.archetypes` (Table I's textbook cells as
one-cell observation patterns) and :mod:`imac.sim.daily` (multi-day runs on wall-clock
schedules with the truth per hour of day).
"""

from __future__ import annotations

from .carmen_writer import write_carmen
from .laser import LaserSpec, cast_scans
from .odometry import drifting_odometry
from .presets import PRESETS, SimConfig, SimResult, build_world, get_preset, simulate
from .truth import Truth, compute_truth, truth_for_window
from .world import Agent, Rect, TimedRect, Trajectory, World

__all__ = [
    "PRESETS",
    "Agent",
    "LaserSpec",
    "Rect",
    "SimConfig",
    "SimResult",
    "TimedRect",
    "Trajectory",
    "Truth",
    "World",
    "build_world",
    "cast_scans",
    "compute_truth",
    "drifting_odometry",
    "get_preset",
    "simulate",
    "truth_for_window",
    "write_carmen",
]
