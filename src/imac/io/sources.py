"""Compatibility: the names this module held before the readers were split, re-exported.

New code imports from :mod:`imac.io` (or :mod:`imac.io.base`, :mod:`imac.io.factory`,
:mod:`imac.io.prefetch`).
"""

from __future__ import annotations

from .base import (
    DEFAULT_BATCH_BEAMS,
    Batch,
    ReaderStats,
    ReaderWarning,
    ScanSource,
    TimeOrderCheck,
    batches_from_scans,
    iter_batches,
    pack_scans,
)
from .factory import ChainedSource, detect_format, open_many, open_scans
from .prefetch import prefetch

__all__ = [
    "DEFAULT_BATCH_BEAMS",
    "Batch",
    "ChainedSource",
    "ReaderStats",
    "ReaderWarning",
    "ScanSource",
    "TimeOrderCheck",
    "batches_from_scans",
    "detect_format",
    "iter_batches",
    "open_many",
    "open_scans",
    "pack_scans",
    "prefetch",
]
