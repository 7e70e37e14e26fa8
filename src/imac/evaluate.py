"""Evaluate an :class:`imac.IMacMap` against per-cell ground truth (:class:`imac.sim.Truth`).

Map and truth share the world-anchored lattice (SPEC 0), so they are aligned by origin cell,
never by shape: every map layer is placed on the truth's window (cells of the truth the map
does not hold count as never observed; map cells outside the truth window are ignored).

Metrics (see docs/EVALUATION.md):

- static map (``static_map == 100``) vs truth static occupied, on observable cells:
  precision / recall / F1, strict and with a one-cell (8-neighbourhood) tolerance;
- ghost rates: the fraction of observable, observed (>= 1 observation) truth-dynamic /
  semi-static / door cells that the static map marks occupied, for iMac and for the baseline
  log-odds grid (``baseline_map``);
- seen ghost rates (``ghost_rates_seen``, ``ghost_rates_baseline_seen``, ``ghost_cells_seen``):
  the same, on the cells the truth's ``classes_seen`` gives that class (a slot or door cell a
  perfect sensor saw change at least once, a dynamic cell it saw entered twice); a slot only
  ever seen full is static occupied there, not a ghost. The geometric rates stay the headline.
  ``ghost_unseen`` (a diagnostic): per class, the geometric ghost cells (iMac ``imac_total``,
  baseline ``baseline_total``) and how many of them are not of that class in the seen truth
  (``imac``, ``baseline``: cells no sensor could tell from a wall or from free space). A truth
  without ``classes_seen`` (files of the first session) leaves these three fields and
  ``ghost_unseen`` empty (``{}``), as it leaves ``class_f1_seen``;
- class confusion (truth 1..5 vs the map's ``classes``) on observable cells with at least
  ``min_observations`` (100) observations, per-class F1 and their mean (macro-F1); also
  ``macro_f1_visible``: the same without dynamic / semi-static / door cells whose occupied
  state no true ray ever hit (such cells look static free to any sensor); and
  ``macro_f1_seen`` (``class_f1_seen``, ``confusion_seen``): the same gated cells scored
  against the truth's ``classes_seen`` (a dynamic cell needs two entries a perfect sensor
  saw, a slot or door cell one seen change; :func:`imac.sim.truth.seen_classes`);
- ``surface_free_seen``: a diagnostic, not a score: the gated cells the seen truth calls
  static free although a perfect sensor saw them change (>= 2 seen entries, hit by true rays),
  counted by the class the map gives them. Under the truth's ``"centre"`` occupancy rule these
  are surface cells whose centre lies just outside a wall, rack or slot face (most errors of
  "static occupied" and "sensor noise" were these); under the default ``"overlap"`` rule such
  cells are occupied in the truth and the count is near zero (a check of the truth);
- current-occupancy accuracy at the end (``occupancy >= 0.5`` vs ``occupied_end``) on gated
  (``occupancy`` defined) observable cells.
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from .classes import CLASS_NAMES, ClassThresholds, classify

__all__ = ["EvaluationResult", "align_to_truth", "evaluate", "evaluate_layers"]

TRUTH_CLASSES = (1, 2, 3, 4, 5)
#: the ghost-rate keys and the truth class code each one selects
GHOST_CODES = (("dynamic", 3), ("semi_static", 4), ("door", 5))
GHOST_KEYS = tuple(k for k, _ in GHOST_CODES)


@dataclass
class EvaluationResult:
    """Scores of a map against truth (fractions in [0, 1]; NaN where undefined)."""

    static_precision: float
    static_recall: float
    static_f1: float
    static_precision_tol: float
    static_recall_tol: float
    static_f1_tol: float
    ghost_rates: dict[str, float]
    ghost_rates_baseline: dict[str, float]
    ghost_cells: dict[str, int]
    confusion: list[list[int]]
    class_f1: dict[str, float]
    macro_f1: float
    occupancy_accuracy: float
    n_observable: int
    n_class_cells: int
    n_occupancy_cells: int
    class_f1_visible: dict[str, float] = field(default_factory=dict)
    macro_f1_visible: float = float("nan")
    confusion_seen: list[list[int]] = field(default_factory=list)
    class_f1_seen: dict[str, float] = field(default_factory=dict)
    macro_f1_seen: float = float("nan")
    n_class_cells_seen: dict[str, int] = field(default_factory=dict)
    surface_free_seen: dict[str, int] = field(default_factory=dict)
    ghost_rates_seen: dict[str, float] = field(default_factory=dict)
    ghost_rates_baseline_seen: dict[str, float] = field(default_factory=dict)
    ghost_cells_seen: dict[str, int] = field(default_factory=dict)
    ghost_unseen: dict[str, dict[str, int]] = field(default_factory=dict)
    extra: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able values (NaN becomes None)."""
        return _clean(asdict(self))

    def to_json(self) -> str:
        """JSON text of :meth:`to_dict`."""
        return json.dumps(self.to_dict(), indent=1, sort_keys=True)

    def format_table(self) -> str:
        """A plain-text table for the terminal."""
        lines = ["metric                          value"]
        lines.append("-" * 40)

        def row(name: str, v: float) -> None:
            lines.append(f"{name:<30}  {_pct(v)}")

        row("static precision", self.static_precision)
        row("static recall", self.static_recall)
        row("static F1", self.static_f1)
        row("static precision (1-cell tol)", self.static_precision_tol)
        row("static recall (1-cell tol)", self.static_recall_tol)
        row("static F1 (1-cell tol)", self.static_f1_tol)
        for k in GHOST_KEYS:
            lines.append(f"{'ghost rate ' + k:<30}  {_pct(self.ghost_rates[k])}  "
                         f"(baseline {_pct(self.ghost_rates_baseline[k])}, "
                         f"{self.ghost_cells[k]} cells)")
        for k in GHOST_KEYS:
            if k not in self.ghost_rates_seen:
                continue
            u = self.ghost_unseen.get(k, {})
            lines.append(f"{'ghost rate ' + k + ' (seen)':<30}  "
                         f"{_pct(self.ghost_rates_seen[k])}  "
                         f"(baseline {_pct(self.ghost_rates_baseline_seen[k])}, "
                         f"{self.ghost_cells_seen[k]} cells; unseen ghosts "
                         f"{u.get('imac', 0)} of {u.get('imac_total', 0)}, baseline "
                         f"{u.get('baseline', 0)} of {u.get('baseline_total', 0)})")
        for k, v in self.class_f1.items():
            row(f"F1 {k}", v)
        row("macro-F1 (classes 1-5)", self.macro_f1)
        row("macro-F1 (occupied state seen)", self.macro_f1_visible)
        for k, v in self.class_f1_seen.items():
            row(f"F1 {k} (seen truth)", v)
        row("macro-F1 (seen truth)", self.macro_f1_seen)
        if self.surface_free_seen:
            n = sum(self.surface_free_seen.values())
            wrong = n - self.surface_free_seen.get(CLASS_NAMES[1], 0)
            lines.append(f"{'seen-free surface cells':<30}  {n} ({wrong} not called free)")
        row("occupancy accuracy (end)", self.occupancy_accuracy)
        lines.append(f"{'observable cells':<30}  {self.n_observable}")
        lines.append(f"{'cells in class scores':<30}  {self.n_class_cells}")
        lines.append("confusion (rows truth 1..5, cols predicted 0..6):")
        for c, r in zip(TRUTH_CLASSES, self.confusion, strict=True):
            lines.append(f"  {c} " + " ".join(f"{v:>8d}" for v in r))
        if self.confusion_seen:
            lines.append("confusion, seen truth (rows 1..5, cols predicted 0..6):")
            for c, r in zip(TRUTH_CLASSES, self.confusion_seen, strict=True):
                lines.append(f"  {c} " + " ".join(f"{v:>8d}" for v in r))
        return "\n".join(lines)


def _pct(v: float) -> str:
    return "   n/a" if v is None or not np.isfinite(v) else f"{100.0 * v:6.2f}%"


def _clean(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return None if not np.isfinite(x) else float(x)
    if isinstance(x, (np.integer,)):
        return int(x)
    return x


def align_to_truth(layer: np.ndarray, map_origin_cell: tuple[int, int], truth: Any,
                   fill: Any) -> np.ndarray:
    """Place a map layer (``[j - j0, i - i0]``) on the truth's window; ``fill`` elsewhere."""
    th, tw = truth.shape
    out = np.full((th, tw), fill, dtype=layer.dtype)
    mi0, mj0 = map_origin_cell
    ti0, tj0 = truth.origin_cell
    mh, mw = layer.shape
    i_lo, i_hi = max(mi0, ti0), min(mi0 + mw, ti0 + tw)
    j_lo, j_hi = max(mj0, tj0), min(mj0 + mh, tj0 + th)
    if i_lo < i_hi and j_lo < j_hi:
        out[j_lo - tj0:j_hi - tj0, i_lo - ti0:i_hi - ti0] = \
            layer[j_lo - mj0:j_hi - mj0, i_lo - mi0:i_hi - mi0]
    return out


def _dilate(mask: np.ndarray) -> np.ndarray:
    p = np.pad(mask, 1)
    out = np.zeros_like(mask)
    h, w = mask.shape
    for dr in (0, 1, 2):
        for dc in (0, 1, 2):
            out |= p[dr:dr + h, dc:dc + w]
    return out


def _ratio(a: int, b: int) -> float:
    return a / b if b else float("nan")


def _f1(p: float, r: float) -> float:
    if not (np.isfinite(p) and np.isfinite(r)) or p + r == 0:
        return float("nan") if not (np.isfinite(p) and np.isfinite(r)) else 0.0
    return 2 * p * r / (p + r)


def class_scores(truth_cls: np.ndarray, pred: np.ndarray
                 ) -> tuple[list[list[int]], dict[str, float], float]:
    """Confusion (truth 1..5 x predicted 0..6), per-class F1 and macro-F1 of 1-D arrays."""
    conf = np.zeros((5, 7), np.int64)
    np.add.at(conf, (truth_cls.astype(np.int64) - 1, pred.astype(np.int64)), 1)
    f1s: dict[str, float] = {}
    for n, c in enumerate(TRUTH_CLASSES):
        tp = int(conf[n, c])
        fp = int(conf[:, c].sum()) - tp
        fn = int(conf[n].sum()) - tp
        f1s[CLASS_NAMES[c]] = _ratio(2 * tp, 2 * tp + fp + fn)
    vals = [v for v in f1s.values() if np.isfinite(v)]
    return conf.tolist(), f1s, float(np.mean(vals)) if vals else float("nan")


def _ghosts(seen: np.ndarray, truth_cls: np.ndarray, pred: np.ndarray, base: np.ndarray
            ) -> tuple[dict[str, float], dict[str, float], dict[str, int]]:
    """Ghost rates of ``pred`` and ``base`` (static occupied masks) and the cell counts, on
    the ``seen`` cells of each ghost class of ``truth_cls``."""
    rates: dict[str, float] = {}
    rates_b: dict[str, float] = {}
    cells: dict[str, int] = {}
    for key, code in GHOST_CODES:
        sel = seen & (truth_cls == code)
        n = int(sel.sum())
        cells[key] = n
        rates[key] = _ratio(int((sel & pred).sum()), n)
        rates_b[key] = _ratio(int((sel & base).sum()), n)
    return rates, rates_b, cells


def evaluate_layers(truth: Any, static_map: np.ndarray, baseline_map: np.ndarray, *,
                    classes: np.ndarray, occupancy: np.ndarray, observations: np.ndarray,
                    min_observations: int = 100) -> EvaluationResult:
    """:func:`evaluate` on layers already aligned to the truth's window."""
    obs_ok = truth.observable.astype(bool)
    tcls = truth.classes
    true_occ = tcls == 2
    pred = (static_map == 100)
    pred_obs = pred & obs_ok
    true_obs = true_occ & obs_ok
    tp = int((pred_obs & true_occ).sum())
    p = _ratio(tp, int(pred_obs.sum()))
    r = _ratio(int((true_obs & pred).sum()), int(true_obs.sum()))
    p_tol = _ratio(int((pred_obs & _dilate(true_occ)).sum()), int(pred_obs.sum()))
    r_tol = _ratio(int((true_obs & _dilate(pred)).sum()), int(true_obs.sum()))
    seen = obs_ok & (observations >= 1)
    base = baseline_map == 100
    ghosts, ghosts_b, n_ghost = _ghosts(seen, tcls, pred, base)
    cs = getattr(truth, "classes_seen", None)
    ghosts_s: dict[str, float] = {}
    ghosts_bs: dict[str, float] = {}
    n_ghost_s: dict[str, int] = {}
    unseen: dict[str, dict[str, int]] = {}
    if cs is not None:
        ghosts_s, ghosts_bs, n_ghost_s = _ghosts(seen, cs, pred, base)
        for key, code in GHOST_CODES:
            geo = seen & (tcls == code)
            not_seen = geo & (cs != code)
            unseen[key] = {"imac": int((not_seen & pred).sum()),
                           "imac_total": int((geo & pred).sum()),
                           "baseline": int((not_seen & base).sum()),
                           "baseline_total": int((geo & base).sum())}
    gated = obs_ok & (observations >= min_observations) & (tcls >= 1) & (tcls <= 5)
    conf, f1s, macro = class_scores(tcls[gated], classes[gated])
    hp = getattr(truth, "hits_possible", None)
    if hp is not None:
        # cells whose occupied state no true ray ever saw look static free to any sensor
        vis = gated & ~((tcls >= 3) & (hp <= 0))
        _, f1v, macro_v = class_scores(tcls[vis], classes[vis])
    else:
        f1v, macro_v = f1s, macro
    if cs is not None:
        conf_s, f1_s, macro_s = class_scores(cs[gated], classes[gated])
        n_s = {CLASS_NAMES[c]: int((cs[gated] == c).sum()) for c in TRUTH_CLASSES}
        ent = getattr(truth, "entries_seen", None)
        surf: dict[str, int] = {}
        if ent is not None and hp is not None:
            sel = gated & (cs == 1) & (ent >= 2) & (hp > 0)
            surf = {CLASS_NAMES[c]: int((classes[sel] == c).sum()) for c in range(7)}
    else:
        conf_s, f1_s, macro_s, n_s, surf = [], {}, float("nan"), {}, {}
    occ_ok = obs_ok & np.isfinite(occupancy)
    acc = _ratio(int(((occupancy[occ_ok] >= 0.5) == truth.occupied_end[occ_ok]).sum()),
                 int(occ_ok.sum()))
    return EvaluationResult(
        static_precision=p, static_recall=r, static_f1=_f1(p, r),
        static_precision_tol=p_tol, static_recall_tol=r_tol, static_f1_tol=_f1(p_tol, r_tol),
        ghost_rates=ghosts, ghost_rates_baseline=ghosts_b, ghost_cells=n_ghost,
        confusion=conf, class_f1=f1s, macro_f1=macro, occupancy_accuracy=acc,
        n_observable=int(obs_ok.sum()), n_class_cells=int(gated.sum()),
        n_occupancy_cells=int(occ_ok.sum()), class_f1_visible=f1v, macro_f1_visible=macro_v,
        confusion_seen=conf_s, class_f1_seen=f1_s, macro_f1_seen=macro_s,
        n_class_cells_seen=n_s, surface_free_seen=surf, ghost_rates_seen=ghosts_s,
        ghost_rates_baseline_seen=ghosts_bs, ghost_cells_seen=n_ghost_s, ghost_unseen=unseen)


def evaluate(imac_map: Any, truth: Any, thresholds: ClassThresholds | None = None
             ) -> EvaluationResult:
    """Score ``imac_map`` (an :class:`imac.IMacMap`) against ``truth`` (a
    :class:`imac.sim.Truth` or the path of its ``.npz``).

    The map's resolution must equal the truth's. ``thresholds`` overrides the class
    thresholds of the map's config (classes are recomputed from the counters).
    """
    if isinstance(truth, (str, os.PathLike)):
        from .sim.truth import Truth

        truth = Truth.load(truth)
    if abs(float(imac_map.resolution) - float(truth.resolution)) > 1e-12:
        raise ValueError(f"map resolution {imac_map.resolution} m differs from the truth's "
                         f"{truth.resolution} m")
    oc = imac_map.origin_cell
    cfg = imac_map.config
    if thresholds is None:
        cls = imac_map.layer("classes")
    else:
        st = imac_map.state
        cls = classify(st.alpha_entry, st.beta_entry, st.alpha_exit, st.beta_exit,
                       st.observations, thresholds)
    res = evaluate_layers(
        truth,
        static_map=align_to_truth(imac_map.layer("static_map"), oc, truth, np.int8(-1)),
        baseline_map=align_to_truth(imac_map.layer("baseline_map"), oc, truth, np.int8(-1)),
        classes=align_to_truth(cls, oc, truth, np.uint8(0)),
        occupancy=align_to_truth(imac_map.layer("occupancy"), oc, truth, np.nan),
        observations=align_to_truth(imac_map.layer("observations"), oc, truth, 0),
        min_observations=cfg.min_observations,
    )
    res.extra["map_config"] = cfg.to_dict()
    return res
