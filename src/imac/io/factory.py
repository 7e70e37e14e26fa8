"""Opening scan sources by path: format detection, dispatch to a reader, chaining.

Every reader (:class:`imac.io.carmen.CarmenReader`, :class:`imac.io.rosbag.RosbagReader`) is
a re-iterable object: ``iter(reader)`` opens the file and yields :class:`imac.Scan` objects
in file order, ``reader.batches()`` yields packed :class:`imac.io.base.Batch` arrays that
:meth:`imac.IMacMap.integrate_arrays` accepts directly, and ``reader.stats`` holds the counts
of the last pass (scans read, lines or messages skipped by reason). The options each reader
takes are its constructor's keyword arguments (:func:`reader_options`), not a table here.

Example:
    >>> from imac import IMacMap
    >>> from imac.io import open_scans, iter_batches
    >>> m = IMacMap()
    >>> for b in iter_batches(open_scans("fr079_corrected.log.gz")):  # doctest: +SKIP
    ...     m.integrate_arrays(*b.arrays())
"""

from __future__ import annotations

import inspect
import os
from collections.abc import Iterable, Iterator, Sequence
from functools import cache
from pathlib import Path
from typing import Any

from ..errors import InputError
from ..scan import Scan
from .base import DEFAULT_BATCH_BEAMS, Batch, ReaderStats, ScanSource, iter_batches

__all__ = ["ChainedSource", "detect_format", "open_many", "open_scans", "reader_class",
           "reader_options"]

_CARMEN_SUFFIXES = (".log", ".clf", ".gz", ".txt", ".carmen")
_ROS2_SUFFIXES = (".mcap", ".db3")


def detect_format(path: str | os.PathLike[str]) -> str:
    """``"carmen"`` or ``"rosbag"`` for a path, from its name and (for folders) contents.

    ``.log``, ``.clf``, ``.gz`` (also ``.log.gz``, ``.clf.gz``), ``.txt``, ``.carmen``: CARMEN.
    ``.bag`` (ROS1), ``.mcap`` / ``.db3`` (ROS2 storage files) and folders holding a
    ``metadata.yaml`` or ``.mcap`` / ``.db3`` files (ROS2 bags): rosbag.

    Raises:
        InputError: the path does not exist or its format cannot be told from its name.
    """
    p = Path(path)
    if not p.exists():
        raise InputError(f"{p}: no such file or folder")
    if p.is_dir():
        if (p / "metadata.yaml").is_file() or any(
                c.suffix in _ROS2_SUFFIXES for c in p.iterdir()):
            return "rosbag"
        raise InputError(f"{p}: a folder that is not a ROS2 bag (no metadata.yaml, .mcap or .db3)")
    name = p.name.lower()
    if name.endswith(".bag") or name.endswith(_ROS2_SUFFIXES):
        return "rosbag"
    if name.endswith(_CARMEN_SUFFIXES):
        return "carmen"
    raise InputError(
        f"{p}: cannot tell the format from the name (expected .log/.clf[.gz] for CARMEN, "
        ".bag/.mcap/.db3 or a ROS2 bag folder); choose with --format carmen|rosbag "
        "(Python: format=...)")


def reader_class(fmt: str) -> type:
    """The reader class of a format (``"carmen"`` or ``"rosbag"``)."""
    if fmt == "carmen":
        from .carmen import CarmenReader
        return CarmenReader
    if fmt == "rosbag":
        from .rosbag import RosbagReader
        return RosbagReader
    raise InputError(f"unknown format {fmt!r}; use 'carmen' or 'rosbag'")


@cache
def reader_options(fmt: str) -> frozenset[str]:
    """The option names a format's reader takes: its constructor's keyword-only arguments."""
    sig = inspect.signature(reader_class(fmt).__init__)
    return frozenset(n for n, p in sig.parameters.items()
                     if p.kind is inspect.Parameter.KEYWORD_ONLY)


def open_scans(path: str | os.PathLike[str], *, format: str | None = None,
               **options: Any) -> ScanSource:
    """Open a log or bag as a re-iterable scan source.

    Args:
        path: a CARMEN log (``.log``, ``.clf``, gzipped or not), a ROS1 ``.bag``, a ROS2 bag
            folder or a bare ``.mcap`` / ``.db3`` file.
        format: ``"carmen"`` or ``"rosbag"`` to override detection from the name.
        **options: passed to the reader.

            CARMEN (:class:`imac.io.carmen.CarmenReader`): ``nohit_range`` (m, None =
            detect from the data, ``inf`` = none), ``fov`` and ``start`` (rad, FLASER beam
            geometry, default CARMEN's guess from the beam count and -pi/2), ``linspace``
            (bool), ``laser_offset`` (m or ``(x, y, theta)`` or ``"param"``), ``strict``
            (bool), ``messages`` (laser message types to read), ``range_min`` (m, default
            1 mm), ``detect_scans`` (int).

            Bags (:class:`imac.io.rosbag.RosbagReader`): ``topic`` (LaserScan topic),
            ``pose`` (fixed sensor pose ``(x, y, theta)``), ``fixed_frame`` (TF frame, default
            ``map`` else ``odom``), ``odom_topic`` (nav_msgs/Odometry topic),
            ``laser_offset`` (base->laser ``(x, y, theta)``), ``tf_tolerance`` (s),
            ``stamp`` (``"header"`` or ``"receive"``), ``strict`` (bool).

    Returns:
        A reader: iterate it for :class:`imac.Scan` objects, call ``.batches()`` for packed
        arrays, read ``.stats`` after a pass.

    Raises:
        InputError: unknown format, unknown option, missing file.
    """
    fmt = format if format is not None else detect_format(path)
    if fmt in ("ros1", "ros2", "bag", "mcap"):
        fmt = "rosbag"
    if fmt not in ("carmen", "rosbag"):
        raise InputError(f"{path}: unknown format {fmt!r}; use 'carmen' or 'rosbag'")
    _check_options(options, reader_options(fmt), "CARMEN" if fmt == "carmen" else "rosbag")
    return reader_class(fmt)(path, **options)


def _check_options(options: dict[str, Any], allowed: frozenset[str], what: str) -> None:
    bad = sorted(set(options) - allowed)
    if bad:
        raise InputError(f"unknown {what} reader option(s) {', '.join(bad)}; "
                         f"known: {', '.join(sorted(allowed))}")


class ChainedSource:
    """Several sources read one after the other, in the order given.

    Attributes:
        sources: the underlying readers.
        stats: the merged statistics of the last pass.
    """

    def __init__(self, sources: Sequence[ScanSource]) -> None:
        self.sources = list(sources)
        self.stats = ReaderStats()

    def __iter__(self) -> Iterator[Scan]:
        self.stats = ReaderStats()
        for src in self.sources:
            yield from src
            self.stats = self.stats.merged(src.stats)

    def batches(self, max_beams: int = DEFAULT_BATCH_BEAMS) -> Iterator[Batch]:
        """Packed batches of every source in turn (a batch never spans two files)."""
        self.stats = ReaderStats()
        for src in self.sources:
            yield from iter_batches(src, max_beams)
            self.stats = self.stats.merged(src.stats)


def open_many(paths: Iterable[str | os.PathLike[str]], *, format: str | None = None,
              **options: Any) -> ChainedSource:
    """Open several logs/bags as one source that reads them in the order given.

    Args:
        paths: the files or bag folders.
        format, options: as for :func:`open_scans`, applied to every path.

    Raises:
        InputError: no path given, or any path fails :func:`open_scans`.
    """
    sources = [open_scans(p, format=format, **options) for p in paths]
    if not sources:
        raise InputError("no input file given")
    return ChainedSource(sources)
