"""Opening scan sources by path: format detection, chaining, and packed batches.

Every reader (:class:`imac.io.carmen.CarmenReader`, :class:`imac.io.rosbag.RosbagReader`) is
a re-iterable object: ``iter(reader)`` opens the file and yields :class:`imac.Scan` objects
in file order, ``reader.batches()`` yields packed :class:`Batch` arrays that
:meth:`imac.IMacMap.integrate_arrays` accepts directly, and ``reader.stats`` holds the counts
of the last pass (scans read, lines or messages skipped by reason).

Example:
    >>> from imac import IMacMap
    >>> from imac.io import open_scans, iter_batches
    >>> m = IMacMap()
    >>> for b in iter_batches(open_scans("fr079_corrected.log.gz")):  # doctest: +SKIP
    ...     m.integrate_arrays(*b.arrays())
"""

from __future__ import annotations

import math
import os
import queue
import threading
from collections import Counter
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple, Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt

from ..errors import InputError
from ..scan import Scan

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

DEFAULT_BATCH_BEAMS = 1 << 18
"""Default beams per packed batch (the same as :meth:`imac.IMacMap.integrate_many`)."""

_CARMEN_SUFFIXES = (".log", ".clf", ".gz", ".txt", ".carmen")
_ROS2_SUFFIXES = (".mcap", ".db3")


class ReaderWarning(UserWarning):
    """A reader skipped data or met something odd (timestamps, malformed lines) but went on."""


@dataclass
class ReaderStats:
    """Counts of one pass over a source (reset at the start of each pass).

    Attributes:
        path: the file or folder read.
        scans: scans yielded.
        lines: lines read (CARMEN) or messages read (bags).
        skipped: skipped lines/messages by reason, e.g. ``{"ODOM": 9725, "malformed": 2}``.
        nohit_range: the no-hit cut-off used (m; ``inf`` when none), CARMEN only.
        time_backsteps: times a scan's timestamp was smaller than the previous scan's.
        time_repeats: times a scan's timestamp equalled the previous scan's.
        first_time, last_time: timestamps (s) of the first and last scan yielded.
        complete: True once the pass reached the end of the source.
    """

    path: str = ""
    scans: int = 0
    lines: int = 0
    skipped: Counter[str] = field(default_factory=Counter)
    nohit_range: float = math.inf
    time_backsteps: int = 0
    time_repeats: int = 0
    first_time: float = math.nan
    last_time: float = math.nan
    complete: bool = False

    def merged(self, other: ReaderStats) -> ReaderStats:
        """The sum of two passes (for chained sources)."""
        out = ReaderStats(
            path=f"{self.path}, {other.path}" if self.path else other.path,
            scans=self.scans + other.scans,
            lines=self.lines + other.lines,
            skipped=self.skipped + other.skipped,
            nohit_range=other.nohit_range,
            time_backsteps=self.time_backsteps + other.time_backsteps,
            time_repeats=self.time_repeats + other.time_repeats,
            first_time=self.first_time if self.scans else other.first_time,
            last_time=other.last_time if other.scans else self.last_time,
            complete=other.complete,
        )
        return out


class Batch(NamedTuple):
    """A packed batch of ``K`` scans with ``B`` beams in all.

    ``imap.integrate_arrays(*batch.arrays())`` integrates it (the first six fields are the
    arguments of :meth:`imac.IMacMap.integrate_arrays`, in order).

    Attributes:
        poses: ``(K, 3)`` float64 sensor poses ``(x m, y m, theta rad)``.
        offsets: ``(K + 1,)`` int64; scan ``k`` owns beams ``offsets[k]:offsets[k + 1]``.
        angles: ``(B,)`` float64 beam bearings in the sensor frame (rad).
        ranges: ``(B,)`` float64 ranges (m); NaN / +inf kept.
        range_min: ``(K,)`` float64 per-scan minimum range (m).
        range_max: ``(K,)`` float64 per-scan sensor maximum (m; inf when unknown).
        times: ``(K,)`` float64 timestamps (s).
    """

    poses: npt.NDArray[np.float64]
    offsets: npt.NDArray[np.int64]
    angles: npt.NDArray[np.float64]
    ranges: npt.NDArray[np.float64]
    range_min: npt.NDArray[np.float64]
    range_max: npt.NDArray[np.float64]
    times: npt.NDArray[np.float64]

    @property
    def n_scans(self) -> int:
        """Number of scans ``K``."""
        return int(self.poses.shape[0])

    def arrays(self) -> tuple[np.ndarray, ...]:
        """``(poses, offsets, angles, ranges, range_min, range_max)`` for ``integrate_arrays``."""
        return (self.poses, self.offsets, self.angles, self.ranges, self.range_min,
                self.range_max)

    def scans(self) -> list[Scan]:
        """The batch unpacked into :class:`imac.Scan` objects."""
        out = []
        for k in range(self.n_scans):
            a, b = int(self.offsets[k]), int(self.offsets[k + 1])
            out.append(Scan(time=float(self.times[k]), pose=tuple(self.poses[k]),
                            angles=self.angles[a:b], ranges=self.ranges[a:b],
                            range_min=float(self.range_min[k]),
                            range_max=float(self.range_max[k])))
        return out


@runtime_checkable
class ScanSource(Protocol):
    """What every reader offers: re-iterable scans, packed batches and pass statistics."""

    stats: ReaderStats

    def __iter__(self) -> Iterator[Scan]: ...

    def batches(self, max_beams: int = DEFAULT_BATCH_BEAMS) -> Iterator[Batch]: ...


def pack_scans(scans: Sequence[Scan]) -> Batch:
    """Pack scans into one :class:`Batch` (generic path; readers may build batches faster)."""
    k = len(scans)
    offsets = np.zeros(k + 1, np.int64)
    if k:
        np.cumsum([s.n_beams for s in scans], out=offsets[1:])
    return Batch(
        poses=np.array([s.pose for s in scans], dtype=np.float64).reshape(k, 3),
        offsets=offsets,
        angles=np.concatenate([s.angles for s in scans]) if k else np.zeros(0),
        ranges=np.concatenate([s.ranges for s in scans]) if k else np.zeros(0),
        range_min=np.array([s.range_min for s in scans], dtype=np.float64),
        range_max=np.array([s.range_max for s in scans], dtype=np.float64),
        times=np.array([s.time for s in scans], dtype=np.float64),
    )


def batches_from_scans(scans: Iterable[Scan], max_beams: int = DEFAULT_BATCH_BEAMS
                       ) -> Iterator[Batch]:
    """Group scans in order into batches of at least ``max_beams`` beams (the last smaller)."""
    buf: list[Scan] = []
    beams = 0
    for s in scans:
        buf.append(s)
        beams += s.n_beams
        if beams >= max_beams:
            yield pack_scans(buf)
            buf, beams = [], 0
    if buf:
        yield pack_scans(buf)


def iter_batches(source: ScanSource | Iterable[Scan], max_beams: int = DEFAULT_BATCH_BEAMS
                 ) -> Iterator[Batch]:
    """Packed batches from any source: the reader's fast path if it has one, else generic.

    Args:
        source: a reader from :func:`open_scans` / :func:`open_many`, or any iterable of
            :class:`imac.Scan`.
        max_beams: a batch is closed once it holds at least this many beams.

    Yields:
        :class:`Batch` objects in scan order.
    """
    fast = getattr(source, "batches", None)
    if callable(fast):
        yield from fast(max_beams)
    else:
        yield from batches_from_scans(source, max_beams)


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


_CARMEN_OPTIONS = frozenset({
    "nohit_range", "fov", "start", "linspace", "laser_offset", "strict", "messages",
    "range_min", "detect_scans"})
_ROSBAG_OPTIONS = frozenset({
    "topic", "pose", "fixed_frame", "odom_topic", "laser_offset", "tf_tolerance", "stamp",
    "strict"})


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
    if fmt == "carmen":
        _check_options(options, _CARMEN_OPTIONS, "CARMEN")
        from .carmen import CarmenReader
        return CarmenReader(path, **options)
    if fmt == "rosbag":
        _check_options(options, _ROSBAG_OPTIONS, "rosbag")
        from .rosbag import RosbagReader
        return RosbagReader(path, **options)
    raise InputError(f"{path}: unknown format {fmt!r}; use 'carmen' or 'rosbag'")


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


class TimeOrderCheck:
    """Counts timestamps that step backwards or repeat; warns once per pass at the end.

    File order is always kept: the model steps once per scan, so order, not time, matters.
    """

    def __init__(self, stats: ReaderStats) -> None:
        self.stats = stats
        self._last = math.nan
        self._nonzero = False
        self._first_where = ""

    def update(self, t: float, where: str) -> None:
        """Record the timestamp ``t`` (s) of the next scan, found at ``where`` (file:line)."""
        st = self.stats
        if st.scans == 0:
            st.first_time = t
        elif t < self._last:
            st.time_backsteps += 1
            self._first_where = self._first_where or where
        elif t == self._last:
            st.time_repeats += 1
            self._first_where = self._first_where or where
        if t != 0.0:
            self._nonzero = True
        self._last = t
        st.last_time = t

    def finish(self) -> None:
        """Emit the one :class:`ReaderWarning` of this pass, if any timestamp was odd."""
        import warnings

        st = self.stats
        if st.scans > 1 and not self._nonzero:
            warnings.warn(f"{st.path}: all {st.scans} scan timestamps are zero; "
                          "kept file order", ReaderWarning, stacklevel=3)
        elif st.time_backsteps or st.time_repeats:
            warnings.warn(
                f"{st.path}: scan timestamps are not increasing ({st.time_backsteps} backward "
                f"step(s), {st.time_repeats} repeat(s); first at {self._first_where}); kept "
                "file order", ReaderWarning, stacklevel=3)


def prefetch(items: Iterable[Any], depth: int = 2) -> Iterator[Any]:
    """Iterate ``items`` in a background thread, up to ``depth`` items ahead.

    The integration kernel releases the GIL, so parsing the next batch overlaps with
    integrating this one. Items arrive in order; an exception in the producer is raised in the
    consumer; stopping the consumer (break, exception, Ctrl-C) stops the producer.
    """
    q: queue.Queue[tuple[str, Any]] = queue.Queue(maxsize=max(1, depth))
    stop = threading.Event()

    def put(entry: tuple[str, Any]) -> bool:
        while not stop.is_set():
            try:
                q.put(entry, timeout=0.1)
                return True
            except queue.Full:
                continue
        return False

    def work() -> None:
        try:
            for item in items:
                if not put(("item", item)):
                    return
            put(("end", None))
        except BaseException as exc:  # handed to the consumer, raised there
            put(("error", exc))

    thread = threading.Thread(target=work, name="imac-prefetch", daemon=True)
    thread.start()
    try:
        while True:
            kind, value = q.get()
            if kind == "item":
                yield value
            elif kind == "error":
                raise value
            else:
                return
    finally:
        stop.set()
        thread.join(timeout=5.0)
