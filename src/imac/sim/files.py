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

    if preset not in PRESETS:
        raise ImacError(f"unknown preset {preset!r} (known: {', '.join(PRESETS)})")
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
