"""Issue 14, items 5-11: all outputs or none, SIGTERM like Ctrl-C, memory budgets, lying
lines, crafted map files, hostile API inputs, internal errors and the smaller ones."""

from __future__ import annotations

import gzip
import io
import json
import math
import os
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest
from _robust import assert_one_error, flaser, moving_log, names, run_cli

from imac import IMacMap, MapConfig, Scan
from imac.errors import ImacError, MapFileError, MapSizeError


@pytest.fixture
def log(tmp_path: Path) -> Path:
    p = tmp_path / "in.log"
    p.write_text(moving_log())
    return p




# --------------------------------------------------------------- 5. all outputs or none
@pytest.mark.parametrize("case", ["config_is_folder", "missing_checkpoint_folder",
                                  "snapshot_is_folder", "long_name"])
def test_build_refuses_an_unwritable_output_before_the_first_scan(log: Path, case: str
                                                                  ) -> None:
    tmp = log.parent
    out = tmp / "h.npz"
    extra: list[str | Path] = []
    if case == "config_is_folder":
        (tmp / "h.config.json").mkdir()
    elif case == "missing_checkpoint_folder":
        (tmp / "ro").mkdir()
        os.chmod(tmp / "ro", 0o500)
        extra = ["--checkpoint", tmp / "ro" / "sub" / "ck.npz", "--checkpoint-every", "10"]
    elif case == "snapshot_is_folder":
        (tmp / "h_scan30.npz").mkdir()
        extra = ["--snapshots", "10,30"]
    else:
        out = tmp / ("x" * 230 + ".npz")
    before = names(tmp)
    try:
        code, _, err = run_cli(["build", log, "-o", out, "-q", *extra])
        if case == "missing_checkpoint_folder" and os.geteuid() == 0:
            pytest.skip("root writes into read-only folders")
        assert_one_error(code, err)
        assert names(tmp) == before  # nothing written: no map, no snapshot, no temp file
    finally:
        if (tmp / "ro").exists():
            os.chmod(tmp / "ro", 0o700)


def test_checkpoint_in_a_new_folder_is_created(log: Path) -> None:
    ck = log.parent / "new" / "deeper" / "ck.npz"
    code, _, err = run_cli(["build", log, "-o", log.with_name("o.npz"), "-q", "--checkpoint",
                            ck, "--checkpoint-every", "20"])
    assert code == 0, err
    assert ck.is_file()


def test_a_late_failure_leaves_no_snapshot(log: Path, monkeypatch: pytest.MonkeyPatch
                                           ) -> None:
    """Disk full at the final save: the snapshots written before it go too (all or none)."""
    import imac.map as imap

    real = imap.IMacMap.save
    calls = {"n": 0}

    def save(self: IMacMap, path: str | os.PathLike[str], **kw: object) -> None:
        calls["n"] += 1
        if calls["n"] == 3:  # two snapshots saved, then the map itself
            raise OSError(28, "No space left on device", str(path))
        real(self, path, **kw)  # type: ignore[arg-type]

    monkeypatch.setattr(imap.IMacMap, "save", save)
    before = names(log.parent)
    code, _, err = run_cli(["build", log, "-o", log.with_name("o.npz"), "-q",
                            "--snapshots", "10,20"])
    line = assert_one_error(code, err, "No space left")
    assert ".tmp" not in line  # names the target, not a temporary file
    assert names(log.parent) == before


def test_export_with_a_folder_where_the_yaml_goes_writes_nothing(log: Path) -> None:
    m = log.with_name("m.npz")
    assert run_cli(["build", log, "-o", m, "-q"])[0] == 0
    (log.parent / "st.yaml").mkdir()
    before = names(log.parent)
    code, _, err = run_cli(["export", m, "--format", "ros", "-o", log.parent / "st"])
    assert_one_error(code, err, "st.yaml")
    assert names(log.parent) == before  # no .pgm left behind


def test_output_through_a_symlink_writes_the_target(log: Path) -> None:
    real = log.with_name("real.npz")
    real.write_bytes(b"old")
    link = log.with_name("link.npz")
    link.symlink_to(real.name)
    assert run_cli(["build", log, "-o", link, "-q"])[0] == 0
    assert link.is_symlink()
    assert IMacMap.load(real).n_scans == 60


# ------------------------------------------------------------------------------ 6. SIGTERM
@pytest.mark.parametrize("with_checkpoint", [True, False])
def test_sigterm_is_like_ctrl_c(tmp_path: Path, with_checkpoint: bool) -> None:
    log = tmp_path / "big.log.gz"
    with gzip.open(log, "wt") as fh:
        for _ in range(40):
            fh.write(moving_log(500))
    ck, out = tmp_path / "ck.npz", tmp_path / "o.npz"
    args = [sys.executable, "-m", "imac.cli", "build", str(log), "-o", str(out),
            "--snapshots", "100"]
    if with_checkpoint:
        args += ["--checkpoint", str(ck), "--checkpoint-every", "100"]
    proc = subprocess.Popen(args, stderr=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    deadline = time.time() + 60
    time.sleep(1.0)
    def started() -> bool:  # the build is under way: a checkpoint, or a staged snapshot
        return ck.exists() if with_checkpoint else any(
            p.name.startswith(".o_scan100.npz.") for p in tmp_path.iterdir())

    while not started() and proc.poll() is None and time.time() < deadline:
        time.sleep(0.05)
    if proc.poll() is not None:
        pytest.skip("the build finished before it could be stopped")
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert not out.exists()
    assert [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")] == []
    if with_checkpoint:
        assert "resume with --resume" in err
        assert IMacMap.load(ck).n_scans > 0


def test_temp_names_are_random(tmp_path: Path) -> None:
    from imac.mapfile import temp_prefix

    names = {temp_prefix(tmp_path / "m.npz") for _ in range(50)}
    assert len(names) == 50
    assert all(str(os.getpid()) not in n.split(".") for n in names)


# ------------------------------------------------------------------------------- 7. memory
def test_build_budget_follows_the_memory_available(log: Path,
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    import imac.memory as mem

    monkeypatch.setattr(mem, "available_bytes", lambda: 50_000_000)  # ~520k cells
    m = IMacMap(MapConfig(resolution=0.05))
    jump = Scan(time=0, pose=(400.0, 400.0, 0.0), angles=[0.0], ranges=[1.0])
    m.integrate(Scan(time=0, pose=(0.0, 0.0, 0.0), angles=[0.0], ranges=[1.0]))
    with pytest.raises(MapSizeError, match="available memory"):
        m.integrate(jump)


def test_available_bytes_respects_rlimit_as() -> None:
    import imac.memory as mem

    if mem.available_bytes() < 2**31:
        pytest.skip("less than 2 GiB available: the limit would not be the smallest bound")
    code = ("import resource; resource.setrlimit(resource.RLIMIT_AS, (2**30, "
            "resource.RLIM_INFINITY)); import imac.memory as m; print(m.available_bytes())")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert 0 < int(out.stdout) < 2**30


def test_map_loader_counts_what_using_the_map_needs(tmp_path: Path,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    import imac.mapfile as mf

    m = IMacMap(MapConfig(resolution=0.1))
    m.integrate(Scan(time=0, pose=(0.0, 0.0, 0.0), angles=np.linspace(-3, 3, 200),
                     ranges=np.full(200, 20.0)))
    path = tmp_path / "m.npz"
    m.save(path)
    cells = m.shape[0] * m.shape[1]
    # room for the arrays themselves (24 bytes a cell) but not for using them
    monkeypatch.setattr(mf, "available_bytes", lambda: cells * 40)
    with pytest.raises(MapSizeError, match="bytes per cell"):
        IMacMap.load(path)


def test_an_over_long_line_is_skipped_without_holding_it(tmp_path: Path) -> None:
    import resource

    from imac.io.carmen import MAX_LINE_BYTES

    log = tmp_path / "long.log"
    with open(log, "w") as fh:
        fh.write(moving_log(5))
        fh.write("FLASER " + "1 " * (3 * MAX_LINE_BYTES // 2) + "\n")
        fh.write(moving_log(5))
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    code, _, err = run_cli(["build", log, "-o", tmp_path / "l.npz"])
    assert code == 0, err
    assert any("line too long" in e for e in err), err
    assert any("read 10 scans" in e for e in err), err
    grown_kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before
    assert grown_kib < 60_000  # not the 12 MB line parsed into floats


def test_a_long_log_is_read_once(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from imac.io import carmen

    opens = {"n": 0}
    real = carmen.CarmenReader._open

    def counted(self: carmen.CarmenReader):  # type: ignore[no-untyped-def]
        opens["n"] += 1
        return real(self)

    monkeypatch.setattr(carmen.CarmenReader, "_open", counted)
    log = tmp_path / "l.log"
    log.write_text(moving_log(30))
    assert run_cli(["build", log, "-o", tmp_path / "l.npz", "-q"])[0] == 0
    assert opens["n"] == 1


# -------------------------------------------------------------------- 8. lying beam counts
def test_a_beam_count_that_understates_the_readings_is_skipped(tmp_path: Path) -> None:
    lying = ["FLASER 180 " + " ".join(["2.0"] * 183) + " 1 2 0.1 1 2 0.1\n",
             "FLASER 24 " + " ".join(["2.0"] * 26) + " 1 2 0.1 1 2 0.1 5.0\n"]
    log = tmp_path / "lie.log"
    log.write_text(moving_log(10) + "".join(lying * 5))
    code, _, err = run_cli(["build", log, "-o", tmp_path / "l.npz"])
    assert code == 0, err
    assert any("read 10 scans" in e for e in err), err
    assert any("skipped 10 malformed" in e and "host" in e for e in err), err
    code, _, err = run_cli(["build", log, "-o", tmp_path / "s.npz", "--strict"])
    assert_one_error(code, err, f"{log}:11")


def test_non_finite_timestamps_are_malformed(tmp_path: Path) -> None:
    from imac.io import open_scans

    log = tmp_path / "t.log"
    log.write_text(moving_log(3) + flaser(24, t=math.nan).replace("nan robot nan", "nan robot 1.0"))
    src = open_scans(log)
    with pytest.warns(UserWarning, match="time"):
        assert len(list(src)) == 3


# ---------------------------------------------------------------------------- 9. map files
@pytest.fixture
def payload(tmp_path: Path) -> tuple[Path, dict[str, np.ndarray]]:
    m = IMacMap(MapConfig(resolution=0.1))
    m.integrate(Scan(time=0, pose=(0.0, 0.0, 0.0), angles=np.linspace(-1, 1, 30),
                     ranges=np.full(30, 2.0)))
    path = tmp_path / "m.npz"
    m.save(path)
    with np.load(path, allow_pickle=False) as z:
        return path, {k: z[k] for k in z.files}


def _write(path: Path, data: dict[str, np.ndarray]) -> Path:
    from imac.mapfile import write_npz

    with open(path, "wb") as fh:
        write_npz(fh, data)
    return path


@pytest.mark.parametrize("edit,word", [
    (lambda d: d["beta_entry"].__setitem__((0, 0), 0.5), "below 1"),
    (lambda d: d["observations"].__setitem__((0, 0), 2**32 - 1), "observations"),
    (lambda d: d.update(n_scans=np.uint64(2**63 + 5)), "n_scans"),
    (lambda d: d.update(origin_cell=np.array([2**63 + 5, 0], np.uint64)), "origin_cell"),
    (lambda d: d.update(resolution=np.float64(1e300)), "resolution"),
])
def test_crafted_map_values_are_refused(payload: tuple[Path, dict[str, np.ndarray]],
                                        edit: object, word: str, tmp_path: Path) -> None:
    _, data = payload
    data = {k: v.copy() for k, v in data.items()}
    edit(data)  # type: ignore[operator]
    path = _write(tmp_path / "bad.npz", data)
    with pytest.raises(MapFileError, match=word):
        IMacMap.load(path)
    code, _, err = run_cli(["info", path])
    assert_one_error(code, err, str(path))


def test_big_endian_arrays_load_native_and_integrate(
        payload: tuple[Path, dict[str, np.ndarray]], tmp_path: Path) -> None:
    src, data = payload
    swapped = {k: (v.astype(v.dtype.newbyteorder(">")) if v.dtype.kind in "fiu" else v)
               for k, v in data.items()}
    m = IMacMap.load(_write(tmp_path / "be.npz", swapped))
    ref = IMacMap.load(src)
    scan = Scan(time=1, pose=(0.1, 0.0, 0.2), angles=np.linspace(-1, 1, 30),
                ranges=np.full(30, 2.5))
    m.integrate(scan)
    ref.integrate(scan)
    m.save(tmp_path / "a.npz")
    ref.save(tmp_path / "b.npz")
    assert (tmp_path / "a.npz").read_bytes() == (tmp_path / "b.npz").read_bytes()


@pytest.mark.parametrize("pose", ["123", b"123", {1.0, 2.0, 3.0}, {"x": 1, "y": 2, "z": 3}])
def test_pose_of_the_wrong_type_is_refused(pose: object) -> None:
    with pytest.raises(ImacError, match="pose"):
        Scan(time=0, pose=pose, angles=[0.0, 0.1, 0.2], ranges=[1.0, 1.0, 1.0])  # type: ignore[arg-type]


def test_object_ranges_and_non_scans_are_project_errors() -> None:
    with pytest.raises(ImacError):
        Scan(time=0, pose=(0, 0, 0), angles=[0.0], ranges=np.array([object()]))
    m = IMacMap()
    with pytest.raises(ImacError, match="Scan"):
        m.integrate("not a scan")  # type: ignore[arg-type]
    with pytest.raises(ImacError):
        m.integrate_arrays(np.zeros((1, 3)), [0, 1], ["a"], [1.0], [0.0], [np.inf])


# ----------------------------------------------------------------------- 10. internal errors
def test_deeply_nested_config_json_is_a_map_file_error(
        payload: tuple[Path, dict[str, np.ndarray]], tmp_path: Path) -> None:
    _, data = payload
    data = dict(data, config=np.array("[" * 100_000 + "]" * 100_000))
    path = _write(tmp_path / "deep.npz", data)
    code, _, err = run_cli(["info", path])
    assert_one_error(code, err, str(path))


def test_encrypted_member_is_a_map_file_error(payload: tuple[Path, dict[str, np.ndarray]],
                                              tmp_path: Path) -> None:
    src, _ = payload
    raw = bytearray(src.read_bytes())
    with zipfile.ZipFile(io.BytesIO(bytes(raw))) as zf:
        infos = zf.infolist()
    # set the "encrypted" flag bit in every local and central header
    for sig in (b"PK\x03\x04", b"PK\x01\x02"):
        at = 0
        while (at := raw.find(sig, at)) >= 0:
            flag = at + (6 if sig == b"PK\x03\x04" else 8)
            raw[flag] |= 1
            at += 4
    path = tmp_path / "enc.npz"
    path.write_bytes(bytes(raw))
    assert infos
    code, _, err = run_cli(["info", path])
    assert_one_error(code, err, str(path))


@pytest.mark.parametrize("args", [["figures", "{m}", "-o", "{d}", "--dpi", "100000"],
                                  ["export", "{m}", "--format", "png", "--scale", "100000",
                                   "-o", "{d}/x.png"],
                                  ["export", "{m}", "--format", "costmap", "--kind",
                                   "keepout", "--threshold", "-100", "-o", "{d}/k"]])
def test_absurd_option_values_are_usage_errors(log: Path, args: list[str]) -> None:
    m = log.with_name("m.npz")
    assert run_cli(["build", log, "-o", m, "-q"])[0] == 0
    before = names(log.parent)
    code, _, err = run_cli([a.format(m=m, d=log.parent) for a in args])
    assert code == 2, err
    assert names(log.parent) == before


def test_config_from_a_device_or_huge_file_is_refused(log: Path) -> None:
    code, _, err = run_cli(["build", log, "-o", log.with_name("o.npz"), "--config",
                            "/dev/zero"])
    assert code == 2 and len(err) == 1 and "/dev/zero" in err[0], err


# ---------------------------------------------------------------------------- 11. smaller
def test_yaml_config_errors_are_one_line_and_numbers_are_numbers(log: Path) -> None:
    bad = log.with_name("bad.yaml")
    bad.write_text("resolution: [1,\n  2\nmax_range: : 3\n")
    code, _, err = run_cli(["build", log, "-o", log.with_name("o.npz"), "--config", bad])
    assert code == 2 and len(err) == 1 and str(bad) in err[0], err
    good = log.with_name("good.yaml")
    good.write_text("resolution: 1e-1\n")  # YAML 1.1 reads this as a string
    out = log.with_name("o.npz")
    code, _, err = run_cli(["build", log, "-o", out, "-q", "--config", good])
    assert code == 0, err
    assert json.loads(out.with_suffix(".config.json").read_text())["resolution"] == 0.1


def test_non_utf8_config_names_the_file(log: Path) -> None:
    bad = log.with_name("latin.yaml")
    bad.write_bytes(b"resolution: 0.1 # caf\xe9\n")
    code, _, err = run_cli(["build", log, "-o", log.with_name("o.npz"), "--config", bad])
    assert code == 2 and len(err) == 1 and str(bad) in err[0], err


@pytest.mark.parametrize("reading", ["0", "nan", "-1"])
def test_a_log_without_any_usable_reading_is_an_error(tmp_path: Path, reading: str) -> None:
    log = tmp_path / "z.log"
    log.write_text("".join(flaser(8, t=float(i), ranges=[reading] * 8) for i in range(5)))
    out = tmp_path / "z.npz"
    code, _, err = run_cli(["build", log, "-o", out, "-q"])
    assert_one_error(code, err, str(log), "no usable reading")
    assert not out.exists()


@pytest.mark.parametrize("args", [["--checkpoint-every", "-5", "--checkpoint", "c.npz"],
                                  ["--snapshots", "-3"]])
def test_negative_counts_are_usage_errors(log: Path, args: list[str]) -> None:
    code, _, err = run_cli(["build", log, "-o", log.with_name("o.npz"), "-q",
                            *[a if a != "c.npz" else str(log.with_name(a)) for a in args]])
    assert code == 2, err


def test_debug_shows_the_traceback(log: Path) -> None:
    proc = subprocess.run([sys.executable, "-m", "imac.cli", "--debug", "info",
                           str(log.with_name("missing.npz"))], capture_output=True, text=True,
                          check=False)
    assert proc.returncode != 0 and "Traceback" in proc.stderr
