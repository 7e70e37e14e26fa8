"""The demo, end to end on a short run: every artefact the report promises exists."""

from __future__ import annotations

from pathlib import Path

from imac.cli import main


def test_demo_short_run(tmp_path: Path) -> None:
    out = tmp_path / "demo"
    assert main(["demo", "-o", str(out), "--scans", "1500"]) == 0
    report = (out / "report.md").read_text()
    for name in ("fig4_rates", "fig5_histogram", "fig6_occupancy", "fig7_recency",
                 "fig8_activity", "classes", "localization"):
        png = out / "figures" / f"{name}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
        assert f"figures/{name}.png" in report
    for f in ("static_map.yaml", "static_map.pgm", "speed_mask.yaml", "keepout_mask.yaml",
              "dynamics_cost.yaml"):
        assert (out / "ros" / f).is_file(), f
    assert (out / "ros" / "layers_bag").is_dir()
    assert (out / "evaluation.json").stat().st_size > 100
    assert "static F1" in report
    assert "## Localisation against the map" in report
    assert len((out / "localization.tum").read_text().splitlines()) == 500
    assert "](viewer.html)" in report
    page = (out / "viewer.html").read_text()
    assert 'id="imac-meta"' in page and "static_map" in page
