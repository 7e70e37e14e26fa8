"""Checkpoints of a build: the whole map state plus where in which inputs the build stands.

A checkpoint is a map file (:mod:`imac.mapfile`, uncropped, so that resuming changes no
window) with two more keys: ``checkpoint_scans`` (scans integrated) and ``checkpoint_inputs``
(JSON: ``inputs``, the input names with their sizes; ``options``, every reader option that
changes the scans, with the format; ``scan_hash``, a hash of the scans integrated so far).
Resuming refuses other inputs or options, re-reads the inputs, hashes the scans it skips,
refuses when they differ from the checkpoint's (an edited file of the same size), and goes
on; because the result does not depend on batch boundaries or window growth, a resumed build
saves the byte-identical map of an uninterrupted one. Checkpoints of an older layout (a bare
list of inputs) are refused: they cannot be verified.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .errors import MapFileError
from .map import IMacMap
from .mapfile import read_arrays, save_map

__all__ = ["input_identity", "load_checkpoint", "save_checkpoint"]


def input_identity(paths: Sequence[str | os.PathLike[str]]) -> list[dict[str, Any]]:
    """Name and size (bytes; summed over a folder) of each input, to recognise them again."""
    out = []
    for p in map(Path, paths):
        if p.is_dir():
            size = sum(f.stat().st_size for f in p.rglob("*") if f.is_file())
        else:
            size = p.stat().st_size
        out.append({"path": p.name, "size": size})
    return out


def save_checkpoint(path: str | os.PathLike[str], m: IMacMap,
                    inputs: dict[str, Any]) -> None:
    """Write a checkpoint atomically (uncompressed: it is written often and read once)."""
    bins = m._bins  # as they stand, with the open interval saved beside them
    extra: dict[str, Any] = {
        "checkpoint_scans": np.int64(m.n_scans),
        "checkpoint_inputs": np.array(json.dumps(inputs)),
    }
    if bins is not None:
        extra.update(bins.interval_arrays())
    save_map(path, m.state, m.config, m.n_scans, compress=False, bins=bins,
             events=m.events() if m.has_events else None, scan_origins=m.scan_origins(),
             event_obs=m.event_observations() if m.has_events else None, extra=extra)


def load_checkpoint(path: str | os.PathLike[str]) -> tuple[IMacMap, dict[str, Any]]:
    """Read a checkpoint: the map and the identity of what it was built from (``inputs``,
    ``options``, ``scan_hash``)."""
    m = IMacMap.load(path)
    z = read_arrays(path, ("checkpoint_scans", "checkpoint_inputs"))
    if len(z) != 2 or z["checkpoint_scans"].shape != () or z["checkpoint_inputs"].shape != ():
        raise MapFileError(f"{path}: a map file, but not a checkpoint")
    try:
        n = int(z["checkpoint_scans"])
        inputs = json.loads(str(z["checkpoint_inputs"]))
    except (TypeError, ValueError):
        raise MapFileError(f"{path}: damaged checkpoint") from None
    if not isinstance(inputs, dict) or not {"inputs", "options", "scan_hash"} <= set(inputs):
        raise MapFileError(f"{path}: a checkpoint of an older imac that does not record the "
                           "reader options and a hash of its scans; rebuild without --resume")
    if n != m.n_scans:
        raise MapFileError(f"{path}: damaged checkpoint ({n} scans vs {m.n_scans})")
    if m._bins is not None:  # the open interval of the build, continued exactly
        keys = ("time_open", "time_last_bin", "time_obs0", "time_last0", "time_cells0",
                "time_cnt0", "time_seen")
        try:
            m._bins.restore_interval(read_arrays(path, keys))
        except ValueError as exc:
            raise MapFileError(f"{path}: damaged checkpoint ({exc})") from None
    return m, inputs
