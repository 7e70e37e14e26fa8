"""Do two maps come from the same run? (``imac figures --snapshot`` / ``--without-recency``).

A snapshot of a run is the map after its first ``n`` scans: the same lattice (resolution),
the same configuration, no more scans than the map, and every cell observed no more often
than in the map (observation counts only grow, recency never shrinks them). A map of the
same scans without recency weighting has the same scans and exactly the same observation
counts. These are necessary conditions, checked cell by cell on the world-anchored lattice.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from .map import IMacMap

__all__ = ["same_scans_mismatch", "snapshot_mismatch"]

_RECENCY_FIELDS = ("recency", "n_limit", "eta", "forgetting")


def _observations_on(m: IMacMap, other: IMacMap) -> tuple[np.ndarray, np.ndarray] | None:
    """``other``'s observation counts and ``m``'s on ``other``'s window; None when ``other``
    observed a cell outside ``m``'s window."""
    obs_o = other.state.observations
    rows, cols = np.nonzero(obs_o)
    i0, j0 = other.origin_cell
    mi0, mj0 = m.origin_cell
    mr, mc = rows + (j0 - mj0), cols + (i0 - mi0)
    h, w = m.shape
    if rows.size and (mr.min() < 0 or mc.min() < 0 or mr.max() >= h or mc.max() >= w):
        return None
    return obs_o[rows, cols], m.state.observations[mr, mc]


def snapshot_mismatch(m: IMacMap, snap: IMacMap) -> str | None:
    """Why ``snap`` cannot be an earlier state of ``m`` (None when it can)."""
    if snap.resolution != m.resolution:
        return f"resolution {snap.resolution} m, the map's is {m.resolution} m"
    if snap.n_scans > m.n_scans:
        return f"{snap.n_scans:,} scans, more than the map's {m.n_scans:,}"
    a, b = snap.config.to_dict(), m.config.to_dict()
    diff = sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))
    if diff:
        return f"built with another configuration ({', '.join(diff)})"
    pair = _observations_on(m, snap)
    if pair is None:
        return "it observed cells outside the map"
    obs_s, obs_m = pair
    more = int((obs_s > obs_m).sum())
    if more:
        return f"{more:,} cells observed more often than in the map (another recording)"
    return None


def same_scans_mismatch(m: IMacMap, other: IMacMap) -> str | None:
    """Why ``other`` cannot be ``m``'s scans integrated with other recency settings."""
    if other.resolution != m.resolution:
        return f"resolution {other.resolution} m, the map's is {m.resolution} m"
    if other.n_scans != m.n_scans:
        return f"{other.n_scans:,} scans, the map has {m.n_scans:,}"
    a, b = other.config.to_dict(), m.config.to_dict()
    diff = sorted(k for k in set(a) | set(b)
                  if a.get(k) != b.get(k) and k not in _RECENCY_FIELDS)
    if diff:
        return f"built with another configuration ({', '.join(diff)})"
    pair = _observations_on(m, other)
    if pair is None or int(other.state.observations.sum()) != int(m.state.observations.sum()):
        return "other observation counts (another recording)"
    obs_o, obs_m = pair
    if not np.array_equal(obs_o, obs_m):
        return "other observation counts (another recording)"
    return None
