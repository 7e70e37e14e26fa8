"""CARMEN log reader (``.log``, ``.clf``, gzipped or not), streamed line by line.

Messages read (one per line, tokens separated by white space, ``#`` comments):

``FLASER`` / ``RLASER`` ``n r1..rn x y theta odom_x odom_y odom_theta ts host lts``
    ``n + 11`` tokens, or ``n + 10`` / ``n + 9`` / ``n + 8`` (logs without ``lts``, without
    ``host lts``, without any time: the time is then NaN). The first pose is the laser's pose
    (where the beams start). The old format carries no angles: as CARMEN's own reader
    (``readlog.c``: start ``-pi/2``, ``carmen_laser_guess_angle_increment``), beam ``i`` lies
    at ``-pi/2 + i * inc`` with ``inc`` = 1 degree for 180/181 beams, 0.5 degree for 360/361,
    0.25 degree for 400/401 (a 100-degree SICK mode) and ``pi / (n - 1)`` otherwise. For 180
    and 360 beams this is ``-pi/2 + i*pi/n``, which fits the Freiburg/Intel corrected logs
    best. ``fov=`` gives ``start + i * fov / n`` instead, ``linspace=True``
    ``linspace(start, start + fov, n)``. ``laser_offset`` (default 0) is composed onto this
    pose, for logs
    whose first pose is really the robot's; the Freiburg 079 corrected log says
    ``robot_frontlaser_offset -0.04`` in a PARAM line, yet its poses fit offset 0 best, so
    the PARAM value is used only when asked for (``laser_offset="param"``).

``ROBOTLASER1`` ``laser_type start_angle fov angular_res max_range accuracy remission_mode
n r1..rn m v1..vm laser_x laser_y laser_theta robot_x robot_y robot_theta tv rv
forward_safety side_safety turn_axis ts host lts``
    ``n + m + 24`` tokens (or ``n + m + 22`` without ``host lts``).
    Beam ``i`` lies at ``start_angle + i * angular_res`` (CARMEN's own convention; for a
    180-degree SICK with 181 beams ``angular_res = fov / (n - 1)``). When ``angular_res`` is
    not positive and finite, ``fov / (n - 1)`` is used. The laser pose is where beams start
    (no offset applied) and ``max_range`` becomes :attr:`imac.Scan.range_max`.

Everything else (``ODOM``, ``PARAM``, ``NEFF``, ``SYNC``, ``TRUEPOS``, unknown types) is
skipped and counted in :attr:`CarmenReader.stats`.

No-hit cut-off: readings at or beyond ``nohit_range`` become ``+inf`` (no return). With
``nohit_range=None`` it is detected from the first ``detect_scans`` scans: the largest
finite reading, if it occurs at least ``max(2, min(0.1 % of the readings, 100))`` times (a
saturated sensor maximum such as 81.83, 81.91, 50.0 or 32.767), else no cut-off.

Timestamps (``ipc_timestamp``) are kept as written, in file order; if they step backwards,
repeat or are all zero, one :class:`imac.io.base.ReaderWarning` says so at the end of the
pass. Malformed laser lines (wrong token count, non-numbers, beam counts < 1 or > 100000,
non-finite poses, ROBOTLASER beam angles that overflow) are skipped with one counted warning
naming the first ``file:line``, or raise :class:`imac.InputError` with ``strict=True``.
"""

from __future__ import annotations

import gzip
import io
import itertools
import math
import os
import re
import stat
import warnings
import zlib
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import IO, NamedTuple

import numba
import numpy as np

from ..errors import InputError
from ..scan import Scan
from .base import (
    DEFAULT_BATCH_BEAMS,
    Batch,
    ReaderStats,
    ReaderWarning,
    TimeOrderCheck,
)

__all__ = ["LASER_MESSAGES", "MAX_BEAMS", "CarmenReader", "carmen_angle_increment",
           "detect_nohit_range"]

LASER_MESSAGES = ("FLASER", "RLASER", "ROBOTLASER1", "ROBOTLASER2")
"""Laser message types this reader understands."""

MAX_BEAMS = 100_000
"""Beam counts above this are taken as a malformed line."""

MAX_LINE_BYTES = 1 << 22
"""Lines longer than this (4 MiB; 100,000 beams with remissions take about 2 MB) are
malformed: skipped (counted) without being held in memory whole."""

_OLD_STYLE = frozenset({"FLASER", "RLASER"})
_NAME = re.compile(r"^[A-Z][A-Z0-9_]{0,31}$")
_MAX_REASONS = 64


class _Malformed(Exception):
    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(detail)
        self.reason = reason


class _Record(NamedTuple):
    lineno: int
    time: float
    pose: tuple[float, float, float]
    angles: np.ndarray
    ranges: np.ndarray
    range_max: float


class CarmenReader:
    """A CARMEN log as a re-iterable source of :class:`imac.Scan`.

    Args:
        path: the log file; gzip is recognised by its magic bytes, not by its name.
        nohit_range: readings at or beyond this (m) become +inf; None detects it from the
            data (see the module docstring); ``math.inf`` disables it.
        fov: field of view of FLASER/RLASER scans (rad); None (default): CARMEN's guess of
            the angle increment from the beam count (see the module docstring).
        start: bearing of the first FLASER/RLASER beam (rad, CCW, 0 = forward).
        linspace: FLASER/RLASER beams at ``linspace(start, start + fov, n)`` (``fov``
            default pi).
        laser_offset: pose of the laser in the frame of an FLASER/RLASER line's first pose:
            a forward offset in m, ``(x m, y m, theta rad)``, or ``"param"`` to read
            ``robot_frontlaser_offset`` / ``robot_rearlaser_offset`` from PARAM lines.
            Default 0: the first pose is taken to be the laser's own.
        strict: raise :class:`imac.InputError` on the first malformed laser line.
        messages: laser message types to read (any of :data:`LASER_MESSAGES`).
        range_min: readings below this (m) are dropped by the map (:attr:`Scan.range_min`);
            the default 1 mm drops CARMEN's 0 readings, an error code, not an obstacle.
        detect_scans: scans read to detect the no-hit cut-off.

    Attributes:
        path: the log.
        stats: :class:`imac.io.base.ReaderStats` of the last (or current) pass.
    """

    def __init__(self, path: str | os.PathLike[str], *, nohit_range: float | None = None,
                 fov: float | None = None, start: float = -math.pi / 2,
                 linspace: bool = False,
                 laser_offset: float | Sequence[float] | str = 0.0, strict: bool = False,
                 messages: Sequence[str] = LASER_MESSAGES,
                 range_min: float = 1e-3, detect_scans: int = 2000) -> None:
        self.path = Path(path)
        if not self.path.exists():
            raise InputError(f"{self.path}: no such file")
        if self.path.is_dir():
            raise InputError(f"{self.path}: is a folder, not a CARMEN log")
        if nohit_range is not None and not (float(nohit_range) > 0):
            raise InputError(f"nohit_range must be > 0 m or None, got {nohit_range}")
        if (fov is not None and not (math.isfinite(fov) and fov > 0)) or not math.isfinite(start):
            raise InputError(f"fov must be finite and > 0 and start finite (rad), got "
                             f"fov={fov}, start={start}")
        unknown = [m for m in messages if m not in LASER_MESSAGES]
        if unknown or not messages:
            raise InputError(f"messages must be among {', '.join(LASER_MESSAGES)}, "
                             f"got {list(messages)}")
        self.nohit_range = None if nohit_range is None else float(nohit_range)
        self.fov = None if fov is None else float(fov)
        self.start = float(start)
        self.linspace = bool(linspace)
        self.strict = bool(strict)
        self.messages = frozenset(messages)
        self.range_min = float(range_min)
        self.detect_scans = int(detect_scans)
        self._offset_param = isinstance(laser_offset, str)
        if isinstance(laser_offset, str):
            if laser_offset != "param":
                raise InputError(f"laser_offset must be metres, (x, y, theta) or 'param', "
                                 f"got {laser_offset!r}")
            self._offset = {"FLASER": (0.0, 0.0, 0.0), "RLASER": (0.0, 0.0, 0.0)}
        else:
            off = _offset_tuple(laser_offset)
            self._offset = {"FLASER": off, "RLASER": off}
        self._angle_cache: dict[tuple[float, float, int, bool], np.ndarray] = {}
        self._detected: float | None = None
        try:
            self._seekable = stat.S_ISREG(os.stat(self.path).st_mode)
        except OSError:
            self._seekable = False
        self._consumed = False
        self._first_bad = ""
        self.stats = ReaderStats(path=str(self.path))

    # ----------------------------------------------------------------- public API
    def nohit_cutoff(self) -> float:
        """The no-hit cut-off (m) in use: the given one, or the one detected from the data.

        For a regular file not yet read this reads its first ``detect_scans`` scans; a pipe
        or FIFO is read once, so there it is known only after (or during) the pass.
        """
        if self.nohit_range is not None:
            return self.nohit_range
        if self._detected is None:
            if not self._seekable:
                raise InputError(f"{self.path}: a pipe is read once; its no-hit cut-off is "
                                 "detected during the pass (give nohit_range= to fix it)")
            self._detected = self._detect()
        return self._detected

    def __iter__(self) -> Iterator[Scan]:
        rmin = self.range_min
        for rec in self._pass():
            yield Scan(time=rec.time, pose=rec.pose, angles=rec.angles, ranges=rec.ranges,
                       range_min=rmin, range_max=rec.range_max)

    def batches(self, max_beams: int = DEFAULT_BATCH_BEAMS) -> Iterator[Batch]:
        """Packed :class:`imac.io.base.Batch` arrays, built without Scan objects.

        Args:
            max_beams: a batch is closed once it holds at least this many beams.
        """
        recs: list[_Record] = []
        beams = 0
        for rec in self._pass():
            recs.append(rec)
            beams += rec.ranges.size
            if beams >= max_beams:
                yield self._pack(recs)
                recs, beams = [], 0
        if recs:
            yield self._pack(recs)

    # ------------------------------------------------------------------ internals
    def _pack(self, recs: list[_Record]) -> Batch:
        k = len(recs)
        offsets = np.zeros(k + 1, np.int64)
        np.cumsum([r.ranges.size for r in recs], out=offsets[1:])
        return Batch(
            poses=np.array([r.pose for r in recs], dtype=np.float64),
            offsets=offsets,
            angles=np.concatenate([r.angles for r in recs]),
            ranges=np.concatenate([r.ranges for r in recs]),
            range_min=np.full(k, self.range_min),
            range_max=np.array([r.range_max for r in recs], dtype=np.float64),
            times=np.array([r.time for r in recs], dtype=np.float64),
        )

    def _pass(self) -> Iterator[_Record]:
        """One full pass: records with the cut-off applied, stats and warnings kept.

        The file is opened once: when the cut-off is to be detected, the first
        ``detect_scans`` records are parsed, held, used for the detection and then yielded,
        so a pipe or FIFO loses no scan and a long file is not read twice.
        """
        if not self._seekable:
            if self._consumed:
                raise InputError(f"{self.path}: a pipe or FIFO can be read only once")
            self._consumed = True
        self.stats = stats = ReaderStats(path=str(self.path))
        records = self._records(stats)
        head: list[_Record] = []
        if self.nohit_range is not None:
            cut = self.nohit_range
        elif self._detected is not None:
            cut = self._detected
        else:
            head = list(itertools.islice(records, max(self.detect_scans, 1)))
            cut = self._detected = detect_nohit_range([r.ranges for r in head])
        stats.nohit_range = cut
        times = TimeOrderCheck(stats)
        path = self.path
        for rec in itertools.chain(head, records):
            if cut < math.inf:
                r = rec.ranges
                r[r >= cut] = np.inf
            times.update(rec.time, f"{path}:{rec.lineno}")
            stats.scans += 1
            yield rec
        head = []
        stats.complete = True
        if stats.scans == 0:
            first = f"; first: {self._first_bad}" if self._first_bad else ""
            raise InputError(f"{path}: no usable laser scan ({_describe_skips(stats)}){first}")
        self._warn_malformed(stats)
        times.finish()

    def _detect(self) -> float:
        st = ReaderStats(path=str(self.path))
        values = [r.ranges for _, r in zip(range(max(self.detect_scans, 1)),
                                           self._records(st), strict=False)]
        return detect_nohit_range(values)

    def _warn_malformed(self, stats: ReaderStats) -> None:
        bad = {k[len("malformed:"):]: v for k, v in stats.skipped.items()
               if k.startswith("malformed:")}
        if bad:
            total = sum(bad.values())
            reasons = ", ".join(f"{k}: {v}" for k, v in sorted(bad.items()))
            warnings.warn(f"{self.path}: skipped {total} malformed laser line(s) ({reasons}); "
                          f"first at {self._first_bad}", ReaderWarning, stacklevel=4)

    def _open(self) -> IO[bytes]:
        """Open the log once (a pipe, FIFO or ``/dev/stdin`` too): gzip told by peeking."""
        try:
            raw = open(self.path, "rb", buffering=1 << 20)  # noqa: SIM115
            magic = raw.peek(2)[:2]
        except OSError as e:
            raise InputError(f"{self.path}: cannot read ({e.strerror or e})") from None
        buf: IO[bytes]
        if magic == b"\x1f\x8b":
            buf = io.BufferedReader(gzip.GzipFile(fileobj=raw, mode="rb"),  # type: ignore[arg-type]
                                    buffer_size=1 << 20)
        else:
            buf = raw
        try:
            head = buf.peek(8192)[:8192]  # type: ignore[attr-defined]
        except (EOFError, OSError, zlib.error) as e:
            buf.close()
            raw.close()
            raise InputError(f"{self.path}:1: corrupt or truncated gzip data ({e})") from None
        if _looks_binary(head):
            buf.close()
            raw.close()
            raise InputError(f"{self.path}: binary data, not a CARMEN text log")
        self._raw = raw
        return buf

    def _records(self, stats: ReaderStats) -> Iterator[_Record]:
        """Parse the file; raw ranges (no cut-off); counts into ``stats``."""
        skipped = stats.skipped
        messages = {m.encode(): m for m in self.messages}
        strict = self.strict
        self._first_bad = ""
        lineno = 0
        fh = self._open()
        readline = fh.readline
        cap = MAX_LINE_BYTES
        try:
            while True:
                try:
                    line = readline(cap)
                    if not line:
                        break
                    if len(line) == cap and not line.endswith(b"\n"):
                        while True:  # the rest of an over-long line, in pieces
                            more = readline(cap)
                            if not more or more.endswith(b"\n"):
                                break
                        lineno += 1
                        where = f"{self.path}:{lineno}"
                        if strict:
                            raise InputError(f"{where}: line longer than {cap:,} bytes")
                        skipped["malformed:line too long"] += 1
                        if not self._first_bad:
                            self._first_bad = f"{where}: line longer than {cap:,} bytes"
                        continue
                except (EOFError, OSError, zlib.error) as e:
                    raise InputError(f"{self.path}:{lineno + 1}: corrupt or truncated gzip "
                                     f"data ({e})") from None
                lineno += 1
                if lineno == 1 and line.startswith(b"\xef\xbb\xbf"):
                    line = line[3:]  # a UTF-8 byte order mark
                parts = line.split(None, 1)
                if not parts:
                    skipped["blank"] += 1
                    continue
                bkind = parts[0]
                kind = messages.get(bkind)
                if kind is None:
                    if bkind[:1] == b"#":
                        skipped["comment"] += 1
                        continue
                    name = bkind.decode("utf-8", "replace")
                    if name == "PARAM" and self._offset_param:
                        self._param(line.decode("utf-8", "replace").split())
                    if _NAME.match(name) and (name in skipped or len(skipped) < _MAX_REASONS):
                        skipped[name] += 1
                    else:
                        skipped["unknown"] += 1
                    continue
                rec = self._fast(kind, line, lineno)
                if rec is None:
                    tok = line.decode("utf-8", "replace").split()
                    try:
                        if kind in _OLD_STYLE:
                            rec = self._old_style(kind, tok, lineno)
                        else:
                            rec = self._robotlaser(tok, lineno)
                    except _Malformed as e:
                        where = f"{self.path}:{lineno}"
                        if strict:
                            raise InputError(f"{where}: {kind}: {e}") from None
                        skipped["malformed:" + e.reason] += 1
                        if not self._first_bad:
                            self._first_bad = f"{where}: {e}"
                        continue
                yield rec
        finally:
            stats.lines = lineno
            fh.close()
            self._raw.close()

    def _fast(self, kind: str, line: bytes, lineno: int) -> _Record | None:
        """Parse a well-formed laser line with the compiled scanner; None: use the slow path.

        The slow path handles everything unusual (very long mantissas, non-finite poses,
        malformed lines) and names the problem; both give bit-identical numbers.
        """
        out = np.empty(len(line) // 2 + 2)
        nnum, ntok = _scan_numbers(np.frombuffer(line, np.uint8), out)
        if kind in _OLD_STYLE:
            if nnum < 1:
                return None
            nf = out[0]
            if not (1 <= nf <= MAX_BEAMS) or nf != int(nf):
                return None
            n = int(nf)
            # n + 9 tokens: ... ts; n + 11: ... ts host lts, where the host is no number
            if nnum != n + 8 or ntok not in (n + 9, n + 11):
                return None
            if ntok == n + 11 and not _is_number(line.rsplit(None, 1)[-1]):
                return None
            x, y, th = float(out[n + 1]), float(out[n + 2]), float(out[n + 3])
            if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(th)):
                return None  # the slow path names the problem
            dx, dy, dth = self._offset[kind]
            if dx or dy or dth:
                c, s = math.cos(th), math.sin(th)
                x, y, th = x + c * dx - s * dy, y + s * dx + c * dy, th + dth
            if not math.isfinite(out[n + 7]):
                return None
            return _Record(lineno, float(out[n + 7]), (x, y, th), self._old_angles(n),
                           out[1:n + 1], math.inf)
        # ROBOTLASER1/2: type start fov res max_range acc remission n r.. m v.. pose6 5 ts
        if nnum < 9:
            return None
        nf = out[7]
        if not (1 <= nf <= MAX_BEAMS) or nf != int(nf) or nnum < int(nf) + 9:
            return None
        n = int(nf)
        mf = out[8 + n]
        if not (0 <= mf <= MAX_BEAMS) or mf != int(mf):
            return None
        m = int(mf)
        p = 9 + n + m
        if nnum != p + 12 or ntok not in (n + m + 22, n + m + 24) or not math.isfinite(
                out[p + 11]):
            return None
        if ntok == n + m + 24 and not _is_number(line.rsplit(None, 1)[-1]):
            return None
        start, fov, res, max_range = (float(v) for v in out[1:5])
        x, y, th = float(out[p]), float(out[p + 1]), float(out[p + 2])
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(th)):
            return None  # the slow path names the problem
        angles = self._res_angles(start, fov, res, n)
        if not math.isfinite(angles[-1]):
            return None
        return _Record(lineno, float(out[p + 11]), (x, y, th), angles, out[8:8 + n],
                       max_range if max_range > 0 else math.inf)

    def _old_angles(self, n: int) -> np.ndarray:
        key = (self.start, self.fov, n, self.linspace)
        angles = self._angle_cache.get(key)
        if angles is None:
            if self.linspace:
                angles = np.linspace(self.start, self.start + (self.fov or math.pi), n)
            elif self.fov is not None:
                angles = self.start + np.arange(n) * (self.fov / n)
            else:
                angles = self.start + np.arange(n) * carmen_angle_increment(n)
            angles.flags.writeable = False
            self._angle_cache[key] = angles
        return angles

    def _res_angles(self, start: float, fov: float, res: float, n: int) -> np.ndarray:
        if not (math.isfinite(res) and res > 0):
            res = fov / (n - 1) if n > 1 and math.isfinite(fov) and fov > 0 else 0.0
        key = (start, res, n, True)
        angles = self._angle_cache.get(key)
        if angles is None:
            with np.errstate(over="ignore", invalid="ignore"):
                angles = start + np.arange(n) * res
            angles.flags.writeable = False
            self._angle_cache[key] = angles
        return angles

    def _param(self, tok: list[str]) -> None:
        if len(tok) < 3:
            return
        which = {"robot_frontlaser_offset": "FLASER", "robot_rearlaser_offset": "RLASER"}
        if tok[1] in which:
            try:
                dx = float(tok[2])
            except ValueError:
                return
            if math.isfinite(dx):
                self._offset[which[tok[1]]] = (dx, 0.0, 0.0)

    def _old_style(self, kind: str, tok: list[str], lineno: int) -> _Record:
        n = _beam_count(tok[1] if len(tok) > 1 else "")
        if len(tok) not in (n + 8, n + 9, n + 10, n + 11):
            raise _Malformed("token count", f"{len(tok)} tokens for {n} beams "
                             f"(expected {n + 11}, or {n + 8}-{n + 10} without the times)")
        try:
            vals = np.array(tok[2:n + 8], dtype=np.float64)
            t = float(tok[n + 8]) if len(tok) > n + 8 else math.nan
        except ValueError:
            raise _Malformed("not a number", "a reading, pose or time is not a number"
                             ) from None
        if len(tok) > n + 8:
            _check_tail(tok[n + 8:], n)
        x, y, th = float(vals[n]), float(vals[n + 1]), float(vals[n + 2])
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(th)):
            raise _Malformed("pose not finite", f"pose ({x}, {y}, {th}) is not finite")
        dx, dy, dth = self._offset[kind]
        if dx or dy or dth:
            c, s = math.cos(th), math.sin(th)
            x, y, th = x + c * dx - s * dy, y + s * dx + c * dy, th + dth
        return _Record(lineno, t, (x, y, th), self._old_angles(n), vals[:n], math.inf)

    def _robotlaser(self, tok: list[str], lineno: int) -> _Record:
        if len(tok) < 10:
            raise _Malformed("token count", f"only {len(tok)} tokens")
        n = _beam_count(tok[8])
        if len(tok) < n + 10:
            raise _Malformed("token count", f"{len(tok)} tokens for {n} beams")
        m = _beam_count(tok[9 + n], allow_zero=True)
        if len(tok) not in (n + m + 22, n + m + 24):
            raise _Malformed("token count", f"{len(tok)} tokens for {n} beams and {m} "
                             f"remissions (expected {n + m + 24})")
        try:
            start, fov, res, max_range = (float(v) for v in tok[2:6])
            ranges = np.array(tok[9:9 + n], dtype=np.float64)
            p = 10 + n + m
            x, y, th = float(tok[p]), float(tok[p + 1]), float(tok[p + 2])
            t = float(tok[p + 11])
        except ValueError:
            raise _Malformed("not a number", "a field, reading, pose or time is not a number"
                             ) from None
        _check_tail(tok[p + 11:], n)
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(th)):
            raise _Malformed("pose not finite", f"laser pose ({x}, {y}, {th}) is not finite")
        if not math.isfinite(start):
            raise _Malformed("not a number", f"start_angle {start} is not finite")
        angles = self._res_angles(start, fov, res, n)
        if not math.isfinite(angles[-1]):
            raise _Malformed("angles not finite", f"beam angles start_angle {start} + i * "
                             f"angular_res {res} overflow")
        rmax = max_range if (math.isfinite(max_range) and max_range > 0) else math.inf
        return _Record(lineno, t, (x, y, th), angles, ranges, rmax)


def carmen_angle_increment(n: int) -> float:
    """CARMEN's guess of the angle between beams of an old-style laser line of ``n`` beams
    (``carmen_laser_guess_angle_increment`` in CARMEN's ``readlog.c``), in radians."""
    if n in (180, 181):
        return math.pi / 180.0
    if n in (360, 361):
        return math.pi / 360.0
    if n in (400, 401):
        return math.pi / 720.0
    return math.pi / (n - 1) if n > 1 else 0.0


#: no laser saturates below this range (m); a repeated maximum below it is a real surface
NOHIT_MIN_RANGE = 4.0


def detect_nohit_range(scans_ranges: Sequence[np.ndarray]) -> float:
    """The no-hit value of a log: the saturation code its laser writes for "no return".

    A saturation code is a value that repeats far more often than the readings just below it
    (a spike at the top of the range distribution), at 4 m or more. Taken from the readings
    of a prefix of the log:

    1. the candidates are the values that occur at least ``max(2, min(0.001 * readings,
       100))`` times; the largest of them is ``M`` (so a single stray reading above the code
       does not hide it);
    2. repeated values within 1 % below ``M`` are codes too (SICK lasers write 8.18 and 8.19
       in 8 m mode), and the cut-off is the lowest of them;
    3. the codes must make a spike: together at least three times as frequent as the most
       frequent single value in the 10 % below the cut-off. A log of a static scene without
       noise repeats its farthest wall as often as any other wall and has no spike.

    Returns:
        The cut-off (m): readings at or beyond it are no-hits; ``inf`` when there is none.
    """
    parts = [np.asarray(r, np.float64).reshape(-1) for r in scans_ranges]
    allr = np.concatenate(parts) if parts else np.empty(0)
    total = allr.size
    fin = allr[np.isfinite(allr) & (allr > 0)]
    if fin.size == 0:
        return math.inf
    vals, counts = np.unique(fin, return_counts=True)
    need = max(2.0, min(0.001 * total, 100.0))
    repeated = vals[counts >= need]
    if repeated.size == 0:
        return math.inf
    top = float(repeated.max())
    if top < NOHIT_MIN_RANGE:
        return math.inf
    codes = (vals >= 0.99 * top) & (vals <= top) & (counts >= need)
    cut = float(vals[codes].min())
    near = (vals >= 0.9 * cut) & (vals < cut)
    if near.any() and int(counts[codes].sum()) < 3 * int(counts[near].max()):
        return math.inf
    return cut


def _is_number(text: bytes | str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _check_tail(tail: list[str], n: int) -> None:
    """The time fields ``ts [host [lts]]``: finite times and a host that is no number (a
    number there means the beam count understates the readings)."""
    if not math.isfinite(float(tail[0])):
        raise _Malformed("time", f"timestamp {tail[0]} is not finite")
    if len(tail) >= 2 and _is_number(tail[1]):
        raise _Malformed("host", f"a number ({tail[1]}) where the host name belongs: the beam "
                         f"count {n} does not match the readings")
    if len(tail) == 3:
        try:
            lt = float(tail[2])
        except ValueError:
            raise _Malformed("time", f"logger timestamp {tail[2]!r} is not a number"
                             ) from None
        if not math.isfinite(lt):
            raise _Malformed("time", f"logger timestamp {tail[2]} is not finite")


def _beam_count(text: str, allow_zero: bool = False) -> int:
    try:
        n = int(text)
    except ValueError:
        raise _Malformed("beam count", f"beam count {text!r} is not an integer") from None
    if n < (0 if allow_zero else 1) or n > MAX_BEAMS:
        raise _Malformed("beam count", f"beam count {n} outside 1..{MAX_BEAMS}")
    return n


def _offset_tuple(off: float | Sequence[float]) -> tuple[float, float, float]:
    vals = (float(off), 0.0, 0.0) if isinstance(off, int | float) else tuple(
        float(v) for v in off)
    if len(vals) != 3 or not all(math.isfinite(v) for v in vals):
        raise InputError(f"laser_offset must be finite metres or (x, y, theta), got {off!r}")
    return vals  # type: ignore[return-value]


def _looks_binary(head: bytes) -> bool:
    if not head:
        return False
    if b"\x00" in head:
        return True
    ctrl = sum(head.count(bytes([c])) for c in (*range(1, 9), *range(14, 32)))
    return ctrl > 0.01 * len(head)


def _describe_skips(stats: ReaderStats) -> str:
    if not stats.lines:
        return "the file is empty"
    parts = ", ".join(f"{k}: {v}" for k, v in stats.skipped.most_common(6))
    return f"{stats.lines} line(s) read; skipped {parts}"


_POW10 = np.array([10.0**k for k in range(23)])


@numba.njit(cache=True, nogil=True)
def _special_value(buf: np.ndarray, j: int, end: int) -> int:  # pragma: no cover
    """1 if ``buf[j:end]`` spells ``nan``, 2 if ``inf`` or ``infinity`` (any case), else 0."""
    n = end - j
    if n != 3 and n != 8:  # noqa: PLR1714 (numba: no set literal in the hot loop)
        return 0
    word = 0  # the lower-cased letters packed into an integer
    for q in range(j, end):
        c = buf[q]
        if 65 <= c <= 90:
            c += 32
        if not 97 <= c <= 122:
            return 0
        word = word * 256 + c
    if n == 3:
        if word == 0x6E616E:  # "nan"
            return 1
        return 2 if word == 0x696E66 else 0  # "inf"
    return 2 if word == 0x696E66696E697479 else 0  # "infinity"


@numba.njit(cache=True, nogil=True)
def _scan_numbers(buf: np.ndarray, out: np.ndarray) -> tuple[int, int]:  # pragma: no cover
    """Parse the plain decimal tokens after the first token of one line.

    Tokens are separated by ASCII white space. Parsing stops at the first token that is not
    a plain decimal number ``[+-]digits[.digits][(e|E)[+-]digits]`` with a mantissa below
    2**53 and a decimal exponent within +-22 (so each value is one correctly rounded
    operation, bit-identical to Python's ``float``) or ``[+-]nan`` / ``inf`` / ``infinity``
    in any case (a dropped-out reading; 2/3 of the lines of a 541-beam log with 0.2 %
    dropouts hold one); later tokens are only counted.

    Args:
        buf: the line's bytes as uint8.
        out: float64 output buffer.

    Returns:
        ``(numbers parsed into out, tokens in the line including the first)``.
    """
    size = buf.size
    i = 0
    ntok = 0
    nnum = 0
    parsing = True
    pow10 = _POW10
    while True:
        while i < size and (buf[i] == 32 or (9 <= buf[i] <= 13)):
            i += 1
        if i >= size:
            break
        start = i
        while i < size and not (buf[i] == 32 or (9 <= buf[i] <= 13)):
            i += 1
        ntok += 1
        if ntok == 1 or not parsing:
            continue
        j = start
        neg = False
        if buf[j] == 45 or buf[j] == 43:
            neg = buf[j] == 45
            j += 1
        # nan / inf / infinity in any case, as Python's float() reads them (no rounding)
        special = _special_value(buf, j, i)
        if special != 0:
            if nnum >= out.size:
                parsing = False
                continue
            v = math.nan if special == 1 else math.inf
            out[nnum] = -v if neg else v
            nnum += 1
            continue
        mant = 0
        digits = 0
        exp10 = 0
        ok = True
        while j < i and 48 <= buf[j] <= 57:
            mant = mant * 10 + (buf[j] - 48)
            digits += 1
            j += 1
            if mant >= 9007199254740992:
                ok = False
                break
        if ok and j < i and buf[j] == 46:
            j += 1
            while j < i and 48 <= buf[j] <= 57:
                mant = mant * 10 + (buf[j] - 48)
                digits += 1
                exp10 -= 1
                j += 1
                if mant >= 9007199254740992:
                    ok = False
                    break
        if ok and digits > 0 and j < i and (buf[j] == 101 or buf[j] == 69):
            j += 1
            eneg = False
            if j < i and (buf[j] == 45 or buf[j] == 43):
                eneg = buf[j] == 45
                j += 1
            e = 0
            edigits = 0
            while j < i and 48 <= buf[j] <= 57 and e < 1000:
                e = e * 10 + (buf[j] - 48)
                edigits += 1
                j += 1
            if edigits == 0:
                ok = False
            exp10 += -e if eneg else e
        if not ok or digits == 0 or j != i or exp10 > 22 or exp10 < -22 or nnum >= out.size:
            parsing = False
            continue
        v = float(mant)
        if exp10 < 0:
            v = v / pow10[-exp10]
        elif exp10 > 0:
            v = v * pow10[exp10]
        out[nnum] = -v if neg else v
        nnum += 1
    return nnum, ntok
