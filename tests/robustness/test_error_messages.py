"""Errors a user causes (issue 14, second attack): bad option values are usage errors (exit
2), a closed stdout pipe ends quietly, and disk-full, read-only and pipe errors name the file
the user gave."""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
from _robust import assert_one_error, moving_log, names, run_cli


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    d = tmp_path_factory.mktemp("err")
    log = d / "in.log"
    log.write_text(moving_log(40))
    m = d / "m.npz"
    code, _, err = run_cli(["build", log, "-o", m, "-q"])
    assert code == 0, err
    return log, m




# ------------------------------------------------------------ bad option values: exit 2
@pytest.mark.parametrize("args", [
    ["build", "{log}", "-o", "{d}/o.npz", "--nohit-range", "-1"],
    ["build", "{log}", "-o", "{d}/o.npz", "--nohit-range", "nan"],
    ["build", "{log}", "-o", "{d}/o.npz", "--nohit-range", "0"],
    ["build", "{log}", "-o", "{d}/o.npz", "--laser-offset", "nan,0,0"],
    ["build", "{log}", "-o", "{d}/o.npz", "--pose", "0,inf,0"],
    ["build", "{log}", "-o", "{d}/o.npz", "--tf-tolerance", "nan"],
    ["build", "{log}", "-o", "{d}/o.zarr", "--tile", "0"],
    ["build", "{log}", "-o", "{d}/o.zarr", "--engine", "dask", "--workers", "0"],
    ["localize", "{m}", "{log}", "-o", "{d}/t.tum", "--initial-pose", "nan,0,0"],
    ["simulate", "nosuchpreset", "-o", "{d}/s"],
    ["simulate", "tiny", "-o", "{d}/s", "--scans", "0"],
    ["simulate", "tiny", "-o", "{d}/s", "--resolution", "nan"],
    ["simulate", "tiny", "-o", "{d}/s", "--pose-noise", "-1"],
    ["simulate", "tiny", "-o", "{d}/s", "--seed", "-1"],
    ["demo", "-o", "{d}/demo", "--scans", "-1"],
    ["demo", "-o", "{d}/demo", "--seed", "-1"],
])
def test_bad_option_values_exit_2_and_write_nothing(built: tuple[Path, Path],
                                                    args: list[str]) -> None:
    log, m = built
    before = names(log.parent)
    code, _, err = run_cli([a.format(log=log, m=m, d=log.parent) for a in args])
    assert code == 2, (code, err)
    assert len(err) == 1 and err[0].startswith("imac: error: "), err
    assert "internal error" not in err[0], err
    assert names(log.parent) == before


# ---------------------------------------------------------------- a closed stdout pipe
def test_a_closed_stdout_pipe_ends_quietly(built: tuple[Path, Path]) -> None:
    """``imac info m.npz | head -0``: no "Broken pipe" error; the status of cat (SIGPIPE)."""
    _, m = built
    r, w = os.pipe()
    os.close(r)  # the reader is gone before the first write
    try:
        proc = subprocess.run([sys.executable, "-m", "imac.cli", "info", str(m)], stdout=w,
                              stderr=subprocess.PIPE, timeout=120, check=False)
    finally:
        os.close(w)
    assert proc.returncode == 141, proc
    assert proc.stderr == b"", proc.stderr


# ---------------------------------------------------------------------- bags from pipes
def test_a_bag_from_a_pipe_says_so(built: tuple[Path, Path]) -> None:
    log, _ = built
    fifo = log.parent / "x.bag"
    os.mkfifo(fifo)
    try:
        code, _, err = run_cli(["build", fifo, "--format", "rosbag", "-o",
                                log.parent / "b.npz"])
        line = assert_one_error(code, err, str(fifo))
        assert "pipe" in line and "storage format" not in line, line
    finally:
        fifo.unlink()


# ------------------------------------------------------------ disk full and read-only
@contextlib.contextmanager
def _tmpfs(at: Path, *options: str) -> Iterator[Path]:
    """A small tmpfs at ``at`` (root only; skipped where mounting is not allowed)."""
    at.mkdir()
    if os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root")
    opts = ",".join(("size=256k", *options))
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", opts, "tmpfs", str(at)],
                          capture_output=True, check=False)
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {done.stderr.decode().strip()}")
    try:
        yield at
    finally:
        subprocess.run(["umount", str(at)], check=False)


def _fill(folder: Path, leave: int) -> None:
    """Fill the filesystem of ``folder`` but about ``leave`` bytes."""
    st = os.statvfs(folder)
    free = st.f_bavail * st.f_frsize
    with open(folder / "fill", "wb") as fh:
        fh.write(b"\0" * max(free - leave, 0))


@pytest.mark.parametrize("fmt,name", [("bag", "bg"), ("npy", "ly"), ("ros", "r")])
@pytest.mark.parametrize("leave", [0, 8192])
def test_disk_full_errors_name_the_output(built: tuple[Path, Path], tmp_path: Path,
                                          fmt: str, name: str, leave: int) -> None:
    _, m = built
    with _tmpfs(tmp_path / "small") as small:
        _fill(small, leave)
        out = small / name
        code, _, err = run_cli(["export", m, "--format", fmt, "-o", out])
        line = assert_one_error(code, err, str(out), "No space left on device")
        assert ".tmp" not in line, line
        assert names(small) == ["fill"]


def test_bag_export_into_a_read_only_folder_names_the_bag(built: tuple[Path, Path],
                                                          tmp_path: Path) -> None:
    _, m = built
    with _tmpfs(tmp_path / "ro", "ro") as ro:
        out = ro / "bg"
        code, _, err = run_cli(["export", m, "--format", "bag", "-o", out])
        line = assert_one_error(code, err, str(out))
        assert f"{out}.x" not in line and ".tmp" not in line, line
