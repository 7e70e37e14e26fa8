"""Determinism: the same inputs and config give byte-identical map files."""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from _robust import run_cli


def build_twice(log: Path, tmp: Path, *extra: str, pause: bool = False) -> tuple[bytes, bytes]:
    outs = []
    for k in range(2):
        out = tmp / f"run{k}" / "map.npz"
        code, _, err = run_cli(["build", log, "-o", out, "-q", *extra])
        assert code == 0, err
        outs.append(out)
        if k == 0 and pause:
            time.sleep(2.1)  # zip timestamps have 2 s resolution: a clock in the file shows
    a, b = (p.read_bytes() for p in outs)
    ca, cb = (p.with_suffix(".config.json").read_bytes() for p in outs)
    assert ca == cb
    return a, b


def test_carmen_build_is_byte_identical(tmp_path: Path) -> None:
    code, _, err = run_cli(["simulate", "tiny", "-o", tmp_path / "sim", "--scans", "150",
                            "--resolution", "0.1"])
    assert code == 0, err
    a, b = build_twice(tmp_path / "sim" / "tiny.log.gz", tmp_path, "--resolution", "0.1",
                       pause=True)
    assert a == b


@pytest.mark.data
def test_bag_build_is_byte_identical(tmp_path: Path, laser_data: Path) -> None:
    bag = laser_data / "leg_tracker_stationary_people.bag"
    a, b = build_twice(bag, tmp_path, "--pose", "0,0,0", "--no-crop")
    assert a == b


@pytest.mark.data
def test_real_carmen_build_is_byte_identical(tmp_path: Path, laser_data: Path) -> None:
    a, b = build_twice(laser_data / "intel_corrected.log.gz", tmp_path, "--resolution", "0.1")
    assert a == b
