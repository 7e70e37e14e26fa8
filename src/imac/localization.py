"""Monte Carlo localisation against an iMac map, static structure weighed above what moves.

The paper's future work: "the model parameters can be used to influence the likelihood
function e.g. by giving higher weight for the observations obtained from likely static
structures". This module is that likelihood and a particle filter around it.

Sensor model (:class:`SensorModel`): a likelihood field. Every cell of the map gets

- ``dist``: the distance (m) from the cell centre to the nearest *structure* cell centre,
  capped at ``max_dist`` (an exact Euclidean distance transform, Felzenszwalb-Huttenlocher),
  read at a beam endpoint by bilinear interpolation between cell centres;
- ``weight``: how much an endpoint in the cell counts, :func:`localization_weight`.

A beam ending at distance ``d`` from structure with weight ``w`` scores
``w * log(z_hit * exp(-d^2 / (2 sigma_hit^2)) + z_rand) + (1 - w) * neutral``, where
``neutral`` is the score of a beam ``2 sigma_hit`` off a wall: a beam with weight 0 neither
helps nor hurts one particle against another whose beam has weight 0 too, and scores below a
good match (else poses whose beams leave the map would win). A particle whose own position
is not in known, non-structure space (inside a wall, outside the map) loses
``off_map_penalty`` nats per scan. The *fit* of a pose (its self-assessment, behind
``unsure`` and ``lost``) is the weighted share of beams within ``fit_dist`` of structure,
where a weight-0 endpoint counts as one unexplained beam if its cell was never seen occupied
(``beta_exit - 1 < 1``; unmapped space, or space only ever seen free) or lies off the grid,
and is left out only where the map did see something there (a person, a pallet, a wall seen
too rarely to classify). Without that, a wrong pose whose beams pass through walls into
unmapped space scores a good fit on the few beams that land on structure, and the filter
is confidently wrong. The score is tabulated over ``d`` every 0.5 mm (no
``exp`` or ``log`` per beam). No-hit, invalid and out-of-limit readings are skipped. The sum over a
scan's beams is multiplied by ``effective_beams / n_beams`` (beams of one scan are not
independent; without this the posterior collapses onto one particle).

Models (``model=``):

- ``"imac"``: structure = cells whose chain is mostly occupied (``static_occupancy`` at or
  above the map's static threshold, or ``stationary_occupied >= 0.5``) seen at least the
  map's ``min_observations`` times, plus mostly occupied cells seen at least ``LOW_GATE``
  (3) times that lie farther than ``FILL_CLEARANCE`` (0.2 m) from that gated structure (they
  fill in what few scans saw, a log of keyframes); cells past the lower gate but still
  unclassified weigh 1;
  weights from the classes (:func:`localization_weight`), and on structure cells at least
  their stationary occupancy ``le / (le + lx)`` (the class thresholds may call a flickering
  wall face semi-static or noise; with ``robust``'s session-5 thresholds, class weights
  alone gave 0.025 m RMSE on held-out seed 2 against 0.020 m with this rule);
- ``"baseline"``: structure = the log-odds grid's occupied cells (``baseline_map == 100``),
  every weight 1 (the standard likelihood field on a standard grid);
- ``"unweighted"``: the iMac structure with every weight 1 (the ablation).

Filter (:class:`ParticleFilter`): the poses of the log are odometry; only the increment
between consecutive scans is used (in the previous pose's frame), sampled with noise that
grows with the motion (:class:`LocalizationConfig`: ``alpha_*``). Weights are updated every
scan and resampled (systematic) when the effective sample size drops below half. Without an
initial pose the filter starts *globally*: ``global_particles`` poses drawn uniformly over the
map's known free space (cells at least ``global_clearance`` from structure) with uniform
heading, reduced to ``particles`` once their spread is below ``converged_spread``, the
estimate explains at least ``lost_fit`` of the beams, ``global_min_scans`` scans have
been weighed and either the odometry has moved ``global_min_travel`` or the cloud has stayed
so for ``global_settle_scans`` scans in a row (a sensor standing still). A filter whose
estimate explains too
few beams (``fit`` below ``lost_fit``) for ``lost_scans`` scans in a row says it is lost and,
with ``recover``, first searches locally (the cloud resampled to ten times ``particles``, at
most ``global_particles``, spread by ``jump_sigma_*`` and weighed like a global start until it
converges again; not on a map without known free space, where nothing anchors a search:
there it only says lost and tracks on); lost a second time without a scan fitting
``unsure_fit`` in between, or not converged within ``5 lost_scans`` scans of searching, it
starts globally. An odometry increment beyond ``jump_translation`` / ``jump_rotation`` (a
jump in the log) is not applied; the filter searches locally instead, unless the scan fits
the estimate moved by the increment clearly better than the estimate left where it is (a
real fast turn, as the hospital robot's in-place turn of pi between two scans); a turn of
more than 0.5 rad below the limit is a jump when the scan fits the estimate left where it
is clearly better. An
unreadable (non-finite) odometry pose and the first readable one after it are jumps too:
the first pose after a gap is a new reference (the increment from the last readable pose
would span the whole gap, which the particles already followed on the scans).

Kernels are numba, serial, ``cache=True`` (as :mod:`imac.kernel`); the rest is numpy.

Example:
    >>> from imac.localization import localize
    >>> for est in localize(imac_map, scans, initial_pose=(1.0, 2.0, 0.0)):  # doctest: +SKIP
    ...     print(est.time, est.pose, est.unsure)
"""

# ruff: noqa: RUF046
from __future__ import annotations

import math
import os
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numba as nb
import numpy as np
import numpy.typing as npt

from .classes import CellClass
from .errors import ConfigError, MapFileError

if TYPE_CHECKING:
    from .map import IMacMap
    from .scan import Scan

__all__ = [
    "MODELS",
    "Estimate",
    "LocalizationConfig",
    "ModelInputs",
    "ParticleFilter",
    "SensorModel",
    "associate_weights",
    "distance_transform",
    "localization_weight",
    "localize",
    "localize_file",
    "map_localization_weight",
    "model_inputs",
    "pose_errors",
    "read_tum",
    "relative_motion",
    "valid_hits",
    "write_tum",
]

MODELS = ("imac", "baseline", "unweighted")
_JIT = {"cache": True, "nogil": True, "fastmath": False}
_MOTION_MARGIN = 0.1  # share of beams: a suspected jump's motion is kept if it fits this much
#: the offsets (m, m, rad) within which a suspected jump's two hypotheses are scored: the
#: odometry's error over one increment (heading +-0.1 rad, position +-0.1 m)
_JUMP_SPREAD = np.array([[x, y, t] for t in np.linspace(-0.1, 0.1, 9)
                         for x, y in ((0.0, 0.0), (0.1, 0.0), (-0.1, 0.0), (0.0, 0.1),
                                      (0.0, -0.1))])
# better than no motion (the hospital's in-place pi turn: 0.32 against 0.03)
_SUSPECT_ROTATION = 0.5  # rad: a turn between two scans beyond this is scored both ways
_TABLE_STEP = 0.0005  # m: the beam likelihood is tabulated over the distance at this step

CLASS_WEIGHTS: dict[int, float] = {
    int(CellClass.UNKNOWN): 0.0,
    int(CellClass.STATIC_FREE): 1.0,
    int(CellClass.STATIC_OCCUPIED): 1.0,
    int(CellClass.DYNAMIC): 0.0,
    int(CellClass.SEMI_STATIC): 0.25,
    int(CellClass.SEMI_STATIC_OCCUPIED): 0.25,
    int(CellClass.SENSOR_NOISE): 0.5,
}
"""Beam weight of a cell by its class (see :func:`localization_weight`)."""


# ------------------------------------------------------------------------------ config
@dataclass(frozen=True)
class LocalizationConfig:
    """Parameters of the sensor model and the particle filter (m, rad, per scan).

    Sensor: ``sigma_hit`` (m) the spread of a hit about the structure, ``z_hit`` / ``z_rand``
    the mixture of hit and random reading, ``max_dist`` (m) where the distance field is capped,
    ``effective_beams`` how many independent beams a scan is worth, ``assoc_dist`` (m): an
    endpoint within it of structure takes the weight of that structure, one farther away the
    weight of its own cell, ``fit_dist`` (m): a beam within it of structure counts as explained
    in ``fit``.

    Motion (odometry increments, wheel-odometry defaults): per scan the standard deviation of
    the translation is ``alpha_tt * |dt| + alpha_tr * |dtheta| + sigma_xy_min`` and of the
    rotation ``alpha_rr * |dtheta| + alpha_rt * |dt| + sigma_theta_min`` (``dt`` m, ``dtheta``
    rad of the increment).

    Filter: ``particles`` while tracking, ``global_particles`` for global localisation,
    ``init_sigma_xy`` / ``init_sigma_theta`` the spread about an initial pose,
    ``converged_spread`` (m) at which a global start counts as converged (its estimate must
    also fit at least ``lost_fit``, a global start after at least ``global_min_scans``
    scans and once the odometry has moved ``global_min_travel`` m since the global start,
    or, whatever the motion, once the cloud has stayed within ``converged_spread`` with such
    a fit for ``global_settle_scans`` scans in a row (a sensor standing still);
    until then the estimate is ``ambiguous``), ``global_candidates`` how many poses a global
    start draws over the free space and scores on ``global_candidate_beams`` beams of its
    first scan to keep the ``global_particles`` best (uniform samples alone rarely put a
    particle within the basin of the true pose and heading), ``hypothesis_cell`` (m) the
    squares an unsettled cloud is split into hypotheses by, each resampled within itself
    with its total weight kept and at least ``hypothesis_min_particles`` particles (no
    hypothesis dies by resampling chance, only by the scans), ``global_effective_beams``
    the ``effective_beams`` of a scan until then (softer: the cloud must not collapse
    early), ``global_sigma_hit`` (m) the wider ``sigma_hit`` and ``global_jitter_xy`` (m) /
    ``global_jitter_theta`` (rad) the noise per scan of the particles until then (they
    explore about their samples), ``unsure_spread`` (m) / ``unsure_fit`` above / below
    which an estimate is flagged unsure, ``lost_fit`` and
    ``lost_scans`` when the filter declares itself lost, ``recover`` whether it then starts
    globally, ``jump_translation`` (m) / ``jump_rotation`` (rad, below pi) the increment
    beyond which odometry is taken as a jump, ``jump_sigma_xy`` / ``jump_sigma_theta`` the
    spread added instead, ``global_clearance`` (m) how far from structure global samples
    lie, ``off_map_penalty`` (nats per scan) what a particle outside known free space
    loses, ``seed`` of the random generator.
    """

    particles: int = 400
    global_particles: int = 20_000
    sigma_hit: float = 0.03
    z_hit: float = 0.9
    z_rand: float = 0.1
    max_dist: float = 1.0
    effective_beams: float = 60.0
    assoc_dist: float = 0.3
    fit_dist: float = 0.1
    alpha_tt: float = 0.05
    alpha_tr: float = 0.01
    alpha_rr: float = 0.05
    alpha_rt: float = 0.02
    sigma_xy_min: float = 0.002
    sigma_theta_min: float = 0.002
    init_sigma_xy: float = 0.1
    init_sigma_theta: float = 0.05
    converged_spread: float = 0.3
    unsure_spread: float = 0.1
    unsure_fit: float = 0.7
    lost_fit: float = 0.35
    global_effective_beams: float = 10.0
    global_min_scans: int = 0
    global_min_travel: float = 3.0
    global_settle_scans: int = 50
    global_candidates: int = 200_000
    global_candidate_beams: int = 60
    hypothesis_cell: float = 1.0
    hypothesis_min_particles: int = 20
    global_sigma_hit: float = 0.15
    global_jitter_xy: float = 0.05
    global_jitter_theta: float = 0.03
    lost_scans: int = 20
    recover: bool = True
    jump_translation: float = 1.0
    jump_rotation: float = 2.0
    jump_sigma_xy: float = 0.3
    jump_sigma_theta: float = 0.3
    global_clearance: float = 0.2
    off_map_penalty: float = 10.0
    seed: int = 0

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name in ("recover",):
                continue
            if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v):
                raise ConfigError(f"LocalizationConfig.{f.name} must be a finite number, "
                                  f"got {v!r}")
            if v < 0:
                raise ConfigError(f"LocalizationConfig.{f.name} must be >= 0, got {v!r}")
        if self.particles < 1 or self.global_particles < 1:
            raise ConfigError("particles and global_particles must be at least 1")
        if self.sigma_hit <= 0 or self.z_hit + self.z_rand <= 0 or self.z_rand <= 0:
            raise ConfigError("sigma_hit and z_rand must be positive")
        if self.effective_beams <= 0 or self.max_dist <= 0:
            raise ConfigError("effective_beams and max_dist must be positive")
        if self.jump_rotation >= math.pi:
            raise ConfigError("LocalizationConfig.jump_rotation must be below pi (an "
                              "increment's heading change is at most pi, so it could never "
                              f"detect a jump), got {self.jump_rotation!r}")

    def replace(self, **changes: Any) -> LocalizationConfig:
        """A copy with fields changed (validated)."""
        return replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """The fields as a JSON-able dict."""
        return asdict(self)


# ------------------------------------------------------------------------ weights, EDT
def localization_weight(classes: npt.ArrayLike, observations: npt.ArrayLike | None = None,
                        min_observations: float = 100.0) -> np.ndarray:
    """How much a beam endpoint explained by a cell counts, in ``[0, 1]`` (float32).

    A function of the chain layers: the weight of the cell's class (Table I codes,
    :data:`CLASS_WEIGHTS`: static free and static occupied 1, sensor noise 0.5, semi-static
    and door-like 0.25, dynamic and unknown 0) times the evidence,
    ``min(1, observations / min_observations)`` (1 where ``observations`` is None). Likely
    static structure counts fully; doors and pallet slots, which may have changed since the
    map, a quarter; cells where people and vehicles pass, or that were never seen, not at all
    (such a reading is explained by what moves, not held against the pose).
    """
    cls = np.asarray(classes)
    table = np.zeros(256, np.float32)
    for code, w in CLASS_WEIGHTS.items():
        table[code] = w
    out = table[cls.astype(np.uint8)]
    if observations is not None:
        obs = np.asarray(observations, np.float64)
        out = out * np.minimum(1.0, obs / max(float(min_observations), 1.0)).astype(np.float32)
    return out.astype(np.float32)


@nb.njit(**_JIT)
def _edt_1d(f: np.ndarray, d: np.ndarray, arg: np.ndarray, v: np.ndarray, z: np.ndarray
            ) -> None:  # pragma: no cover - compiled
    """Felzenszwalb-Huttenlocher lower envelope: d[q] = min_p (q-p)^2 + f[p], arg = argmin."""
    n = f.size
    k = 0
    first = -1
    for q in range(n):
        if f[q] < 1e30:
            first = q
            break
    if first < 0:
        for q in range(n):
            d[q] = 1e30
            arg[q] = -1
        return
    v[0] = first
    z[0] = -1e300
    z[1] = 1e300
    for q in range(first + 1, n):
        if f[q] >= 1e30:
            continue
        while True:
            p = v[k]
            s = ((f[q] + q * q) - (f[p] + p * p)) / (2.0 * q - 2.0 * p)
            if s <= z[k] and k > 0:
                k -= 1
                continue
            if s <= z[k]:  # k == 0: replace the only parabola
                v[0] = q
                z[0] = -1e300
                z[1] = 1e300
                break
            k += 1
            v[k] = q
            z[k] = s
            z[k + 1] = 1e300
            break
    k = 0
    for q in range(n):
        while z[k + 1] < q:
            k += 1
        p = v[k]
        d[q] = (q - p) * (q - p) + f[p]
        arg[q] = p


@nb.njit(**_JIT)
def _edt(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # pragma: no cover
    h, w = mask.shape
    n = max(h, w)
    f = np.empty(n)
    d = np.empty(n)
    arg = np.empty(n, np.int64)
    v = np.empty(n, np.int64)
    z = np.empty(n + 1)
    col_d = np.empty((h, w))
    col_r = np.empty((h, w), np.int64)
    for j in range(w):
        for i in range(h):
            f[i] = 0.0 if mask[i, j] else 1e30
        _edt_1d(f[:h], d[:h], arg[:h], v, z)
        for i in range(h):
            col_d[i, j] = d[i]
            col_r[i, j] = arg[i]
    out = np.empty((h, w))
    near_r = np.full((h, w), -1, np.int64)
    near_c = np.full((h, w), -1, np.int64)
    for i in range(h):
        for j in range(w):
            f[j] = col_d[i, j]
        _edt_1d(f[:w], d[:w], arg[:w], v, z)
        for j in range(w):
            out[i, j] = d[j]
            c = arg[j]
            if c >= 0 and d[j] < 1e30:
                near_c[i, j] = c
                near_r[i, j] = col_r[i, c]
    return out, near_r, near_c


def distance_transform(mask: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact Euclidean distance (in cells) from every cell to the nearest True cell of ``mask``.

    Returns ``(dist, rows, cols)``: float64 distances (``inf`` where ``mask`` has no True
    cell) and the row and column of the nearest True cell (-1 where none).
    """
    m = np.ascontiguousarray(np.asarray(mask, dtype=np.bool_))
    if m.ndim != 2:
        raise ValueError(f"mask must be 2-D, got shape {m.shape}")
    if m.size == 0:
        return (np.zeros(m.shape), np.zeros(m.shape, np.int64), np.zeros(m.shape, np.int64))
    sq, r, c = _edt(m)
    dist = np.sqrt(sq)
    dist[sq >= 1e29] = np.inf
    return dist, r, c


FILL_CLEARANCE = 0.2
"""m: a cell below the evidence gate is structure only this far from gated structure."""


@dataclass(frozen=True)
class ModelInputs:
    """What a :class:`SensorModel` is built from (all ``(H, W)``): ``structure`` (bool), the
    per-cell beam ``weight`` (float32, before association), ``free`` (bool, where a global
    start samples), ``inside`` (bool, where a particle may stand), ``unknown`` (bool or None,
    where a weight-0 endpoint counts as unexplained) and ``w_outside`` (weight off the grid)."""

    structure: np.ndarray
    weight: np.ndarray
    free: np.ndarray
    inside: np.ndarray
    unknown: np.ndarray | None
    w_outside: float


LOW_GATE = 3.0
"""Observations a cell below the map's evidence gate needs to count as structure or weigh 1."""


def _low_gate(gate: float) -> float:
    """The lower evidence gate: :data:`LOW_GATE`, at most ``gate``."""
    return min(gate, LOW_GATE)


def model_inputs(imac_map: IMacMap, model: str = "imac") -> ModelInputs:
    """The structure, cell weights and free space of ``imac_map`` for ``model``.

    ``"imac"`` / ``"unweighted"``: structure = cells mostly occupied (``static_occupancy`` at
    or above the map's static threshold, or ``stationary_occupied >= 0.5``) seen at least the
    map's ``min_observations`` times; a cell seen fewer times (but at least :data:`LOW_GATE`
    times, at most the map's gate) is structure too when it is mostly occupied and farther
    than :data:`FILL_CLEARANCE` from that gated structure: it fills in what only a few scans
    saw (a log of keyframes, as Intel's) without thickening well-observed walls by the rarely
    seen cells beside them (on the simulator, letting every cell past the median count of 8
    observations in doubled the structure and the error). ``"imac"`` weights: the class
    weights times evidence (:func:`localization_weight`); on structure cells at least their
    stationary occupancy (the class thresholds may call a flickering wall face semi-static or
    noise), and 1 on every cell past the lower gate that has no class (too few observations
    for one; a map of keyframes has few others).
    ``"baseline"``: the log-odds grid's occupied cells, weight 1.
    """
    if model not in MODELS:
        raise ConfigError(f"unknown localisation model {model!r} (known: "
                          f"{', '.join(MODELS)})")
    mc = imac_map.config
    obs = imac_map.layer("observations")
    gate = max(float(mc.min_observations), 1.0)
    if model == "baseline":
        base = imac_map.layer("baseline_map")
        structure = base == 100
        if not structure.any():
            raise MapFileError("the map has no occupied structure to localise against")
        free = base == 0
        return ModelInputs(structure, np.ones(structure.shape, np.float32), free, free, None,
                           1.0)
    so = np.nan_to_num(imac_map.layer("static_occupancy"), nan=0.0)
    st = np.nan_to_num(imac_map.layer("stationary_occupied"), nan=0.0)
    classes = imac_map.layer("classes")
    mostly = (so >= mc.static_threshold) | (st >= 0.5)
    gated = (obs >= gate) & mostly
    sgate = _low_gate(gate)
    low = (obs >= sgate) & (obs < gate) & mostly
    if low.any() and gated.any():
        dg, _, _ = distance_transform(gated)
        low &= dg * imac_map.resolution > FILL_CLEARANCE
    structure = gated | low
    if not structure.any():
        raise MapFileError("the map has no occupied structure to localise against")
    free = classes == int(CellClass.STATIC_FREE)
    inside = (obs >= gate) & ~structure
    if model == "unweighted":
        return ModelInputs(structure, np.ones(structure.shape, np.float32), free, inside,
                           None, 1.0)
    weight = localization_weight(classes, obs, gate)
    # structure counts by how much of the time it is occupied, whatever class the
    # thresholds gave it (a wall face that flickers is still a wall)
    weight[gated] = np.maximum(weight[gated], np.clip(st[gated], 0.0, 1.0)).astype(np.float32)
    if sgate < gate:  # too few observations for classes: seen cells count fully
        weight[(classes == int(CellClass.UNKNOWN)) & (obs >= sgate)] = 1.0
    # never seen occupied: nothing there could explain a hit
    unknown = imac_map.layer("beta_exit") < 2.0
    return ModelInputs(structure, weight, free, inside, unknown, 0.0)


def associate_weights(structure: np.ndarray, weight: npt.ArrayLike, resolution: float,
                      assoc_dist: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The weight an endpoint in each cell gets: that of the nearest structure cell within
    ``assoc_dist`` (m), else the cell's own. Returns ``(dist_cells, weight (float32),
    near)``: the distance transform of ``structure`` in cells, the weights, the cells within
    ``assoc_dist`` of structure."""
    d, nr, nc = distance_transform(structure)
    w = np.asarray(weight, np.float32)
    near = (d * resolution <= assoc_dist) & (nr >= 0)
    wn = w.copy()
    wn[near] = w[nr[near], nc[near]]
    return d, np.ascontiguousarray(wn, np.float32), near


def map_localization_weight(imac_map: IMacMap,
                            config: LocalizationConfig | None = None) -> np.ndarray:
    """The beam weight ``--model imac`` gives an endpoint in each cell of ``imac_map``
    (float32 ``(H, W)``, 0..1): exactly :attr:`SensorModel.weight` of
    ``SensorModel.from_map(imac_map, "imac", config)`` (what the layer
    ``localization_weight`` exports): :func:`model_inputs`' cell weights, associated to the
    nearest structure within ``assoc_dist`` (:func:`associate_weights`); all 0 on a map
    without structure (which the filter refuses)."""
    cfg = config or LocalizationConfig()
    try:
        inp = model_inputs(imac_map, "imac")
    except MapFileError:  # no structure (an empty map): nothing explains a hit
        return np.zeros(imac_map.layer("observations").shape, np.float32)
    return associate_weights(inp.structure, inp.weight, imac_map.resolution,
                             cfg.assoc_dist)[1]


# ------------------------------------------------------------------------------ kernels
@nb.njit(**_JIT)
def _scan_log_likelihoods(particles: np.ndarray, cos_a: np.ndarray, sin_a: np.ndarray,
                          ranges: np.ndarray, dist: np.ndarray, weight: np.ndarray,
                          unknown: np.ndarray, x0: float, y0: float, inv_res: float,
                          max_dist: float,
                          w_outside: float, table: np.ndarray, inv_step: float,
                          neutral: float, fit_dist: float, out: np.ndarray,
                          fit: np.ndarray) -> None:  # pragma: no cover - compiled
    """Sum over beams of the weighted log-likelihood of each particle; ``fit`` the weighted
    share of beams within ``fit_dist`` of structure, where a weight-0 endpoint on an
    ``unknown`` cell or outside the grid counts as one unexplained beam."""
    h, w = dist.shape
    nb_ = ranges.size
    for p in range(particles.shape[0]):
        px = particles[p, 0]
        py = particles[p, 1]
        c = math.cos(particles[p, 2])
        s = math.sin(particles[p, 2])
        acc = 0.0
        good = 0.0
        total = 0.0
        for b in range(nb_):
            r = ranges[b]
            ex = px + r * (c * cos_a[b] - s * sin_a[b])
            ey = py + r * (s * cos_a[b] + c * sin_a[b])
            u = (ex - x0) * inv_res
            v = (ey - y0) * inv_res
            fu = math.floor(u)
            fv = math.floor(v)
            wt = w_outside
            unexplained = True
            if 0.0 <= fu < w and 0.0 <= fv < h:
                wt = weight[int(fv), int(fu)]
                unexplained = unknown[int(fv), int(fu)]
            if wt <= 0.0:
                acc += neutral
                if unexplained:
                    total += 1.0
                continue
            uc = u - 0.5
            vc = v - 0.5
            j0 = math.floor(uc)
            i0 = math.floor(vc)
            if j0 >= 0.0 and j0 + 1.0 < w and i0 >= 0.0 and i0 + 1.0 < h:
                a = uc - j0
                bb = vc - i0
                jj = int(j0)
                ii = int(i0)
                d = ((1.0 - a) * (1.0 - bb) * dist[ii, jj] + a * (1.0 - bb) * dist[ii, jj + 1]
                     + (1.0 - a) * bb * dist[ii + 1, jj] + a * bb * dist[ii + 1, jj + 1])
            else:
                d = max_dist
            ll = table[int(d * inv_step + 0.5)]
            acc += wt * ll + (1.0 - wt) * neutral
            total += wt
            if d <= fit_dist:
                good += wt
        out[p] = acc
        fit[p] = good / total if total > 0.0 else 0.0


@nb.njit(**_JIT)
def _apply_motion(particles: np.ndarray, dx: float, dy: float, dth: float,
                  noise: np.ndarray, s_xy: float, s_th: float) -> None:  # pragma: no cover
    """Compose every particle with the increment ``(dx, dy, dth)`` plus its own noise."""
    for p in range(particles.shape[0]):
        ddx = dx + s_xy * noise[p, 0]
        ddy = dy + s_xy * noise[p, 1]
        ddt = dth + s_th * noise[p, 2]
        th = particles[p, 2]
        c = math.cos(th)
        s = math.sin(th)
        particles[p, 0] += c * ddx - s * ddy
        particles[p, 1] += s * ddx + c * ddy
        t = th + ddt
        particles[p, 2] = math.atan2(math.sin(t), math.cos(t))


# -------------------------------------------------------------------------- sensor model
class SensorModel:
    """The likelihood field of a map for one model (``"imac"``, ``"baseline"``,
    ``"unweighted"``); see the module docstring.

    Attributes:
        dist: ``(H, W)`` float64 distance (m) of each cell centre to structure, capped.
        weight: ``(H, W)`` float32 beam weight of an endpoint in the cell.
        structure: ``(H, W)`` bool structure cells. free: ``(H, W)`` bool known free space
            (where global localisation samples).
        origin: ``(x, y)`` of the lower-left corner of cell ``[0, 0]`` (m); resolution (m).
    """

    def __init__(self, structure: np.ndarray, weight: np.ndarray, free: np.ndarray,
                 origin: tuple[float, float], resolution: float,
                 inside: np.ndarray | None = None,
                 config: LocalizationConfig | None = None, *, w_outside: float = 0.0,
                 model: str = "custom", unknown: np.ndarray | None = None) -> None:
        cfg = config or LocalizationConfig()
        self.config = cfg
        self.model = model
        self.structure = np.ascontiguousarray(structure, np.bool_)
        self.origin = (float(origin[0]), float(origin[1]))
        self.resolution = float(resolution)
        d, wn, near = associate_weights(self.structure, weight, self.resolution,
                                        cfg.assoc_dist)
        self.dist = np.minimum(d * self.resolution, cfg.max_dist)
        self.weight = wn
        # an endpoint in never-observed space (and not near structure) is unexplained: it
        # scores neutral but counts against ``fit`` (else a wrong pose whose beams pass
        # through walls into unmapped space would look like a good one)
        unk = (np.zeros(self.structure.shape, np.bool_) if unknown is None
               else np.asarray(unknown, np.bool_))
        self.unknown = np.ascontiguousarray(unk & ~near & (wn <= 0.0))
        self.free = np.ascontiguousarray(free, np.bool_) & (
            d * self.resolution >= cfg.global_clearance)
        self.w_outside = float(w_outside)
        self.inside = (np.ascontiguousarray(inside, np.bool_) if inside is not None
                       else ~self.structure)
        self.neutral = math.log(cfg.z_hit * math.exp(-2.0) + cfg.z_rand)
        # log(z_hit exp(-d^2 / 2 sigma^2) + z_rand) tabulated every 0.5 mm up to max_dist
        n = int(math.ceil(cfg.max_dist / _TABLE_STEP)) + 2
        d_tab = np.arange(n) * _TABLE_STEP
        self._table = np.log(cfg.z_hit * np.exp(-0.5 * (d_tab / cfg.sigma_hit) ** 2)
                             + cfg.z_rand)
        self._inv_step = 1.0 / _TABLE_STEP
        self._table_global = np.log(cfg.z_hit * np.exp(
            -0.5 * (d_tab / cfg.global_sigma_hit) ** 2) + cfg.z_rand)

    @classmethod
    def from_map(cls, imac_map: IMacMap, model: str = "imac",
                 config: LocalizationConfig | None = None) -> SensorModel:
        """The sensor model of ``imac_map`` for ``model`` (see :data:`MODELS`)."""
        inp = model_inputs(imac_map, model)
        return cls(inp.structure, inp.weight, inp.free, imac_map.origin, imac_map.resolution,
                   inp.inside, config, w_outside=inp.w_outside, model=model,
                   unknown=inp.unknown)

    def log_likelihoods(self, particles: npt.ArrayLike, angles: np.ndarray,
                        ranges: np.ndarray, *, coarse: bool = False
                        ) -> tuple[np.ndarray, np.ndarray]:
        """Per-particle log-likelihood of a scan and the share of beams it explains.

        ``particles`` ``(N, 3)`` laser poses (m, m, rad); ``angles`` / ``ranges`` the valid
        hits only (rad in the laser frame, m). Returns ``(loglik (N,), fit (N,))``; the
        log-likelihood is the unscaled sum over beams. ``coarse``: with ``global_sigma_hit``
        (the wide basin of a global start).
        """
        p = np.ascontiguousarray(np.asarray(particles, np.float64).reshape(-1, 3))
        a = np.asarray(angles, np.float64)
        r = np.ascontiguousarray(np.asarray(ranges, np.float64))
        out = np.empty(p.shape[0])
        fit = np.empty(p.shape[0])
        cfg = self.config
        _scan_log_likelihoods(p, np.ascontiguousarray(np.cos(a)), np.ascontiguousarray(np.sin(a)),
                              r, self.dist, self.weight, self.unknown, self.origin[0],
                              self.origin[1],
                              1.0 / self.resolution, cfg.max_dist, self.w_outside,
                              self._table_global if coarse else self._table,
                              self._inv_step, self.neutral, cfg.fit_dist, out,
                              fit)
        return out, fit

    def off_map(self, particles: np.ndarray) -> np.ndarray:
        """True for particles ``(N, 3)`` whose position is not in known non-structure space."""
        h, w = self.inside.shape
        j = np.floor((particles[:, 0] - self.origin[0]) / self.resolution)
        i = np.floor((particles[:, 1] - self.origin[1]) / self.resolution)
        ok = (i >= 0) & (i < h) & (j >= 0) & (j < w)
        out = np.ones(particles.shape[0], np.bool_)
        out[ok] = ~self.inside[i[ok].astype(np.int64), j[ok].astype(np.int64)]
        return out

    def sample_free(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` poses uniform over the known free space, uniform heading ``(n, 3)``."""
        rows, cols = np.nonzero(self.free)
        if rows.size == 0:
            raise MapFileError("the map has no known free space to localise in globally")
        k = rng.integers(rows.size, size=n)
        out = np.empty((n, 3))
        out[:, 0] = self.origin[0] + (cols[k] + rng.random(n)) * self.resolution
        out[:, 1] = self.origin[1] + (rows[k] + rng.random(n)) * self.resolution
        out[:, 2] = rng.uniform(-math.pi, math.pi, n)
        return out


def valid_hits(angles: np.ndarray, ranges: np.ndarray, range_min: float = 0.0,
               range_max: float = math.inf) -> tuple[np.ndarray, np.ndarray]:
    """The beams that are hits: finite, above ``range_min``, below ``range_max`` (m)."""
    r = np.asarray(ranges, np.float64)
    a = np.asarray(angles, np.float64)
    ok = np.isfinite(r) & (r >= max(range_min, 1e-6)) & (r < range_max)
    return a[ok], r[ok]


# ------------------------------------------------------------------------------- filter
@dataclass(frozen=True)
class Estimate:
    """The filter's answer for one scan.

    ``pose`` the laser pose in the map frame (m, m, rad), ``std`` the particles' weighted
    standard deviations (m, m, rad), ``fit`` the weighted share of beams at the estimate within
    ``fit_dist`` of structure (a hit on space never seen occupied counts as a miss; see the
    module docstring), ``unsure`` spread or fit outside the limits, ``lost`` the filter
    has declared itself lost (this scan), ``jumped`` the odometry jumped before this scan,
    ``n_particles``, ``time`` (s), ``ambiguous`` the filter has not settled on one pose (a
    global start or a search still weighing places apart; ``pose`` is then the mean of
    several hypotheses and no answer).
    """

    time: float
    pose: tuple[float, float, float]
    std: tuple[float, float, float]
    fit: float
    unsure: bool
    lost: bool
    jumped: bool
    n_particles: int
    ambiguous: bool = False


def relative_motion(a: npt.ArrayLike, b: npt.ArrayLike) -> tuple[float, float, float]:
    """Pose ``b`` in the frame of pose ``a`` (``(x, y, theta)`` m, m, rad): the increment."""
    ax, ay, at = (float(v) for v in np.asarray(a, np.float64)[:3])
    bx, by, bt = (float(v) for v in np.asarray(b, np.float64)[:3])
    c, s = math.cos(at), math.sin(at)
    dx, dy = bx - ax, by - ay
    dth = math.atan2(math.sin(bt - at), math.cos(bt - at))
    return (c * dx + s * dy, -s * dx + c * dy, dth)


class ParticleFilter:
    """Monte Carlo localisation driven scan by scan (:meth:`step`).

    Args:
        sensor: the :class:`SensorModel`.
        initial_pose: the laser pose of the first scan (m, m, rad), or None for a global
            start over the map's free space.
        config: the parameters (default :class:`LocalizationConfig`).
    """

    def __init__(self, sensor: SensorModel, initial_pose: Sequence[float] | None = None,
                 config: LocalizationConfig | None = None) -> None:
        self.sensor = sensor
        self.config = config or sensor.config
        self.rng = np.random.default_rng(self.config.seed)
        self._last_odom: np.ndarray | None = None
        self._odom_gap = False
        self._bad = 0
        self._strikes = 0
        self._searching = 0
        self._spread_next = False
        self._phase_scans = 0
        self._travel = 0.0
        self._collapsed = 0
        self._fresh_global = False
        self._has_free = bool(sensor.free.any())
        self.converged = False
        self.n_lost = 0
        if initial_pose is not None:
            self.reset(initial_pose)
        else:
            self.reset_global()

    def reset(self, pose: Sequence[float]) -> None:
        """Start about ``pose`` (m, m, rad) with the configured initial spread."""
        cfg = self.config
        n = cfg.particles
        p = np.empty((n, 3))
        p[:, 0] = pose[0] + self.rng.normal(0.0, cfg.init_sigma_xy, n)
        p[:, 1] = pose[1] + self.rng.normal(0.0, cfg.init_sigma_xy, n)
        p[:, 2] = pose[2] + self.rng.normal(0.0, cfg.init_sigma_theta, n)
        self.particles = p
        self.weights = np.full(n, 1.0 / n)
        self.converged = True
        self._bad = 0
        self._searching = 0

    def reset_global(self) -> None:
        """Start over the whole known free space (global localisation). On a map without
        known free space a filter that has a cloud searches about it instead (a start
        without one is refused: :class:`MapFileError`)."""
        if not self.sensor.free.any():
            if getattr(self, "particles", None) is not None:
                self.search_locally()
                return
            raise MapFileError("the map has no known free space (static free cells) to "
                               "start globally in: give an initial pose")
        n = self.config.global_particles
        self.particles = self.sensor.sample_free(n, self.rng)
        self.weights = np.full(n, 1.0 / n)
        self._fresh_global = True
        self.converged = False
        self._bad = 0
        self._searching = 0
        self._phase_scans = 0
        self._travel = 0.0
        self._collapsed = 0

    def search_locally(self) -> None:
        """Search about the current cloud like a global start: ten times ``particles`` (at
        most ``global_particles``), spread by ``jump_sigma_*`` at the next prediction."""
        self.resample(min(self.config.global_particles, 10 * self.config.particles))
        self.converged = False
        self._searching = 1
        self._spread_next = True

    def predict(self, odom_pose: Sequence[float], angles: np.ndarray | None = None,
                ranges: np.ndarray | None = None) -> bool:
        """Move the particles by the odometry increment to ``odom_pose``; True if it jumped.

        With the scan at ``odom_pose`` (``angles`` / ``ranges``, rad / m), an increment beyond
        the jump limits of a tracking filter is scored both ways: the estimate moved by it and
        left where it was are weighed by the scan's fit; the motion is kept (a real fast turn
        or move, not a jump) when the moved pose explains clearly more of the beams
        (:data:`_MOTION_MARGIN`)."""
        cfg = self.config
        cur = np.asarray(odom_pose, np.float64)
        prev = self._last_odom
        finite = bool(np.all(np.isfinite(cur)))
        if finite:
            self._last_odom = cur.copy()
        gap, self._odom_gap = self._odom_gap, not finite
        if prev is None:
            return not finite
        if not finite or gap:
            # an unreadable pose, or the first readable one after it: the increment from the
            # last readable pose spans the whole gap, which the particles already followed
            # on the scans; a new reference, searched about like a jump
            dx = dy = dth = 0.0
            jumped = True
        else:
            dx, dy, dth = relative_motion(prev, cur)
            t = math.hypot(dx, dy)
            jumped = t > cfg.jump_translation or abs(dth) > cfg.jump_rotation
            if (self.converged and angles is not None and ranges is not None
                    and ranges.size):
                if jumped:
                    jumped = self._motion_fit_gain(dx, dy, dth, angles, ranges) < _MOTION_MARGIN
                elif abs(dth) > _SUSPECT_ROTATION:  # a turn below the limit is motion
                    # unless the scan says clearly it was not (a smaller jump of the frame)
                    jumped = self._motion_fit_gain(dx, dy, dth, angles, ranges) <= -_MOTION_MARGIN
            if not jumped:
                self._travel += t
        if jumped and self.converged:
            self.search_locally()
        n = self.particles.shape[0]
        noise = self.rng.standard_normal((n, 3))
        if jumped or self._spread_next:
            if jumped:
                dx = dy = dth = 0.0
            s_xy, s_th = cfg.jump_sigma_xy, cfg.jump_sigma_theta
            self._spread_next = False
        elif not self.converged:  # a global start explores about its samples
            t = math.hypot(dx, dy)
            s_xy = cfg.alpha_tt * t + cfg.global_jitter_xy
            s_th = cfg.alpha_rr * abs(dth) + cfg.global_jitter_theta
        else:
            t = math.hypot(dx, dy)
            r = abs(dth)
            s_xy = cfg.alpha_tt * t + cfg.alpha_tr * r + cfg.sigma_xy_min
            s_th = cfg.alpha_rr * r + cfg.alpha_rt * t + cfg.sigma_theta_min
        _apply_motion(self.particles, dx, dy, dth, noise, s_xy, s_th)
        return jumped

    def _motion_fit_gain(self, dx: float, dy: float, dth: float, angles: np.ndarray,
                         ranges: np.ndarray) -> float:
        """How much more of the scan's beams the estimate moved by the increment ``(dx, dy,
        dth)`` (m, m, rad, in the estimate's frame) explains than the estimate left where it
        is (the difference of their fits, -1..1)."""
        mean, _ = self.estimate()
        c, s = math.cos(mean[2]), math.sin(mean[2])
        moved = np.array([mean[0] + c * dx - s * dy, mean[1] + s * dx + c * dy,
                          math.atan2(math.sin(mean[2] + dth), math.cos(mean[2] + dth))])
        # each hypothesis is scored at its best within the odometry's own error over one
        # increment (a turn of pi drifts by a few hundredths of a radian): a single point
        # would take a real fast turn whose heading is 0.07 rad off for a jump
        grid = _JUMP_SPREAD
        poses = np.vstack([moved + grid, mean + grid])
        _, fit = self.sensor.log_likelihoods(poses, angles, ranges)
        k = grid.shape[0]
        return float(fit[:k].max() - fit[k:].max())

    def update(self, angles: np.ndarray, ranges: np.ndarray) -> None:
        """Weigh the particles by a scan's valid hits (rad, m)."""
        if ranges.size == 0:
            return
        cfg = self.config
        if self._fresh_global:  # keep the best of many candidates for the first scan
            self._fresh_global = False
            n = cfg.global_particles
            if cfg.global_candidates > n:
                cand = self.sensor.sample_free(cfg.global_candidates, self.rng)
                step = max(1, ranges.size // max(1, cfg.global_candidate_beams))
                cl, _ = self.sensor.log_likelihoods(cand, angles[::step], ranges[::step],
                                                    coarse=True)
                self.particles = cand[np.argpartition(-cl, n - 1)[:n]]
                self.weights = np.full(n, 1.0 / n)
        ll, _ = self.sensor.log_likelihoods(self.particles, angles, ranges,
                                            coarse=not self.converged)
        eff = (self.config.effective_beams if self.converged
               else self.config.global_effective_beams)
        scale = min(1.0, eff / ranges.size)
        lw = np.log(np.maximum(self.weights, 1e-300)) + scale * ll
        lw -= self.config.off_map_penalty * self.sensor.off_map(self.particles)
        lw -= lw.max()
        w = np.exp(lw)
        w /= w.sum()
        self.weights = w

    def estimate(self) -> tuple[np.ndarray, np.ndarray]:
        """Weighted mean pose (circular mean of heading) and standard deviations."""
        w = self.weights
        p = self.particles
        mx = float(w @ p[:, 0])
        my = float(w @ p[:, 1])
        c = float(w @ np.cos(p[:, 2]))
        s = float(w @ np.sin(p[:, 2]))
        mt = math.atan2(s, c)
        sx = math.sqrt(max(float(w @ (p[:, 0] - mx) ** 2), 0.0))
        sy = math.sqrt(max(float(w @ (p[:, 1] - my) ** 2), 0.0))
        dt = np.arctan2(np.sin(p[:, 2] - mt), np.cos(p[:, 2] - mt))
        st = math.sqrt(max(float(w @ dt**2), 0.0))
        return np.array([mx, my, mt]), np.array([sx, sy, st])

    def resample(self, n: int | None = None) -> None:
        """Systematic resampling to ``n`` particles (default: the current count)."""
        n = self.particles.shape[0] if n is None else n
        cw = np.cumsum(self.weights)
        cw[-1] = 1.0
        u = (self.rng.random() + np.arange(n)) / n
        idx = np.searchsorted(cw, u)
        self.particles = self.particles[idx].copy()
        self.weights = np.full(n, 1.0 / n)

    def resample_hypotheses(self, n: int | None = None) -> None:
        """Resample a multi-modal cloud hypothesis by hypothesis: the particles are grouped
        by ``hypothesis_cell`` (m) squares of position; each group keeps its total weight and
        is resampled (systematic) within itself to a share of the ``n`` particles
        proportional to that weight but at least ``hypothesis_min_particles`` (the heaviest
        groups first when not every group fits). Plain resampling lets look-alike places
        (the rack aisles of a warehouse) die by chance before the robot has moved far enough
        to tell them apart; here only the scans' likelihoods remove them."""
        cfg = self.config
        n = self.particles.shape[0] if n is None else n
        w = self.weights
        cell = max(cfg.hypothesis_cell, 1e-3)
        key = (np.floor(self.particles[:, 0] / cell).astype(np.int64) * 1_000_003
               + np.floor(self.particles[:, 1] / cell).astype(np.int64))
        _, inv = np.unique(key, return_inverse=True)
        mass = np.bincount(inv, weights=w)
        order = np.argsort(-mass)
        floor_n = max(1, int(cfg.hypothesis_min_particles))
        alive = order[mass[order] > 1e-9 * mass[order[0]]][: max(1, n // floor_n)]
        m_alive = mass[alive] / mass[alive].sum()
        counts = np.maximum(floor_n, np.floor(m_alive * n)).astype(np.int64)
        while counts.sum() > n:  # trim the largest groups back to n in total
            j = int(np.argmax(counts))
            counts[j] -= min(counts[j] - floor_n, counts.sum() - n) or 1
        by_group = np.argsort(inv, kind="stable")
        bounds = np.searchsorted(inv[by_group], np.arange(mass.size + 1))
        new_p = []
        new_w = []
        for g, c, mg in zip(alive, counts, m_alive, strict=True):
            members = by_group[bounds[g]:bounds[g + 1]]
            cw = np.cumsum(w[members])
            cw /= cw[-1]
            u = (self.rng.random() + np.arange(c)) / c
            new_p.append(self.particles[members[np.minimum(np.searchsorted(cw, u),
                                                           members.size - 1)]])
            new_w.append(np.full(c, mg / c))
        self.particles = np.concatenate(new_p)
        wt = np.concatenate(new_w)
        self.weights = wt / wt.sum()

    def step(self, odom_pose: Sequence[float], angles: np.ndarray, ranges: np.ndarray,
             time: float = 0.0) -> Estimate:
        """One scan: predict with the odometry pose (only its increment is used), weigh by
        the valid hits ``angles`` / ``ranges`` (rad, m; see :func:`valid_hits`), resample,
        estimate."""
        cfg = self.config
        jumped = self.predict(odom_pose, angles, ranges)
        self.update(angles, ranges)
        mean, std = self.estimate()
        spread = math.hypot(std[0], std[1])
        _, fit_a = self.sensor.log_likelihoods(mean[None, :], angles, ranges)
        fit = float(fit_a[0]) if ranges.size else 0.0
        self._phase_scans += 1
        need = cfg.lost_fit
        one_place = spread <= cfg.converged_spread and fit >= need
        self._collapsed = self._collapsed + 1 if one_place and not self.converged else 0
        if (not self.converged and one_place
                and (self._searching or (self._phase_scans >= cfg.global_min_scans
                                         and (self._travel >= cfg.global_min_travel
                                              or self._collapsed
                                              >= cfg.global_settle_scans)))):
            self.resample(cfg.particles)
            self.converged = True
            self._searching = 0
        else:
            ess = 1.0 / float(np.sum(self.weights**2))
            if ess < 0.5 * self.particles.shape[0]:
                if self.converged:
                    self.resample()
                else:
                    self.resample_hypotheses()
        lost = False
        if fit >= cfg.unsure_fit:
            self._strikes = 0
        if self.converged:
            self._bad = self._bad + 1 if fit < cfg.lost_fit else 0
            if self._bad >= cfg.lost_scans:
                lost = True
                self.n_lost += 1
                self._strikes += 1
                self._bad = 0
                # on a map without known free space nothing anchors a search (no place is
                # known to be open, so none is held against a particle) and the likelihood is
                # weak everywhere: a search drifts, tracking on does not; it only says lost
                if not self._has_free:
                    pass
                elif cfg.recover and self._strikes >= 2:
                    self.reset_global()
                elif cfg.recover:
                    self.search_locally()
        elif self._searching:
            self._searching += 1
            if cfg.recover and self._searching > 5 * cfg.lost_scans:
                lost = True
                self.n_lost += 1
                self.reset_global()
        unsure = (not self.converged or lost or jumped or spread > cfg.unsure_spread
                  or fit < cfg.unsure_fit)
        return Estimate(float(time), (float(mean[0]), float(mean[1]), float(mean[2])),
                        (float(std[0]), float(std[1]), float(std[2])), fit, bool(unsure),
                        lost, bool(jumped), int(self.particles.shape[0]),
                        not self.converged)


def localize(imac_map: IMacMap | SensorModel, scans: Iterable[Scan], *,
             initial_pose: Sequence[float] | None = None, model: str = "imac",
             config: LocalizationConfig | None = None) -> Iterator[Estimate]:
    """Localise each scan of ``scans`` against ``imac_map``; yields one :class:`Estimate` each.

    The scans' poses are odometry: only the increments between consecutive scans are used.
    ``initial_pose`` is the laser pose of the first scan (m, m, rad); None starts globally.
    ``imac_map`` may also be a ready :class:`SensorModel` (then ``model`` is ignored).
    """
    cfg = config or LocalizationConfig()
    sensor = (imac_map if isinstance(imac_map, SensorModel)
              else SensorModel.from_map(imac_map, model, cfg))
    pf = ParticleFilter(sensor, initial_pose, cfg)
    for scan in scans:
        a, r = valid_hits(scan.angles, scan.ranges, scan.range_min, scan.range_max)
        yield pf.step(scan.pose, a, r, time=scan.time)


# ------------------------------------------------------------------------------ TUM, errors
def write_tum(path: str | os.PathLike[str], times: npt.ArrayLike, poses: npt.ArrayLike) -> Path:
    """Write ``t x y z qx qy qz qw`` lines (z = 0, yaw-only quaternion) atomically."""
    from .mapfile import atomic_write

    t = np.asarray(times, np.float64).reshape(-1)
    p = np.asarray(poses, np.float64).reshape(-1, 3)
    lines = [f"{ti:.6f} {x:.6f} {y:.6f} 0 0 0 {math.sin(th / 2):.9f} {math.cos(th / 2):.9f}\n"
             for ti, (x, y, th) in zip(t, p, strict=True)]
    path = Path(path)
    with atomic_write(path) as fh:
        fh.write("".join(lines).encode())
    return path


def read_tum(path: str | os.PathLike[str]) -> tuple[np.ndarray, np.ndarray]:
    """Read a planar TUM file: ``(times (K,), poses (K, 3))`` with yaw from the quaternion."""
    data = np.loadtxt(path, ndmin=2)
    if data.shape[1] != 8:
        raise ValueError(f"{path}: a TUM file has 8 columns, found {data.shape[1]}")
    qx, qy, qz, qw = data[:, 4], data[:, 5], data[:, 6], data[:, 7]
    yaw = np.arctan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
    return data[:, 0], np.column_stack([data[:, 1], data[:, 2], yaw])


def pose_errors(estimated: npt.ArrayLike, truth: npt.ArrayLike) -> dict[str, float]:
    """Translation RMSE / max (m) and heading RMSE / max (deg) of ``(K, 3)`` poses."""
    e = np.asarray(estimated, np.float64).reshape(-1, 3)
    g = np.asarray(truth, np.float64).reshape(-1, 3)
    dt = np.hypot(e[:, 0] - g[:, 0], e[:, 1] - g[:, 1])
    dh = np.degrees(np.abs(np.arctan2(np.sin(e[:, 2] - g[:, 2]), np.cos(e[:, 2] - g[:, 2]))))
    return {"rmse_m": float(np.sqrt(np.mean(dt**2))), "max_m": float(dt.max()),
            "heading_rmse_deg": float(np.sqrt(np.mean(dh**2))),
            "heading_max_deg": float(dh.max()), "n": int(dt.size)}


# ------------------------------------------------------------------------------ a whole log
def localize_file(map_path: str | os.PathLike[str], log_path: str | os.PathLike[str],
                  output: str | os.PathLike[str], *,
                  initial_pose: Sequence[float] | None = None, model: str = "imac",
                  config: LocalizationConfig | None = None, fmt: str | None = None,
                  reader_options: dict[str, Any] | None = None,
                  progress: Any = None) -> dict[str, Any]:
    """Localise every scan of the log ``log_path`` against the map ``map_path``, write TUM.

    The log's poses are odometry (increments only). ``progress(n)`` is called with the scans
    done. Returns a summary: ``scans``, ``seconds`` (wall time of the filter), ``log_seconds``
    (span of the scans' stamps), ``realtime`` (their ratio), ``unsure`` (share of scans
    flagged unsure), ``lost`` (times the filter declared itself lost), ``jumps`` (odometry
    jumps), ``ambiguous`` (share of scans before the filter settled on one pose),
    ``model``, ``particles``, ``output``.
    """
    import time as _time

    from .io import open_scans
    from .map import IMacMap

    cfg = config or LocalizationConfig()
    m = IMacMap.load(map_path)
    try:
        sensor = SensorModel.from_map(m, model, cfg)
        if initial_pose is None and not sensor.free.any():
            raise MapFileError("the map has no known free space (static free cells) to "
                               "start globally in: give --initial-pose")
    except MapFileError as exc:
        raise MapFileError(f"{map_path}: {exc}") from None
    source = open_scans(log_path, format=fmt, **(reader_options or {}))
    times: list[float] = []
    poses: list[tuple[float, float, float]] = []
    unsure = lost = jumps = ambiguous = 0
    t0 = _time.perf_counter()
    for est in localize(sensor, source, initial_pose=initial_pose, config=cfg):
        times.append(est.time)
        poses.append(est.pose)
        unsure += est.unsure
        lost += est.lost
        jumps += est.jumped
        ambiguous += est.ambiguous
        if progress is not None and len(times) % 50 == 0:
            progress(len(times))
    seconds = _time.perf_counter() - t0
    if not times:
        raise MapFileError(f"{log_path}: no scans to localise")
    out = write_tum(output, times, poses)
    span = (times[-1] - times[0]) if len(times) > 1 else 0.0
    return {"scans": len(times), "seconds": seconds, "log_seconds": span,
            "realtime": span / seconds if seconds > 0 else float("inf"),
            "unsure": unsure / len(times), "lost": lost, "jumps": jumps,
            "ambiguous": ambiguous / len(times), "model": model,
            "particles": cfg.particles, "global": initial_pose is None, "output": str(out)}
