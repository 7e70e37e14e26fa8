"""ROS 2 MCAP bag export, read back with rosbags' AnyReader."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.interfaces import QosDurability
from rosbags.typesys import Stores, get_typestore

from imac.errors import OutputError
from imac.export import to_percent, write_map_bag, write_occupancy_bag


def _read(path: Path) -> dict[str, tuple[object, object, int]]:
    out = {}
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        for conn in reader.connections:
            assert conn.msgtype == "nav_msgs/msg/OccupancyGrid"
            qos = conn.ext.offered_qos_profiles
            assert [q.durability for q in qos] == [QosDurability.TRANSIENT_LOCAL]
        for conn, t_ns, raw in reader.messages():
            assert conn.topic not in out
            out[conn.topic] = (conn, reader.deserialize(raw, conn.msgtype), t_ns)
    return out


def test_map_bag_round_trip(small_map, tmp_path):
    names = ("static_map", "dynamics_cost", "occupancy")
    stamp = 1_700_000_000_123_456_789
    bag = write_map_bag(small_map, tmp_path / "maps", names, stamp_ns=stamp)
    assert bag == tmp_path / "maps" and (bag / "metadata.yaml").is_file()
    assert list(bag.glob("*.mcap"))
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temp left
    msgs = _read(bag)
    assert set(msgs) == {f"/imac/{n}" for n in names}
    h, w = small_map.shape
    for name in names:
        _, msg, t_ns = msgs[f"/imac/{name}"]
        assert t_ns == stamp
        assert msg.header.frame_id == "map"
        assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (1_700_000_000, 123_456_789)
        assert msg.info.map_load_time == msg.header.stamp
        assert (msg.info.width, msg.info.height) == (w, h)
        assert msg.info.resolution == np.float32(small_map.resolution)
        p = msg.info.origin
        assert (p.position.x, p.position.y, p.position.z) == (*small_map.origin, 0.0)
        assert (p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w) == (
            0.0, 0.0, 0.0, 1.0)
        assert msg.data.dtype == np.int8
        np.testing.assert_array_equal(msg.data.reshape(h, w), to_percent(small_map.layer(name)))
    occ = small_map.layer("occupancy")
    data = msgs["/imac/occupancy"][1].data.reshape(h, w)
    assert np.all(data[np.isnan(occ)] == -1)
    assert np.all(np.abs(data[~np.isnan(occ)] - occ[~np.isnan(occ)] * 100) <= 0.5)


def test_bag_row_order_and_overwrite(tmp_path):
    g = np.array([[0, 1, 2], [3, 4, -1]], np.int8)  # row 0 bottom
    bag = write_occupancy_bag(tmp_path / "b", {"/map": g}, resolution=0.5, origin=(1.0, 2.0),
                              frame_id="world", stamp_ns=5)
    msg = _read(bag)["/map"][1]
    assert msg.data.tolist() == [0, 1, 2, 3, 4, -1]
    assert msg.header.frame_id == "world"
    with pytest.raises(OutputError):
        write_occupancy_bag(bag, {"/map": g}, resolution=0.5, origin=(0, 0))
    write_occupancy_bag(bag, {"/map": g[::-1]}, resolution=0.5, origin=(0, 0), overwrite=True)
    assert _read(bag)["/map"][1].data.tolist() == [3, 4, -1, 0, 1, 2]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b"]


def test_bag_metadata_is_the_version_humble_reads(small_map, tmp_path):
    """metadata.yaml as ROS 2 Humble (rosbag2 0.15) writes it: version 5, each topic's
    offered_qos_profiles a YAML string (Humble's yaml-cpp cannot convert a list), no key
    of a later version but ``custom_data`` holding imac's marker alone (rosbag2 reads the
    metadata's fields by name, so Humble ignores it; it proves imac wrote the folder)."""
    import yaml

    bag = write_map_bag(small_map, tmp_path / "maps", ("static_map", "occupancy"))
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 5 and info["storage_identifier"] == "mcap"
    v5 = {"version", "storage_identifier", "duration", "starting_time", "message_count",
          "topics_with_message_count", "compression_format", "compression_mode",
          "relative_file_paths", "files"}
    assert set(info) - v5 == {"custom_data"}
    assert info["custom_data"] == {"imac_writer": "imac"}
    for t in info["topics_with_message_count"]:
        meta = t["topic_metadata"]
        assert set(meta) == {"name", "type", "serialization_format", "offered_qos_profiles"}
        assert isinstance(meta["offered_qos_profiles"], str)
        (qos,) = yaml.safe_load(meta["offered_qos_profiles"])
        # KEEP_LAST 1, RELIABLE, TRANSIENT_LOCAL: rmw's enum values, as Humble writes them
        assert (qos["history"], qos["depth"], qos["reliability"], qos["durability"]) == \
            (1, 1, 1, 1)
        assert qos["deadline"] == {"sec": 0, "nsec": 0}
    assert len(_read(bag)) == 2  # and rosbags reads it back, QoS included
