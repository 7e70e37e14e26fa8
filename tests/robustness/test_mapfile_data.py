"""Map files are data: anything that is not a valid map is refused with one clear error.

Nothing in a file is ever executed (no pickle), and a header declaring a huge array is
refused before numpy allocates it.
"""

from __future__ import annotations

import io
import json
import pickle
import zipfile
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from _robust import assert_one_error, run_cli

from imac import IMacMap, MapConfig, MapFileError, MapSizeError
from imac.mapfile import FORMAT_VERSION, write_npz


@pytest.fixture(scope="module")
def payload(tmp_path_factory: pytest.TempPathFactory) -> dict[str, np.ndarray]:
    from _scenes import static_room_scans

    m = IMacMap(MapConfig(resolution=0.1, max_range=8.0))
    m.integrate_many(static_room_scans(20))
    path = tmp_path_factory.mktemp("payload") / "room.npz"
    m.save(path)
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def write(path: Path, arrays: dict[str, np.ndarray]) -> Path:
    with open(path, "wb") as fh:
        write_npz(fh, arrays)
    return path


def refused(path: Path, *words: str) -> str:
    with pytest.raises(MapFileError) as info:
        IMacMap.load(path)
    msg = str(info.value)
    assert str(path) in msg
    for w in words:
        assert w in msg, (w, msg)
    code, _, err = run_cli(["info", path])
    assert_one_error(code, err, str(path))
    return msg


def test_valid_payload_loads(payload: dict[str, np.ndarray], tmp_path: Path) -> None:
    IMacMap.load(write(tmp_path / "ok.npz", payload))


Edit = Callable[[dict[str, np.ndarray]], None]

EDITS: dict[str, tuple[Edit, str]] = {
    "version_newer": (lambda d: d.update(format_version=np.int64(FORMAT_VERSION + 1)), "newer"),
    "version_0": (lambda d: d.update(format_version=np.int64(0)), "version 0"),
    "version_float": (lambda d: d.update(format_version=np.float64(1.0)), "format_version"),
    "version_array": (lambda d: d.update(format_version=np.array([1, 1])), "format_version"),
    "no_version": (lambda d: d.pop("format_version"), "format_version"),
    "no_counter": (lambda d: d.pop("beta_exit"), "beta_exit"),
    "no_config": (lambda d: d.pop("config"), "config"),
    "f16_counter": (lambda d: d.update(alpha_entry=d["alpha_entry"].astype(np.float16)),
                    "dtype"),
    "mixed_counters": (lambda d: d.update(alpha_exit=d["alpha_exit"].astype(np.float64)),
                       "share one dtype"),
    "obs_int64": (lambda d: d.update(observations=d["observations"].astype(np.int64)),
                  "observations"),
    "counter_1d": (lambda d: d.update(alpha_entry=d["alpha_entry"].ravel()), "2-D"),
    "counter_3d": (lambda d: d.update(alpha_entry=d["alpha_entry"][None]), "2-D"),
    "shape_mismatch": (lambda d: d.update(log_odds=d["log_odds"][:-1]), "shape"),
    "nan_counter": (lambda d: d["beta_entry"].__setitem__((0, 0), np.nan), "non-finite"),
    # an alpha may underflow to 0 (recency with a tiny n_limit); a zero beta or a negative
    # alpha is never a count
    "zero_beta": (lambda d: d["beta_exit"].__setitem__((0, 0), 0.0), "below 1"),
    "negative_alpha": (lambda d: d["alpha_entry"].__setitem__((0, 0), -1.0), "negative"),
    "bad_last_state": (lambda d: d["last_state"].__setitem__((0, 0), 7), "last_state"),
    "state_unobserved": (lambda d: (d["observations"].__setitem__((1, 1), 0),
                                    d["last_state"].__setitem__((1, 1), 1)), "observation"),
    "origin_float": (lambda d: d.update(origin_cell=np.array([0.5, 1.0])), "origin_cell"),
    "origin_3": (lambda d: d.update(origin_cell=np.array([0, 0, 0])), "origin_cell"),
    "resolution_str": (lambda d: d.update(resolution=np.array("0.1")), "resolution"),
    "resolution_other": (lambda d: d.update(resolution=np.float64(0.2)), "disagrees"),
    "config_json_junk": (lambda d: d.update(config=np.array("{not json")), "config"),
    "config_number": (lambda d: d.update(config=np.array(5)), "config"),
    "config_list": (lambda d: d.update(config=np.array('["a"]')), "config"),
    "config_bad_field": (lambda d: d.update(config=np.array(json.dumps(
        {**json.loads(str(d["config"])), "resolution": -1}))), "config"),
    "config_unknown_field": (lambda d: d.update(config=np.array(json.dumps(
        {**json.loads(str(d["config"])), "frobnicate": 1}))), "config"),
    "config_huge": (lambda d: d.update(config=np.array("x" * 2_000_000)), "config"),
    "scale": (lambda d: d.update(log_odds_scale=np.float64(3.0)), "log_odds_scale"),
    "scale_array": (lambda d: d.update(log_odds_scale=np.ones(3)), "log_odds_scale"),
    "n_scans_negative": (lambda d: d.update(n_scans=np.int64(-5)), "n_scans"),
    "n_scans_float": (lambda d: d.update(n_scans=np.float64(3.0)), "n_scans"),
}


@pytest.mark.parametrize("name", sorted(EDITS))
def test_inconsistent_map_files(name: str, payload: dict[str, np.ndarray],
                                tmp_path: Path) -> None:
    edit, word = EDITS[name]
    data = {k: v.copy() for k, v in payload.items()}
    edit(data)
    refused(write(tmp_path / f"{name}.npz", data), word)


class _Boom:
    def __reduce__(self) -> tuple[object, tuple[str]]:
        return (Path.touch, (str(MARKER),))


MARKER = Path("/nonexistent")


@pytest.mark.parametrize("key", ["alpha_entry", "config", "n_scans"])
def test_object_arrays_are_never_unpickled(key: str, payload: dict[str, np.ndarray],
                                           tmp_path: Path, monkeypatch: pytest.MonkeyPatch
                                           ) -> None:
    marker = tmp_path / "executed"
    monkeypatch.setattr(__import__(__name__), "MARKER", marker, raising=False)
    globals()["MARKER"] = marker
    evil = np.empty(1, dtype=object)
    evil[0] = _Boom()
    path = tmp_path / "evil.npz"
    arrays = dict(payload)
    arrays[key] = evil
    np.savez(path, **arrays, allow_pickle=True)
    refused(path, "pickle")
    assert not marker.exists(), "a pickle in the map file was executed"
    # a whole pickle renamed .npz
    pk = tmp_path / "pickle.npz"
    pk.write_bytes(pickle.dumps(_Boom()))
    refused(pk)
    assert not marker.exists()


def _npy_header(shape: tuple[int, ...], dtype: str = "<f4") -> bytes:
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(
        buf, {"descr": dtype, "fortran_order": False, "shape": shape})
    return buf.getvalue()


def test_huge_declared_shape_is_refused_before_allocation(
        payload: dict[str, np.ndarray], tmp_path: Path) -> None:
    """A 40 GB header over a few bytes of data: refused from the header, nothing allocated."""
    import resource

    path = tmp_path / "bomb.npz"
    write(path, {k: v for k, v in payload.items() if k != "alpha_entry"})
    with zipfile.ZipFile(path, "a") as zf:
        zf.writestr("alpha_entry.npy", _npy_header((100_000, 100_000)) + b"\0" * 64)
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    refused(path, "alpha_entry", "declares shape (100000, 100000)")
    assert resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before < 200_000  # KiB


def test_arrays_beyond_memory_are_refused(payload: dict[str, np.ndarray], tmp_path: Path,
                                          monkeypatch: pytest.MonkeyPatch) -> None:
    """The zip-bomb guard: declared sizes are compared with the memory available."""
    import imac.mapfile as mf

    path = write(tmp_path / "big.npz", payload)
    monkeypatch.setattr(mf, "available_bytes", lambda: 2 * 1024)
    with pytest.raises(MapSizeError, match="available"):
        IMacMap.load(path)
    code, _, err = run_cli(["info", path])
    assert_one_error(code, err, str(path), "GB")


def test_non_npy_members_and_broken_zips(payload: dict[str, np.ndarray],
                                         tmp_path: Path) -> None:
    path = tmp_path / "text_member.npz"
    write(path, {k: v for k, v in payload.items() if k != "log_odds"})
    with zipfile.ZipFile(path, "a") as zf:
        zf.writestr("log_odds.npy", b"this is not an array")
    refused(path, "log_odds")
    # an npy header version numpy has not written for maps
    v3 = tmp_path / "v3.npz"
    write(v3, {k: v for k, v in payload.items() if k != "n_scans"})
    with zipfile.ZipFile(v3, "a") as zf:
        zf.writestr("n_scans.npy", b"\x93NUMPY\x09\x00" + b"\0" * 60)
    refused(v3)
    good = write(tmp_path / "good.npz", payload).read_bytes()
    for cut in (10, len(good) // 3, len(good) - 30):
        p = tmp_path / "cut.npz"
        p.write_bytes(good[:cut])
        refused(p)
    # flip bytes in the middle of the (uncompressed) data: CRC error or bad values
    raw = tmp_path / "raw.npz"
    with open(raw, "wb") as fh:
        write_npz(fh, payload, compress=False)
    b = bytearray(raw.read_bytes())
    b[len(b) // 2] ^= 0xFF
    raw.write_bytes(bytes(b))
    refused(raw)
    # a bare .npy named .npz
    npy = tmp_path / "bare.npz"
    np.save(open(npy, "wb"), payload["alpha_entry"])  # noqa: SIM115
    refused(npy)


# ------------------------------------------------------------- issue 14, second attack
def test_an_empty_grid_is_refused(payload: dict[str, np.ndarray], tmp_path: Path) -> None:
    """0 x 0 counters: refused on load, so info, exports and png never see an empty map."""
    data = dict(payload)
    for name in ("alpha_entry", "beta_entry", "alpha_exit", "beta_exit", "last_state",
                 "observations", "log_odds"):
        data[name] = payload[name][:0, :0].copy()
    data["n_scans"] = np.int64(0)
    path = write(tmp_path / "empty.npz", data)
    refused(path, "empty")
    for fmt, out in (("png", "e.png"), ("ros", "e_ros")):
        code, _, err = run_cli(["export", path, "--format", fmt, "-o", tmp_path / out])
        assert_one_error(code, err, str(path))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["empty.npz"]


@pytest.mark.parametrize("key", ["notes", "time_extra", "checkpoint_other"])
def test_unknown_members_are_refused(payload: dict[str, np.ndarray], tmp_path: Path,
                                     key: str) -> None:
    data = {**payload, key: np.arange(3)}
    refused(write(tmp_path / "extra.npz", data), key)


def test_the_documented_optional_keys_are_accepted(payload: dict[str, np.ndarray],
                                                   tmp_path: Path) -> None:
    ok = {**payload, "events": np.zeros((4, 3), np.int32),
          "event_observations": np.zeros(4, np.uint32),
          "checkpoint_scans": np.int64(20), "checkpoint_inputs": np.array("{}")}
    assert IMacMap.load(write(tmp_path / "ok.npz", ok)).n_scans == 20
    bad = {**payload, "events": np.zeros((4, 2), np.float64)}
    refused(write(tmp_path / "bad.npz", bad), "events")
