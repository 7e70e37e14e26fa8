"""ROS 2 bag (MCAP) export: one latched ``nav_msgs/msg/OccupancyGrid`` topic per layer.

Each topic carries one message and is offered with a TRANSIENT_LOCAL, RELIABLE, KEEP_LAST(1)
QoS (what ``map_server`` uses for ``/map``), so ``ros2 bag play`` re-latches it for late
subscribers. The bag is written into a temporary folder beside the target and renamed into
place, so a crash never leaves a half-written bag under the target name. An existing target
is replaced only when imac provably wrote it: exactly ``metadata.yaml`` and ``NAME.mcap``
(the names this module writes into ``NAME/``), and ``metadata.yaml`` carries the marker
``custom_data: {imac_writer: imac}``. Any other file or folder, a ROS 2 recording among them,
is refused, never moved or deleted.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
import time
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from ..errors import OutputError
from ..mapfile import forget_temp, fsync_dir, register_temp, temp_prefix
from .ros_map import TIME_KEY, time_metadata, to_percent

if TYPE_CHECKING:
    from ..map import IMacMap

__all__ = [
    "LATCHED_QOS",
    "METADATA_VERSION",
    "OCCUPANCY_GRID",
    "is_map_bag",
    "occupancy_grid_message",
    "write_map_bag",
    "write_occupancy_bag",
]

OCCUPANCY_GRID = "nav_msgs/msg/OccupancyGrid"

#: the ``custom_data`` entry of ``metadata.yaml`` that marks a bag folder imac wrote
MARKER_KEY, MARKER_VALUE = "imac_writer", "imac"

#: ``metadata.yaml`` larger than this is not one imac wrote (it holds a few topics)
_MAX_METADATA = 1 << 20


#: the rosbag2 metadata version written: Humble's (rosbag2 0.15) and read by every later one
METADATA_VERSION = 5


def _as_humble_metadata(path: Path) -> None:
    """Rewrite a version-8 ``metadata.yaml`` as version 5 (what ROS 2 Humble writes and
    reads): the same fields without the ones later versions added (``custom_data`` 6,
    ``ros_distro`` 7, ``type_description_hash`` 8); ``offered_qos_profiles`` stays a YAML
    string (version 9 made it a list, which Humble's yaml-cpp cannot convert)."""
    import yaml

    doc = yaml.safe_load(path.read_text())
    info = doc["rosbag2_bagfile_information"]
    info["version"] = METADATA_VERSION
    # custom_data (version 6) keeps only imac's marker, which tells a later export that imac
    # wrote this folder; rosbag2 reads metadata fields by name, so Humble ignores the key
    custom = info.pop("custom_data", None) or {}
    info.pop("ros_distro", None)
    for t in info.get("topics_with_message_count", []):
        t["topic_metadata"].pop("type_description_hash", None)
        if not isinstance(t["topic_metadata"].get("offered_qos_profiles"), str):
            raise AssertionError("offered_qos_profiles must be a string in version 5")
    if MARKER_KEY in custom:
        info["custom_data"] = {MARKER_KEY: custom[MARKER_KEY]}
        if TIME_KEY in custom:  # the time a map at a time is of (JSON)
            info["custom_data"][TIME_KEY] = custom[TIME_KEY]
    path.write_text(yaml.safe_dump(doc, sort_keys=False, default_flow_style=False))


def _latched_qos() -> Any:
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )

    zero = QosTime(0, 0)  # the RMW default: infinite
    return Qos(QosHistory.KEEP_LAST, 1, QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL,
               zero, zero, QosLiveliness.AUTOMATIC, zero, False)


LATCHED_QOS = _latched_qos()
"""The offered QoS of every topic: KEEP_LAST 1, RELIABLE, TRANSIENT_LOCAL (latched)."""


def _typestore() -> Any:
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE)


def occupancy_grid_message(grid: npt.ArrayLike, *, resolution: float, origin: Sequence[float],
                           frame_id: str = "map", stamp_ns: int = 0,
                           typestore: Any = None) -> Any:
    """An ``OccupancyGrid`` message of a grid (row 0 bottom); resolution m, origin m, stamp ns."""
    ts = typestore if typestore is not None else _typestore()
    t = ts.types
    data = to_percent(grid)
    h, w = data.shape
    stamp = t["builtin_interfaces/msg/Time"](sec=int(stamp_ns // 1_000_000_000),
                                             nanosec=int(stamp_ns % 1_000_000_000))
    pose = t["geometry_msgs/msg/Pose"](
        position=t["geometry_msgs/msg/Point"](x=float(origin[0]), y=float(origin[1]), z=0.0),
        orientation=t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
    )
    info = t["nav_msgs/msg/MapMetaData"](map_load_time=stamp, resolution=float(resolution),
                                         width=int(w), height=int(h), origin=pose)
    header = t["std_msgs/msg/Header"](stamp=stamp, frame_id=frame_id)
    return t[OCCUPANCY_GRID](header=header, info=info,
                             data=np.ascontiguousarray(data.reshape(-1), np.int8))


def write_occupancy_bag(path: str | os.PathLike[str], layers: Mapping[str, npt.ArrayLike], *,
                        resolution: float, origin: Sequence[float], frame_id: str = "map",
                        stamp_ns: int | None = None, overwrite: bool = False,
                        custom: Mapping[str, str] | None = None) -> Path:
    """Write a ROS 2 MCAP bag folder with one latched OccupancyGrid per ``topic -> grid`` (m, ns).

    Float grids are probabilities converted to ``round(p*100)`` (NaN -> -1); integer grids must
    hold -1..100. ``stamp_ns`` (default: now) is the header stamp, ``map_load_time`` and the
    bag time of every message. ``custom``: more ``custom_data`` entries of ``metadata.yaml``
    (strings, as rosbag2 keeps them). Returns the bag folder.
    """
    from rosbags.rosbag2 import StoragePlugin, Writer

    if not layers:
        raise ValueError("no layers to write")
    if not (resolution > 0 and np.isfinite(resolution)):
        raise ValueError(f"resolution must be a positive number of metres, got {resolution!r}")
    target = Path(os.path.abspath(path))  # "." and "dir/.." get a real name
    if target.exists() or target.is_symlink():
        if not overwrite:
            raise OutputError(f"{path}: already exists (pass overwrite=True to replace it)")
        if not is_map_bag(target):
            raise OutputError(f"{path}: exists and is not a bag folder that imac wrote "
                              f"(metadata.yaml with imac's marker and {target.name}.mcap, "
                              "nothing else); refusing to replace it")
    stamp = time.time_ns() if stamp_ns is None else int(stamp_ns)
    ts = _typestore()
    messages = [(topic, occupancy_grid_message(g, resolution=resolution, origin=origin,
                                               frame_id=frame_id, stamp_ns=stamp, typestore=ts))
                for topic, g in layers.items()]
    folder = target.parent if str(target.parent) else Path(".")
    try:
        tmpdir = Path(tempfile.mkdtemp(prefix=temp_prefix(target), suffix=".tmp", dir=folder))
    except OSError as exc:  # name the bag, not the temporary folder
        raise OutputError(f"{path}: cannot write the bag: {exc.strerror or exc}") from None
    register_temp(tmpdir)
    try:
        staged = tmpdir / target.name
        # version 8: the last whose offered_qos_profiles is a YAML string; then rewritten
        # as version 5, the metadata ROS 2 Humble reads (see _as_humble_metadata)
        with Writer(staged, version=8, storage_plugin=StoragePlugin.MCAP) as writer:
            writer.set_custom_data(MARKER_KEY, MARKER_VALUE)
            for key, value in (custom or {}).items():
                writer.set_custom_data(key, str(value))
            for topic, msg in messages:
                conn = writer.add_connection(topic, OCCUPANCY_GRID, typestore=ts,
                                             offered_qos_profiles=[LATCHED_QOS])
                writer.write(conn, stamp, ts.serialize_cdr(msg, OCCUPANCY_GRID))
        _as_humble_metadata(staged / "metadata.yaml")
        _fsync_tree(staged)
        if target.exists():  # overwrite: move the old bag aside (deleted with tmpdir)
            os.replace(target, tmpdir / (target.name + ".old"))
        os.replace(staged, target)
        fsync_dir(folder)
    except OSError as exc:  # disk full, read-only: name the bag, not a file inside it
        raise OutputError(f"{path}: cannot write the bag: {exc.strerror or exc}") from None
    except Exception as exc:
        from rosbags.rosbag2 import WriterError

        if not isinstance(exc, WriterError):
            raise
        cause = exc.__cause__ if isinstance(exc.__cause__, OSError) else None
        why = cause.strerror if cause is not None and cause.strerror else exc
        raise OutputError(f"{path}: cannot write the bag: {why}") from None
    finally:
        shutil.rmtree(tmpdir, ignore_errors=True)
        forget_temp(tmpdir)
    return Path(path)


def is_map_bag(path: str | os.PathLike[str]) -> bool:
    """True when ``path`` is a bag folder imac provably wrote: a real folder holding exactly
    ``metadata.yaml`` and ``NAME.mcap`` (regular files; ``NAME`` the folder's name), whose
    ``metadata.yaml`` carries ``custom_data: {imac_writer: imac}`` and lists that one file.
    The only kind of existing target :func:`write_occupancy_bag` replaces."""
    import yaml

    p = Path(os.path.abspath(path))
    if p.is_symlink() or not p.is_dir():
        return False
    mcap = f"{p.name}.mcap"
    try:
        entries = list(os.scandir(p))
        if {e.name for e in entries} != {"metadata.yaml", mcap} or not all(
                e.is_file(follow_symlinks=False) for e in entries):
            return False
        meta = p / "metadata.yaml"
        if meta.stat().st_size > _MAX_METADATA:
            return False
        doc = yaml.safe_load(meta.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError):
        return False
    info = doc.get("rosbag2_bagfile_information") if isinstance(doc, dict) else None
    if not isinstance(info, dict):
        return False
    custom = info.get("custom_data")
    return (isinstance(custom, dict) and custom.get(MARKER_KEY) == MARKER_VALUE
            and info.get("relative_file_paths") == [mcap])


def write_map_bag(m: IMacMap, path: str | os.PathLike[str],
                  layer_names: Iterable[str] = ("static_map", "occupancy", "dynamics_cost"), *,
                  topic_prefix: str = "/imac/", frame_id: str = "map",
                  stamp_ns: int | None = None, overwrite: bool = False) -> Path:
    """Write layers of an :class:`~imac.IMacMap` as latched topics ``topic_prefix + name``
    (a map at a time records it in ``custom_data`` under ``imac_time``, JSON)."""
    import json

    layers = {topic_prefix + name: m.layer(name) for name in layer_names}
    when = time_metadata(m)
    return write_occupancy_bag(path, layers, resolution=m.resolution, origin=m.origin,
                               frame_id=frame_id, stamp_ns=stamp_ns, overwrite=overwrite,
                               custom=None if when is None else {TIME_KEY: json.dumps(when)})


def _fsync_tree(folder: Path) -> None:
    for p in folder.rglob("*"):
        if p.is_file():
            with contextlib.suppress(OSError), open(p, "rb") as fh:
                os.fsync(fh.fileno())
    fsync_dir(folder)


