"""CARMEN reader: the two shared logs, and small generated logs for every odd case."""

from __future__ import annotations

import gzip
import math
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from imac import IMacMap, InputError, MapConfig
from imac.io import CarmenReader, ReaderWarning, detect_nohit_range
from imac.io.carmen import _scan_numbers


def _flaser(ranges: list[str], pose: str = "1 2 0.5", t: str = "10.5") -> str:
    return f"FLASER {len(ranges)} {' '.join(ranges)} {pose} {pose} {t} host {t}\n"


def _scans(reader: CarmenReader) -> list:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        return list(reader)


@pytest.mark.data
def test_fr079(laser_data: Path) -> None:
    r = CarmenReader(laser_data / "fr079_corrected.log.gz")
    scans = _scans(r)  # strictly increasing times: no warning
    assert len(scans) == 4791 and {s.n_beams for s in scans} == {360}
    assert r.stats.nohit_range == 81.91 and r.nohit_cutoff() == 81.91
    assert scans[0].time == 0.227623 and scans[-1].time == pytest.approx(1061.50, abs=0.01)
    assert list(scans[0].ranges[:3]) == [1.65, 1.66, 1.63] and scans[0].ranges[25] == np.inf
    np.testing.assert_allclose(scans[0].angles, -math.pi / 2 + np.arange(360) * math.pi / 360)
    fin = np.concatenate([s.ranges for s in scans])
    share = np.isinf(fin).mean()
    assert 0.015 < share < 0.03 and fin[np.isfinite(fin)].max() < 40
    assert dict(r.stats.skipped) == {"comment": 2, "PARAM": 187, "ODOM": 9725, "NEFF": 4791}
    assert r.stats.lines == 19496 and r.stats.time_backsteps == 0
    # the batch path gives the same numbers
    batches = list(r.batches())
    np.testing.assert_array_equal(np.concatenate([b.ranges for b in batches]), fin)
    np.testing.assert_array_equal(np.concatenate([b.poses for b in batches]),
                                  [s.pose for s in scans])
    assert sum(b.n_scans for b in batches) == 4791


@pytest.mark.data
def test_intel_warns_once_about_time(laser_data: Path) -> None:
    r = CarmenReader(laser_data / "intel_corrected.log.gz")
    with pytest.warns(ReaderWarning) as rec:
        scans = list(r)
    assert len(rec) == 1 and "4 backward" in str(rec[0].message)
    assert len(scans) == 910 and {s.n_beams for s in scans} == {180}
    assert r.stats.nohit_range == 81.83 and r.stats.time_backsteps == 4
    assert scans[0].time == pytest.approx(32.91, abs=0.01)
    assert scans[-1].time == pytest.approx(2683.77, abs=0.01)
    assert [s.time for s in scans][295] < scans[294].time  # file order kept


def test_malformed_lines_skipped_and_counted(tmp_path: Path) -> None:
    good = _flaser(["1.0", "2.0", "3.0"])
    bad = [
        "FLASER 3 1.0 2.0 1 2 0.5 1 2\n",  # too few tokens
        _flaser(["1.0", "x", "3.0"]),  # not a number
        "FLASER -3 1 2 3 1 2 0.5 1 2 0.5 10 host 10\n",
        "FLASER 200000 1 2 3\n",
        _flaser(["1.0", "2.0", "3.0"], pose="nan 2 0.5"),
        _flaser(["1.0", "2.0", "3.0"], pose="1 inf 0.5"),
    ]
    p = tmp_path / "bad.log"
    p.write_text("# comment\nPARAM a b c\n" + good + "".join(bad) + "ODOM 1 2 3 0 0 0 1 h 1\n"
                 + "SOMETHING else\n" + _flaser(["4", "nan", "inf"], t="11"))
    r = CarmenReader(p, nohit_range=math.inf)
    with pytest.warns(ReaderWarning, match=r"skipped 6 malformed.*bad\.log:4") as rec:
        scans = list(r)
    assert len(rec) == 1
    assert len(scans) == 2
    np.testing.assert_array_equal(scans[1].ranges, [4.0, np.nan, np.inf])
    sk = r.stats.skipped
    assert sk["malformed:token count"] == 1 and sk["malformed:not a number"] == 1
    assert sk["malformed:beam count"] == 2 and sk["malformed:pose not finite"] == 2
    assert sk["ODOM"] == 1 and sk["SOMETHING"] == 1 and sk["comment"] == 1
    with pytest.raises(InputError, match=r"bad\.log:4: "):
        list(CarmenReader(p, strict=True))


def test_gzip_detected_by_magic(tmp_path: Path) -> None:
    text = "".join(_flaser(["1.5", "2.5"], t=str(k)) for k in range(5))  # no no-hit value
    plain, packed, misnamed = tmp_path / "a.gz", tmp_path / "b.log", tmp_path / "c.clf"
    plain.write_text(text)  # a plain text file named .gz
    packed.write_bytes(gzip.compress(text.encode()))  # gzip named .log
    misnamed.write_bytes(gzip.compress(text.encode()))
    got = [[s.ranges.tolist() for s in CarmenReader(q, nohit_range=math.inf)]
           for q in (plain, packed, misnamed)]
    assert got[0] == got[1] == got[2] == [[1.5, 2.5]] * 5


def test_truncated_gzip(tmp_path: Path) -> None:
    text = "".join(_flaser([f"{k % 7 + 0.5}"] * 50, t=str(k)) for k in range(2000))
    data = gzip.compress(text.encode())
    p = tmp_path / "cut.log.gz"
    p.write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError, match=r"cut\.log\.gz:\d+: corrupt or truncated gzip"):
        list(CarmenReader(p))


def test_binary_empty_and_missing(tmp_path: Path) -> None:
    junk = tmp_path / "junk.log"
    junk.write_bytes(np.random.default_rng(1).integers(0, 256, 5000, np.uint8).tobytes())
    with pytest.raises(InputError, match=r"junk\.log: binary"):
        list(CarmenReader(junk))
    empty = tmp_path / "empty.log"
    empty.write_bytes(b"")
    with pytest.raises(InputError, match=r"empty\.log: no usable laser scan.*empty"):
        list(CarmenReader(empty))
    only_odom = tmp_path / "odom.log"
    only_odom.write_text("ODOM 1 2 3 0 0 0 1 h 1\n")
    with pytest.raises(InputError, match=r"odom\.log: no usable.*ODOM: 1"):
        list(CarmenReader(only_odom))
    with pytest.raises(InputError, match="no such file"):
        CarmenReader(tmp_path / "missing.log")
    latin = tmp_path / "latin.log"
    latin.write_bytes(b"# \xd6rebro log\n" + _flaser(["1"]).encode())
    assert len(list(CarmenReader(latin))) == 1


def test_robotlaser1(tmp_path: Path) -> None:
    ranges = "1.0 2.0 3.0 8.0 2.5"
    line = (f"ROBOTLASER1 0 -1.5 3.0 0.75 8.0 0.01 0 5 {ranges} 2 7 8 "
            "1.0 2.0 0.5 0.9 1.9 0.4 0.1 0.0 0.3 0.2 0.1 12.25 host 12.25\n")
    zero_res = line.replace(" 0.75 8.0", " 0 8.0").replace("12.25", "13.0")
    p = tmp_path / "rl.clf"
    p.write_text(line + zero_res + line.replace(" 2 7 8 ", " 0 ").replace("12.25", "14"))
    s = list(CarmenReader(p, nohit_range=math.inf))
    assert len(s) == 3
    assert s[0].pose == (1.0, 2.0, 0.5) and s[0].range_max == 8.0 and s[0].time == 12.25
    np.testing.assert_array_equal(s[0].angles, -1.5 + np.arange(5) * 0.75)
    np.testing.assert_array_equal(s[0].ranges, [1.0, 2.0, 3.0, 8.0, 2.5])
    np.testing.assert_allclose(s[1].angles, -1.5 + np.arange(5) * 3.0 / 4)  # fov / (n - 1)
    np.testing.assert_array_equal(s[2].ranges, s[0].ranges)


def test_nohit_detection_and_override(tmp_path: Path) -> None:
    lines = [_flaser(["1.0", "50.0", "2.0", "50.0"], t=str(k)) for k in range(20)]
    p = tmp_path / "n.log"
    p.write_text("".join(lines))
    assert next(iter(CarmenReader(p))).ranges.tolist() == [1.0, math.inf, 2.0, math.inf]
    assert next(iter(CarmenReader(p, nohit_range=math.inf))).ranges.tolist() == [1, 50, 2, 50]
    assert next(iter(CarmenReader(p, nohit_range=1.5))).ranges.tolist() == [1, *[math.inf] * 3]
    assert detect_nohit_range([np.array([1.0, 2.0, 3.0])]) == math.inf
    assert detect_nohit_range([np.array([1.0, np.inf, np.nan, 9.0, 9.0])]) == 9.0
    assert detect_nohit_range([]) == math.inf


def test_time_anomalies_warn_once(tmp_path: Path) -> None:
    zero = tmp_path / "zero.log"
    zero.write_text("".join(_flaser(["1"], t="0") for _ in range(4)))
    with pytest.warns(ReaderWarning, match="all 4 scan timestamps are zero") as rec:
        assert len(list(CarmenReader(zero))) == 4
    assert len(rec) == 1
    rep = tmp_path / "rep.log"
    rep.write_text("".join(_flaser(["1"], t=t) for t in ("1", "2", "2", "1.5", "3")))
    r = CarmenReader(rep)
    with pytest.warns(ReaderWarning, match=r"1 backward step\(s\), 1 repeat\(s\)") as rec:
        assert [s.time for s in r] == [1, 2, 2, 1.5, 3]
    assert len(rec) == 1


def test_geometry_options(tmp_path: Path) -> None:
    p = tmp_path / "g.log"
    p.write_text("PARAM robot_frontlaser_offset 0.25 nohost 0\n"
                 + _flaser(["1", "2", "3", "4"], pose="1 2 1.5707963267948966"))
    s = next(iter(CarmenReader(p)))
    assert s.pose == (1.0, 2.0, math.pi / 2)
    # CARMEN's readlog.c guess for 4 beams: pi / (n - 1)
    np.testing.assert_allclose(s.angles, -math.pi / 2 + np.arange(4) * math.pi / 3)
    s = next(iter(CarmenReader(p, fov=math.pi)))  # an explicit fov: start + i * fov / n
    np.testing.assert_allclose(s.angles, -math.pi / 2 + np.arange(4) * math.pi / 4)
    s = next(iter(CarmenReader(p, linspace=True, fov=1.0, start=-0.5)))
    np.testing.assert_allclose(s.angles, np.linspace(-0.5, 0.5, 4))
    for off in (0.25, (0.25, 0.0, 0.0), "param"):
        s = next(iter(CarmenReader(p, laser_offset=off)))
        assert s.pose == pytest.approx((1.0, 2.25, math.pi / 2))
    s = next(iter(CarmenReader(p, laser_offset=(0.0, 0.1, 0.2))))
    assert s.pose == pytest.approx((0.9, 2.0, math.pi / 2 + 0.2))
    with pytest.raises(InputError):
        CarmenReader(p, laser_offset="front")
    with pytest.raises(InputError):
        CarmenReader(p, messages=("LASER9",))


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(allow_nan=False, allow_infinity=False, width=64), min_size=1,
                max_size=30),
       st.sampled_from(["{!r}", "{:.6g}", "{:.2f}", "{:.3e}", "{:.17g}"]))
def test_compiled_parser_is_bit_identical(values: list[float], fmt: str) -> None:
    tokens = [fmt.format(v) for v in values]
    line = ("X " + " ".join(tokens) + " host 1").encode()
    out = np.empty(len(line))
    nnum, ntok = _scan_numbers(np.frombuffer(line, np.uint8), out)
    assert ntok == len(tokens) + 3
    # the scanner stops (and the reader falls back to Python) only on long/extreme tokens
    want = [float(t) for t in tokens]
    assert out[:nnum].tolist() == want[:nnum]
    if nnum < len(tokens):
        t = tokens[nnum].lstrip("+-").lower()
        digits = len(t.split("e")[0].replace(".", "").lstrip("0"))
        assert digits > 15 or "e" in t or len(t) > 17


_SPECIAL = ["nan", "-nan", "NaN", "+nan", "inf", "-inf", "Infinity", "-INFINITY", "+Inf"]


@settings(max_examples=60, deadline=None)
@given(st.lists(st.one_of(st.sampled_from(_SPECIAL),
                          st.floats(-1e6, 1e6).map("{:.4f}".format)),
                min_size=1, max_size=30))
def test_compiled_parser_reads_nan_and_inf_as_python_does(tokens: list[str]) -> None:
    line = ("X " + " ".join(tokens) + " host 1").encode()
    out = np.empty(len(line))
    nnum, ntok = _scan_numbers(np.frombuffer(line, np.uint8), out)
    assert (nnum, ntok) == (len(tokens), len(tokens) + 3)
    want = np.array([float(t) for t in tokens])
    assert out[:nnum].view(np.int64).tolist() == want.view(np.int64).tolist()  # NaN signs too
    for bad in ("nana", "infinit", "in", "-", "n4n", "1nan"):  # not numbers: parsing stops
        nnum, _ = _scan_numbers(np.frombuffer(f"X 1 {bad} 2".encode(), np.uint8), out)
        assert nnum == 1


def test_lines_with_dropouts_take_the_fast_path(tmp_path: Path) -> None:
    # a dropped-out reading is written as nan: such lines are the common case of a real log
    ranges = ["1.5", "nan", "2.25", "inf", "-nan", "3.0"]
    line = ("ROBOTLASER1 0 -1.5 3.0 0.5 15.0 0.01 0 6 " + " ".join(ranges) +
            " 0 1.0 2.0 0.5 1.0 2.0 0.5 0.0 0.0 0.0 0.0 0.0 12.5 host 12.5\n")
    p = tmp_path / "d.log"
    p.write_text(line)
    r = CarmenReader(p, nohit_range=math.inf)
    fast = r._fast("ROBOTLASER1", line.encode(), 1)
    slow = r._robotlaser(line.split(), 1)
    assert fast is not None
    assert fast.ranges.view(np.int64).tolist() == slow.ranges.view(np.int64).tolist()
    assert (fast.time, fast.pose, fast.range_max) == (slow.time, slow.pose, slow.range_max)
    assert fast.angles.tolist() == slow.angles.tolist()
    # a non-finite pose still goes to the slow path, which names the problem
    bad = line.replace(" 1.0 2.0 0.5 1.0 2.0 0.5 ", " nan 2.0 0.5 nan 2.0 0.5 ")
    assert r._fast("ROBOTLASER1", bad.encode(), 1) is None


@pytest.mark.parametrize("n, inc", [(180, 1.0), (181, 1.0), (360, 0.5), (361, 0.5),
                                    (400, 0.25), (401, 0.25), (541, 180 / 540), (90, 180 / 89)])
def test_old_style_angles_follow_carmen_readlog(tmp_path: Path, n: int, inc: float) -> None:
    """FLASER lines carry no angles: CARMEN's reader starts at -90 degrees and guesses the
    increment from the beam count (carmen_laser_guess_angle_increment)."""
    p = tmp_path / "a.log"
    p.write_text(_flaser(["1.0"] * n))
    s = next(iter(CarmenReader(p, nohit_range=math.inf)))
    np.testing.assert_allclose(np.degrees(s.angles), -90.0 + np.arange(n) * inc, atol=1e-9)
    if n in (180, 360):  # the shared Freiburg / Intel logs: the first session's rule, exactly
        np.testing.assert_array_equal(s.angles, -math.pi / 2 + np.arange(n) * (math.pi / n))


def test_flaser_lines_without_their_times(tmp_path: Path) -> None:
    p = tmp_path / "t.log"
    p.write_text("FLASER 3 1 2 3 1 2 0.5 1 2 0.5\n"          # n + 8: no times at all
                 "FLASER 3 1 2 3 1 2 0.5 1 2 0.5 7.5\n"      # n + 9: ipc time only
                 "FLASER 3 1 2 3 1 2 0.5 1 2 0.5 8.5 host\n")  # n + 10: no logger time
    scans = list(CarmenReader(p, nohit_range=math.inf))
    assert [s.pose for s in scans] == [(1.0, 2.0, 0.5)] * 3
    assert math.isnan(scans[0].time) and [s.time for s in scans[1:]] == [7.5, 8.5]


def test_zero_readings_are_dropped(tmp_path: Path) -> None:
    p = tmp_path / "z.log"
    p.write_text(_flaser(["0", "0.0", "2.5"]))
    s = next(iter(CarmenReader(p, nohit_range=math.inf)))
    assert np.isnan(s.ranges[:2]).all() or s.range_min > 0
    m = IMacMap(MapConfig(resolution=0.1))
    m.integrate(s)
    only = IMacMap(MapConfig(resolution=0.1))  # the 2.5 m beam alone
    only.integrate_arrays(np.array([s.pose]), np.array([0, 1]), s.angles[2:], s.ranges[2:],
                          np.zeros(1), np.full(1, np.inf))
    np.testing.assert_array_equal(m.layer("last_state"), only.layer("last_state"))
    assert int((m.layer("last_state") == 1).sum()) == 1  # the hit, not the sensor's cell


def test_all_rejected_names_the_first_bad_line(tmp_path: Path) -> None:
    p = tmp_path / "bad.log"
    p.write_text("FLASER 3 1 2 0.5\nFLASER 3 1 2 0.5\n")
    with pytest.raises(InputError, match=r"bad\.log:1: 5 tokens for 3 beams"):
        list(CarmenReader(p))


@pytest.mark.parametrize("values, want", [
    ([3.0] * 400, math.inf),                                     # everything at 3 m: a wall
    ([8.19] * 300 + [8.18] * 200 + list(np.linspace(0.5, 8.0, 500)), 8.18),  # two codes
    ([8.19] * 300 + [12.34] + list(np.linspace(0.5, 8.0, 500)), 8.19),       # a stray value
    ([81.91] * 300 + list(np.linspace(0.5, 30.0, 2000)), 81.91),
    # a static scene without noise: the farthest wall repeats as often as the others
    (list(np.round(np.linspace(5.0, 9.87, 50), 2)) * 40, math.inf),
])
def test_nohit_detection(values: list[float], want: float) -> None:
    rng = np.random.default_rng(0)
    arr = np.array(values)
    rng.shuffle(arr)
    assert detect_nohit_range(np.array_split(arr, 10)) == want


def test_byte_order_mark_on_the_first_line(tmp_path: Path) -> None:
    p = tmp_path / "bom.log"
    p.write_bytes(b"\xef\xbb\xbf" + _flaser(["1.0", "2.0", "3.0"]).encode()
                  + _flaser(["1.0", "2.0", "3.0"], t="11.5").encode())
    assert len(_scans(CarmenReader(p, nohit_range=math.inf))) == 2
