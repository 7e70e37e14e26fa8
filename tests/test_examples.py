"""The worked example in examples/ runs as documented."""

from __future__ import annotations

import runpy
from pathlib import Path

import pytest

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "python_api.py"


def test_python_api_example(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                            monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    mod = runpy.run_path(str(EXAMPLE), run_name="example")
    mod["main"]([str(EXAMPLE)])
    text = capsys.readouterr().out
    assert "transition matrix" in text and "scans to converge" in text
    assert (tmp_path / "lambda_entry.png").stat().st_size > 1000


def test_localization_example(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                              monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    path = EXAMPLE.parent / "localization.py"
    mod = runpy.run_path(str(path), run_name="example")
    err = mod["main"](["150"])
    text = capsys.readouterr().out
    assert "150 scans: RMSE" in text and "dead reckoning" in text
    assert err["rmse_m"] < 0.05
    assert len((tmp_path / "trajectory.tum").read_text().splitlines()) == 150
