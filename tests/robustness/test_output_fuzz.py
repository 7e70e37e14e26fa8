"""Hypothesis fuzzing of output paths and pipes (issue 14).

Output paths: any mix of map, checkpoint and snapshot paths drawn among the input, each
other, existing folders and files: the build either succeeds with every output written and
the input intact, or fails with one line (exit 1 or 2) having written nothing at all.

Pipes: any log, plain or gzipped, read through a FIFO gives exactly the scans the same bytes
give from a regular file, whatever the number of scans the no-hit detection holds back.
"""

from __future__ import annotations

import gzip
import os
import shutil
import tempfile
import threading
from pathlib import Path

import numpy as np
import pytest
from _robust import flaser, run_cli
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from imac.io import open_scans

LOG = "".join(flaser(12, pose=(0.1 * i, 0.0, 0.02 * i), t=float(i),
                     ranges=[f"{1.5 + 0.1 * ((i + j) % 5):.2f}" for j in range(12)])
              for i in range(30))

#: names an output may take: fresh, the input, a folder, another file, nested, odd
NAMES = ["o.npz", "in.log", "dir", "dir/o.npz", "other.npz", "new/sub/o.npz", "o_scan10.npz",
         "ck.npz", "o.config.json", "x" * 240 + ".npz", "notes.txt"]


def _tree(root: Path) -> dict[str, bytes | None]:
    out: dict[str, bytes | None] = {}
    for p in sorted(root.rglob("*")):
        out[str(p.relative_to(root))] = None if p.is_dir() else p.read_bytes()
    return out


@settings(max_examples=30, deadline=None, suppress_health_check=list(HealthCheck))
@given(output=st.sampled_from([n for n in NAMES if n.endswith(".npz")]),
       checkpoint=st.none() | st.sampled_from(NAMES),
       snapshots=st.sampled_from(["", "10", "10,20"]))
def test_output_paths_all_or_nothing(output: str, checkpoint: str | None, snapshots: str
                                     ) -> None:
    root = Path(tempfile.mkdtemp())
    try:
        (root / "in.log").write_text(LOG)
        (root / "dir").mkdir()
        (root / "other.npz").write_bytes(b"not mine")
        (root / "notes.txt").write_text("keep me")
        before = _tree(root)
        args: list[str | Path] = ["build", root / "in.log", "-o", root / output, "-q"]
        if checkpoint is not None:
            args += ["--checkpoint", root / checkpoint, "--checkpoint-every", "10"]
        if snapshots:
            args += ["--snapshots", snapshots]
        code, _, err = run_cli(args)
        after = _tree(root)
        assert after["in.log"] == before["in.log"]
        assert after["notes.txt"] == before["notes.txt"] or "notes.txt" in (checkpoint,)
        assert not [k for k in after if k.split("/")[-1].startswith(".")], after.keys()
        if code == 0:
            assert after.get(output) is not None
            assert after.get(output.replace(".npz", ".config.json")) is not None
            for s in filter(None, snapshots.split(",")):
                assert after.get(output.replace(".npz", f"_scan{s}.npz")) is not None
        else:
            assert code in (1, 2), err
            assert len(err) == 1 and err[0].startswith("imac: error: "), err
            assert "internal error" not in err[0], err
            assert after == before  # a refused build writes nothing
    finally:
        shutil.rmtree(root, ignore_errors=True)


@st.composite
def logs(draw: st.DrawFn) -> str:
    k = draw(st.integers(0, 40))
    lines = []
    for i in range(k):
        n = draw(st.integers(1, 6))
        sat = draw(st.booleans())
        ranges = ["50.0" if sat and j % 2 else f"{1.0 + 0.5 * j:.1f}" for j in range(n)]
        lines.append(flaser(n, pose=(0.1 * i, 0.0, 0.0), t=float(i), ranges=ranges,
                            host=draw(st.booleans())))
        if draw(st.booleans()):
            lines.append(draw(st.sampled_from(["ODOM 0 0 0 0 0 0 1 r 1\n", "# c\n", "\n",
                                               "FLASER 3 x\n"])))
    return "".join(lines)


def _scans(src: object) -> list[tuple[tuple[float, ...], bytes]]:
    return [(s.pose, np.asarray(s.ranges).tobytes()) for s in src]  # type: ignore[attr-defined]


@pytest.mark.filterwarnings("ignore::imac.io.ReaderWarning")
@settings(max_examples=25, deadline=None, suppress_health_check=list(HealthCheck))
@given(text=logs(), gz=st.booleans(), detect=st.integers(1, 30),
       nohit=st.sampled_from([None, 40.0]))
def test_a_fifo_gives_the_scans_of_the_file(text: str, gz: bool, detect: int,
                                            nohit: float | None) -> None:
    root = Path(tempfile.mkdtemp())
    try:
        payload = gzip.compress(text.encode(), mtime=0) if gz else text.encode()
        plain = root / "f.log"
        plain.write_bytes(payload)
        fifo = root / "p.log"
        os.mkfifo(fifo)

        def feed() -> None:
            with open(fifo, "wb") as fh:
                fh.write(payload)

        writer = threading.Thread(target=feed, daemon=True)
        writer.start()
        got: list[object] = []
        errors: list[str] = []
        for path, sink in ((fifo, got), (plain, None)):
            try:
                scans = _scans(open_scans(path, detect_scans=detect, nohit_range=nohit))
            except Exception as exc:  # the same error for both, or none
                errors.append(f"{type(exc).__name__}")
                scans = []
            if sink is not None:
                sink.extend(scans)
            else:
                assert got == scans
        writer.join(timeout=10)
        assert len(set(errors)) <= 1 and len(errors) in (0, 2), errors
    finally:
        shutil.rmtree(root, ignore_errors=True)
