"""Nothing lost (issue 14, items 1-4): exports never delete what the tool did not write,
outputs never overwrite inputs, pipes lose no scan, and a resume is refused unless it
continues exactly the build its checkpoint came from."""

from __future__ import annotations

import gzip
import os
import subprocess
import sys
import threading
from pathlib import Path

import pytest
from _robust import assert_one_error, moving_log, run_cli


def _log(k: int = 60, *, seed: float = 0.0) -> str:
    """A small valid log of ``k`` FLASER scans that moves, after a comment line."""
    return "# tiny\n" + moving_log(k, seed=seed)


@pytest.fixture
def small_map(tmp_path: Path) -> Path:
    log = tmp_path / "in.log"
    log.write_text(_log())
    out = tmp_path / "fr.npz"
    code, _, err = run_cli(["build", log, "-o", out, "-q"])
    assert code == 0, err
    return out


# ------------------------------------------------------------------- 1. bag export targets
def test_bag_export_refuses_an_existing_folder_and_keeps_its_files(small_map: Path) -> None:
    maps = small_map.parent / "maps"
    maps.mkdir()
    (maps / "notes.txt").write_text("x")
    code, _, err = run_cli(["export", small_map, "--format", "bag", "-o", maps])
    assert_one_error(code, err, str(maps))
    assert (maps / "notes.txt").read_text() == "x"
    assert sorted(p.name for p in maps.iterdir()) == ["notes.txt"]


@pytest.mark.parametrize("target", ["cwd", "dot", "input"])
def test_bag_export_never_replaces_the_input_or_the_working_folder(
        small_map: Path, target: str, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(small_map.parent)
    before = sorted(p.name for p in small_map.parent.iterdir())
    data = small_map.read_bytes()
    out = {"cwd": str(small_map.parent), "dot": ".", "input": small_map.name}[target]
    code, _, err = run_cli(["export", small_map.name, "--format", "bag", "-o", out])
    assert_one_error(code, err)
    assert sorted(p.name for p in small_map.parent.iterdir()) == before
    assert small_map.read_bytes() == data


@pytest.mark.parametrize("kind", ["recording", "renamed", "extra_file", "no_marker"])
def test_bag_export_refuses_a_bag_imac_did_not_provably_write(small_map: Path,
                                                              kind: str) -> None:
    """A ROS 2 recording (metadata.yaml + .mcap) is not imac's: it is never replaced."""
    rec = small_map.parent / "rec"
    if kind == "recording":
        rec.mkdir()
        (rec / "metadata.yaml").write_text(
            "rosbag2_bagfile_information:\n  version: 5\n  storage_identifier: mcap\n")
        (rec / "rec_0.mcap").write_bytes(os.urandom(100_000))
    else:
        own = small_map.parent / ("rec" if kind != "renamed" else "own")
        code, _, err = run_cli(["export", small_map, "--format", "bag", "-o", own])
        assert code == 0, err
        if kind == "renamed":  # imac's bag under another name: its .mcap name no longer fits
            own.rename(rec)
        elif kind == "extra_file":
            (rec / "notes.txt").write_text("mine")
        else:
            meta = rec / "metadata.yaml"
            meta.write_text(meta.read_text().replace("imac_writer", "someone"))
    before = {p.name: p.read_bytes() for p in rec.iterdir()}
    code, _, err = run_cli(["export", small_map, "--format", "bag", "-o", rec])
    assert_one_error(code, err, str(rec))
    assert {p.name: p.read_bytes() for p in rec.iterdir()} == before


def test_bag_export_replaces_its_own_bag(small_map: Path) -> None:
    bag = small_map.parent / "b"
    for _ in range(2):
        code, _, err = run_cli(["export", small_map, "--format", "bag", "-o", bag])
        assert code == 0, err
    assert (bag / "metadata.yaml").is_file()
    assert [p.name for p in small_map.parent.iterdir() if p.name.startswith(".")] == []


# ------------------------------------------------------- 2. outputs that are inputs or twins
@pytest.mark.parametrize("case", ["checkpoint_is_log", "output_is_log", "snapshot_is_checkpoint",
                                  "checkpoint_is_output", "config_is_log"])
def test_build_refuses_outputs_that_collide(tmp_path: Path, case: str) -> None:
    log = tmp_path / "in.log"
    log.write_text(_log(40))
    data = log.read_bytes()
    args = {
        "checkpoint_is_log": ["-o", tmp_path / "o.npz", "--checkpoint", log,
                              "--checkpoint-every", "10"],
        "output_is_log": ["-o", tmp_path / "in.npz"],
        "snapshot_is_checkpoint": ["-o", tmp_path / "s.npz", "--checkpoint",
                                   tmp_path / "s_scan30.npz", "--snapshots", "30"],
        "checkpoint_is_output": ["-o", tmp_path / "o.npz", "--checkpoint", tmp_path / "o.npz"],
        "config_is_log": ["-o", tmp_path / "in.npz"],
    }[case]
    if case == "output_is_log":
        log = log.rename(tmp_path / "in.npz")  # a log named like the output
        args = ["--format", "carmen", *args]
    if case == "config_is_log":
        log = log.rename(tmp_path / "in.config.json")
        args = ["--format", "carmen", *args]
    code, _, err = run_cli(["build", log, "-q", *args])
    assert_one_error(code, err)
    assert log.read_bytes() == data
    assert sorted(p.name for p in tmp_path.iterdir()) == [log.name]


# ------------------------------------------------------------------------------- 3. pipes
def _fifo_build(tmp_path: Path, payload: bytes, name: str, *extra: str
                ) -> tuple[int, list[str]]:
    fifo = tmp_path / name
    os.mkfifo(fifo)

    def feed() -> None:
        with open(fifo, "wb") as fh:
            fh.write(payload)

    writer = threading.Thread(target=feed, daemon=True)
    writer.start()
    proc = subprocess.run([sys.executable, "-m", "imac.cli", "build", str(fifo), "-o",
                           str(tmp_path / "f.npz"), *extra], capture_output=True, text=True,
                          timeout=120, check=False)
    writer.join(timeout=10)
    return proc.returncode, proc.stderr.splitlines()


@pytest.mark.parametrize("gz", [False, True])
def test_a_fifo_is_read_once_with_every_scan(tmp_path: Path, gz: bool) -> None:
    # 2,600 scans: more than the 2,000 the no-hit detection reads, so a second open of the
    # pipe (the old reader opened it three times) loses scans or hangs
    text = _log(2600).encode()
    payload = gzip.compress(text, mtime=0) if gz else text
    code, err = _fifo_build(tmp_path, payload, "f.log.gz" if gz else "f.log",
                            "--format", "carmen")
    assert code == 0, err
    assert any("read 2,600 scans" in line for line in err), err
    ref = tmp_path / "ref.log"
    ref.write_bytes(text)
    code, _, e2 = run_cli(["build", ref, "-o", tmp_path / "ref.npz", "-q"])
    assert code == 0, e2
    assert (tmp_path / "f.npz").read_bytes() == (tmp_path / "ref.npz").read_bytes()


def test_stdin_pipe_with_nohit_range_keeps_the_head(tmp_path: Path) -> None:
    text = _log(300).encode()
    proc = subprocess.run([sys.executable, "-m", "imac.cli", "build", "/dev/stdin",
                           "--format", "carmen", "--nohit-range", "50", "-o",
                           str(tmp_path / "p.npz")], input=text, capture_output=True,
                          timeout=120, check=False)
    assert proc.returncode == 0, proc.stderr
    assert b"read 300 scans" in proc.stderr


def test_a_pipe_reader_refuses_a_second_pass(tmp_path: Path) -> None:
    from imac.errors import InputError
    from imac.io import open_scans

    fifo = tmp_path / "p.log"
    os.mkfifo(fifo)
    t = threading.Thread(target=lambda: fifo.write_text(_log(5)), daemon=True)
    t.start()
    src = open_scans(fifo)
    assert len(list(src)) == 5
    t.join(timeout=10)
    with pytest.raises(InputError, match="only once"):
        list(src)


# ------------------------------------------------------------------ 4. resume identity
@pytest.fixture
def checkpointed(tmp_path: Path) -> tuple[Path, Path]:
    log = tmp_path / "in.log"
    log.write_text(_log(80))
    ck = tmp_path / "ck.npz"
    code, _, err = run_cli(["build", log, "-o", tmp_path / "a.npz", "-q", "--checkpoint", ck,
                            "--checkpoint-every", "50"])
    assert code == 0, err
    return log, ck


@pytest.mark.parametrize("extra", [["--nohit-range", "2.3"], ["--laser-offset", "0.1,0,0"],
                                   ["--strict"]])
def test_resume_with_other_reader_options_is_refused(checkpointed: tuple[Path, Path],
                                                     extra: list[str]) -> None:
    log, ck = checkpointed
    out = log.with_name("r.npz")
    code, _, err = run_cli(["build", log, "-o", out, "-q", "--resume", ck, *extra])
    assert_one_error(code, err, str(ck), "option")
    assert not out.exists()


def test_resume_of_an_edited_file_of_the_same_size_is_refused(
        checkpointed: tuple[Path, Path]) -> None:
    log, ck = checkpointed
    text = log.read_text()
    edited = text.replace("2.05", "2.15", 1)
    assert edited != text and len(edited) == len(text)
    log.write_text(edited)
    out = log.with_name("r.npz")
    code, _, err = run_cli(["build", log, "-o", out, "-q", "--resume", ck])
    assert_one_error(code, err, str(ck), "differ")
    assert not out.exists()


def test_resume_of_the_same_build_is_identical(checkpointed: tuple[Path, Path]) -> None:
    log, ck = checkpointed
    out = log.with_name("r.npz")
    code, _, err = run_cli(["build", log, "-o", out, "-q", "--resume", ck])
    assert code == 0, err
    assert out.read_bytes() == log.with_name("a.npz").read_bytes()
