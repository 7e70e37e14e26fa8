"""The scan spool: every scan of the inputs, parsed once, as packed binary chunks on disk.

The first pass of a tiled build parses the logs once and writes each packed batch
(:class:`imac.io.Batch`) as ``.npy`` files (float64 / int64, no pickle) in a folder that every
worker can read (on one machine, beside the output; on a cluster, a shared filesystem), with
each scan's cell box (:func:`imac.fleet.tiles.scan_boxes`). A tile task then reads the boxes
of every chunk, memory-maps only the chunks holding scans that reach it, and never parses
text.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np

__all__ = ["CHUNK_FIELDS", "ScanSpool"]

CHUNK_FIELDS = ("poses", "offsets", "angles", "ranges", "range_min", "range_max", "times",
                "boxes")


class ScanSpool:
    """A folder of packed scan chunks ``c{n:06d}.{field}.npy`` (see the module doc)."""

    def __init__(self, folder: str | os.PathLike[str]) -> None:
        self.folder = Path(folder)

    def create(self) -> ScanSpool:
        """Make the (empty) folder; an old spool there is removed."""
        shutil.rmtree(self.folder, ignore_errors=True)
        self.folder.mkdir(parents=True)
        return self

    def write(self, n: int, arrays: dict[str, np.ndarray]) -> None:
        """Write chunk ``n`` (every field of :data:`CHUNK_FIELDS`)."""
        for f in CHUNK_FIELDS:
            np.save(self.folder / f"c{n:06d}.{f}.npy", np.ascontiguousarray(arrays[f]),
                    allow_pickle=False)

    def read(self, n: int, field: str, mmap: bool = True) -> np.ndarray:
        """One field of chunk ``n`` (memory-mapped by default)."""
        return np.load(self.folder / f"c{n:06d}.{field}.npy", mmap_mode="r" if mmap else None,
                       allow_pickle=False)

    def remove(self) -> None:
        """Delete the spool."""
        shutil.rmtree(self.folder, ignore_errors=True)
