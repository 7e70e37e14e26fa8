"""nav2 costmap-filter masks: raw map_server maps that survive exactly."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from imac.export import filter_info, keepout_mask, read_ros_map, write_costmap_mask


def test_speed_mask_round_trip(small_map, tmp_path):
    cost = small_map.layer("dynamics_cost")
    assert cost.max() > 50  # the fixture has a dynamic sector
    mask_yaml, info_yaml = write_costmap_mask(small_map, tmp_path / "speed", kind="speed")
    assert (mask_yaml.name, info_yaml.name) == ("speed.yaml", "speed_filter_info.yaml")
    assert yaml.safe_load(mask_yaml.read_text())["mode"] == "raw"
    grid, res, origin = read_ros_map(mask_yaml)
    assert (cost < 0).any()
    np.testing.assert_array_equal(grid, np.where(cost < 0, 0, cost))  # unknown -> no limit
    assert (res, origin) == (small_map.resolution, small_map.origin)
    exact, _ = write_costmap_mask(small_map, tmp_path / "speed_u", unknown_value=None)
    np.testing.assert_array_equal(read_ros_map(exact)[0], cost)
    info = yaml.safe_load(info_yaml.read_text())
    server = info["speed_costmap_filter_info_server"]["ros__parameters"]
    assert server["type"] == 1
    assert server["base"] == 100.0 and server["multiplier"] == pytest.approx(-0.8)
    assert server["mask_topic"] == info["speed_filter_mask_server"]["ros__parameters"]["topic_name"]
    assert info["speed_filter_mask_server"]["ros__parameters"]["yaml_filename"] == "speed.yaml"
    plugin = info["global_costmap"]["global_costmap"]["ros__parameters"]["speed_filter"]
    assert plugin["plugin"] == "nav2_costmap_2d::SpeedFilter"
    # the speed limit nav2 computes stays within 20..100 % of the maximum speed
    known = cost[cost > 0].astype(float)
    limit = server["base"] + server["multiplier"] * known
    assert limit.min() >= 20.0 and limit.max() <= 100.0


def test_keepout_mask_round_trip(small_map, tmp_path):
    cost = small_map.layer("dynamics_cost")
    mask_yaml, info_yaml = write_costmap_mask(small_map, tmp_path / "keep", kind="keepout",
                                              threshold=60)
    grid, _, _ = read_ros_map(mask_yaml)
    expect = np.where(cost >= 60, 100, 0)
    expect[cost < 0] = -1
    np.testing.assert_array_equal(grid, expect)
    assert set(np.unique(grid).tolist()) == {-1, 0, 100}
    server = yaml.safe_load(info_yaml.read_text())["keepout_costmap_filter_info_server"]
    assert server["ros__parameters"]["type"] == 0
    assert (server["ros__parameters"]["base"], server["ros__parameters"]["multiplier"]) == (
        0.0, 1.0)


def test_unknown_value_and_errors(small_map, tmp_path):
    mask_yaml, _ = write_costmap_mask(small_map, tmp_path / "k", kind="keepout",
                                      unknown_value=0)
    grid, _, _ = read_ros_map(mask_yaml)
    assert grid.min() == 0
    np.testing.assert_array_equal(keepout_mask(np.array([[-1, 49, 50]])), [[-1, 0, 100]])
    with pytest.raises(ValueError):
        write_costmap_mask(small_map, tmp_path / "z", kind="nope")  # type: ignore[arg-type]
    with pytest.raises(ValueError):
        filter_info("speed", "m.yaml", min_speed_percent=120.0)
    assert not (tmp_path / "z.yaml").exists()


def test_keepout_and_speed_snippets_combine_into_two_filters(small_map, tmp_path):
    """Both snippets pasted into one params file: distinct nodes and topics, and the joined
    global_costmap holds two filters, each listening to its own info server."""
    docs = {}
    for kind in ("keepout", "speed"):
        _, info_yaml = write_costmap_mask(small_map, tmp_path / kind, kind=kind)
        docs[kind] = yaml.safe_load(info_yaml.read_text())
    nodes = [set(d) - {"global_costmap"} for d in docs.values()]
    assert not nodes[0] & nodes[1]  # no node of one snippet overwrites the other's
    merged: dict = {}
    for d in docs.values():
        for node, params in d.items():
            if node != "global_costmap":
                merged[node] = params
        gc = d["global_costmap"]["global_costmap"]["ros__parameters"]
        into = merged.setdefault("global_costmap", {"global_costmap": {"ros__parameters": {
            "filters": []}}})["global_costmap"]["ros__parameters"]
        into["filters"] += gc["filters"]
        into.update({k: v for k, v in gc.items() if k != "filters"})
    text = yaml.safe_dump(merged)
    gc = yaml.safe_load(text)["global_costmap"]["global_costmap"]["ros__parameters"]
    assert sorted(gc["filters"]) == ["keepout_filter", "speed_filter"]
    infos = {n: p["ros__parameters"] for n, p in yaml.safe_load(text).items()
             if n.endswith("costmap_filter_info_server")}
    masks = {n: p["ros__parameters"] for n, p in yaml.safe_load(text).items()
             if n.endswith("filter_mask_server")}
    assert len(infos) == 2 and len(masks) == 2
    assert len({p["filter_info_topic"] for p in infos.values()}) == 2
    assert len({p["topic_name"] for p in masks.values()}) == 2
    for kind in ("keepout", "speed"):
        info = infos[f"{kind}_costmap_filter_info_server"]
        assert gc[f"{kind}_filter"]["filter_info_topic"] == info["filter_info_topic"]
        assert info["mask_topic"] == masks[f"{kind}_filter_mask_server"]["topic_name"]
