"""The map file: contract keys, exact round trip, validation, atomic writes."""

from __future__ import annotations

import json
import os
import zipfile
from pathlib import Path

import numpy as np
import pytest

from imac import IMacMap, MapConfig, MapFileError
from imac.mapfile import FORMAT_VERSION


def test_contract_keys_and_dtypes(room_map: IMacMap, tmp_path: Path) -> None:
    path = tmp_path / "room.npz"
    room_map.save(path)
    with np.load(path, allow_pickle=False) as z:
        for k in ("alpha_entry", "beta_entry", "alpha_exit", "beta_exit"):
            assert z[k].dtype.kind == "f" and z[k].shape == room_map.shape
        assert z["last_state"].dtype == np.int8
        assert set(np.unique(z["last_state"])) <= {-1, 0, 1}
        assert z["observations"].dtype.kind in "iu"
        assert z["origin_cell"].dtype == np.int64 and list(z["origin_cell"]) == list(
            room_map.origin_cell)
        assert float(z["resolution"]) == room_map.resolution
        assert int(z["format_version"]) == FORMAT_VERSION
        cfg = json.loads(str(z["config"]))
        assert cfg["resolution"] == room_map.resolution


@pytest.mark.parametrize("compress", [True, False])
def test_round_trip_is_exact(room_map: IMacMap, tmp_path: Path, compress: bool) -> None:
    path = tmp_path / "m.npz"
    room_map.save(path, compress=compress)
    back = IMacMap.load(path)
    assert back.config == room_map.config
    assert back.n_scans == room_map.n_scans
    assert back.origin_cell == room_map.origin_cell and back.shape == room_map.shape
    for name, arr in room_map.state.arrays().items():
        got = back.state.arrays()[name]
        assert got.dtype == arr.dtype
        np.testing.assert_array_equal(got, arr)
    for layer in ("static_map", "classes", "activity_16", "occupancy"):
        np.testing.assert_array_equal(back.layer(layer), room_map.layer(layer))
    # saving the loaded map gives the same bytes (determinism)
    path2 = tmp_path / "m2.npz"
    back.save(path2, compress=compress)
    assert path.read_bytes() == path2.read_bytes()


def test_loaded_map_keeps_integrating(tmp_path: Path) -> None:
    from _scenes import static_room_scans

    scans = static_room_scans(60)
    whole = IMacMap(MapConfig(resolution=0.1, max_range=8.0))
    whole.integrate_many(scans)
    half = IMacMap(MapConfig(resolution=0.1, max_range=8.0))
    half.integrate_many(scans[:30])
    half.save(tmp_path / "half.npz")
    resumed = IMacMap.load(tmp_path / "half.npz")
    resumed.integrate_many(scans[30:])
    for name, arr in whole.state.arrays().items():
        np.testing.assert_array_equal(resumed.state.arrays()[name], arr)


def _rewrite(src: Path, dst: Path, **changes: object) -> None:
    with np.load(src, allow_pickle=False) as z:
        data = {k: z[k] for k in z.files}
    for k, v in changes.items():
        if v is None:
            del data[k]
        else:
            data[k] = v
    np.savez(dst, **data)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"format_version": np.int64(FORMAT_VERSION + 1)}, "newer"),
        ({"format_version": None}, "format_version"),
        ({"alpha_entry": None}, "lacks alpha_entry"),
        ({"last_state": np.zeros((2, 2), np.int8)}, "shape"),
        ({"observations": np.zeros((3, 3), np.float32)}, "dtype"),
        ({"config": np.array("{not json")}, "config"),
        ({"config": np.array('{"bogus": 1}')}, "unknown config field"),
        ({"origin_cell": np.array([1.5, 2.0])}, "origin_cell"),
    ],
)
def test_bad_files_are_refused(room_map: IMacMap, tmp_path: Path, changes: dict,
                               message: str) -> None:
    good = tmp_path / "good.npz"
    room_map.save(good)
    bad = tmp_path / "bad.npz"
    _rewrite(good, bad, **changes)
    with pytest.raises(MapFileError, match=message):
        IMacMap.load(bad)


def test_not_a_map(tmp_path: Path) -> None:
    p = tmp_path / "x.npz"
    p.write_bytes(b"this is not a zip file")
    with pytest.raises(MapFileError, match="not a map file"):
        IMacMap.load(p)
    with pytest.raises(MapFileError, match="no such"):
        IMacMap.load(tmp_path / "missing.npz")
    obj = tmp_path / "obj.npz"
    np.savez(obj, format_version=np.array([object()], dtype=object))
    with pytest.raises(MapFileError):
        IMacMap.load(obj)  # object arrays need pickle, which is never allowed


def test_failed_save_leaves_old_file(room_map: IMacMap, tmp_path: Path,
                                     monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "m.npz"
    room_map.save(path)
    before = path.read_bytes()

    def boom(*a: object, **k: object) -> None:
        raise OSError("disk full")

    monkeypatch.setattr(np.lib.format, "write_array", boom)
    with pytest.raises(OSError):
        room_map.save(path)
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["m.npz"]  # no temp file left
    assert zipfile.is_zipfile(path)


def test_saved_files_get_ordinary_permissions(room_map: IMacMap, tmp_path: Path) -> None:

    path = tmp_path / "perm.npz"
    room_map.save(path)
    umask = os.umask(0)
    os.umask(umask)
    assert (path.stat().st_mode & 0o777) == (0o666 & ~umask)


def test_map_file_bytes_do_not_depend_on_the_clock(room_map: IMacMap, tmp_path: Path,
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    import time as _time

    room_map.save(tmp_path / "a.npz")
    real = _time.time
    monkeypatch.setattr(_time, "time", lambda: real() + 86400 * 400)
    room_map.save(tmp_path / "b.npz")
    assert (tmp_path / "a.npz").read_bytes() == (tmp_path / "b.npz").read_bytes()


def test_temp_names_are_random_and_other_writers_temps_are_kept(tmp_path: Path) -> None:
    from imac.mapfile import atomic_write, temp_prefix

    target = tmp_path / "m.npz"
    assert temp_prefix(target) != temp_prefix(target)  # unique per write, not per PID
    # another writer's temporary file (live in another PID namespace, or dead: nobody can
    # tell) is never removed by this one
    other = tmp_path / ".m.npz.0123456789abcdef.xyz.tmp"
    other.write_bytes(b"x")
    with atomic_write(target) as fh:
        fh.write(b"data")
    assert target.read_bytes() == b"data"
    assert other.exists()
    with pytest.raises(RuntimeError), atomic_write(target) as fh:
        fh.write(b"half")
        raise RuntimeError("boom")
    assert target.read_bytes() == b"data"
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["m.npz", other.name])


def test_map_written_before_the_door_rule_keeps_plain_table_one(room_map: IMacMap,
                                                              tmp_path: Path) -> None:
    src = tmp_path / "new.npz"
    room_map.save(src)
    cfg = json.loads(str(np.load(src, allow_pickle=False)["config"]))
    del cfg["door_occupancy"]  # what a map file of the first session holds
    old = tmp_path / "old.npz"
    _rewrite(src, old, config=np.array(json.dumps(cfg)))
    loaded = IMacMap.load(old)
    assert loaded.config.door_occupancy == 1.0
    assert loaded.config.replace(door_occupancy=room_map.config.door_occupancy) == \
        room_map.config
