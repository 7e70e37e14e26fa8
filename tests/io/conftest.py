"""Fixtures of the reader tests: the shared recordings and synthetic ROS2 bags."""

from __future__ import annotations

import math
import types
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest


def compose2d(a: tuple[float, float, float], b: tuple[float, float, float]
              ) -> tuple[float, float, float]:
    """2-D pose composition ``a * b``."""
    x, y, th = a
    c, s = math.cos(th), math.sin(th)
    return (x + c * b[0] - s * b[1], y + s * b[0] + c * b[1], th + b[2])


# Ground truth of the synthetic bags: every moving edge is linear in time over the whole bag,
# so interpolating between any two samples reproduces it (up to rounding).
def map_odom(t: float) -> tuple[float, float, float]:
    """``map -> odom`` at time ``t`` (s from the bag start): slow drift."""
    return (1.0 + 0.01 * t, -0.5 + 0.02 * t, 0.05 + 0.002 * t)


def odom_base(t: float) -> tuple[float, float, float]:
    """``odom -> base_link`` at ``t``: the robot drives and turns."""
    return (0.5 * t, 0.2 * t - 0.3, -0.4 + 0.3 * t)


BASE_LASER = (0.2, 0.05, 0.1)
"""``base_link -> laser`` (static), plus a z of 0.3 m in the bag."""

T0_NS = 1_700_000_000 * 10**9
"""Absolute start of the synthetic bags (ns)."""


@dataclass
class SyntheticBag:
    """A written bag and its ground truth."""

    path: Path
    stamps: list[float]  # header stamps of the scans that have a pose (s, absolute)
    poses: list[tuple[float, float, float]]  # ground-truth laser poses
    ranges: list[np.ndarray]  # float32 ranges of those scans
    angle_min: float
    angle_increment: float
    n_without_pose: int


def write_ros2_bag(path: Path, *, storage: str = "mcap", pose_source: str = "tf",
                   n_beams: int = 40, angle_increment: float = 0.05,
                   extra_scan_topic: bool = False) -> SyntheticBag:
    """Write a small ROS2 bag: ``/tf_static``, ``/tf`` or ``/odom``, and ``/scan``.

    Args:
        path: the bag folder to create (must not exist).
        storage: ``"mcap"`` or ``"sqlite3"``.
        pose_source: ``"tf"`` (map -> odom -> base_link on /tf) or ``"odom"`` (an
            Odometry topic, odom -> base_link, and no /tf).
        n_beams, angle_increment: scan geometry (the increment may be negative).
        extra_scan_topic: also write a second LaserScan topic ``/scan2``.
    """
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    T = ts.types
    Time, Header = T["builtin_interfaces/msg/Time"], T["std_msgs/msg/Header"]
    Vector3, Quaternion = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Quaternion"]
    Transform, TransformStamped = (T["geometry_msgs/msg/Transform"],
                                   T["geometry_msgs/msg/TransformStamped"])
    TFMessage, LaserScan = T["tf2_msgs/msg/TFMessage"], T["sensor_msgs/msg/LaserScan"]
    Odometry, Point, Pose = (T["nav_msgs/msg/Odometry"], T["geometry_msgs/msg/Point"],
                             T["geometry_msgs/msg/Pose"])
    PoseCov, Twist, TwistCov = (T["geometry_msgs/msg/PoseWithCovariance"],
                                T["geometry_msgs/msg/Twist"],
                                T["geometry_msgs/msg/TwistWithCovariance"])

    def stamp(t_ns: int) -> object:
        return Time(sec=t_ns // 10**9, nanosec=t_ns % 10**9)

    def quat(yaw: float) -> object:
        return Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))

    def tfs(t_ns: int, parent: str, child: str, p: tuple[float, float, float],
            z: float = 0.0) -> object:
        return TransformStamped(
            header=Header(stamp=stamp(t_ns), frame_id=parent), child_frame_id=child,
            transform=Transform(translation=Vector3(x=p[0], y=p[1], z=z), rotation=quat(p[2])))

    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    rng = np.random.default_rng(7)
    out = SyntheticBag(path, [], [], [], -1.0, angle_increment, 0)
    with Writer(path, version=Writer.VERSION_LATEST, storage_plugin=plugin) as w:
        c_static = w.add_connection("/tf_static", "tf2_msgs/msg/TFMessage", typestore=ts)
        c_scan = w.add_connection("/scan", "sensor_msgs/msg/LaserScan", typestore=ts)
        c_scan2 = (w.add_connection("/scan2", "sensor_msgs/msg/LaserScan", typestore=ts)
                   if extra_scan_topic else None)
        if pose_source == "tf":
            c_pose = w.add_connection("/tf", "tf2_msgs/msg/TFMessage", typestore=ts)
        else:
            c_pose = w.add_connection("/odom", "nav_msgs/msg/Odometry", typestore=ts)
        msg = TFMessage(transforms=[tfs(T0_NS, "base_link", "laser", BASE_LASER, z=0.3)])
        w.write(c_static, T0_NS, ts.serialize_cdr(msg, "tf2_msgs/msg/TFMessage"))
        events: list[tuple[int, str]] = [(T0_NS + k * 50_000_000, "pose") for k in range(101)]
        # scans at 10 Hz, half-way between pose samples, and one after the last pose sample
        events += [(T0_NS + 25_000_000 + k * 100_000_000, "scan") for k in range(50)]
        events.append((T0_NS + 5_500_000_000, "scan"))
        for t_ns, kind in sorted(events):
            t = (t_ns - T0_NS) * 1e-9
            if kind == "pose" and pose_source == "tf":
                msg = TFMessage(transforms=[tfs(t_ns, "map", "odom", map_odom(t)),
                                            tfs(t_ns, "odom", "base_link", odom_base(t))])
                w.write(c_pose, t_ns, ts.serialize_cdr(msg, "tf2_msgs/msg/TFMessage"))
            elif kind == "pose":
                x, y, yaw = odom_base(t)
                pose = Pose(position=Point(x=x, y=y, z=0.0), orientation=quat(yaw))
                twist = Twist(linear=Vector3(x=0.0, y=0.0, z=0.0),
                              angular=Vector3(x=0.0, y=0.0, z=0.0))
                msg = Odometry(header=Header(stamp=stamp(t_ns), frame_id="odom"),
                               child_frame_id="base_link",
                               pose=PoseCov(pose=pose, covariance=np.zeros(36)),
                               twist=TwistCov(twist=twist, covariance=np.zeros(36)))
                w.write(c_pose, t_ns, ts.serialize_cdr(msg, "nav_msgs/msg/Odometry"))
            else:
                ranges = rng.uniform(0.1, 8.0, n_beams).astype(np.float32)
                ranges[rng.random(n_beams) < 0.1] = np.inf
                ranges[rng.random(n_beams) < 0.05] = np.nan
                msg = LaserScan(
                    header=Header(stamp=stamp(t_ns), frame_id="laser"),
                    angle_min=-1.0, angle_max=-1.0 + (n_beams - 1) * angle_increment,
                    angle_increment=angle_increment, time_increment=0.0, scan_time=0.1,
                    range_min=0.05, range_max=10.0, ranges=ranges,
                    intensities=np.zeros(0, np.float32))
                raw = ts.serialize_cdr(msg, "sensor_msgs/msg/LaserScan")
                w.write(c_scan, t_ns + 1_000_000, raw)
                if c_scan2 is not None:
                    w.write(c_scan2, t_ns + 1_000_000, raw)
                if t > 5.0:
                    out.n_without_pose += 1
                    continue
                base = odom_base(t) if pose_source == "odom" else compose2d(map_odom(t),
                                                                            odom_base(t))
                out.stamps.append(t_ns // 10**9 + (t_ns % 10**9) * 1e-9)
                out.poses.append(compose2d(base, BASE_LASER))
                out.ranges.append(ranges)
    return out


@pytest.fixture
def ros2() -> types.SimpleNamespace:
    """The synthetic-bag writer and its ground truth (conftest modules are not importable)."""
    return types.SimpleNamespace(write=write_ros2_bag, compose2d=compose2d, map_odom=map_odom,
                                 odom_base=odom_base, BASE_LASER=BASE_LASER, T0_NS=T0_NS)
