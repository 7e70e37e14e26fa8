"""``imac figures --snapshot`` refuses maps of another run; ``--without-recency`` too."""

from __future__ import annotations

import pytest

from _scenes import static_room_scans
from imac import IMacMap, MapConfig, Scan
from imac.cli import main
from imac.snapshots import same_scans_mismatch, snapshot_mismatch

CFG = MapConfig(resolution=0.1, max_range=8.0)


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    d = tmp_path_factory.mktemp("snap")
    scans = static_room_scans(240, door=True, seed=1)
    m = IMacMap(CFG)
    m.integrate_many(scans[:80])
    m.cropped().save(d / "early.npz")
    m.integrate_many(scans[80:])
    m.cropped().save(d / "map.npz")
    norec = IMacMap(CFG.replace(recency=False))
    norec.integrate_many(scans)
    norec.cropped().save(d / "norec.npz")
    other = IMacMap(CFG)  # another recording: a room 1 m further east
    other.integrate_many(Scan(time=s.time, pose=(s.pose[0] + 1.0, *s.pose[1:]),
                              angles=s.angles, ranges=s.ranges)
                         for s in static_room_scans(80, seed=9))
    other.cropped().save(d / "other.npz")
    coarse = IMacMap(CFG.replace(resolution=0.2))
    coarse.integrate_many(scans[:80])
    coarse.cropped().save(d / "coarse.npz")
    return d


def test_checks(run):
    m = IMacMap.load(run / "map.npz")
    early = IMacMap.load(run / "early.npz")
    assert snapshot_mismatch(m, early) is None
    assert snapshot_mismatch(m, m) is None
    assert "more than" in snapshot_mismatch(early, m)
    why = snapshot_mismatch(m, IMacMap.load(run / "other.npz"))
    assert "another recording" in why or "outside the map" in why
    # the same run's cells, but one seen more often than the map has it: another recording
    fake = IMacMap.load(run / "early.npz")
    fake.state.observations[fake.state.observations.shape[0] // 2, 5] += 10_000
    assert "another recording" in snapshot_mismatch(m, fake)
    assert "resolution" in snapshot_mismatch(m, IMacMap.load(run / "coarse.npz"))
    norec = IMacMap.load(run / "norec.npz")
    assert "configuration (recency)" in snapshot_mismatch(m, norec)
    assert same_scans_mismatch(m, norec) is None
    assert same_scans_mismatch(m, early) is not None


def test_cli_refuses_another_runs_snapshot(run, tmp_path, capsys):
    args = ["figures", str(run / "map.npz"), "-o", str(tmp_path / "f")]
    assert main([*args, "--snapshot", str(run / "other.npz")]) == 1
    err = capsys.readouterr().err
    assert "other.npz" in err and "not an earlier snapshot" in err
    assert len(err.strip().splitlines()) == 1
    assert main([*args, "--without-recency", str(run / "early.npz")]) == 1
    assert "early.npz" in capsys.readouterr().err
    assert not (tmp_path / "f" / "fig4_rates.png").exists()
