"""Exports of an iMac map into the formats robotics tools read.

* :mod:`imac.export.ros_map`: ROS ``map_server`` / nav2 YAML + PGM (trinary, raw, scale) and
  a reader implementing nav2's load rules.
* :mod:`imac.export.ros_bag`: ROS 2 MCAP bag with one latched ``nav_msgs/msg/OccupancyGrid``
  topic per layer.
* :mod:`imac.export.layers`: float layers as ``.npy`` + YAML sidecar; pixel-exact PNG quick
  looks.
* :mod:`imac.export.costmap`: nav2 costmap-filter masks (keepout, speed) and their parameters.

Every file is written atomically (temporary file beside the target, then rename).
"""

from __future__ import annotations

from .costmap import filter_info, keepout_mask, speed_mask, write_costmap_mask
from .layers import (
    layer_kind,
    read_npy_layer,
    render_layer,
    write_npy_layer,
    write_png_layer,
    write_png_map_layer,
)
from .ros_bag import occupancy_grid_message, write_map_bag, write_occupancy_bag
from .ros_map import (
    FREE_THRESH,
    OCCUPIED_THRESH,
    TIME_KEY,
    grid_to_image,
    read_ros_map,
    time_metadata,
    to_percent,
    write_ros_map,
    write_ros_map_layer,
)

__all__ = [
    "FREE_THRESH",
    "OCCUPIED_THRESH",
    "TIME_KEY",
    "filter_info",
    "grid_to_image",
    "keepout_mask",
    "layer_kind",
    "occupancy_grid_message",
    "read_npy_layer",
    "read_ros_map",
    "render_layer",
    "speed_mask",
    "time_metadata",
    "to_percent",
    "write_costmap_mask",
    "write_map_bag",
    "write_npy_layer",
    "write_occupancy_bag",
    "write_png_layer",
    "write_png_map_layer",
    "write_ros_map",
    "write_ros_map_layer",
]
