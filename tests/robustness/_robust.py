"""Helpers of the robustness tests (importable as ``_robust``): the CLI in-process, CARMEN lines."""

from __future__ import annotations

import contextlib
import io
import math
from collections.abc import Sequence
from pathlib import Path


def run_cli(args: Sequence[str]) -> tuple[int, str, list[str]]:
    """``imac ARGS`` in-process: ``(exit code, stdout, stderr lines)``.

    Uses redirection rather than ``capsys`` so that it also works inside hypothesis tests.
    """
    from imac.cli import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main([str(a) for a in args])
    return code, out.getvalue(), err.getvalue().splitlines()


def assert_one_error(code: int, err: list[str], *names: str) -> str:
    """Exit 1 and exactly one ``imac: error: `` line naming each of ``names``."""
    assert code == 1, (code, err)
    assert len(err) == 1, err
    line = err[0]
    assert line.startswith("imac: error: "), line
    assert "Traceback" not in line and "internal error" not in line, line
    for n in names:
        assert n in line, (n, line)
    return line


def flaser(n: int = 8, *, pose: tuple[float, float, float] = (1.0, 2.0, 0.1), t: float = 0.0,
           ranges: Sequence[str] | None = None, host: bool = True) -> str:
    """One FLASER line (``n + 11`` tokens, or ``n + 9`` without host and logger time)."""
    r = list(ranges) if ranges is not None else [f"{1.0 + 0.1 * i:.2f}" for i in range(n)]
    x, y, th = pose
    tail = f" {t:.3f} robot {t:.3f}" if host else f" {t:.3f}"
    return (f"FLASER {n} {' '.join(r)} {x!r} {y!r} {th!r} {x!r} {y!r} {th!r}{tail}\n")


def robotlaser(n: int = 8, m: int = 0, *, pose: tuple[float, float, float] = (1.0, 2.0, 0.1),
               t: float = 0.0, res: float | None = None) -> str:
    """One ROBOTLASER1 line (``n + m + 24`` tokens)."""
    fov = math.pi
    res = fov / (n - 1) if res is None and n > 1 else (res if res is not None else 0.01)
    r = " ".join(f"{1.0 + 0.1 * i:.2f}" for i in range(n))
    v = " ".join("0" for _ in range(m))
    x, y, th = pose
    return (f"ROBOTLASER1 0 {-fov / 2!r} {fov!r} {res!r} 8.0 0.01 0 {n} {r} {m}"
            f"{' ' + v if v else ''} {x!r} {y!r} {th!r} {x!r} {y!r} {th!r} 0 0 0 0 0 "
            f"{t:.3f} robot {t:.3f}\n")


def good_log(k: int = 6) -> str:
    """A small valid log: ``k`` FLASER scans with increasing time, plus ODOM noise."""
    lines = ["# a tiny log\n", "PARAM robot_frontlaser_offset 0.0 robot 0.0\n"]
    for i in range(k):
        lines.append(f"ODOM {0.1 * i} 0 0 0 0 0 {i}.0 robot {i}.0\n")
        lines.append(flaser(pose=(0.1 * i, 0.0, 0.0), t=float(i) + 0.5))
    return "".join(lines)


def moving_log(k: int = 60, *, seed: float = 0.0) -> str:
    """A small valid log of ``k`` 24-beam FLASER scans that moves (so every scan adds cells);
    ``seed`` shifts every reading (another log of the same shape)."""
    lines = []
    for i in range(k):
        ranges = [f"{2.0 + 0.05 * ((i * 7 + j) % 11) + seed:.2f}" for j in range(24)]
        lines.append(flaser(24, pose=(0.05 * i, 0.02 * i, 0.01 * i), t=1.0 + i, ranges=ranges))
    return "".join(lines)


def names(folder: Path) -> list[str]:
    """The sorted names in a folder."""
    return sorted(p.name for p in folder.iterdir())
