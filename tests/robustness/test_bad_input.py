"""Bad input through the CLI: one ``imac: error:`` line naming the file, exit 1, no output.

A bad line inside a good log is a counted skip with one warning line and exit 0.
"""

from __future__ import annotations

import gzip
import os
import shutil
import tempfile
from pathlib import Path

import pytest
from _robust import assert_one_error, flaser, good_log, robotlaser, run_cli
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from imac import IMacMap


def build(log: Path, out: Path, *extra: str) -> tuple[int, str, list[str]]:
    return run_cli(["build", log, "-o", out, "-q", *extra])


def assert_fails(log: Path, tmp: Path, *names: str, extra: tuple[str, ...] = ()) -> str:
    out = tmp / "out.npz"
    code, _, err = build(log, out, *extra)
    line = assert_one_error(code, err, str(log), *names)
    assert not out.exists(), "a failed build left its output behind"
    assert not out.with_suffix(".config.json").exists()
    assert not [p for p in tmp.iterdir() if p.name.startswith(".out.npz.")], "temp file left"
    return line


BAD_LOGS: dict[str, bytes] = {
    "empty.log": b"",
    "blank.log": b"\n\n   \n",
    "comments.log": b"# only\n# comments\n",
    "odom_only.log": b"ODOM 0 0 0 0 0 0 1.0 robot 1.0\n" * 5,
    "garbage.log": bytes(range(256)) * 20,
    "nul.clf": b"FLASER 3 1 1 1 0 0 0 0 0 0 1 r 1\n\x00\x00\x00",
    "wrong_tokens.log": flaser(8).replace(" 1.00 ", " ", 1).encode() * 3,
    "negative_beams.log": b"FLASER -5 1 2 3 4 5 6 7 8 9 10 11\n",
    "enormous_beams.log": b"FLASER 99999999999999999999 1 2 3 4 5 6 7 8 9 10 11\n",
    "float_beams.log": b"FLASER 2.5 1 2 3 4 5 6 7 8 9 10 11 12\n",
    "zero_beams.log": b"FLASER 0 1 2 3 4 5 6 7.0 robot 7.0\n",
    "zero_beams_rl.log": robotlaser(8).replace(" 0 8 ", " 0 0 ", 1).encode(),
    "nan_pose.log": flaser(pose=(float("nan"), 0.0, 0.0)).encode() * 2,
    "inf_pose.log": flaser(pose=(0.0, float("inf"), 0.0)).encode() * 2,
    "nan_theta_rl.log": robotlaser(pose=(0.0, 0.0, float("nan"))).encode(),
    "words.log": b"FLASER 3 a b c d e f g h i j k\n",
    "utf8_junk.log": "FLASER 3 \u00e9 \u00e8 \u00ea 0 0 0 0 0 0 1 r 1\n".encode(),
}


@pytest.mark.parametrize("name", sorted(BAD_LOGS))
def test_log_without_a_usable_scan_is_one_error(name: str, tmp_path: Path) -> None:
    log = tmp_path / name
    log.write_bytes(BAD_LOGS[name])
    assert_fails(log, tmp_path)
    # --strict also fails with one line (naming the line when one is malformed)
    assert_fails(log, tmp_path, extra=("--strict",))


@pytest.mark.parametrize("name", ["nan_pose.log", "wrong_tokens.log", "negative_beams.log"])
def test_strict_names_file_and_line(name: str, tmp_path: Path) -> None:
    log = tmp_path / name
    log.write_bytes(good_log(3).encode() + BAD_LOGS[name])
    line = assert_fails(log, tmp_path, extra=("--strict",))
    bad_line = good_log(3).count("\n") + 1
    assert f"{log}:{bad_line}:" in line


def test_truncated_gzip(tmp_path: Path) -> None:
    data = gzip.compress(good_log(400).encode())
    for cut in (5, 11, 40, len(data) // 2, len(data) - 4):
        log = tmp_path / "cut.log.gz"
        log.write_bytes(data[:cut])
        assert "gzip" in assert_fails(log, tmp_path)


def test_truncated_gzip_after_first_block(tmp_path: Path) -> None:
    """The break comes after many good lines: still an error naming file and line."""
    import random

    rnd = random.Random(1)
    text = "".join(flaser(60, pose=(rnd.random(), rnd.random(), 0.0), t=float(i),
                          ranges=[f"{rnd.uniform(0.2, 5):.4f}" for _ in range(60)])
                   for i in range(3000))
    data = gzip.compress(text.encode(), compresslevel=1)
    log = tmp_path / "long.log.gz"
    log.write_bytes(data[: len(data) * 3 // 4])
    line = assert_fails(log, tmp_path, "gzip")
    lineno = int(line.split(f"{log}:")[1].split(":")[0])
    assert lineno > 100


def test_gzip_of_binary(tmp_path: Path) -> None:
    log = tmp_path / "bin.log.gz"
    log.write_bytes(gzip.compress(os.urandom(5000)))
    assert "binary" in assert_fails(log, tmp_path)


def test_bad_line_in_good_log_is_a_counted_skip(tmp_path: Path) -> None:
    log = tmp_path / "mostly_good.log"
    good = good_log(6).splitlines(keepends=True)
    bad = [flaser(pose=(float("nan"), 0, 0), t=99), "FLASER 3 1 2\n",
           flaser(8).replace(" 1.00 ", " x ", 1), "FLASER -1 0 0 0 0 0 0 0 0 0 0\n"]
    log.write_text("".join(good[:5] + bad + good[5:]))
    out = tmp_path / "m.npz"
    code, _, err = build(log, out)
    assert code == 0, err
    warn = [e for e in err if "malformed" in e]
    assert len(warn) == 1 and warn[0].startswith("imac: warning: "), err
    assert "skipped 4 malformed" in warn[0] and f"{log}:6" in warn[0]
    assert all(e.startswith("imac: warning: ") for e in err), err
    assert IMacMap.load(out).n_scans == 6
    # the same log with --strict: one error naming the first bad line
    out.unlink()
    assert f"{log}:6:" in assert_fails(log, tmp_path, extra=("--strict",))


def test_nan_inf_ranges_are_beam_rules_not_errors(tmp_path: Path) -> None:
    log = tmp_path / "r.log"
    ranges = ["nan", "inf", "-inf", "-1", "0", "1e308", "2.5", "NaN"]
    log.write_text("".join(flaser(8, ranges=ranges, t=float(i)) for i in range(3)))
    out = tmp_path / "r.npz"
    code, _, err = build(log, out)
    assert code == 0 and not err, err
    m = IMacMap.load(out)
    assert m.n_scans == 3 and 0 < m.shape[0] * m.shape[1] < 1e6


def test_not_a_bag(tmp_path: Path) -> None:
    for data in (b"", b"#ROSBAG V2.0\n" + os.urandom(300), b"just text\n", os.urandom(4096)):
        bag = tmp_path / "fake.bag"
        bag.write_bytes(data)
        assert_fails(bag, tmp_path)
    mcap = tmp_path / "fake.mcap"
    mcap.write_bytes(b"\x89MCAP0\r\n" + os.urandom(100))
    assert_fails(mcap, tmp_path)


def test_truncated_real_bag(tmp_path: Path, laser_data: Path) -> None:
    src = laser_data / "leg_tracker_stationary_people.bag"
    data = src.read_bytes()
    for frac in (0.01, 0.5):
        bag = tmp_path / "cut.bag"
        bag.write_bytes(data[: int(len(data) * frac)])
        assert_fails(bag, tmp_path, extra=("--pose", "0,0,0"))


def test_folders_and_odd_paths(tmp_path: Path) -> None:
    folder = tmp_path / "logs"
    folder.mkdir()
    assert_fails(folder, tmp_path)
    as_log = tmp_path / "dir.log"
    as_log.mkdir()
    assert_fails(as_log, tmp_path)
    as_bag = tmp_path / "dir.bag"
    as_bag.mkdir()
    assert_fails(as_bag, tmp_path)
    assert_fails(tmp_path / "missing.log", tmp_path)
    assert_fails(tmp_path / "missing.bag", tmp_path)
    noext = tmp_path / "data.dat"
    noext.write_text(good_log())
    assert_fails(noext, tmp_path)


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0,
                    reason="root reads files whatever their mode")
def test_unreadable_file(tmp_path: Path) -> None:
    log = tmp_path / "secret.log"
    log.write_text(good_log())
    log.chmod(0)
    try:
        assert_fails(log, tmp_path)
    finally:
        log.chmod(0o644)


def test_info_on_non_maps(tmp_path: Path) -> None:
    cases = {"empty.npz": b"", "text.npz": b"hello", "junk.npz": os.urandom(1000),
             "log.npz": good_log().encode()}
    for name, data in cases.items():
        p = tmp_path / name
        p.write_bytes(data)
        code, _, err = run_cli(["info", p])
        assert_one_error(code, err, str(p))
    code, _, err = run_cli(["info", tmp_path])
    assert_one_error(code, err, str(tmp_path))
    code, _, err = run_cli(["info", tmp_path / "missing.npz"])
    assert_one_error(code, err, "missing.npz")


# ---------------------------------------------------------------- fuzzing through the CLI
_TOKENS = st.sampled_from(["FLASER", "ROBOTLASER1", "ODOM", "PARAM", "#", "8", "0", "-1",
                           "1e400", "nan", "inf", "-inf", "1e9", "3", "2.5", "x", "", "\t",
                           "100001", "1.0", "robot"])


@st.composite
def fuzzed_logs(draw: st.DrawFn) -> bytes:
    kind = draw(st.sampled_from(["bytes", "tokens", "mutated"]))
    if kind == "bytes":
        return draw(st.binary(max_size=300))
    if kind == "tokens":
        lines = draw(st.lists(st.lists(_TOKENS, max_size=30), max_size=6))
        return "".join(" ".join(t) + "\n" for t in lines).encode()
    base = (good_log(2) + robotlaser(5, 2, t=3.0)).encode()
    data = bytearray(base)
    for pos, val in draw(st.lists(st.tuples(st.integers(0, len(base) - 1),
                                            st.integers(0, 255)), max_size=6)):
        data[pos] = val
    cut = draw(st.integers(len(data) // 2, len(data)))
    return bytes(data[:cut])


@settings(max_examples=60, deadline=2000, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(data=fuzzed_logs(), gz=st.booleans())
def test_fuzzed_logs_never_crash(data: bytes, gz: bool) -> None:
    tmp = Path(tempfile.mkdtemp())
    try:
        log = tmp / ("fuzz.log.gz" if gz else "fuzz.log")
        log.write_bytes(gzip.compress(data) if gz else data)
        out = tmp / "out.npz"
        code, _, err = build(log, out)
        assert code in (0, 1), (code, err)
        if code == 1:
            assert_one_error(code, err, str(log))
            assert not out.exists()
        else:
            assert all(e.startswith("imac: warning: ") for e in err), err
            m = IMacMap.load(out)
            assert m.n_scans >= 1
    finally:
        shutil.rmtree(tmp)
