"""Data readers: CARMEN logs and ROS bags as streams of :class:`imac.Scan` or packed batches.

Example:
    >>> from imac import IMacMap
    >>> from imac.io import open_scans, iter_batches
    >>> src = open_scans("fr079_corrected.log.gz")            # doctest: +SKIP
    >>> m = IMacMap()
    >>> for batch in iter_batches(src):                        # doctest: +SKIP
    ...     m.integrate_arrays(*batch.arrays())
    >>> src.stats.scans, src.stats.nohit_range                 # doctest: +SKIP
    (4791, 81.91)

:func:`open_scans` picks the reader from the path (``.log``/``.clf``/``.gz`` -> CARMEN,
``.bag`` -> ROS1, ROS2 bag folder / ``.mcap`` / ``.db3`` -> ROS2) or from ``format=``;
:func:`open_many` chains several files in order.

Layout (imports point one way): :mod:`imac.io.base` (batches, stats, the source protocol,
packers), :mod:`imac.io.carmen` and :mod:`imac.io.rosbag` (the readers, on base;
:mod:`imac.io.tf` is the bag reader's TF library), :mod:`imac.io.factory` (format detection,
dispatch, chaining; reader options from the readers' signatures) and
:mod:`imac.io.prefetch` (a batch ahead, in a thread: its function ``prefetch`` is
re-exported here as :func:`read_ahead`, so that ``imac.io.prefetch`` names the module).
"""

from __future__ import annotations

from .base import (
    DEFAULT_BATCH_BEAMS,
    Batch,
    ReaderStats,
    ReaderWarning,
    ScanSource,
    iter_batches,
    pack_scans,
)
from .carmen import CarmenReader, detect_nohit_range
from .factory import ChainedSource, detect_format, open_many, open_scans, reader_options
from .prefetch import prefetch as read_ahead  # ``imac.io.prefetch`` stays the module
from .rosbag import RosbagReader

__all__ = [
    "DEFAULT_BATCH_BEAMS",
    "Batch",
    "CarmenReader",
    "ChainedSource",
    "ReaderStats",
    "ReaderWarning",
    "RosbagReader",
    "ScanSource",
    "detect_format",
    "detect_nohit_range",
    "iter_batches",
    "open_many",
    "open_scans",
    "pack_scans",
    "read_ahead",
    "reader_options",
]
