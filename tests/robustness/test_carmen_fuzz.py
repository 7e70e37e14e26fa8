"""Hypothesis fuzzing of the CARMEN parser: token mutations of valid laser lines.

Every mutated line either parses to a sane scan (finite pose and beam angles, as many beams
as the line declares) or is skipped / raises :class:`imac.InputError`; nothing else.
"""

from __future__ import annotations

import math
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pytest
from _robust import flaser, robotlaser
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from imac import InputError
from imac.io import CarmenReader, iter_batches

_ODD = ["nan", "NaN", "inf", "-inf", "+inf", "1e308", "-1e308", "1e400", "1e-400", "0", "-0",
        "-1", "1", "2", "3", "100000", "100001", "99999999999999999999", "0x10", "1_0", "",
        "1e", "e5", ".", "-", "+", "1.5e3", "12345678901234567890.5", "\u00e9", "1,5", "#",
        "FLASER", "ROBOTLASER1"]

token = st.one_of(st.sampled_from(_ODD),
                  st.floats(allow_nan=True, allow_infinity=True).map(repr),
                  st.integers(-10**6, 10**6).map(str),
                  st.text(alphabet="0123456789.-+eE", min_size=1, max_size=8))


@st.composite
def mutated_line(draw: st.DrawFn) -> str:
    kind = draw(st.sampled_from(["FLASER", "ROBOTLASER1"]))
    n = draw(st.integers(1, 6))
    if kind == "FLASER":
        line = flaser(n, host=draw(st.booleans()))
    else:
        line = robotlaser(n, draw(st.integers(0, 3)))
    tok = line.split()
    for _ in range(draw(st.integers(1, 4))):
        op = draw(st.sampled_from(["replace", "replace", "delete", "insert", "duplicate"]))
        i = draw(st.integers(1, len(tok) - 1)) if len(tok) > 1 else 0
        if op == "replace" and len(tok) > 1:
            tok[i] = draw(token)
        elif op == "delete" and len(tok) > 1:
            del tok[i]
        elif op == "insert":
            tok.insert(i, draw(token))
        elif len(tok) > 1:
            tok.insert(i, tok[i])
    sep = draw(st.sampled_from([" ", "\t", "  "]))
    return sep.join(t for t in tok if t) + "\n"


def declared_beams(line: str) -> int | None:
    """The beam count the line declares (an integral float such as ``3.0`` counts)."""
    tok = line.split()
    try:
        v = float(tok[1] if tok[0] == "FLASER" else tok[8])
    except (IndexError, ValueError):
        return None
    return int(v) if v.is_integer() else None


@pytest.fixture(scope="module", autouse=True)
def _warm(tmp_path_factory: pytest.TempPathFactory) -> None:
    """Load the compiled line scanner once, outside the hypothesis deadlines."""
    log = tmp_path_factory.mktemp("warm") / "w.log"
    log.write_text(flaser(3, t=1.0) + robotlaser(3, t=2.0))
    list(CarmenReader(log))


def check_line(line: str, tmp: Path) -> None:
    log = tmp / "one.log"
    log.write_bytes(line.encode("utf-8", "surrogateescape"))
    for strict in (False, True):
        reader = CarmenReader(log, strict=strict, nohit_range=math.inf)
        try:
            scans = list(reader)
        except InputError as e:
            assert str(log) in str(e)
            scans = []
        try:
            batches = list(iter_batches(reader))
        except InputError:
            batches = []
        assert len(scans) <= 1
        assert sum(b.n_scans for b in batches) == len(scans)
        for s in scans:
            assert all(math.isfinite(v) for v in s.pose), (line, s.pose)
            assert np.isfinite(s.angles).all(), line
            assert s.n_beams == declared_beams(line), line
        for b in batches:
            assert np.isfinite(b.poses).all() and np.isfinite(b.angles).all(), line
            assert int(b.offsets[-1]) == b.ranges.size == b.angles.size
            np.testing.assert_array_equal(b.ranges, scans[0].ranges)
            np.testing.assert_array_equal(b.angles, scans[0].angles)


@settings(max_examples=400, deadline=1000, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(line=mutated_line())
@example(line=robotlaser(3, res=1e308))
@example(line=robotlaser(3, res=float("inf")).replace("3.14159", "inf", 1))
@example(line=robotlaser(4).replace(" -1.57", " 1e308", 1).replace(" 1.0471", " 1e308", 1))
@example(line=flaser(3, host=False).replace("FLASER 3", "FLASER 3.0"))
def test_mutated_laser_lines(line: str) -> None:
    tmp = Path(tempfile.mkdtemp())
    try:
        check_line(line, tmp)
    finally:
        shutil.rmtree(tmp)


@settings(max_examples=150, deadline=1000, derandomize=True)
@given(data=st.binary(max_size=200), prefix=st.sampled_from([b"", b"FLASER ", b"ROBOTLASER1 "]))
def test_random_bytes(data: bytes, prefix: bytes) -> None:
    tmp = Path(tempfile.mkdtemp())
    try:
        log = tmp / "b.log"
        log.write_bytes(prefix + data)
        try:
            scans = list(CarmenReader(log, nohit_range=math.inf))
        except InputError:
            return
        for s in scans:
            assert all(math.isfinite(v) for v in s.pose)
            assert np.isfinite(s.angles).all()
    finally:
        shutil.rmtree(tmp)
