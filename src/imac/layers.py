"""The registry of map layers: what each layer is, and how it is computed, in one place.

Every layer :meth:`imac.IMacMap.layer` returns is one :class:`Layer` of :data:`LAYERS`: its
name, dtype, unit, render kind, how it exports to a ROS ``map_server`` map, the thresholds
that make it, a description, and the function that computes it from the map. The map, the
exporters (``.npy`` sidecar units, PNG render kinds, ROS modes) and the docs read this table;
adding a layer is adding one entry here. A *parametric* layer (``activity_<N>``) is one entry
whose name carries a whole number (:func:`layer_spec` resolves ``activity_32``).

Example:
    >>> from imac.layers import layer_spec
    >>> s = layer_spec("lambda_entry")
    >>> s.unit, s.kind, s.ros_mode
    ('1/scan', 'rate', None)
    >>> layer_spec("activity_32").name
    'activity_<N>'
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import numpy as np

from . import queries
from .classes import CellClass, ClassThresholds, classify
from .errors import UnknownLayerError
from .objects import (
    SURFACE_THRESHOLDS,
    ObjectClass,
    refine_classes,
    refine_noise,
    structure_fringe,
)
from .state import LOG_ODDS_SCALE
from .structure import component_extent, longest_stays, wall_line_occupied

if TYPE_CHECKING:
    from .map import IMacMap

__all__ = ["FREE_THRESH", "LAYERS", "OCCUPIED_THRESH", "Layer", "layer_names", "layer_spec"]

OCCUPIED_THRESH = 0.65
"""``occupied_thresh`` that ROS ``map_saver`` writes (dimensionless): the baseline map's and
every trinary ROS export's occupied threshold."""
FREE_THRESH = 0.196
"""``free_thresh`` that ``map_saver`` writes (dimensionless); 205 grey just stays unknown."""

Kind = Literal["rate", "probability", "classes", "trinary", "cost", "count"]
RosMode = Literal["trinary", "raw"]


@dataclass(frozen=True)
class Layer:
    """One layer of a map.

    Attributes:
        name: the name :meth:`imac.IMacMap.layer` takes (``activity_<N>`` for a parametric one).
        dtype: numpy dtype of the array returned.
        unit: unit of the values (``1/scan``, ``probability``, ``count``, ...).
        kind: how it renders (:func:`imac.export.render_layer`'s kinds).
        ros_mode: the ``map_server`` mode it exports in by default (``trinary``: thresholded
            occupancy, ``raw``: values kept), None where it is not an occupancy or a cost
            (exported thresholded like a probability unless a mode is given).
        thresholds: ``(occupied, free)`` thresholds that make the layer, or the name of the
            :class:`imac.MapConfig` field that holds them; None where there are none.
        description: what it means (one line, for docs and sidecars).
        compute: ``compute(m, n)`` -> the array (``n`` the whole number of a parametric
            layer, else 0).
    """

    name: str
    dtype: str
    unit: str
    kind: Kind
    ros_mode: RosMode | None
    thresholds: tuple[float, float] | str | None
    description: str
    compute: Callable[[IMacMap, int], np.ndarray]

    @property
    def parametric(self) -> bool:
        """Whether the name carries a whole number ``<N>``."""
        return "<N>" in self.name


# ---------------------------------------------------------------- compute functions
def _seen(m: IMacMap) -> np.ndarray:
    return m.state.observations > 0


def _gated(m: IMacMap) -> np.ndarray:
    return m.state.observations >= max(m.config.min_observations, 1)


def _masked(a: np.ndarray, where: np.ndarray) -> np.ndarray:
    return np.where(where, a, np.nan)


def _counter(name: str) -> Callable[[IMacMap, int], np.ndarray]:
    return lambda m, n: getattr(m.state, name).astype(np.float64)


def _trinary(p: np.ndarray, seen: np.ndarray, occ: float, free: float) -> np.ndarray:
    """0 free (``p <= free``) / 100 occupied (``p >= occ``) / -1 unknown, int8."""
    out = np.full(p.shape, -1, np.int8)
    out[seen & (p >= occ)] = 100
    out[seen & (p <= free)] = 0
    return out


def _log_odds_probability(m: IMacMap) -> np.ndarray:
    return queries.log_odds_to_probability(m.state.log_odds / LOG_ODDS_SCALE)


def seen_away(m: IMacMap) -> np.ndarray | None:
    """The cells seen away (bool): the longest stay in the free state at least
    ``away_free`` observations and in the occupied state at least ``away_occupied``
    (:func:`imac.structure.longest_stays` of the event record); None where the test is off
    (``away_free = 0``) or the map has no record of its stays."""
    cfg = m.config
    stays = _stays(m) if cfg.away_free > 0 else None
    if stays is None:
        return None
    free, held = stays
    return (free >= cfg.away_free) & (held >= cfg.away_occupied)


def _stays(m: IMacMap) -> tuple[np.ndarray, np.ndarray] | None:
    """The longest free and occupied stays of the map's cells
    (:func:`imac.structure.longest_stays`), None without a record of them; kept on the map
    until the record grows."""
    if not m.has_events:
        return None
    eo = m.event_observations()
    if eo is None:
        return None
    key = (eo.size, m.shape, m.origin_cell, int(m.state.observations.sum()))
    memo = getattr(m, "_stays_memo", None)
    if memo is not None and memo[0] == key:
        return memo[1]
    ev = m.events()
    w = m.shape[1]
    i0, j0 = m.origin_cell
    cells = (ev[:, 1].astype(np.int64) - j0) * w + (ev[:, 0].astype(np.int64) - i0)
    st = m.state
    out = longest_stays(cells, eo, st.observations, st.last_state)
    m._stays_memo = (key, out)  # type: ignore[attr-defined]
    return out


def static_structure(m: IMacMap) -> np.ndarray:
    """The static map's occupied cells without the seen-away test (bool): the structure the
    objects' grouping stops crossings at and finds door leaves between
    (:meth:`imac.IMacMap.grouped_objects`). A door leaf that stood shut and stood open is
    seen away; the wall line it sits in is still a line."""
    le, lx = m.rates()
    return _static_occupied(m, le, lx, with_away=False) & _seen(m)


def _static_occupied(m: IMacMap, le: np.ndarray, lx: np.ndarray,
                     with_away: bool = True) -> np.ndarray:
    """The occupied cells of ``static_map`` (bool): Eq. 11 and, with ``wall_length > 0``, the
    wall-line rule (imac.structure) with the seen-away test (unless ``with_away`` is
    False), else the bare flicker rule."""
    cfg = m.config
    if cfg.wall_length > 0:
        return wall_line_occupied(
            le, lx, m.state.beta_exit - 1.0, _seen(m), cfg.resolution,
            static_threshold=cfg.static_threshold, flicker_occupancy=cfg.flicker_occupancy,
            flicker_exit=cfg.flicker_exit, occupancy=cfg.wall_occupancy,
            exit_rate=cfg.wall_exit, min_occupied=cfg.wall_min_occupied,
            support=cfg.wall_support, bridge=cfg.wall_bridge, length=cfg.wall_length,
            away=seen_away(m) if with_away else None)
    occ = queries.static_occupancy(le, lx) >= cfg.static_threshold
    if cfg.flicker_occupancy < 1.0:
        occ |= queries.flicker_occupied(le, lx, cfg.flicker_occupancy, cfg.flicker_exit)
    return occ


def _static_map(m: IMacMap, n: int) -> np.ndarray:
    le, lx = m.rates()
    out = np.where(_static_occupied(m, le, lx), 100, 0).astype(np.int8)
    out[~_seen(m)] = -1
    return out


def _surface_occupied(m: IMacMap, n: int) -> np.ndarray:
    """Stationary P(occupied), with a flickering surface read as occupied: 1 where a cell
    passes the bare flicker rule (``static_map``'s thresholds), on structure of any length.

    The layer answers "does something stand here" (at a time: then), not "is it static":
    the wall-line rule's length gate (``wall_length``) keeps the faces of compact pallets out
    of ``static_map`` because they are not structure, and a pallet standing at night is
    exactly what the layer should read as there. The flicker rule alone (occupied most of
    the time and leaving it within a few scans) passes no passer-by, shut door or parked
    vehicle, whose cells keep their stationary occupancy."""
    cfg = m.config
    le, lx = m.rates()
    p = queries.stationary_distribution(le, lx)[..., 1]
    if cfg.flicker_occupancy < 1.0:
        flick = queries.flicker_occupied(le, lx, cfg.flicker_occupancy, cfg.flicker_exit)
        p = np.where(flick, 1.0, p)
    return _masked(p, _seen(m))


def _table_one(m: IMacMap, n: int) -> np.ndarray:
    st = m.state
    return classify(st.alpha_entry, st.beta_entry, st.alpha_exit, st.beta_exit,
                    st.observations, ClassThresholds.from_config(m.config))


def _classes(m: IMacMap, n: int) -> np.ndarray:
    if not m.has_events:
        return _table_one(m, n)
    st = m.state
    # the counters without the changes that were a passer-by hiding the cell (occlusions)
    ae, be, ax, bx = m.class_counters()
    table = classify(ae, be, ax, bx, st.observations, ClassThresholds.from_config(m.config))
    surface = classify(ae, be, ax, bx, st.observations, dataclasses.replace(
                           SURFACE_THRESHOLDS, min_observations=m.config.min_observations,
                           door_occupancy=m.config.door_occupancy))
    objects = m.grouped_objects()
    out = refine_classes(table, objects, surface)
    stays = _stays(m) if m.config.semi_min_stay > 0 else None
    if stays is not None:
        # a pallet object's cell that never stayed occupied semi_min_stay observations in a
        # row held nothing that stood (the floor a slot's group reached, the edge of a
        # person who paused): Table I's class
        never = ((objects.classes == ObjectClass.PALLET) & (stays[1] < m.config.semi_min_stay)
                 & (out != CellClass.UNKNOWN))
        out[never] = table[never]
    cfg = m.config
    # the static map's structure, computed once for the rules below that read it
    sm = _static_map(m, n) == 100 if (cfg.wall_length > 0 or cfg.noise_band > 0) else None
    if cfg.wall_length > 0:
        # a cell whose chain says "sensor noise" (fast in and out) that the static map's
        # wall-line rule keeps (a flickering face on structure at least wall_length across)
        # is a wall face under pose / range noise: static occupied. The neighbourhood decides
        # what one chain cannot (issue #20); without the wall-line rule the classes are the
        # objects' refinement alone.
        out[(out == CellClass.SENSOR_NOISE) & sm] = CellClass.STATIC_OCCUPIED
    if cfg.noise_band > 0:
        # pose / range noise of structure (issue #20): the cells whose changes are the
        # structure's hits landing a few centimetres off are not dynamic or semi-static
        line = None
        if cfg.wall_length > 0:
            bridge = max(round(cfg.wall_bridge / cfg.resolution), 1)
            line = component_extent(sm, bridge) * cfg.resolution >= cfg.wall_length
        occ = queries.stationary_distribution(*m.rates())[..., 1]
        out = refine_noise(out, objects, sm,
                           structure_fringe(sm, cfg.resolution, cfg.noise_band), occ,
                           cfg.noise_band_occupancy, line)
    away = seen_away(m) if cfg.wall_length > 0 else None
    if away is not None:
        # something stood there for a long stretch and was seen away for another: what
        # the chain calls static occupied or sensor noise is semi-static (issue #20; after
        # the fringe's refinement, which reads a cell a few centimetres off a wall as the
        # wall: a bed against a wall that left is no wall)
        out[away & ((out == CellClass.STATIC_OCCUPIED) | (out == CellClass.SENSOR_NOISE))] \
            = CellClass.SEMI_STATIC
    return out


def _occupancy(m: IMacMap, n: int) -> np.ndarray:
    le, lx = m.rates()
    cur = queries.current_occupancy(m.state.last_state, le, lx, m.config.last_state_prior)
    return _masked(cur, _gated(m))


def _activity(m: IMacMap, n: int) -> np.ndarray:
    steps = 2.0**n if m.config.activity_power_of_two else float(n)
    # below the evidence gate the rates are still the prior: unknown, not "active"
    return _masked(queries.activity(*m.rates(), steps), _gated(m))


def _dynamics_cost(m: IMacMap, n: int) -> np.ndarray:
    """0..100: how often the cell changes state, for nav2 keepout / speed filter masks.

    The expected state changes per scan at stationarity, ``2 le lx / (le + lx)``, on a log
    scale from 1e-4 (0) to 1e-1 (100); static cells (either state unrevealed, i.e. a prior
    rate) score 0. -1 where the evidence gate is not met.
    """
    st = m.state
    le, lx = m.rates()
    revealed = ((st.beta_entry - 1.0) >= m.config.min_observations) & (
        (st.beta_exit - 1.0) >= 1.0)
    changes = 2.0 * le * lx / (le + lx)
    score = np.clip((np.log10(changes) + 4.0) / 3.0, 0.0, 1.0) * 100.0
    score = np.where(revealed, score, 0.0)
    out = np.rint(score).astype(np.int8)
    out[~_gated(m)] = -1
    return out


_P = "probability"
def _localization_weight(m: IMacMap, n: int) -> np.ndarray:
    from .localization import map_localization_weight

    return map_localization_weight(m).astype(np.float64)


_T = (OCCUPIED_THRESH, FREE_THRESH)

#: Every layer, in the order docs list them.
LAYERS: tuple[Layer, ...] = (
    Layer("lambda_entry", "float64", "1/scan", "rate", None, None,
          "entry rate: P(free -> occupied) per scan, Eq. 4; NaN unobserved",
          lambda m, n: _masked(m.rates()[0], _seen(m))),
    Layer("lambda_exit", "float64", "1/scan", "rate", None, None,
          "exit rate: P(occupied -> free) per scan, Eq. 4; NaN unobserved",
          lambda m, n: _masked(m.rates()[1], _seen(m))),
    Layer("stationary_occupied", "float64", _P, "probability", "trinary", _T,
          "stationary P(occupied), Eq. 10; NaN unobserved",
          lambda m, n: _masked(queries.stationary_distribution(*m.rates())[..., 1], _seen(m))),
    Layer("surface_occupied", "float64", _P, "probability", "trinary", _T,
          "stationary P(occupied), a surface that flickers read as occupied (1): a cell "
          "passing static_map's bare flicker rule (flicker_occupancy < 1), on structure of "
          "any length (does something stand here, not is it static: no wall-line rule); "
          "stationary_occupied where the rule is off; NaN unobserved",
          _surface_occupied),
    Layer("static_occupancy", "float64", _P, "probability", "trinary", _T,
          "0.5 (1 + lambda_entry - lambda_exit), Eq. 11; NaN unobserved",
          lambda m, n: _masked(queries.static_occupancy(*m.rates()), _seen(m))),
    Layer("static_map", "int8", "0 free / 100 occupied / -1 unknown", "trinary", "trinary",
          "static_threshold", "static occupancy >= static_threshold is occupied (and, when "
          "flicker_occupancy < 1, the flicker rule: le / (le + lx) >= flicker_occupancy and "
          "lambda_exit >= flicker_exit; when wall_length > 0, flickering cells only on structure "
          "at least wall_length long, imac.structure)",
          _static_map),
    Layer("occupancy", "float64", _P, "probability", "trinary", _T,
          "current P(occupied) from the last state (prior last_state_prior); NaN below "
          "min_observations", _occupancy),
    Layer("classes", "uint8", "class code", "classes", None,
          "ClassThresholds (MapConfig)",
          "0 unknown, 1 static free, 2 static occupied, 3 dynamic, 4 semi-static, "
          "5 semi-static occupied (door-like), 6 sensor noise; Table I refined by the "
          "objects where the map recorded its events; a sensor-noise cell that the static "
          "map's wall-line rule keeps (a wall face under pose noise) is static occupied; with "
          "noise_band > 0 the pose / range noise of structure (imac.objects.refine_noise); "
          "with robust's stays tests, a pallet object's cell never occupied semi_min_stay "
          "observations in a row keeps Table I's class and a cell seen away (away_free) "
          "that would be static occupied or sensor noise is semi-static",
          _classes),
    Layer("table_one", "uint8", "class code", "classes", None,
          "ClassThresholds (MapConfig)",
          "the classes by the rates alone (Table I), before the object refinement", _table_one),
    Layer("objects", "int32", "object id", "count", None, None,
          "id of the object the cell belongs to (0 none; IMacMap.objects() lists them)",
          lambda m, n: m.grouped_objects().labels.copy()),
    Layer("object_class", "uint8", "object class code", "count", None, None,
          "the object's class: 0 none, 1 door, 2 pallet, 3 moving, 4 noise, 5 flicker",
          lambda m, n: m.grouped_objects().classes.copy()),
    Layer("activity_<N>", "float64", _P, "probability", None, None,
          "P(the cell changes state within N scans) (2^N with activity_power_of_two); NaN "
          "below the evidence gate (min_observations)", _activity),
    Layer("observations", "uint32", "count", "count", None, None,
          "observations per cell (recency does not shrink it)",
          lambda m, n: m.state.observations.copy()),
    Layer("log_odds_occupancy", "float64", _P, "probability", "trinary", _T,
          "P(occupied) of the baseline log-odds grid fed the same observations; NaN unobserved",
          lambda m, n: _masked(_log_odds_probability(m), _seen(m))),
    Layer("baseline_map", "int8", "0 free / 100 occupied / -1 unknown", "trinary", "trinary",
          _T, "the baseline log-odds grid thresholded as map_saver does",
          lambda m, n: _trinary(_log_odds_probability(m), _seen(m), *_T)),
    Layer("last_state", "int8", "-1 unknown / 0 free / 1 occupied", "trinary", None, None,
          "the state of the cell's last observation", lambda m, n: m.state.last_state.copy()),
    Layer("alpha_entry", "float64", "count", "count", None, None,
          "entry events (weighted) + 1 prior", _counter("alpha_entry")),
    Layer("beta_entry", "float64", "count", "count", None, None,
          "observations in the free state + 1 prior", _counter("beta_entry")),
    Layer("alpha_exit", "float64", "count", "count", None, None,
          "exit events (weighted) + 1 prior", _counter("alpha_exit")),
    Layer("beta_exit", "float64", "count", "count", None, None,
          "observations in the occupied state + 1 prior", _counter("beta_exit")),
    Layer("revealed_free", "bool", "flag", "probability", None, "min_observations",
          "the free state seen at least min_observations times (beta_entry - 1)",
          lambda m, n: (m.state.beta_entry - 1.0) >= m.config.min_observations),
    Layer("revealed_occupied", "bool", "flag", "probability", None, "min_observations",
          "the occupied state seen at least min_observations times (beta_exit - 1)",
          lambda m, n: (m.state.beta_exit - 1.0) >= m.config.min_observations),
    Layer("dynamics_cost", "int8", "cost 0..100 (-1 unknown)", "cost", "raw", None,
          "how often the cell changes state, log scale 1e-4..1e-1 changes per scan, for "
          "nav2 keepout / speed masks; -1 below min_observations", _dynamics_cost),
    Layer("localization_weight", "float64", "weight 0..1", "probability", None, None,
          "how much a laser endpoint in the cell counts in `imac localize --model imac`, "
          "exactly the filter's weights (imac.localization.map_localization_weight: by "
          "class times evidence, structure at least its stationary occupancy, an endpoint "
          "near structure weighs as that structure; 0 where nothing explains a hit)",
          _localization_weight),
)

_BY_NAME = {layer.name: layer for layer in LAYERS}
_PARAMETRIC = {layer.name.split("<N>")[0]: layer for layer in LAYERS if layer.parametric}
_NUMBER = re.compile(r"^(\d+)$")


def layer_names() -> tuple[str, ...]:
    """Every layer name (``activity_<N>`` as written)."""
    return tuple(_BY_NAME)


def resolve(name: str) -> tuple[Layer, int]:
    """The layer of a name and its whole number (0 for a plain layer); unknown names raise
    :class:`imac.UnknownLayerError`."""
    layer = _BY_NAME.get(name)
    if layer is not None and not layer.parametric:
        return layer, 0
    for prefix, spec in _PARAMETRIC.items():
        if name.startswith(prefix) and _NUMBER.match(name[len(prefix):]):
            return spec, int(name[len(prefix):])
    raise UnknownLayerError(f"unknown layer {name!r}; known: {', '.join(_BY_NAME)}")


def layer_spec(name: str) -> Layer:
    """The :class:`Layer` of a name (``activity_32`` gives ``activity_<N>``)."""
    return resolve(name)[0]
