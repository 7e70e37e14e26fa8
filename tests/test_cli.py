"""The command line: build, info, export, simulate, evaluate; exit codes and one-line errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from imac import IMacMap, MapConfig
from imac.cli import main


@pytest.fixture(scope="module")
def sim_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("sim")
    assert main(["simulate", "tiny", "-o", str(out), "--scans", "600", "--resolution",
                 "0.1"]) == 0
    return out


@pytest.fixture(scope="module")
def built(sim_dir: Path) -> Path:
    out = sim_dir / "tiny.npz"
    code = main(["build", str(sim_dir / "tiny.log.gz"), "-o", str(out), "--resolution", "0.1",
                 "--snapshots", "200,400", "--min-observations", "50", "-q"])
    assert code == 0
    return out


def test_build_writes_map_config_and_snapshots(built: Path) -> None:
    m = IMacMap.load(built)
    assert m.n_scans == 600 and m.resolution == 0.1 and m.config.min_observations == 50
    # no --preset: the CLI's default preset (robust), with the flags given on top
    assert m.config == MapConfig.robust(resolution=0.1, min_observations=50)
    assert (m.layer("observations") > 0).sum() > 1000
    cfg = json.loads(built.with_suffix(".config.json").read_text())
    assert cfg["resolution"] == 0.1
    for k in (200, 400):
        snap = IMacMap.load(built.with_name(f"tiny_scan{k}.npz"))
        assert snap.n_scans == k


def test_build_equals_library_path(built: Path, sim_dir: Path) -> None:
    from imac import MapConfig
    from imac.io import iter_batches, open_scans

    # `imac build` starts from the robust preset (MapConfig() is the contract's basic model)
    m = IMacMap(MapConfig.robust(resolution=0.1, min_observations=50))
    for b in iter_batches(open_scans(sim_dir / "tiny.log.gz")):
        m.integrate_arrays(*b.arrays())
    got = IMacMap.load(built)
    ref = m.cropped()
    assert got.origin_cell == ref.origin_cell
    for name in ("alpha_entry", "beta_entry", "alpha_exit", "beta_exit", "observations"):
        np.testing.assert_array_equal(got.layer(name), ref.layer(name))


def test_info_and_json(built: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["info", str(built), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["scans"] == 600 and sum(data["classes"].values()) == data["cells"]
    assert main(["info", str(built)]) == 0
    assert "static free" in capsys.readouterr().out


@pytest.mark.parametrize(("fmt", "extra", "suffixes"), [
    ("ros", [], [".yaml", ".pgm"]),
    ("npy", ["--layer", "lambda_exit"], [".npy", ".yaml"]),
    ("png", ["--layer", "classes"], [".png"]),
    ("costmap", ["--kind", "keepout"], [".yaml"]),
])
def test_export_formats(built: Path, tmp_path: Path, fmt: str, extra: list[str],
                        suffixes: list[str]) -> None:
    prefix = tmp_path / "out"
    assert main(["export", str(built), "--format", fmt, "-o", str(prefix), *extra]) == 0
    for s in suffixes:
        assert any(p.suffix == s for p in tmp_path.iterdir()), s


def test_ros_export_round_trips(built: Path, tmp_path: Path) -> None:
    from imac.export import read_ros_map

    assert main(["export", str(built), "--layer", "static_map", "--format", "ros", "-o",
                 str(tmp_path / "s")]) == 0
    grid, res, origin = read_ros_map(tmp_path / "s.yaml")
    m = IMacMap.load(built)
    np.testing.assert_array_equal(grid, m.layer("static_map"))
    assert res == pytest.approx(m.resolution) and origin[:2] == pytest.approx(m.origin)


def test_evaluate(built: Path, sim_dir: Path, tmp_path: Path,
                  capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "e.json"
    assert main(["evaluate", str(built), str(sim_dir / "tiny_truth.npz"), "--json",
                 str(out)]) == 0
    # the CLI prints and writes what the library computes for the same map and truth
    from imac.evaluate import evaluate

    want = evaluate(IMacMap.load(built), sim_dir / "tiny_truth.npz")
    assert json.loads(out.read_text()) == json.loads(want.to_json())
    assert capsys.readouterr().out.strip() == want.format_table().strip()


def one_line_error(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("imac: error: ")
    assert "Traceback" not in err[0]
    return err[0]


def test_known_errors_are_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                   built: Path) -> None:
    assert main(["build", str(tmp_path / "missing.log"), "-o", str(tmp_path / "m.npz")]) == 1
    assert "missing.log" in one_line_error(capsys)
    assert not (tmp_path / "m.npz").exists()
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"\x00\x01 not a map")
    assert main(["info", str(junk)]) == 1
    assert "junk.npz" in one_line_error(capsys)
    assert main(["export", str(built), "--layer", "nope", "-o", str(tmp_path / "x")]) == 1
    assert "unknown layer" in one_line_error(capsys)
    empty = tmp_path / "empty.log"
    empty.write_text("# nothing here\n")
    assert main(["build", str(empty), "-o", str(tmp_path / "e.npz")]) == 1
    assert "empty.log" in one_line_error(capsys)
    assert not (tmp_path / "e.npz").exists()
    assert main(["build", str(empty), "-o", str(tmp_path / "e.npz"), "--resolution", "-1"]) == 2
    assert "resolution" in one_line_error(capsys)


def test_usage_errors_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["info"]) == 2
    assert main(["build"]) == 2
    assert main(["frobnicate"]) == 2
    capsys.readouterr()


def test_help_has_examples(capsys: pytest.CaptureFixture[str]) -> None:
    for cmd in ("build", "info", "export", "figures", "simulate", "evaluate", "demo"):
        assert main([cmd, "--help"]) == 0
        assert "Example" in capsys.readouterr().out, cmd


@pytest.mark.parametrize("argv", [
    ["view", "{map}", "--html", "{map}"],
    ["export", "{map}", "--format", "npz", "-o", "{map}"],
    ["evaluate", "{map}", "{truth}", "--json", "{truth}"],
    ["evaluate", "{map}", "{truth}", "--json", "{map}"],
    ["build", "{log}", "-o", "{dir}/other.npz", "--rerun-save", "{log}"],
    ["figures", "{map}", "-o", "{dir}", "--snapshot", "{dir}/fig4_rates.png"],
    ["localize", "{map}", "{log}", "-o", "{log}", "--initial-pose", "0,0,0"],
    ["localize", "{map}", "{log}", "-o", "{map}", "--initial-pose", "0,0,0"],
])
def test_no_command_overwrites_its_input(argv: list[str], built: Path, sim_dir: Path,
                                         tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    import shutil

    for src in (built, sim_dir / "tiny_truth.npz", sim_dir / "tiny.log.gz"):
        shutil.copy(src, tmp_path / src.name)
    (tmp_path / "fig4_rates.png").write_bytes(b"not a png, but an input here")
    subs = {"{map}": str(tmp_path / "tiny.npz"), "{truth}": str(tmp_path / "tiny_truth.npz"),
            "{log}": str(tmp_path / "tiny.log.gz"), "{dir}": str(tmp_path)}
    args = [a for a in argv]
    for k, v in subs.items():
        args = [a.replace(k, v) for a in args]
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    capsys.readouterr()
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "input" in err and len(err.strip().splitlines()) == 1
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before


def test_rerun_save_makes_no_folders(sim_dir: Path, tmp_path: Path,
                                     capsys: pytest.CaptureFixture[str]) -> None:
    target = tmp_path / "missing" / "x.rrd"
    assert main(["build", str(sim_dir / "tiny.log.gz"), "-o", str(tmp_path / "m.npz"),
                 "--rerun-save", str(target), "-q"]) == 2
    assert "missing" in capsys.readouterr().err
    assert not (tmp_path / "missing").exists() and not (tmp_path / "m.npz").exists()


def test_info_into_a_closed_pipe_is_quiet(built: Path) -> None:
    """`imac info MAP | head -1`: the reader leaves before imac writes; no error line."""
    import os
    import subprocess
    import sys

    r, w = os.pipe()
    os.close(r)  # the reader is gone before imac writes its first line
    proc = subprocess.run([sys.executable, "-m", "imac.cli", "info", str(built)], stdout=w,
                          stderr=subprocess.PIPE, text=True, timeout=120, check=False)
    os.close(w)
    assert proc.stderr == ""
    assert proc.returncode in (1, 141)  # click's quiet exit on EPIPE, or a SIGPIPE-like one


def test_costmap_export_lists_its_files_and_refuses_another_layer(
        built: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    prefix = tmp_path / "keep"
    capsys.readouterr()
    assert main(["export", str(built), "--format", "costmap", "--kind", "keepout", "-o",
                 str(prefix)]) == 0
    printed = {Path(line) for line in capsys.readouterr().out.split()}
    assert printed == set(tmp_path.iterdir())  # the .pgm, the .yaml and the filter info
    assert {p.suffix for p in printed} == {".pgm", ".yaml"} and len(printed) == 3
    assert main(["export", str(built), "--format", "costmap", "--layer", "dynamics_cost",
                 "-o", str(tmp_path / "same")]) == 0
    for bad in (["--layer", "occupancy"], ["--threshold", "101"], ["--threshold", "-1"]):
        capsys.readouterr()
        assert main(["export", str(built), "--format", "costmap", "-o",
                     str(tmp_path / "bad"), *bad]) == 2, bad
        assert len(capsys.readouterr().err.strip().splitlines()) == 1
    assert not list(tmp_path.glob("bad*"))


def test_info_on_a_folder_says_so(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["info", str(tmp_path)]) == 1
    err = capsys.readouterr().err.strip()
    assert "is a folder" in err and len(err.splitlines()) == 1


def test_pose_in_degrees_warns(sim_dir: Path, tmp_path: Path,
                               capsys: pytest.CaptureFixture[str]) -> None:
    from imac.cli import _parse_pose

    capsys.readouterr()
    assert _parse_pose("0,0,90") == (0.0, 0.0, 90.0)
    err = capsys.readouterr().err
    assert "radians" in err and "1.5708" in err
    assert _parse_pose("0,0,-3.1") == (0.0, 0.0, -3.1)
    assert capsys.readouterr().err == ""


def test_info_classes_and_help_summaries(built: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    capsys.readouterr()
    assert main(["info", str(built)]) == 0
    out = capsys.readouterr().out
    block = out.split("classes      (cells with enough observations)")[1].split("config")[0]
    assert "static free" in block and "unknown" not in block
    assert main(["--help"]) == 0
    line = next(s for s in capsys.readouterr().out.splitlines()
                if s.strip().startswith("figures"))
    assert line.rstrip().endswith("PNGs.")  # the whole summary, not cut at "Fig."


def test_yaml_origins_are_rounded_to_the_lattice(tmp_path: Path) -> None:
    import yaml

    from imac.export import write_npy_layer, write_ros_map

    origin = (-87 * 0.05, -164 * 0.05)  # -4.3500000000000005, -8.200000000000001
    assert repr(origin[0]) != "-4.35"
    y = write_ros_map(np.zeros((2, 2), np.int8), tmp_path / "m", resolution=0.05,
                      origin=origin)
    assert "origin: [-4.35, -8.2, 0.0]" in Path(y).read_text()
    write_npy_layer(np.zeros((2, 2)), tmp_path / "n", resolution=0.05, origin=origin,
                    layer_name="x", units="count")
    assert yaml.safe_load((tmp_path / "n.yaml").read_text())["origin"] == [-4.35, -8.2, 0.0]
