"""ROS bag reader (ROS1 ``.bag``, ROS2 folders with sqlite3 or MCAP storage, bare ``.mcap``).

Reads ``sensor_msgs/LaserScan`` messages from one topic through
``rosbags.highlevel.AnyReader`` (no ROS install needed). Beam ``i`` lies at
``angle_min + i * angle_increment`` (the increment may be negative); ranges are kept as
float (NaN, +inf and -inf kept: :class:`imac.Scan` drops NaN/-inf and treats +inf as a
no-hit); ``range_min`` / ``range_max`` come from the message.

The sensor pose (the pose of the scan's ``header.frame_id`` in a fixed frame) comes from, in
this order of preference:

1. ``pose=(x, y, theta)``: a fixed pose, for a laser that does not move (composed with
   ``laser_offset`` if that is given, i.e. ``pose`` is then the robot's).
2. ``odom_topic=``: a ``nav_msgs/Odometry`` topic (interpolated to the scan stamp), composed
   with the static ``child_frame_id -> laser`` transform from ``/tf_static`` or with
   ``laser_offset``. Used automatically when the bag has no dynamic ``/tf`` and exactly
   one Odometry topic.
3. TF (used when the bag has a dynamic ``/tf``): the chain from ``fixed_frame`` (default
   ``map`` if the bag's TF has it, else ``odom``) to the scan frame. ``/tf_static`` is
   gathered over the whole bag first; dynamic ``/tf`` edges are interpolated to the scan
   stamp (linear in translation, slerp in rotation); the 2-D pose is ``(x, y, yaw)`` of the
   composed 3-D transform.

Scans without a pose (stamp outside the TF/odometry time range, beyond ``tf_tolerance``) are
skipped and counted in ``stats.skipped["no pose"]``.
"""

from __future__ import annotations

import contextlib
import math
import os
from collections import Counter
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError
from ..scan import Scan
from .base import (
    DEFAULT_BATCH_BEAMS,
    Batch,
    ReaderStats,
    TimeOrderCheck,
    batches_from_scans,
)
from .tf import (  # the TF library of the pose resolver below
    _IDENTITY,
    TfTree,
    Transform,
    _compose,
    _from_2d,
    _normalized,
    _Series,
    _to_2d,
)

__all__ = ["LASERSCAN_TYPES", "ODOMETRY_TYPES", "TF_TYPES", "RosbagReader", "TfTree"]

LASERSCAN_TYPES = frozenset({"sensor_msgs/msg/LaserScan", "sensor_msgs/LaserScan"})
ODOMETRY_TYPES = frozenset({"nav_msgs/msg/Odometry", "nav_msgs/Odometry"})
TF_TYPES = frozenset({"tf2_msgs/msg/TFMessage", "tf2_msgs/TFMessage", "tf/tfMessage",
                      "tf/msg/tfMessage"})



def _transform(position: Any, orientation: Any, what: str) -> Transform:
    """A transform from message vector/point and quaternion fields; refuses non-finite ones."""
    q = _normalized((float(orientation.x), float(orientation.y), float(orientation.z),
                     float(orientation.w)))
    t = (float(position.x), float(position.y), float(position.z))
    if not all(math.isfinite(v) for v in t):
        raise ValueError(f"{what} not finite")
    return t, q


def _stamp_ns(stamp: Any) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def _pose3(v: Sequence[float], what: str) -> tuple[float, float, float]:
    try:
        x, y, th = (float(c) for c in v)
    except (TypeError, ValueError):
        raise InputError(f"{what} must be three numbers (x m, y m, theta rad), got {v!r}"
                         ) from None
    if not all(math.isfinite(c) for c in (x, y, th)):
        raise InputError(f"{what} must be finite, got {v!r}")
    return x, y, th


class RosbagReader:
    """A ROS bag's LaserScan topic as a re-iterable source of :class:`imac.Scan`.

    Args:
        path: a ROS1 ``.bag``, a ROS2 bag folder, or a bare ``.mcap`` / ``.db3`` file.
        topic: the LaserScan topic; None picks the only one (error if none or several).
        pose: fixed sensor pose ``(x m, y m, theta rad)`` for a laser that does not move.
        fixed_frame: TF frame the poses are expressed in; None: ``map`` if present, else
            ``odom``.
        odom_topic: a ``nav_msgs/Odometry`` topic giving the robot pose instead of TF.
        laser_offset: pose ``(x m, y m, theta rad)`` of the laser in the robot (odometry
            child) frame; overrides ``/tf_static`` in odometry mode, composed onto ``pose``
            in fixed mode.
        tf_tolerance: a scan up to this many seconds outside the TF/odometry time range
            takes the nearest sample (default 0: such scans are skipped).
        stamp: ``"header"`` (``header.stamp``, default) or ``"receive"`` (bag time) as the
            scan time used for the pose lookup and :attr:`Scan.time`.
        strict: raise :class:`imac.InputError` instead of skipping a scan (no pose,
            undecodable or malformed message).

    Attributes:
        path, topic, mode (``"fixed"``, ``"odom"`` or ``"tf"``), stats.
    """

    def __init__(self, path: str | os.PathLike[str], *, topic: str | None = None,
                 pose: Sequence[float] | None = None, fixed_frame: str | None = None,
                 odom_topic: str | None = None, laser_offset: Sequence[float] | None = None,
                 tf_tolerance: float = 0.0, stamp: str = "header", strict: bool = False
                 ) -> None:
        self.path = Path(path)
        if not self.path.exists():
            raise InputError(f"{self.path}: no such file or folder")
        if not (self.path.is_file() or self.path.is_dir()):
            raise InputError(f"{self.path}: a ROS bag cannot be read from a pipe or device "
                             "(its index is read before its messages); save it to a file "
                             "first")
        if stamp not in ("header", "receive"):
            raise InputError(f"stamp must be 'header' or 'receive', got {stamp!r}")
        if not (tf_tolerance >= 0 and math.isfinite(tf_tolerance)):
            raise InputError(f"tf_tolerance must be >= 0 s, got {tf_tolerance}")
        self.pose = None if pose is None else _pose3(pose, "pose")
        self.laser_offset = None if laser_offset is None else _pose3(laser_offset,
                                                                      "laser_offset")
        self.fixed_frame = None if fixed_frame is None else fixed_frame.lstrip("/")
        self.tf_tolerance_ns = round(tf_tolerance * 1e9)
        self.stamp = stamp
        self.strict = bool(strict)
        self._first_skip = ""
        self.stats = ReaderStats(path=str(self.path))
        with self._reader() as reader:
            topics = {c.topic: c.msgtype for c in reader.connections}
        self.topics = topics
        scans = sorted(t for t, ty in topics.items() if ty in LASERSCAN_TYPES)
        listing = ", ".join(f"{t} ({ty})" for t, ty in sorted(topics.items())) or "none"
        if topic is None:
            if len(scans) != 1:
                what = "no LaserScan topic" if not scans else "several LaserScan topics"
                raise InputError(f"{self.path}: {what}; choose one with --scan-topic "
                                 f"(Python: topic=...) (topics: {listing})")
            topic = scans[0]
        elif topic not in scans:
            raise InputError(f"{self.path}: {topic!r} is not a LaserScan topic of this bag "
                             f"(topics: {listing})")
        self.topic = topic
        self.tf_topics = sorted(t for t, ty in topics.items() if ty in TF_TYPES)
        odoms = sorted(t for t, ty in topics.items() if ty in ODOMETRY_TYPES)
        if odom_topic is not None and odom_topic not in odoms:
            raise InputError(f"{self.path}: {odom_topic!r} is not a nav_msgs/Odometry topic "
                             f"(topics: {listing})")
        if self.pose is not None:
            self.mode = "fixed"
        elif odom_topic is not None:
            self.mode = "odom"
        elif any(not t.endswith("tf_static") for t in self.tf_topics):
            self.mode = "tf"
        elif len(odoms) == 1:
            self.mode, odom_topic = "odom", odoms[0]
        elif self.tf_topics:
            self.mode = "tf"  # a static chain only
        else:
            raise InputError(
                f"{self.path}: no /tf and no (single) odometry topic, so the sensor pose is "
                "unknown; for a laser that does not move pass a fixed pose (--pose X,Y,THETA, "
                "or pose=(x, y, theta))")
        self.odom_topic = odom_topic

    # ------------------------------------------------------------------ internals
    @contextlib.contextmanager
    def _reader(self) -> Iterator[Any]:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore

        try:
            reader = AnyReader([self.path],
                               default_typestore=get_typestore(Stores.ROS2_HUMBLE))
            reader.open()
        except Exception as e:  # rosbags raises several unrelated types
            why = "binary data that is not a bag" if isinstance(e, UnicodeDecodeError) else e
            raise InputError(f"{self.path}: not a readable ROS bag ({why})") from None
        try:
            yield reader
        finally:
            reader.close()

    def _messages(self, reader: Any, topics: set[str]) -> Iterator[tuple[Any, int, Any]]:
        conns = [c for c in reader.connections if c.topic in topics]
        if not conns:  # rosbags reads every connection when given none
            return
        it = reader.messages(connections=conns)
        while True:
            try:
                item = next(it)
            except StopIteration:
                return
            except Exception as e:
                raise InputError(f"{self.path}: corrupt bag data ({e})") from None
            yield item

    def _skip(self, stats: ReaderStats, reason: str, detail: str) -> None:
        if self.strict:
            raise InputError(f"{self.path}: {detail}")
        stats.skipped[reason] += 1
        if not self._first_skip:
            self._first_skip = detail

    def _gather(self, reader: Any, stats: ReaderStats) -> tuple[TfTree, _Series | None, str]:
        tree = TfTree()
        odom: _Series | None = None
        odom_child = ""
        wanted = set(self.tf_topics) if self.mode != "fixed" else set()
        if self.mode == "odom":
            wanted.add(self.odom_topic or "")
            odom = _Series()
        for conn, _t_ns, raw in self._messages(reader, wanted):
            try:
                msg = reader.deserialize(raw, conn.msgtype)
            except Exception:
                stats.skipped["undecodable"] += 1
                continue
            if conn.topic == self.odom_topic and odom is not None:
                try:
                    value = _transform(msg.pose.pose.position, msg.pose.pose.orientation,
                                       "position")
                except ValueError:
                    stats.skipped["bad odometry"] += 1
                    continue
                odom_child = msg.child_frame_id.lstrip("/")
                odom.add(_stamp_ns(msg.header.stamp), value)
                continue
            static = conn.topic.endswith("tf_static")
            for tr in msg.transforms:
                try:
                    value = _transform(tr.transform.translation, tr.transform.rotation,
                                       "translation")
                except ValueError:
                    stats.skipped["bad transform"] += 1
                    continue
                tree.add(tr.header.frame_id, tr.child_frame_id, value,
                         _stamp_ns(tr.header.stamp), static)
        tree.finish()
        if odom is not None:
            odom.finish()
            if not odom.times:
                raise InputError(f"{self.path}: odometry topic {self.odom_topic} has no "
                                 "usable message")
        return tree, odom, odom_child

    def _resolver(self, tree: TfTree, odom: _Series | None, odom_child: str) -> Any:
        """A function ``(frame, t_ns) -> (x, y, theta) | None`` for the chosen mode."""
        tol = self.tf_tolerance_ns
        offset = _from_2d(*self.laser_offset) if self.laser_offset else None
        if self.mode == "fixed":
            base = _from_2d(*self.pose)  # type: ignore[misc]
            fixed = _to_2d(_compose(base, offset)) if offset else self.pose

            def fixed_pose(frame: str, t_ns: int) -> tuple[float, float, float] | None:
                return fixed

            return fixed_pose
        cache: dict[str, Transform] = {}
        if self.mode == "odom":
            assert odom is not None

            def mount(frame: str) -> Transform:
                if offset is not None:
                    return offset
                if frame == odom_child or not odom_child:
                    return _IDENTITY
                if frame not in cache:
                    t = tree.lookup(odom_child, frame, 0, static_only=True)
                    if t is None:
                        raise InputError(
                            f"{self.path}: no static transform {odom_child} -> {frame} in "
                            "/tf_static; give the laser's mounting with "
                            "laser_offset=(x, y, theta) (Python)")
                    cache[frame] = t
                return cache[frame]

            def odom_pose(frame: str, t_ns: int) -> tuple[float, float, float] | None:
                m = mount(frame)
                base = odom.at(t_ns, tol)
                return None if base is None else _to_2d(_compose(base, m))

            return odom_pose
        frames = tree.frames
        fixed_frame = self.fixed_frame
        if fixed_frame is None:
            fixed_frame = "map" if "map" in frames else "odom" if "odom" in frames else None
            if fixed_frame is None:
                raise InputError(f"{self.path}: TF has neither a 'map' nor an 'odom' frame; "
                                 "choose one with --fixed-frame (Python: fixed_frame=...) "
                                 f"(frames: {', '.join(sorted(frames))})")
        self.used_fixed_frame = fixed_frame
        checked: set[str] = set()

        def tf_pose(frame: str, t_ns: int) -> tuple[float, float, float] | None:
            if frame not in checked:
                if frame != fixed_frame and not tree.connected(fixed_frame, frame):
                    raise InputError(
                        f"{self.path}: no TF chain from {fixed_frame!r} to the scan frame "
                        f"{frame!r} (frames: {', '.join(sorted(frames))})")
                checked.add(frame)
            t = tree.lookup(fixed_frame, frame, t_ns, tol)
            return None if t is None else _to_2d(t)

        return tf_pose

    # ----------------------------------------------------------------- public API
    def __iter__(self) -> Iterator[Scan]:
        self.stats = stats = ReaderStats(path=str(self.path))
        times = TimeOrderCheck(stats)
        angle_cache: dict[tuple[float, float, int], np.ndarray] = {}
        with self._reader() as reader:
            tree, odom, odom_child = self._gather(reader, stats)
            resolve = self._resolver(tree, odom, odom_child)
            for conn, t_ns, raw in self._messages(reader, {self.topic}):
                stats.lines += 1
                try:
                    msg = reader.deserialize(raw, conn.msgtype)
                except Exception as e:
                    self._skip(stats, "undecodable", f"message {stats.lines} on {self.topic} "
                               f"cannot be decoded ({e})")
                    continue
                stamp_ns = _stamp_ns(msg.header.stamp) if self.stamp == "header" else t_ns
                a0, inc = float(msg.angle_min), float(msg.angle_increment)
                ranges = np.asarray(msg.ranges, dtype=np.float64)
                n = ranges.size
                if n == 0 or not (math.isfinite(a0) and math.isfinite(inc)):
                    self._skip(stats, "malformed", f"message {stats.lines} on {self.topic}: "
                               "no ranges or non-finite angles")
                    continue
                pose = resolve(msg.header.frame_id.lstrip("/"), stamp_ns)
                if pose is None:
                    self._skip(stats, "no pose", f"scan {stats.lines} at t={stamp_ns * 1e-9:.9f}"
                               " s has no pose (outside the TF / odometry time range)")
                    continue
                key = (a0, inc, n)
                angles = angle_cache.get(key)
                if angles is None:
                    angles = a0 + np.arange(n) * inc
                    angles.flags.writeable = False
                    angle_cache[key] = angles
                t = stamp_ns // 1_000_000_000 + (stamp_ns % 1_000_000_000) * 1e-9
                rmin, rmax = float(msg.range_min), float(msg.range_max)
                if not math.isfinite(rmin) or rmin < 0:
                    rmin = 0.0
                if not (rmax > 0):
                    rmax = math.inf
                times.update(t, f"{self.path}: scan {stats.lines}")
                stats.scans += 1
                yield Scan(time=t, pose=pose, angles=angles, ranges=ranges, range_min=rmin,
                           range_max=rmax)
        stats.complete = True
        if stats.scans == 0:
            parts = ", ".join(f"{k}: {v}" for k, v in Counter(stats.skipped).most_common())
            first = f"; first: {self._first_skip}" if self._first_skip else ""
            raise InputError(f"{self.path}: no usable scan on {self.topic} "
                             f"({stats.lines} message(s); skipped {parts or 'none'}){first}")
        times.finish()

    def batches(self, max_beams: int = DEFAULT_BATCH_BEAMS) -> Iterator[Batch]:
        """Packed :class:`imac.io.base.Batch` arrays (built from the scans)."""
        return batches_from_scans(self, max_beams)
