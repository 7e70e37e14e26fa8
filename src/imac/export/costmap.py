"""nav2 costmap-filter masks (keepout, speed) from the map's ``dynamics_cost`` layer.

A mask is a map_server map written in ``mode: raw``, so that the 0..100 values survive
exactly (pixel = value, unknown = 255 -> -1 on load). nav2 serves it with a second
``map_server`` (``filter_mask_server``) and describes it with a ``costmap_filter_info_server``:

* keepout (``type: 0``, ``base: 0.0``, ``multiplier: 1.0``): the ``KeepoutFilter`` reads the
  mask as costs ``round(value * 254 / 100)``, so 100 -> 254 (lethal), 0 -> free; -1 (255) is
  no information and leaves the costmap alone.
* speed (``type: 1``, percent): the ``SpeedFilter`` reads the raw mask value ``v`` and sets a
  speed limit of ``base + multiplier * v`` percent of the maximum speed; ``v = 0`` means no
  limit and ``v = -1`` is "invalid for this kind of filter" (nav2 logs an error and keeps the
  previous limit), so unknown cells are written as 0 (no limit) by default. The mask holds
  ``dynamics_cost`` (0 static .. 100 very dynamic); with ``min_speed_percent = s`` the info
  server gets ``base: 100.0, multiplier: -(100 - s) / 100`` so the limit runs from 100 %
  (static) down to ``s`` % (``s = 0``: ``multiplier: -1.0``, the robot may be stopped in the
  most dynamic cells).

``PREFIX_filter_info.yaml`` holds the matching nav2 parameters, ready to paste.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
import numpy.typing as npt
import yaml

from ..mapfile import atomic_write
from .ros_map import TIME_KEY, time_metadata, write_ros_map

if TYPE_CHECKING:
    from ..map import IMacMap

__all__ = ["filter_info", "keepout_mask", "speed_mask", "write_costmap_mask"]

FILTER_TYPE = {"keepout": 0, "speed": 1}
"""``costmap_filter_info_server`` ``type``: 0 keepout, 1 speed limit in percent."""


def keepout_mask(dynamics_cost: npt.ArrayLike, threshold: int = 50) -> np.ndarray:
    """Keepout mask (int8): 100 if ``dynamics_cost >= threshold`` (0..100), else 0, -1 unknown."""
    c = np.asarray(dynamics_cost, np.int16)
    out = np.where(c >= threshold, 100, 0).astype(np.int8)
    out[c < 0] = -1
    return out


def speed_mask(dynamics_cost: npt.ArrayLike) -> np.ndarray:
    """Speed mask (int8): ``dynamics_cost`` itself (0..100 % speed reduction, -1 unknown)."""
    c = np.asarray(dynamics_cost)
    if c.size and (int(c.min()) < -1 or int(c.max()) > 100):
        raise ValueError("dynamics_cost must hold values in -1..100")
    return c.astype(np.int8)


def filter_info(kind: Literal["speed", "keepout"], mask_yaml: str, *,
                mask_topic: str | None = None, info_topic: str | None = None,
                min_speed_percent: float = 20.0, frame_id: str = "map") -> dict[str, Any]:
    """The nav2 parameters (dict) that load a mask: map server, info server, costmap plugin.

    Node names and topics carry the kind (``KIND_filter_mask_server``,
    ``KIND_costmap_filter_info_server``, ``/KIND_filter_mask``,
    ``/KIND_costmap_filter_info``), so a keepout and a speed snippet paste into one params
    file side by side: only their ``filters`` lists are joined.
    """
    if kind not in FILTER_TYPE:
        raise ValueError(f"unknown mask kind {kind!r} (speed or keepout)")
    if not 0.0 <= min_speed_percent <= 100.0:
        raise ValueError("min_speed_percent must lie in 0..100")
    topic = mask_topic or f"/{kind}_filter_mask"
    info_topic = info_topic or f"/{kind}_costmap_filter_info"
    if kind == "speed":
        base, multiplier = 100.0, -(100.0 - float(min_speed_percent)) / 100.0
        plugin = {"plugin": "nav2_costmap_2d::SpeedFilter", "enabled": True,
                  "filter_info_topic": info_topic, "speed_limit_topic": "/speed_limit"}
    else:
        base, multiplier = 0.0, 1.0
        plugin = {"plugin": "nav2_costmap_2d::KeepoutFilter", "enabled": True,
                  "filter_info_topic": info_topic}
    return {
        f"{kind}_filter_mask_server": {"ros__parameters": {
            "frame_id": frame_id, "topic_name": topic, "yaml_filename": mask_yaml}},
        f"{kind}_costmap_filter_info_server": {"ros__parameters": {
            "type": FILTER_TYPE[kind], "filter_info_topic": info_topic, "mask_topic": topic,
            "base": base, "multiplier": multiplier}},
        "global_costmap": {"global_costmap": {"ros__parameters": {
            "filters": [f"{kind}_filter"], f"{kind}_filter": plugin}}},
    }


def write_costmap_mask(m: IMacMap, prefix: str | os.PathLike[str], *,
                       kind: Literal["speed", "keepout"] = "speed", threshold: int = 50,
                       min_speed_percent: float = 20.0,
                       unknown_value: int | Literal["auto"] | None = "auto",
                       mask_topic: str | None = None, frame_id: str = "map"
                       ) -> tuple[Path, Path]:
    """Write a nav2 mask ``PREFIX.yaml`` + ``.pgm`` (raw 0..100) and ``PREFIX_filter_info.yaml``.

    ``threshold`` (0..100 of ``dynamics_cost``) picks keepout cells; ``min_speed_percent`` sets
    the speed filter's ``multiplier``; ``unknown_value`` (0..100) replaces unknown cells, or
    ``None`` keeps them unknown (255 in the image); ``"auto"``: 0 (no limit) for speed masks,
    which nav2 cannot read unknown, ``None`` for keepout. Returns ``(mask YAML, info YAML)``.
    """
    cost = m.layer("dynamics_cost")
    if kind == "keepout":
        mask = keepout_mask(cost, threshold)
    elif kind == "speed":
        mask = speed_mask(cost)
    else:
        raise ValueError(f"unknown mask kind {kind!r} (speed or keepout)")
    if unknown_value == "auto":
        unknown_value = 0 if kind == "speed" else None
    if unknown_value is not None:
        if not 0 <= int(unknown_value) <= 100:
            raise ValueError("unknown_value must lie in 0..100")
        mask = np.where(mask < 0, unknown_value, mask).astype(np.int8)
    info = filter_info(kind, "", mask_topic=mask_topic, min_speed_percent=min_speed_percent,
                       frame_id=frame_id)  # validate before writing anything
    when = time_metadata(m)
    mask_yaml = write_ros_map(mask, prefix, resolution=m.resolution, origin=m.origin,
                              mode="raw", time=when)
    info[f"{kind}_filter_mask_server"]["ros__parameters"]["yaml_filename"] = mask_yaml.name
    prefix = Path(prefix)
    info_path = prefix.with_name(prefix.name + "_filter_info.yaml")
    header = (
        f"# nav2 costmap filter ({kind}) for the mask {mask_yaml.name} (mode: raw, 0..100).\n"
        "# Paste these blocks into your nav2 params file; give yaml_filename as a path the\n"
        "# filter_mask_server can open (it is resolved against its working directory).\n"
        f"# Launch nav2_map_server's map_server as {kind}_filter_mask_server and its\n"
        f"# costmap_filter_info_server as {kind}_costmap_filter_info_server; with the other\n"
        "# kind's snippet too, join the two global_costmap filters lists into one.\n"
        "# costmap_filter_info_server type: 0 keepout, 1 speed limit in % (2 absolute m/s).\n"
    )
    if kind == "speed":
        header += ("# Speed limit = base + multiplier * mask value (% of max speed); mask value\n"
                   "# 0 = no limit (unknown cells are written as 0: nav2 rejects -1 here).\n")
    else:
        header += "# Mask value 100 -> cost 254 (lethal); -1 (unknown) leaves the costmap alone.\n"
    if when is not None:
        at = when.get("time_utc", when["time_unix"])
        header += (f"# The mask is of {at} (time bin {when['bin']} of {when['bins']}; "
                   f"{TIME_KEY} in {mask_yaml.name}).\n")
    with atomic_write(info_path, "w") as fh:
        fh.write(header + yaml.safe_dump(info, sort_keys=False))
    return mask_yaml, info_path
