"""Bounded memory: far scans and pose jumps are refused with MapSizeError naming the scan."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from _robust import assert_one_error, flaser, good_log, run_cli

from imac import IMacMap, MapConfig, MapSizeError, Scan


def scan(x: float, y: float = 0.0, n: int = 30) -> Scan:
    return Scan(time=0.0, pose=(x, y, 0.0), angles=np.linspace(-math.pi, math.pi, n),
                ranges=np.full(n, 2.0))


def test_jump_of_1e9_m_is_refused_naming_the_scan() -> None:
    m = IMacMap()
    m.integrate_many([scan(0.0), scan(0.5)])
    with pytest.raises(MapSizeError, match=r"^scan 3 \(pose x=1e\+09"):
        m.integrate_many([scan(0.2), scan(1e9)])
    # the refused batch changed nothing; the map is still usable
    assert m.n_scans == 2 and m.shape[0] * m.shape[1] < 1e6
    m.integrate(scan(0.1))
    assert m.n_scans == 3


def test_far_scan_inside_a_batch_names_its_index() -> None:
    m = IMacMap(MapConfig(max_cells=10_000))
    with pytest.raises(MapSizeError, match=r"^scan 3 .*max_cells=10,000"):
        m.integrate_many([scan(0.0), scan(0.1), scan(0.2), scan(60.0), scan(0.3)])
    assert m.n_scans == 0


@pytest.mark.parametrize("x", [1e15, -1e17, 1e19, 1e300])
def test_pose_too_far_for_the_grid(x: float) -> None:
    """Beyond 2**40 cells float64 cannot resolve the grid: refused, not silent nonsense."""
    m = IMacMap()
    with pytest.raises(MapSizeError, match=r"^scan 0 .*lose precision"):
        m.integrate(scan(x))
    m2 = IMacMap()
    m2.integrate(scan(0.0, 1e9))  # a whole log far away but within range is fine
    assert m2.origin[1] == pytest.approx(1e9, abs=10)


def test_cli_far_jump_one_line(tmp_path: Path) -> None:
    log = tmp_path / "jump.log"
    log.write_text(good_log(4) + flaser(pose=(1e9, 1e9, 0.0), t=10.0) + good_log(2))
    out = tmp_path / "jump.npz"
    code, _, err = run_cli(["build", log, "-o", out, "-q"])
    line = assert_one_error(code, err, "scan 4", "max_cells=300,000,000")
    assert "1e+09" in line
    assert not out.exists()


def test_cli_small_budget(tmp_path: Path) -> None:
    log = tmp_path / "walk.log"
    log.write_text("".join(flaser(pose=(0.5 * i, 0.0, 0.0), t=float(i)) for i in range(40)))
    out = tmp_path / "walk.npz"
    code, _, err = run_cli(["build", log, "-o", out, "-q", "--max-cells", "10000"])
    line = assert_one_error(code, err, "max_cells=10,000")
    assert ": scan " in line and line.startswith("imac: error: ")  # names file and scan
    assert not out.exists()
    code, _, err = run_cli(["build", log, "-o", out, "-q", "--max-cells", "1000000"])
    assert code == 0, err
    h, w = IMacMap.load(out).shape
    assert h * w <= 1_000_000


def test_cli_pose_beyond_the_grid(tmp_path: Path) -> None:
    log = tmp_path / "far.log"
    log.write_text(flaser(pose=(1e17, 0.0, 0.0), t=1.0) * 2)
    out = tmp_path / "far.npz"
    code, _, err = run_cli(["build", log, "-o", out, "-q"])
    assert_one_error(code, err, "scan 0", "precision")
    assert not out.exists()
