"""The final renames of a build (issue 14, second attack): staged beside the file a symlinked
output leads to, checked again just before renaming, all or none with the old versions put
back, and the ``--config`` file is an input."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import pytest
from _robust import assert_one_error, moving_log, names, run_cli

from imac import MapConfig
from imac.build import build_map
from imac.errors import OutputError


@pytest.fixture
def log(tmp_path: Path) -> Path:
    p = tmp_path / "in.log"
    p.write_text(moving_log())
    return p




def _old_outputs(folder: Path) -> dict[str, bytes]:
    """Old versions of a build's outputs ``s.npz``, ``s.config.json``, ``s_scan20.npz``."""
    old = {"s.npz": b"old map", "s.config.json": b"old config", "s_scan20.npz": b"old snap"}
    for name, data in old.items():
        (folder / name).write_bytes(data)
    return old


# ------------------------------------------------------------------ symlinked outputs
def test_a_symlinked_output_is_staged_beside_its_target(log: Path,
                                                        monkeypatch: pytest.MonkeyPatch
                                                        ) -> None:
    """Every staged file is renamed within the folder of the file it replaces (one device)."""
    other = log.parent / "elsewhere"
    other.mkdir()
    link = log.parent / "m.npz"
    link.symlink_to(Path("elsewhere") / "y.npz")
    renames: list[tuple[str, str]] = []
    real_replace = os.replace

    def replace(src: str | os.PathLike[str], dst: str | os.PathLike[str]) -> None:
        renames.append((os.path.dirname(os.path.abspath(src)),
                        os.path.dirname(os.path.abspath(dst))))
        real_replace(src, dst)

    monkeypatch.setattr(os, "replace", replace)
    code, _, err = run_cli(["build", log, "-o", link, "-q", "--snapshots", "20"])
    assert code == 0, err
    assert renames and all(a == b for a, b in renames), renames
    assert link.is_symlink() and (other / "y.npz").is_file()
    assert names(other) == ["y.npz"]  # no temporary file left there


def test_a_symlinked_output_onto_another_filesystem(log: Path) -> None:
    """The case the attack found: -o a link onto tmpfs (skipped when /dev/shm is this fs)."""
    shm = Path("/dev/shm")
    if not shm.is_dir() or os.stat(shm).st_dev == os.stat(log.parent).st_dev:
        pytest.skip("no second filesystem at /dev/shm")
    with tempfile.TemporaryDirectory(dir=shm) as d:
        link = log.parent / "m.npz"
        link.symlink_to(Path(d) / "y.npz")
        code, _, err = run_cli(["build", log, "-o", link, "-q", "--snapshots", "20"])
        assert code == 0, err
        assert names(Path(d)) == ["y.npz"]
        assert "m_scan20.npz" in names(log.parent)


def test_a_symlink_into_a_non_folder_is_refused_before_the_first_scan(log: Path) -> None:
    (log.parent / "plain").write_text("x")
    link = log.parent / "m.npz"
    link.symlink_to(Path("plain") / "y.npz")
    before = names(log.parent)
    code, _, err = run_cli(["build", log, "-o", link, "-q", "--snapshots", "20"])
    assert_one_error(code, err, str(link))
    assert names(log.parent) == before


def test_a_symlink_loop_as_output_is_an_output_error(log: Path) -> None:
    a, b = log.parent / "a.npz", log.parent / "b.npz"
    a.symlink_to(b.name)
    b.symlink_to(a.name)
    before = names(log.parent)
    code, _, err = run_cli(["build", log, "-o", a, "-q"])
    assert_one_error(code, err, str(a))
    assert names(log.parent) == before


# ------------------------------------------------------------------ the final renames
def test_an_output_that_became_a_folder_during_the_build_writes_nothing(log: Path) -> None:
    """``mkdir s.config.json`` while the build runs: no output renamed, old ones kept."""
    old = _old_outputs(log.parent)
    made: list[int] = []

    def progress(n: int) -> None:  # after the check before the first scan
        if not made:
            (log.parent / "s.config.json").unlink()
            (log.parent / "s.config.json").mkdir()
            made.append(n)

    with pytest.raises(OutputError, match=r"s\.config\.json") as info:
        build_map([log], log.parent / "s.npz", MapConfig(), reader_options={},
                  snapshots=[20], progress=progress)
    assert ".tmp" not in str(info.value)
    assert made
    assert names(log.parent) == sorted([*old, "in.log"])
    for name in ("s.npz", "s_scan20.npz"):
        assert (log.parent / name).read_bytes() == old[name]


def test_a_failed_rename_puts_back_the_old_versions(log: Path,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    """The map is renamed last; when that fails, the snapshot and config renamed before it
    are replaced by their old versions again (and the error names the map)."""
    old = _old_outputs(log.parent)
    target = os.path.abspath(log.parent / "s.npz")
    real_replace = os.replace

    def replace(src: str | os.PathLike[str], dst: str | os.PathLike[str]) -> None:
        if os.path.abspath(dst) == target and str(src).endswith("staged.tmp"):
            raise OSError(5, "Input/output error")
        real_replace(src, dst)

    monkeypatch.setattr(os, "replace", replace)
    code, _, err = run_cli(["build", log, "-o", log.parent / "s.npz", "-q",
                            "--snapshots", "20"])
    line = assert_one_error(code, err, "s.npz", "Input/output error")
    assert ".tmp" not in line
    assert names(log.parent) == sorted([*old, "in.log"])
    for name, data in old.items():
        assert (log.parent / name).read_bytes() == data


def test_outputs_are_replaced_when_all_renames_succeed(log: Path) -> None:
    _old_outputs(log.parent)
    code, _, err = run_cli(["build", log, "-o", log.parent / "s.npz", "-q",
                            "--snapshots", "20"])
    assert code == 0, err
    assert (log.parent / "s.npz").read_bytes()[:2] == b"PK"
    assert (log.parent / "s_scan20.npz").read_bytes()[:2] == b"PK"
    assert (log.parent / "s.config.json").read_text().startswith("{")
    assert names(log.parent) == ["in.log", "s.config.json", "s.npz", "s_scan20.npz"]


# ------------------------------------------------------------------ --config is an input
@pytest.mark.parametrize("name", ["o.config.json", "o_scan20.npz", "o.npz"])
def test_the_config_file_is_never_overwritten(log: Path, name: str) -> None:
    cfg = log.parent / name
    cfg.write_text("resolution: 0.1\n")
    code, _, err = run_cli(["build", log, "-o", log.parent / "o.npz", "-q", "--config", cfg,
                            "--snapshots", "20"])
    assert_one_error(code, err, str(cfg))
    assert cfg.read_text() == "resolution: 0.1\n"
    assert names(log.parent) == sorted(["in.log", name])
