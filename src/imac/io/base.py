"""The readers' common types: packed batches, pass statistics, the source protocol, the
generic packers and the time-order check. Every reader imports from here; nothing here
imports a reader (the arrows point one way: readers -> base, factory -> readers)."""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt

from ..scan import Scan

__all__ = [
    "DEFAULT_BATCH_BEAMS",
    "Batch",
    "ReaderStats",
    "ReaderWarning",
    "ScanSource",
    "TimeOrderCheck",
    "batches_from_scans",
    "iter_batches",
    "pack_scans",
]

DEFAULT_BATCH_BEAMS = 1 << 18
"""Default beams per packed batch (the same as :meth:`imac.IMacMap.integrate_many`)."""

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
