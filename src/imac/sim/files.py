"""Simulate a preset to files: its CARMEN log and its per-cell truth (``imac simulate``)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from ..errors import ImacError

__all__ = ["simulate_to"]


def simulate_to(preset: str, output: Path, *, seed: int = 0, scans: int | None = None,
                resolution: float = 0.05, pose_noise: float | None = None
                ) -> tuple[Path, Path]:
    """Simulate a preset and write its log and truth; return both paths."""
    from . import PRESETS, simulate, truth_for_window, write_carmen
    from .daily import DAILY_PRESETS

    if preset in DAILY_PRESETS:
        return _simulate_daily_to(preset, output, seed=seed, scans=scans)
    if preset not in PRESETS:
        known = ", ".join([*PRESETS, *DAILY_PRESETS])
        raise ImacError(f"unknown preset {preset!r} (known: {known})")
    overrides: dict[str, Any] = {}
    if scans is not None:
        overrides["n_scans"] = scans
    if pose_noise is not None:
        overrides["pose_noise_xy"] = pose_noise
    sim = simulate(preset, seed=seed, **overrides)
    output.mkdir(parents=True, exist_ok=True)
    logp = output / f"{preset}.log.gz"
    write_carmen(logp, sim)
    truth = truth_for_window(sim, resolution=resolution)
    truthp = output / f"{preset}_truth.npz"
    truth.save(truthp)
    return logp, truthp


def _simulate_daily_to(preset: str, output: Path, *, seed: int, scans: int | None
                       ) -> tuple[Path, Path]:
    """A multi-day run (:mod:`imac.sim.daily`): its log and its truth per hour of day
    (``hourly``, ``kind``, ``origin_cell``, ``resolution`` at 0.1 m)."""
    import numpy as np

    from ..mapfile import atomic_write, write_npz
    from . import write_carmen
    from .daily import DAILY_PRESETS, hourly_truth, simulate_daily

    cfg = DAILY_PRESETS[preset]
    days = cfg.days if scans is None else scans * cfg.scan_period / 86400.0
    sim = simulate_daily(preset, seed=seed, days=days)
    output.mkdir(parents=True, exist_ok=True)
    logp = output / f"{preset}.log.gz"
    write_carmen(logp, sim)
    truth = hourly_truth(sim, stride=8)
    truthp = output / f"{preset}_hourly_truth.npz"
    with atomic_write(truthp) as fh:
        write_npz(fh, {"hourly": truth.hourly.astype(np.float32), "kind": truth.kind,
                       "solid": truth.solid(), "observed": truth.observed,
                       "origin_cell": np.array([truth.window.i0, truth.window.j0], np.int64),
                       "resolution": np.float64(truth.window.resolution),
                       "utc_offset": np.float64(cfg.utc_offset)})
    return logp, truthp
