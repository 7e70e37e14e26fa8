"""Exports of a map at a time (``imac export --time``) record which time (and bin, period, UTC
offset) they are of, in every format, and nav2 still loads the ROS map."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from PIL import Image

from imac import IMacMap, MapConfig, Scan
from imac.cli import main
from imac.export import TIME_KEY, read_ros_map

T0 = 1772409600.0  # 2026-03-02 00:00:00 UTC
#: 2026-03-02 14:30 UTC: local (UTC+1) 15:30, bin 15 of 24
AT = T0 + 14.5 * 3600.0
#: the keys nav2's map_io (loadMapYaml) reads, with the types it converts them to
NAV2_KEYS = {"image": str, "resolution": float, "origin": list, "free_thresh": float,
             "occupied_thresh": float, "mode": str, "negate": int}


@pytest.fixture(scope="module")
def binned(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A map with 24 bins of local time (UTC+1): a sector blinking by day, shut by night."""
    m = IMacMap(MapConfig(resolution=0.1, max_range=8.0, time_bins=24,
                          time_utc_offset=3600.0))
    ang = np.linspace(-np.pi, np.pi, 180, endpoint=False)
    for hour, blink in ((2.0, False), (14.0, True)):
        for k in range(120):
            r = np.full(180, 3.0)
            if blink and k % 2:
                r[20:40] = 2.0
            m.integrate(Scan(time=T0 + hour * 3600.0 + 10.0 * k, pose=(0.2, -0.1, 0.0),
                             angles=ang, ranges=r))
    path = tmp_path_factory.mktemp("binned") / "m.npz"
    m.save(path)
    return path


def _check_time(info: dict, m: IMacMap) -> None:
    assert info["time_unix"] == AT
    assert info["time_utc"] == "2026-03-02T14:30:00Z"
    assert info["time_local"] == "2026-03-02T15:30:00+01:00"
    assert info["bin"] == m.time_bin(AT) == 15 and info["bins"] == 24
    assert (info["bin_start_s"], info["bin_end_s"]) == (15 * 3600.0, 16 * 3600.0)
    assert info["bin_scans"] == 120  # the scans at 14:00-14:20 UTC
    assert info["period_s"] == 86400.0 and info["utc_offset_s"] == 3600.0


def _export(binned: Path, out: Path, fmt: str, *extra: str, time: bool = True) -> None:
    args = ["export", str(binned), "--format", fmt, "-o", str(out), *extra]
    if time:
        args += ["--time", "2026-03-02T14:30:00Z"]
    assert main(args) == 0


def test_the_ros_map_of_a_time_records_it_and_nav2_still_loads_it(binned: Path,
                                                                  tmp_path: Path) -> None:
    """The yaml keeps nav2's keys, with their types, and adds ``imac_time`` (a mapping):
    nav2's loadMapYaml looks its keys up by name (``doc["image"]`` ...) and ignores others."""
    m = IMacMap.load(binned)
    _export(binned, tmp_path / "day", "ros", "--layer", "static_map")
    doc = yaml.safe_load((tmp_path / "day.yaml").read_text())
    for key, kind in NAV2_KEYS.items():
        assert isinstance(doc[key], kind), key
    assert len(doc["origin"]) == 3 and doc["mode"] in ("trinary", "scale", "raw")
    assert (tmp_path / doc["image"]).is_file()
    assert set(doc) == {*NAV2_KEYS, TIME_KEY}
    _check_time(doc[TIME_KEY], m)
    grid, _, _ = read_ros_map(tmp_path / "day.yaml")
    np.testing.assert_array_equal(grid, m.layer("static_map", time=AT))
    # a whole-day export has no time
    _export(binned, tmp_path / "all", "ros", "--layer", "static_map", time=False)
    assert TIME_KEY not in yaml.safe_load((tmp_path / "all.yaml").read_text())


def test_the_other_formats_of_a_time_record_it(binned: Path, tmp_path: Path) -> None:
    from imac.export.ros_bag import is_map_bag

    m = IMacMap.load(binned)
    _export(binned, tmp_path / "a", "npy", "--layer", "stationary_occupied")
    side = yaml.safe_load((tmp_path / "a.yaml").read_text())
    _check_time(side[TIME_KEY], m)
    np.testing.assert_array_equal(np.load(tmp_path / "a.npy"),
                                  m.layer("stationary_occupied", time=AT))
    _export(binned, tmp_path / "q.png", "png", "--layer", "stationary_occupied")
    with Image.open(tmp_path / "q.png") as img:
        _check_time(json.loads(img.text[TIME_KEY]), m)
    for _ in range(2):  # the second export replaces the bag imac wrote
        _export(binned, tmp_path / "bag", "bag", "--layer", "static_map,occupancy")
    meta = yaml.safe_load((tmp_path / "bag" / "metadata.yaml").read_text())
    custom = meta["rosbag2_bagfile_information"]["custom_data"]
    assert custom["imac_writer"] == "imac" and is_map_bag(tmp_path / "bag")
    _check_time(json.loads(custom[TIME_KEY]), m)
    _export(binned, tmp_path / "mask", "costmap")
    _check_time(yaml.safe_load((tmp_path / "mask.yaml").read_text())[TIME_KEY], m)
    assert "2026-03-02T14:30:00Z (time bin 15 of 24" in (
        tmp_path / "mask_filter_info.yaml").read_text()
    # whole-day exports carry no time
    _export(binned, tmp_path / "b", "npy", "--layer", "stationary_occupied", time=False)
    assert TIME_KEY not in yaml.safe_load((tmp_path / "b.yaml").read_text())
    _export(binned, tmp_path / "bag2", "bag", "--layer", "static_map", time=False)
    meta = yaml.safe_load((tmp_path / "bag2" / "metadata.yaml").read_text())
    assert meta["rosbag2_bagfile_information"]["custom_data"] == {"imac_writer": "imac"}


def test_a_time_beyond_the_calendar_exports_with_its_unix_seconds(binned: Path,
                                                                   tmp_path: Path) -> None:
    """``--time 1e13`` (year 318857) has no ISO 8601 form: the yaml records its Unix seconds
    and bin, and the export is no traceback (before: ValueError from datetime)."""
    assert main(["export", str(binned), "--layer", "static_map", "--time", "1e13",
                 "--format", "ros", "-o", str(tmp_path / "far")]) == 0
    info = yaml.safe_load((tmp_path / "far.yaml").read_text())[TIME_KEY]
    assert info["time_unix"] == 1e13 and "time_utc" not in info
    assert info["bin"] == IMacMap.load(binned).time_bin(1e13)
    assert main(["export", str(binned), "--time", "1e13", "--format", "costmap", "-o",
                 str(tmp_path / "mask")]) == 0
