"""The map's configuration: one typed, validated, JSON-serialisable object.

Every field is flat (so that the CLI can offer each one as a flag) and has a unit in its
docstring. ``MapConfig()`` is the public contract's basic model (no effective events);
``MapConfig.paper()`` is what Saarinen et al. (IROS 2012) ran (their values, recency forgetting
on every update and effective events on every event);
``MapConfig.preset("robust")`` adds exits-only effective events and the class thresholds
calibrated for them, the setting measured to help on simulated ground truth and on real logs
(docs/EVALUATION.md), and is what ``imac build`` and ``imac demo`` use unless told otherwise.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field, fields
from typing import Any, Literal

from .errors import ConfigError

__all__ = ["PRESETS", "ROBUST", "MapConfig"]

Forgetting = Literal["at_limit", "every_update"]
CountDtype = Literal["float32", "float64"]


def _meta(help_text: str, unit: str = "") -> dict[str, str]:
    """A field's metadata: its help text and unit (what ``imac build --help`` shows)."""
    return {"help": help_text, "unit": unit}


@dataclass(frozen=True, kw_only=True)
class MapConfig:
    """Configuration of an :class:`imac.IMacMap`.

    Geometry and sensing:
        resolution: cell edge length in metres.
        max_range: readings at or beyond this range (m) are no-hits; their beams clear
            free space out to it (or to the scan's own ``range_max`` if shorter).

    Recency weighting (SPEC 4, paper Eq. 15-16):
        recency: enable recency weighting.
        n_limit: observation limit of the active state's pair.
        eta: forgetting factor of the inactive pair (closer to 1 forgets slower).
        forgetting: when the inactive pair forgets. ``"every_update"`` (default, SPEC 4): on
            every update of the active pair, as the paper's text puts no condition on it
            ("limit the active state, forget the inactive one") and as the authors' code does
            (``performRecencyFiltering`` in perception_oru's ``EventCounterData.hpp``).
            ``"at_limit"``: only on updates where the active pair hit ``n_limit`` (a reading
            of the text's layout under which recency does nothing until one state of a cell
            was seen 10,000 times). One difference from the authors' code: on a change of
            state they forget the pair of the state left, this project the other one (SPEC
            4's "inactive" is the pair not being updated).

    Effective events (SPEC 5):
        effective_events: weight an event by ``1 - exp(-d^2 / sigma^2)`` where ``d`` is the
            distance to the nearest cell of this scan observed in the state being left. Off
            by default (the public contract's ``effective_events=False``); on, for exits only,
            in the ``robust`` preset (see ``effective_exits_only``).
        effective_sigma: sigma in metres.
        effective_radius: search radius for ``d`` in cells (the paper: two resolutions).
        effective_exits_only: weight only exits (occupied -> free); entries count fully
            (default, used when ``effective_events`` is on). The project's choice over SPEC 5's
            "every event" (``False``): measured on simulated truth, weighting both changes of
            a flickering wall face pulls its static occupancy ``0.5 (1 + le - lx)`` towards
            0.5 and empties the static map (F1 0.92 -> 0.06), while weighting exits only
            raises it (0.92 -> 0.98; with 3 cm pose noise 0.49 -> 0.84). See
            docs/EVALUATION.md.

    Queries:
        min_observations: evidence gate (the paper's 100): fewer observations means unknown
            for ``occupancy`` and ``classes``, and a state seen fewer times is "not revealed".
        static_threshold: ``static_occupancy`` at or above this is occupied (100) in
            ``static_map``, below it free (0); never-observed cells are unknown (-1).
        flicker_occupancy, flicker_exit: the flicker rule of ``static_map`` (a wall face
            under pose and range noise, :func:`imac.queries.flicker_occupied`): a cell whose
            stationary occupancy ``le / (le + lx)`` is at or above ``flicker_occupancy`` (0..1)
            and whose ``lambda_exit`` is at or above ``flicker_exit`` (per scan) is occupied in
            ``static_map`` too. ``flicker_occupancy = 1`` disables it (``MapConfig()`` and
            ``paper()``: Eq. 11 alone); on in the ``robust`` preset (0.6 and 0.1), measured
            on real corrected logs and simulated pose noise (docs/REAL_DATA.md,
            docs/EVALUATION.md).
        wall_length, wall_occupancy, wall_exit, wall_min_occupied, wall_support,
            wall_bridge: the wall-line rule of ``static_map`` (:mod:`imac.structure`), on
            when ``wall_length > 0`` (``robust``: 2 m; off in ``MapConfig()`` and ``paper()``).
            A *candidate* is a cell the flicker rule marks, or one occupied at least
            ``wall_occupancy`` of the time (0..1) that leaves the occupied state at
            ``wall_exit`` per scan or faster and was seen occupied at least
            ``wall_min_occupied`` times. A candidate is occupied only where its structure
            (the 8-connected Eq. 11 cells, candidates and cells occupied at least
            ``wall_support`` of the time, gaps up to ``2 wall_bridge`` m joined) spans at
            least ``wall_length`` m (bounding-box diagonal): a wall face lies on a long line,
            a pallet's face on a compact body (1-2 m). With it on, the flicker rule's cells
            need the line too. Chosen on FR079, Intel and the simulated training runs
            demo:0 and warehouse_busy:1 (docs/REAL_DATA.md, docs/EVALUATION.md).
        away_free, away_occupied: the seen-away test of the wall-line rule (with
            ``wall_length > 0`` and the map's event record; ``away_free = 0`` off, as in
            ``MapConfig()`` and ``paper()``; ``robust``: 50 and 25 observations). A cell
            whose longest stay in the free state is at least ``away_free`` observations
            and in the occupied state at least ``away_occupied``
            (:func:`imac.structure.longest_stays`) held something that left: it is not
            occupied in ``static_map`` (not even by Eq. 11), it does not join a wall line,
            and the Eq. 11 cells and candidates of a compact structure (shorter than
            ``wall_length``) holding one are not occupied either (the object was seen away).
            In the ``classes`` layer such a cell that the classes call static occupied or
            sensor noise is semi-static.
        semi_min_stay: the ``classes`` layer (with the event record): a cell of a pallet
            object (:mod:`imac.objects`) whose longest stay in the occupied state is shorter
            than this many observations held nothing that stood and keeps Table I's class
            (0 off, as in ``MapConfig()`` and ``paper()``; ``robust``: 5).
        last_state_prior: the current-occupancy prior, ``(0.2, 0.8)`` after an occupied
            observation for the default 0.8.
        activity_power_of_two: ``activity_N`` uses ``2**N`` steps (the authors' code) instead
            of ``N`` (the paper's text).

    Classes (SPEC 7; calibrated on simulated ground truth, see docs/EVALUATION.md):
        entry_static_free: lambda_entry below this is "-> 0" (never/rarely becomes occupied).
        entry_high: lambda_entry at or above this is "high".
        exit_low: lambda_exit below this is "low".
        exit_static_occupied: lambda_exit below this is "-> 0".
        min_events: a revealed state with fewer (weighted) changes out of it than this is
            "-> 0" whatever its rate.
        door_occupancy: door rule beyond Table I (dimensionless, 0..1): a cell Table I calls
            semi-static (both rates low) whose stationary occupancy
            ``lambda_entry / (lambda_entry + lambda_exit)`` is at or above this is door-like
            (class 5: mostly closed, briefly open). 1.0 disables the rule (plain Table I).
        noise_band, noise_band_occupancy: pose and range noise of structure in the
            ``classes`` layer (:func:`imac.objects.refine_noise`), on when ``noise_band > 0``
            (``robust``: 0.15 m; off in ``MapConfig()`` and ``paper()``). The floor cells
            within ``noise_band`` m of the static map's structure are its *fringe*, where a
            few centimetres of pose or range error land the structure's hits (Chebyshev
            distance ``floor(noise_band / resolution)`` cells, at least one: 0.2 m at 0.2 m
            cells): their events make no crossing or placement and a fringe cell is crossed
            only beside a crossed cell's change in the same scans; a fringe cell the rates call
            dynamic, semi-static or sensor noise is static occupied when occupied at least
            ``noise_band_occupancy`` of the time (the face itself), else static free. With
            the wall-line rule on, such a cell of the static map on structure at least
            ``wall_length`` long is static occupied. Door and pallet objects and crossed
            cells keep their class.

    Baseline log-odds grid (OctoMap's defaults, in nats):
        log_odds_hit, log_odds_miss: increments for an occupied / free observation.
        log_odds_min, log_odds_max: clamping bounds.

    Time of day (the paper's future work: cyclic dynamics; :mod:`imac.timebins`):
        time_bins: ``K`` bins of the day (0: one chain for all hours, today's model, bit for
            bit). With ``K > 0`` a scan at Unix time ``t`` (s) falls in bin
            ``floor(((t + time_utc_offset) mod time_period) / (time_period / K))`` and the
            cells that saw events keep chain counters per bin (the whole-day chain is kept as
            it is); ``layer(name, time=t)`` answers from the bin of ``t``.
        time_period: length of the cycle in seconds (86400: a day; 604800 with 168 bins: a
            week of hours).
        time_utc_offset: seconds east of UTC of the local time the bins follow (3600: UTC+1).
        time_split_p: significance (0..1] of the per-cell test that the bins differ: a cell
            whose bins' occupied fractions pass a G-test of homogeneity at this level is
            answered by the whole-day chain at every time; otherwise each bin by its own
            counters. 1.0 keeps the bins apart in every cell that saw events.

    Storage and safety:
        count_dtype: dtype of the four counters (float32: 16 bytes per cell, exact counts
            up to 2**24 observations per state; float64 for longer logs without recency).
        max_cells: refuse to grow the map beyond this many cells (memory guard).
        record_events: record every change of a cell (cell, scan, observation count; 16
            bytes each, saved with the map) so that :mod:`imac.objects` can group the cells
            that change together into objects and refine ``classes``; off, ``classes`` is
            Table I's alone.
    """

    resolution: float = field(default=0.05, metadata=_meta(
        'cell size', 'm'))
    max_range: float = field(default=15.0, metadata=_meta(
        'readings at or beyond this are no-hits', 'm'))
    recency: bool = field(default=True, metadata=_meta(
        'recency weighting (paper Eq. 15-16)', ''))
    n_limit: float = field(default=10000.0, metadata=_meta(
        'recency: observation limit of the active state', ''))
    eta: float = field(default=2000.0 / 2001.0, metadata=_meta(
        'recency: forgetting factor of the inactive state', ''))
    # SPEC 4: the paper and the authors' code forget on every update ("at_limit" the option)
    forgetting: Forgetting = field(default="every_update", metadata=_meta(
        "recency: inactive pair forgets 'every_update' or 'at_limit'", ''))
    # off: the public contract's default (the basic model of SPEC 3). Exits-only effective
    # events were measured to help, with and without pose noise (docs/EVALUATION.md): they are
    # the "robust" preset, which the CLI uses by default
    effective_events: bool = field(default=False, metadata=_meta(
        'weight events by distance to same-state cells (pose noise)', ''))
    effective_sigma: float = field(default=0.1, metadata=_meta(
        'effective events: sigma', 'm'))
    effective_radius: int = field(default=2, metadata=_meta(
        'effective events: search radius', 'cells'))
    effective_exits_only: bool = field(default=True, metadata=_meta(
        'effective events weigh exits only (off: SPEC 5, every event)', ''))
    min_observations: int = field(default=100, metadata=_meta(
        'evidence gate for occupancy / classes / revealed rates', ''))
    static_threshold: float = field(default=0.6, metadata=_meta(
        'static map: occupied at or above this static occupancy', ''))
    # the flicker rule of static_map: off here (the contract's Eq. 11), on in robust
    flicker_occupancy: float = field(default=1.0, metadata=_meta(
        'static map: also occupied if le / (le + lx) >= this and lambda_exit >= '
        'flicker_exit (1 = off)', ''))
    flicker_exit: float = field(default=0.1, metadata=_meta(
        'static map flicker rule: lambda_exit at or above this (a wall face under pose '
        'noise)', '1/scan'))
    # the wall-line rule of static_map (imac.structure): off here, on in robust
    wall_length: float = field(default=0.0, metadata=_meta(
        'static map wall-line rule: flickering cells on structure at least this long are '
        'occupied (0 = off)', 'm'))
    wall_occupancy: float = field(default=0.55, metadata=_meta(
        'wall-line rule: candidates occupied at least this fraction of the time', ''))
    wall_exit: float = field(default=0.01, metadata=_meta(
        'wall-line rule: candidates leave the occupied state at least this fast', '1/scan'))
    wall_min_occupied: float = field(default=5.0, metadata=_meta(
        'wall-line rule: candidates seen occupied at least this often', ''))
    wall_support: float = field(default=0.3, metadata=_meta(
        'wall-line rule: cells occupied this fraction of the time connect a line', ''))
    wall_bridge: float = field(default=0.1, metadata=_meta(
        'wall-line rule: gaps up to twice this join a line', 'm'))
    # pose / range noise of structure in the classes (imac.objects): off here, on in robust
    noise_band: float = field(default=0.0, metadata=_meta(
        'classes: floor cells within this of static structure take its pose / range noise, '
        'not a crossing (0 = off)', 'm'))
    noise_band_occupancy: float = field(default=0.4, metadata=_meta(
        'classes: a noisy cell in the band occupied at least this fraction of the time is '
        'the structure (static occupied), else static free', ''))
    # the "seen away" test of static_map (imac.structure.longest_stays): off here, on in robust
    away_free: float = field(default=0.0, metadata=_meta(
        'static map: a cell seen free this many observations in a row and occupied '
        'away_occupied in a row held something that left: not static (0 = off)', ''))
    away_occupied: float = field(default=25.0, metadata=_meta(
        'static map seen-away test: the stay in the occupied state it needs', ''))
    semi_min_stay: float = field(default=0.0, metadata=_meta(
        'classes: a pallet object\'s cell never seen occupied this many observations in a '
        'row keeps Table I\'s class (0 = off)', ''))
    last_state_prior: float = field(default=0.8, metadata=_meta(
        'current occupancy: prior of the last observed state', ''))
    activity_power_of_two: bool = field(default=False, metadata=_meta(
        "activity_N uses 2**N steps (the authors' code)", ''))
    # forced by Table I's archetypes since session 5 (imac.sim.archetypes, both forgetting
    # readings, every preset): the door opened often (exit 0.0102) needs "-> 0" below it and
    # "low" above it, a wall face under pose noise (exit 0.044 with exits-only effective
    # events) must not be "low", 3 stray hits in 1,500 observations (entry 0.0027) are "-> 0";
    # no grid point honouring them scores better by Table I alone on simulated truth
    # (docs/EVALUATION.md, session 5); the classes layer refines them by imac.objects
    entry_static_free: float = field(default=0.005, metadata=_meta(
        "classes: lambda_entry below this is '-> 0'", '1/scan'))
    entry_high: float = field(default=0.1, metadata=_meta(
        "classes: lambda_entry at or above this is 'high'", '1/scan'))
    exit_low: float = field(default=0.03, metadata=_meta(
        "classes: lambda_exit below this is 'low'", '1/scan'))
    exit_static_occupied: float = field(default=0.003, metadata=_meta(
        "classes: lambda_exit below this is '-> 0'", '1/scan'))
    min_events: float = field(default=2.0, metadata=_meta(
        "classes: a revealed state with fewer changes is '-> 0'", ''))
    # the door rule: chosen by session 4's calibration (off for the robust preset)
    door_occupancy: float = field(default=0.7, metadata=_meta(
        'classes: semi-static cells with le/(le+lx) at or above this are door-like (1 = off)', ''))
    log_odds_hit: float = field(default=0.85, metadata=_meta(
        'baseline grid: log-odds added by a hit', 'nat'))
    log_odds_miss: float = field(default=-0.4, metadata=_meta(
        'baseline grid: log-odds added by a miss', 'nat'))
    log_odds_min: float = field(default=-2.0, metadata=_meta(
        'baseline grid: lower clamp', 'nat'))
    log_odds_max: float = field(default=3.5, metadata=_meta(
        'baseline grid: upper clamp', 'nat'))
    time_bins: int = field(default=0, metadata=_meta(
        'time of day: bins of the period (0 = one chain for all hours; 24 = hours)', ''))
    time_period: float = field(default=86400.0, metadata=_meta(
        'time of day: length of the cycle (86400 a day, 604800 a week)', 's'))
    time_utc_offset: float = field(default=0.0, metadata=_meta(
        'time of day: local time of the bins, seconds east of UTC', 's'))
    # a conventional strict level (observations of a cell are autocorrelated); on the runs of
    # imac.sim.daily it changes nothing measurable against 1.0 (docs/EVALUATION.md,
    # "Time of day"): the pruning of alike bins already leaves little to decide
    time_split_p: float = field(default=1e-3, metadata=_meta(
        'time of day: significance of the per-cell test that bins differ', ''))
    count_dtype: CountDtype = field(default="float32", metadata=_meta(
        'counter dtype: float32 or float64', ''))
    max_cells: int = field(default=300_000_000, metadata=_meta(
        'refuse to grow the map beyond this many cells', ''))
    # the event record that imac.objects groups into objects (16 bytes per change of a cell)
    record_events: bool = field(default=True, metadata=_meta(
        'record every change of a cell for the objects (imac.objects)', ''))

    def __post_init__(self) -> None:
        for f in fields(self):
            if f.name.startswith("_"):
                continue
            value = getattr(self, f.name)
            kind = _FIELD_TYPES[f.name]
            if kind is bool:
                if not isinstance(value, bool):
                    raise ConfigError(f"config field {f.name!r} must be true or false, "
                                      f"got {value!r}")
            elif kind is int:
                if isinstance(value, bool) or not isinstance(value, int):
                    if isinstance(value, float) and value.is_integer():
                        object.__setattr__(self, f.name, int(value))
                    else:
                        raise ConfigError(f"config field {f.name!r} must be an integer, "
                                          f"got {value!r}")
            elif kind is float:
                if isinstance(value, bool) or not isinstance(value, (int, float)):
                    raise ConfigError(f"config field {f.name!r} must be a number, got {value!r}")
                object.__setattr__(self, f.name, float(value))
                if not math.isfinite(float(value)):
                    raise ConfigError(f"config field {f.name!r} must be finite, got {value!r}")
        self._check_ranges()

    def _check_ranges(self) -> None:
        def need(cond: bool, msg: str) -> None:
            if not cond:
                raise ConfigError(msg)

        need(self.resolution > 0, f"resolution must be > 0 m, got {self.resolution}")
        need(self.max_range > 0, f"max_range must be > 0 m, got {self.max_range}")
        need(self.max_range / self.resolution <= 1e6, "max_range / resolution is over 1e6 cells")
        need(self.n_limit >= 1, f"n_limit must be >= 1, got {self.n_limit}")
        need(0 < self.eta <= 1, f"eta must be in (0, 1], got {self.eta}")
        need(self.forgetting in ("at_limit", "every_update"),
             f"forgetting must be 'at_limit' or 'every_update', got {self.forgetting!r}")
        need(self.effective_sigma > 0, f"effective_sigma must be > 0 m, got {self.effective_sigma}")
        need(0 <= self.effective_radius <= 10,
             f"effective_radius must be 0..10 cells, got {self.effective_radius}")
        need(self.min_observations >= 0, "min_observations must be >= 0")
        need(0.5 <= self.static_threshold < 1, "static_threshold must be in [0.5, 1)")
        need(0.5 <= self.flicker_occupancy <= 1, "flicker_occupancy must be in [0.5, 1]")
        need(0 < self.flicker_exit <= 1, "flicker_exit must be in (0, 1]")
        need(self.wall_length >= 0, f"wall_length must be >= 0 m, got {self.wall_length}")
        need(0 < self.wall_occupancy <= 1, "wall_occupancy must be in (0, 1]")
        need(0 < self.wall_exit <= 1, "wall_exit must be in (0, 1]")
        need(self.wall_min_occupied >= 0, "wall_min_occupied must be >= 0")
        need(0 < self.wall_support <= 1, "wall_support must be in (0, 1]")
        need(0 <= self.wall_bridge <= 10, "wall_bridge must be 0..10 m")
        need(0 <= self.noise_band <= 1, f"noise_band must be 0..1 m, got {self.noise_band}")
        need(0 < self.noise_band_occupancy <= 1, "noise_band_occupancy must be in (0, 1]")
        need(self.away_free >= 0, f"away_free must be >= 0 observations, got {self.away_free}")
        need(self.away_occupied >= 1,
             f"away_occupied must be >= 1 observation, got {self.away_occupied}")
        need(self.semi_min_stay >= 0,
             f"semi_min_stay must be >= 0 observations, got {self.semi_min_stay}")
        need(0.5 <= self.last_state_prior <= 1, "last_state_prior must be in [0.5, 1]")
        for name in ("entry_static_free", "entry_high", "exit_low", "exit_static_occupied",
                     "door_occupancy"):
            need(0 <= getattr(self, name) <= 1, f"{name} must be in [0, 1]")
        need(self.entry_static_free <= self.entry_high,
             "entry_static_free must not exceed entry_high")
        need(self.exit_static_occupied <= self.exit_low,
             "exit_static_occupied must not exceed exit_low")
        need(self.log_odds_hit > 0 > self.log_odds_miss,
             "log_odds_hit must be > 0 and log_odds_miss < 0")
        need(self.log_odds_min < 0 < self.log_odds_max, "log_odds_min < 0 < log_odds_max")
        need(max(abs(self.log_odds_min), abs(self.log_odds_max)) < 30, "log-odds bounds too large")
        need(self.count_dtype in ("float32", "float64"),
             f"count_dtype must be 'float32' or 'float64', got {self.count_dtype!r}")
        need(self.max_cells >= 1, "max_cells must be >= 1")
        need(self.min_events >= 0, "min_events must be >= 0")
        need(0 <= self.time_bins <= 100_000, f"time_bins must be 0..100000, got {self.time_bins}")
        need(self.time_period > 0, f"time_period must be > 0 s, got {self.time_period}")
        need(0 < self.time_split_p <= 1, f"time_split_p must be in (0, 1], got "
             f"{self.time_split_p}")

    @classmethod
    def paper(cls, **overrides: Any) -> MapConfig:
        """What the paper (Saarinen et al., IROS 2012) ran: 5 cm cells, 15 m range, recency with
        N_limit 10000 and eta 2000/2001 forgetting on every update, and effective events
        "within threshold of two times the grid resolution and sigma = 0.1 m" on every event
        (entries and exits).

        It differs from :class:`MapConfig` () in ``effective_events=True`` and
        ``effective_exits_only=False`` only; the class thresholds are the defaults' (the
        paper gives none: its Table I is qualitative). The weight is SPEC 5's reading
        ``w = 1 - exp(-d^2 / sigma^2)``, a repair of the printed ``exp(-d^2 / sigma^2)``:
        read literally, the printed formula weighs an event most when a cell in the state
        being left is nearest (a border that shifted by one cell would count almost fully)
        and zero when none is near (a real change would never count), the opposite of what
        the paper says effective events are for. Measured: weighting entries too pulls a
        flickering wall face's static occupancy towards 0.5, so this preset's static map is
        much sparser than ``robust``'s (docs/EVALUATION.md).
        """
        base: dict[str, Any] = {
            "resolution": 0.05,
            "max_range": 15.0,
            "recency": True,
            "n_limit": 10000.0,
            "eta": 2000.0 / 2001.0,
            "forgetting": "every_update",
            "effective_events": True,
            "effective_exits_only": False,
            "effective_sigma": 0.1,
            "effective_radius": 2,
            "min_observations": 100,
            "static_threshold": 0.6,
        }
        base.update(overrides)
        return cls(**base)

    @classmethod
    def robust(cls, **overrides: Any) -> MapConfig:
        """The defaults plus exits-only effective events, with the class thresholds Table I's
        archetypes force (the defaults' since session 5) and the door rule off
        (docs/EVALUATION.md, sessions 4 and 5): keeps
        flickering wall faces in the static map (held-out static F1 with one-cell tolerance
        at 15k scans 0.970-0.986, the defaults 0.835-0.962; under 3 cm pose noise 0.85, the
        defaults 0.46), and the flicker rule of ``static_map`` (``flicker_occupancy`` 0.6,
        ``flicker_exit`` 0.1) with the wall-line rule (``wall_length`` 2 m, :mod:`imac.structure`),
        which keep wall faces that flicker under pose error where they lie on a line of
        structure, and not the faces of compact pallets (held-out static F1 with one-cell
        tolerance 0.962-0.985 with and without 3 cm pose noise, Eq. 11 alone 0.77-0.84 under
        noise; FR079's walls at 0.1 m found 0.60 -> 0.95, docs/REAL_DATA.md).
        """
        base: dict[str, Any] = dict(ROBUST)
        base.update(overrides)
        return cls(**base)

    @classmethod
    def preset(cls, name: str, **overrides: Any) -> MapConfig:
        """A named preset: ``default`` (alias ``basic``), ``paper`` or ``robust``."""
        if name == "paper":
            return cls.paper(**overrides)
        if name == "robust":
            return cls.robust(**overrides)
        if name in ("default", "basic"):
            return cls(**overrides)
        raise ConfigError(f"unknown preset {name!r} (known: {', '.join(PRESETS)})")

    def replace(self, **changes: Any) -> MapConfig:
        """A copy with some fields changed (validated)."""
        _check_names(changes)
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """The fields as plain JSON-able values."""
        return {f.name: getattr(self, f.name) for f in fields(self) if not f.name.startswith("_")}

    def to_json(self) -> str:
        """JSON text of :meth:`to_dict`, keys sorted."""
        return json.dumps(self.to_dict(), sort_keys=True)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> MapConfig:
        """Build from a mapping; unknown keys are an error."""
        if not isinstance(data, dict):
            raise ConfigError("a config must be a mapping of field names to values")
        _check_names(data)
        return cls(**data)

    @classmethod
    def from_json(cls, text: str) -> MapConfig:
        """Build from JSON text written by :meth:`to_json`."""
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ConfigError(f"config is not valid JSON: {exc}") from None
        return cls.from_dict(data)



#: names accepted by :meth:`MapConfig.preset`
PRESETS = ("default", "basic", "paper", "robust")

#: the ``robust`` preset's changes to the defaults: exits-only effective events, the class
#: thresholds Table I's archetypes force (the defaults' since session 5), the door rule off
#: (it turns mostly full pallet slots into doors; docs/EVALUATION.md, sessions 4 and 5)
ROBUST: dict[str, Any] = {
    "effective_events": True,
    # the flicker rule: wall faces that flicker under pose noise stay in static_map (chosen
    # on demo:0 with and without 3 cm pose noise; docs/REAL_DATA.md: FR079 wall recall at
    # 0.1 m 0.60 -> 0.84, docs/EVALUATION.md: static F1 under pose noise 0.83 -> 0.96)
    "flicker_occupancy": 0.6,
    "flicker_exit": 0.1,
    # the wall-line rule: flickering cells count only on structure 2 m or longer, which keeps
    # the faces of compact pallets out and lets slower-flickering wall faces in (chosen on
    # FR079, Intel, demo:0 and warehouse_busy:1; docs/REAL_DATA.md, docs/EVALUATION.md)
    "wall_length": 2.0,
    # pose / range noise of structure in the classes: the floor within 0.15 m of the static
    # map's structure is its fringe (imac.objects.refine_noise; chosen on demo:0 and
    # warehouse_busy:1 with and without 3 cm pose noise, docs/EVALUATION.md)
    "noise_band": 0.15,
    # the seen-away test: a cell seen free 50 observations in a row and occupied 25 in a row
    # held a thing that left (a pallet, a bed): out of the static map and of the wall line,
    # and with it the compact body it belongs to (chosen on demo:0 and warehouse_busy:1 with
    # and without pose noise, FR079 and Intel; docs/EVALUATION.md "Objects seen away")
    "away_free": 50.0,
    # the classes: a cell of a pallet object that never stayed occupied 5 observations in a
    # row held nothing that stood (the floor around a slot, people's edges): Table I's
    # class; a cell seen away that the classes call static occupied or sensor noise is
    # semi-static (chosen on demo:0 and warehouse_busy:1; docs/EVALUATION.md "Objects seen
    # away")
    "semi_min_stay": 5.0,
    "effective_exits_only": True,
    "entry_static_free": 0.005,
    "entry_high": 0.1,
    "exit_low": 0.03,
    "exit_static_occupied": 0.003,
    "min_events": 2.0,
    "door_occupancy": 1.0,
}

def _field_types() -> dict[str, type]:
    """Each field's Python type, from the dataclass annotations (a Literal gives its values'
    type)."""
    import typing

    hints = typing.get_type_hints(MapConfig)
    out: dict[str, type] = {}
    for f in fields(MapConfig):
        hint = hints[f.name]
        if typing.get_origin(hint) is Literal:
            hint = type(typing.get_args(hint)[0])
        out[f.name] = hint
    return out


_FIELD_TYPES: dict[str, type] = _field_types()


def _check_names(data: dict[str, Any]) -> None:
    unknown = sorted(set(data) - set(_FIELD_TYPES))
    if unknown:
        raise ConfigError(
            f"unknown config field(s): {', '.join(unknown)} (known: {', '.join(_FIELD_TYPES)})"
        )
