"""``imac build --rerun-save``: the recording, read back with the Rerun SDK, holds the map."""

from __future__ import annotations

import math

import numpy as np
import pytest

from _scenes import static_room_scans
from imac.cli import main

rr = pytest.importorskip("rerun", reason="rerun-sdk is not installed (the test extras have it)")

N_SCANS, EVERY = 450, 200


def _write_log(path):
    """The door room as a CARMEN ROBOTLASER1 log (no-hits written as the maximum range)."""
    scans = static_room_scans(N_SCANS, door=True, seed=5)
    lines = []
    for s in scans:
        a = np.asarray(s.angles)
        r = np.where(np.isfinite(s.ranges), s.ranges, 20.0)
        res = float(a[1] - a[0])
        x, y, th = s.pose
        lines.append(
            f"ROBOTLASER1 0 {a[0]:.9f} {res * (a.size - 1):.9f} {res:.9f} 20.000 0.010 0 "
            f"{a.size} " + " ".join(f"{v:.3f}" for v in r)
            + f" 0 {x:.6f} {y:.6f} {th:.6f} {x:.6f} {y:.6f} {th:.6f} 0 0 0 0 0 "
            f"{s.time:.6f} test {s.time:.6f}")
    path.write_text("\n".join(lines) + "\n")
    return scans


def _chunks(path):
    from rerun.chunk import RrdReader

    out: dict[str, list] = {}
    for c in RrdReader(path).stream().to_chunks():
        out.setdefault(c.entity_path, []).append(c.to_record_batch())
    return out


def _rows(batches, column):
    """``(scan, value)`` of every row of ``column``, in scan order."""
    rows = []
    for rb in batches:
        if column not in rb.schema.names:
            continue
        scans = rb.column("scan").to_pylist()
        for s, v in zip(scans, rb.column(column).to_pylist()):
            rows.append((s, v))
    return sorted(rows, key=lambda t: t[0])


def test_build_rerun_save_reads_back(tmp_path):
    from imac import IMacMap

    log = tmp_path / "room.log"
    scans = _write_log(log)
    rrd = tmp_path / "live.rrd"
    out = tmp_path / "room.npz"
    assert main(["build", str(log), "-o", str(out), "--resolution", "0.1", "--max-range",
                 "8", "--rerun-save", str(rrd), "--rerun-every", str(EVERY), "-q"]) == 0
    m = IMacMap.load(out)
    assert m.n_scans == N_SCANS
    got = _chunks(rrd)
    assert {"/map/static_map", "/map/classes", "/map/activity_16", "/map/robot",
            "/map/scan", "/map/path"} <= set(got)
    # every K scans and after the last one
    marks = [s for s, _ in _rows(got["/map/classes"], "SegmentationImage:buffer")]
    assert marks == [*range(EVERY, N_SCANS + 1, EVERY), N_SCANS]
    # the last classes image is the saved map's classes layer, north up
    _, buf = _rows(got["/map/classes"], "SegmentationImage:buffer")[-1]
    _, fmt = _rows(got["/map/classes"], "SegmentationImage:format")[-1]
    h, w = fmt[0]["height"], fmt[0]["width"]
    assert (h, w) == m.shape
    img = np.asarray(buf[0], np.uint8).reshape(h, w)
    assert np.array_equal(img[::-1], m.layer("classes"))
    # the static map image: black exactly where the map is occupied
    _, buf = _rows(got["/map/static_map"], "Image:buffer")[-1]
    rgb = np.asarray(buf[0], np.uint8).reshape(h, w, 3)[::-1]
    assert np.array_equal((rgb == 0).all(axis=2), m.layer("static_map") == 100)
    # the robot at the last pose, in the image's pixels
    _, pos = _rows(got["/map/robot"], "Points2D:positions")[-1]
    x, y, _ = scans[-1].pose
    u = (x - m.origin[0]) / m.resolution
    v = h - (y - m.origin[1]) / m.resolution
    assert pos[0] == pytest.approx([u, v], abs=1e-3)
    # the current scan: one point per hit of the last scan
    _, pts = _rows(got["/map/scan"], "Points2D:positions")[-1]
    hits = sum(1 for r in scans[-1].ranges if math.isfinite(r) and r < 8.0)
    assert len(pts) == hits
    # the whole path so far: every pose from the first scan, in the last image's pixels
    _, strips = _rows(got["/map/path"], "LineStrips2D:strips")[-1]
    assert len(strips[0]) == N_SCANS
    x0, y0, _ = scans[0].pose
    assert strips[0][0] == pytest.approx([(x0 - m.origin[0]) / m.resolution,
                                          h - (y0 - m.origin[1]) / m.resolution], abs=1e-3)


def test_rerun_refuses_without_a_display(tmp_path, monkeypatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    log = tmp_path / "room.log"
    _write_log(log)
    assert main(["build", str(log), "-o", str(tmp_path / "m.npz"), "--rerun", "-q"]) == 1
    err = capsys.readouterr().err
    assert "--rerun-save" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "m.npz").exists()


def test_long_paths_are_thinned_keeping_both_ends(monkeypatch):
    from imac import live

    monkeypatch.setattr(live, "PATH_POINTS", 100)
    s = object.__new__(live.RerunStream)
    s._path, s._path_len = [], 0
    xy = np.stack([np.arange(1000.0), np.zeros(1000)], axis=1)
    for k in range(0, 1000, 37):
        s._extend_path(xy[k:k + 37])
    got = np.concatenate(s._path)
    assert len(got) <= 100 and got[0, 0] == 0 and got[-1, 0] == 999
    assert np.all(np.diff(got[:, 0]) > 0)  # in order, each pose at most once
