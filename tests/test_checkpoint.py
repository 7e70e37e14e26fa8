"""Checkpoints: Ctrl-C writes one and exits 130; --resume gives the byte-identical map."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from imac.cli import main


@pytest.fixture(scope="module")
def log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("ck")
    assert main(["simulate", "tiny", "-o", str(out), "--scans", "6000"]) == 0
    return out / "tiny.log.gz"


@pytest.fixture(scope="module")
def reference(log: Path) -> Path:
    out = log.with_name("ref.npz")
    assert main(["build", str(log), "-o", str(out), "-q"]) == 0
    return out


def test_resume_after_checkpoint_is_byte_identical(log: Path, reference: Path,
                                                   tmp_path: Path) -> None:
    ck = tmp_path / "ck.npz"
    # a build that checkpoints every 700 scans; then resume from its last checkpoint
    assert main(["build", str(log), "-o", str(tmp_path / "a.npz"), "-q", "--checkpoint",
                 str(ck), "--checkpoint-every", "700"]) == 0
    from imac.checkpoint import load_checkpoint

    m, _ = load_checkpoint(ck)
    assert 0 < m.n_scans < 6000
    out = tmp_path / "resumed.npz"
    assert main(["build", str(log), "-o", str(out), "-q", "--resume", str(ck)]) == 0
    assert out.read_bytes() == reference.read_bytes()
    assert (tmp_path / "a.npz").read_bytes() == reference.read_bytes()


def test_ctrl_c_writes_checkpoint_and_exits_130(log: Path, reference: Path,
                                               tmp_path: Path) -> None:
    ck = tmp_path / "ck.npz"
    out = tmp_path / "out.npz"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(
        [sys.executable, "-m", "imac.cli", "build", str(log), "-o", str(out), "--checkpoint",
         str(ck), "--checkpoint-every", "100", "--max-range", "15"],
        stderr=subprocess.PIPE, stdout=subprocess.PIPE, env=env, text=True)
    deadline = time.time() + 120
    while not ck.exists() and time.time() < deadline and proc.poll() is None:
        time.sleep(0.02)
    if proc.poll() is not None:
        pytest.skip("the build finished before it could be interrupted")
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    if proc.returncode == 0:
        pytest.skip("the build finished before the signal arrived")
    assert proc.returncode == 130, err
    assert "resume" in err and "Traceback" not in err
    assert not out.exists()
    resumed = tmp_path / "resumed.npz"
    assert main(["build", str(log), "-o", str(resumed), "-q", "--resume", str(ck),
                 "--max-range", "15"]) == 0
    assert resumed.read_bytes() == reference.read_bytes()


def test_resume_refuses_other_inputs(log: Path, tmp_path: Path,
                                     capsys: pytest.CaptureFixture[str]) -> None:
    ck = tmp_path / "ck.npz"
    assert main(["build", str(log), "-o", str(tmp_path / "a.npz"), "-q", "--checkpoint",
                 str(ck), "--checkpoint-every", "1000"]) == 0
    other = tmp_path / "other.log"
    other.write_text(log.with_suffix("").name)
    assert main(["build", str(other), "-o", str(tmp_path / "b.npz"), "--resume",
                 str(ck)]) == 1
    assert "checkpoint of other inputs" in capsys.readouterr().err
    assert main(["build", str(log), "-o", str(tmp_path / "b.npz"), "--resume", str(ck),
                 "--resolution", "0.1"]) == 1
    assert "another config" in capsys.readouterr().err


def test_one_core_build_reads_inline_and_gives_the_same_map(
        log: Path, reference: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # with one usable CPU the reader runs in the main thread (a second thread only adds
    # switches there); the map is the same file either way
    import imac.build
    import imac.io

    def no_thread(items: object) -> None:
        raise AssertionError("prefetch thread started on one core")

    monkeypatch.setattr(imac.build, "_usable_cpus", lambda: 1)
    monkeypatch.setattr(imac.io, "prefetch", no_thread)
    out = tmp_path / "one_core.npz"
    assert main(["build", str(log), "-o", str(out), "-q", "--max-range", "15"]) == 0
    assert out.read_bytes() == reference.read_bytes()


def test_a_kept_checkpoint_is_reported(log: Path, tmp_path: Path,
                                       capsys: pytest.CaptureFixture[str]) -> None:
    ck = tmp_path / "ck.npz"
    capsys.readouterr()
    assert main(["build", str(log), "-o", str(tmp_path / "a.npz"), "--checkpoint", str(ck),
                 "--checkpoint-every", "2000"]) == 0
    assert ck.exists()
    err = capsys.readouterr().err
    assert f"checkpoint {ck} kept" in err
