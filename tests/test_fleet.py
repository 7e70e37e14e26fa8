"""The tiled build into a Zarr store equals the one-machine build cell by cell.

In-process tiles (:class:`imac.fleet.SerialExecutor`) cover the configurations and tile sizes
quickly; the Dask tests run a LocalCluster of two processes on a small log (the CLI's path,
a worker killed once, a scheduler joined by address).
"""

from __future__ import annotations

import gzip
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from imac import IMacMap, MapConfig
from imac.build import build_map
from imac.cli import main
from imac.errors import ImacError
from imac.fleet import SerialExecutor, build_tiled
from imac.fleet.tiles import scan_boxes, select_beams
from imac.geometry import window_for_cells
from imac.io import iter_batches, open_scans
from imac.state import CellState
from imac.zarrstore import ZarrStore

SCANS = 160


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, Path]:
    """A small simulated run as one log and as two logs split in time (scans 0:100, 100:)."""
    from imac.sim import simulate, write_carmen

    d = tmp_path_factory.mktemp("fleet")
    sim = simulate("tiny", seed=3, n_scans=SCANS)
    whole, a, b = d / "whole.log", d / "a.log", d / "b.log"
    write_carmen(whole, sim)
    write_carmen(a, sim, stop=100)
    write_carmen(b, sim, start=100)
    return whole, a, b


def _common(a: CellState, b: CellState) -> tuple[CellState, CellState]:
    boxes = [s.observed_box() for s in (a, b)]
    assert boxes[0] is not None and boxes[1] is not None
    lo_i = min(x[0] for x in boxes) - 3
    hi_i = max(x[1] for x in boxes) + 3
    lo_j = min(x[2] for x in boxes) - 3
    hi_j = max(x[3] for x in boxes) + 3
    w = window_for_cells(lo_i, hi_i, lo_j, hi_j, a.window.resolution)
    return a.moved_to(w), b.moved_to(w)


def assert_same_cells(a: IMacMap, b: IMacMap) -> None:
    """Every array of two maps equal cell by cell over a window holding both."""
    assert a.n_scans == b.n_scans
    x, y = _common(a.state, b.state)
    for name in CellState.ARRAY_NAMES:
        u, v = getattr(x, name), getattr(y, name)
        assert u.dtype == v.dtype, name
        assert np.array_equal(u, v), f"{name}: {(u != v).sum()} cells differ"
    for layer in ("log_odds_occupancy", "static_map", "classes"):
        u = a.layer(layer, window=b.extent[:1] + b.extent[2:3] + b.extent[1:2]
                    + b.extent[3:4])
        v = b.layer(layer, window=b.extent[:1] + b.extent[2:3] + b.extent[1:2]
                    + b.extent[3:4])
        assert np.array_equal(u, v, equal_nan=True), layer


def _one_machine(paths: list[Path], out: Path, config: MapConfig) -> IMacMap:
    return build_map(paths, out, config, reader_options={})


CONFIGS = {
    "robust": MapConfig.robust().replace(resolution=0.1),
    "basic": MapConfig(resolution=0.1),
    "no_recency": MapConfig(resolution=0.1, recency=False),
    "every_event": MapConfig(resolution=0.1, effective_events=True, effective_exits_only=False,
                             effective_radius=3, forgetting="every_update", n_limit=60.0),
}


@pytest.mark.parametrize("name", list(CONFIGS))
def test_tiles_equal_one_machine(logs, tmp_path, name):
    whole, _, _ = logs
    cfg = CONFIGS[name]
    ref = _one_machine([whole], tmp_path / "one.npz", cfg)
    # 1.3 m / 3.1 m tiles: every beam of up to 12 m crosses many of them
    tile = 13 if name in ("robust", "every_event") else 31
    r = build_tiled([whole], tmp_path / "t.zarr", cfg, reader_options={}, tile=tile,
                    executor=SerialExecutor())
    assert r.duplication > 3
    got = IMacMap.load(tmp_path / "t.zarr")
    assert_same_cells(ref, got)


def test_a_missing_halo_breaks_equality(logs, tmp_path, monkeypatch):
    """The halo is needed: without it, effective events near tile edges read too few marks."""
    from imac.fleet import engine

    whole, _, _ = logs
    cfg = CONFIGS["every_event"]
    ref = _one_machine([whole], tmp_path / "one.npz", cfg)
    monkeypatch.setattr(engine, "halo_cells", lambda c: 0)
    build_tiled([whole], tmp_path / "t.zarr", cfg, reader_options={}, tile=31,
                executor=SerialExecutor())
    x, y = _common(ref.state, IMacMap.load(tmp_path / "t.zarr").state)
    assert not np.array_equal(x.alpha_exit, y.alpha_exit)


def test_select_beams_keeps_exactly_the_reaching_beams(logs):
    """Against a plain reference: a beam is kept iff its cell box meets the box."""
    whole, _, _ = logs
    cfg = MapConfig(resolution=0.1)
    batch = next(iter_batches(open_scans(whole)))
    box = (3, 9, -4, 2)
    p, o, a, _r, _lo, _hi, idx = select_beams(*batch.arrays(), cfg, box)
    res = cfg.resolution
    kept = 0
    for k in range(batch.n_scans):
        x, y, th = batch.poses[k]
        lim = min(batch.range_max[k], cfg.max_range)
        for bi in range(batch.offsets[k], batch.offsets[k + 1]):
            rr = batch.ranges[bi]
            if not (rr >= batch.range_min[k]) or rr < 0:
                continue
            rr = min(rr, lim)
            ang = th + batch.angles[bi]
            ei = np.floor((x + rr * np.cos(ang)) / res)
            ej = np.floor((y + rr * np.sin(ang)) / res)
            ci, cj = np.floor(x / res), np.floor(y / res)
            if (max(ci, ei) >= box[0] and min(ci, ei) <= box[1] and max(cj, ej) >= box[2]
                    and min(cj, ej) <= box[3]):
                kept += 1
    assert a.size == kept > 0
    assert o[-1] == a.size and p.shape[0] == idx.size
    boxes = scan_boxes(*batch.arrays(), cfg)
    assert np.all(boxes[:, 0] <= boxes[:, 1])


def test_update_equals_building_all_at_once(logs, tmp_path):
    _whole, a, b = logs
    cfg = CONFIGS["robust"]
    ref = _one_machine([a, b], tmp_path / "one.npz", cfg)
    store = tmp_path / "m.zarr"
    build_tiled([a], store, cfg, reader_options={}, tile=40, executor=SerialExecutor())
    build_tiled([b], store, cfg, reader_options={}, update=True, executor=SerialExecutor())
    got = IMacMap.load(store)
    assert_same_cells(ref, got)
    assert got.n_scans == SCANS
    # and the local engine's store (-o MAP.zarr from one machine) can be updated as well
    local = tmp_path / "local.zarr"
    _one_machine([a], local, cfg)
    build_tiled([b], local, cfg, reader_options={}, update=True, executor=SerialExecutor())
    assert_same_cells(ref, IMacMap.load(local))


def test_update_refuses_earlier_scans_and_other_configs(logs, tmp_path):
    _whole, a, b = logs
    cfg = CONFIGS["basic"]
    store = tmp_path / "m.zarr"
    build_tiled([b], store, cfg, reader_options={}, tile=40, executor=SerialExecutor())
    before = ZarrStore(store).n_scans
    with pytest.raises(ImacError, match="not later than the store's last scan"):
        build_tiled([a], store, cfg, reader_options={}, update=True, executor=SerialExecutor())
    with pytest.raises(ImacError, match="another config"):
        build_tiled([b], store, cfg.replace(recency=False), reader_options={}, update=True,
                    executor=SerialExecutor())
    assert ZarrStore(store).n_scans == before
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_update_refuses_an_earlier_log_behind_a_later_one(logs, tmp_path):
    # every new log is checked, not only the first: [b, a] would put a's scans after b's
    _whole, a, b = logs
    cfg = CONFIGS["basic"]
    store = tmp_path / "m.zarr"
    build_tiled([a], store, cfg, reader_options={}, tile=40, executor=SerialExecutor())
    before = ZarrStore(store).n_scans
    with pytest.raises(ImacError, match="not later than the previous log's last scan"):
        build_tiled([b, a], store, cfg, reader_options={}, update=True,
                    executor=SerialExecutor())
    assert ZarrStore(store).n_scans == before


def test_interrupted_build_leaves_no_store(logs, tmp_path):
    whole, _, _ = logs

    class Stop(SerialExecutor):
        def run(self, tasks):
            it = super().run(tasks)
            yield next(it)
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        build_tiled([whole], tmp_path / "m.zarr", CONFIGS["basic"], reader_options={},
                    tile=40, executor=Stop())
    assert list(tmp_path.iterdir()) == []


def test_store_round_trip_and_windows(logs, tmp_path):
    """npz -> zarr -> npz is lossless (same bytes, the event record included); windows read
    equal the full layer's."""
    whole, _, _ = logs
    cfg = CONFIGS["robust"]
    npz = tmp_path / "one.npz"
    m = _one_machine([whole], npz, cfg)
    assert main(["export", str(npz), "--format", "zarr", "-o", str(tmp_path / "m.zarr")]) == 0
    assert main(["export", str(tmp_path / "m.zarr"), "--format", "npz", "-o",
                 str(tmp_path / "back.npz")]) == 0
    assert (tmp_path / "back.npz").read_bytes() == npz.read_bytes()
    lazy = IMacMap.load(tmp_path / "m.zarr")
    assert "_state" not in lazy.__dict__  # nothing read yet
    x0, _x1, y0, _y1 = m.extent
    win = (x0 + 1.05, y0 + 0.5, x0 + 4.0, y0 + 3.3)
    part = lazy.layer("static_occupancy", window=win)
    assert "_state" not in lazy.__dict__  # a window reads only its cells
    full = m.layer("static_occupancy")
    r0, c0 = m.row_col(win[0] + 1e-9, win[1] + 1e-9)
    assert np.array_equal(part, full[r0:r0 + part.shape[0], c0:c0 + part.shape[1]],
                          equal_nan=True)
    assert part.shape == (28, 30)
    assert lazy.shape == m.shape and lazy.origin_cell == m.origin_cell
    assert_same_cells(m, lazy)
    assert main(["info", str(tmp_path / "m.zarr"), "--json"]) == 0



def test_store_keeps_the_event_record_and_a_tiled_store_has_none(logs, tmp_path):
    """A store written from a map keeps its event record (the same objects after loading); a
    tiled build records no events: its map answers classes and has no objects."""
    whole, _, _ = logs
    npz = tmp_path / "rec.npz"
    m = _one_machine([whole], npz, CONFIGS["basic"])
    assert m.has_events and len(m.events())
    m.save(tmp_path / "rec.zarr")
    back = IMacMap.load(tmp_path / "rec.zarr")
    assert back.has_events
    np.testing.assert_array_equal(back.events(), m.events())
    assert [o.id for o in back.objects()] == [o.id for o in m.objects()]
    np.testing.assert_array_equal(back.layer("classes"), m.layer("classes"))
    store = tmp_path / "s.zarr"
    build_tiled([whole], store, CONFIGS["basic"], reader_options={}, tile=64)
    lazy = IMacMap.load(store)
    assert lazy.layer("classes").shape == lazy.shape
    assert lazy.objects() == [] and not lazy.has_events


def test_damaged_store_is_a_one_line_error(tmp_path, capsys):
    bad = tmp_path / "bad.zarr"
    bad.mkdir()
    (bad / "zarr.json").write_text("{not json")
    assert main(["info", str(bad)]) == 1
    err = capsys.readouterr().err
    assert "bad.zarr" in err and "Traceback" not in err


def test_real_log_tiles_equal_one_machine(laser_data, tmp_path):
    """The first 200 scans of FR079, in 48-cell tiles (2.4 m at 5 cm) with effective events."""
    src = laser_data / "fr079_corrected.log.gz"
    part = tmp_path / "fr079_head.log"
    with gzip.open(src, "rt") as fh, part.open("w") as out:
        n = 0
        for line in fh:
            out.write(line)
            n += line.startswith(("FLASER", "ROBOTLASER1"))
            if n >= 200:
                break
    cfg = MapConfig.robust()
    ref = _one_machine([part], tmp_path / "one.npz", cfg)
    r = build_tiled([part], tmp_path / "t.zarr", cfg, reader_options={}, tile=48,
                    executor=SerialExecutor())
    assert r.duplication > 2
    assert_same_cells(ref, IMacMap.load(tmp_path / "t.zarr"))


# ------------------------------------------------------------------------------ dask
def test_dask_cli_two_workers_and_a_killed_worker(logs, tmp_path, monkeypatch, capsys):
    """``imac build --engine dask --workers 2``: equal to the one-machine build, also when a
    worker dies in its first task (the scheduler reruns it)."""
    _whole, a, b = logs
    ref_path = tmp_path / "one.npz"
    assert main(["build", str(a), str(b), "-o", str(ref_path), "--resolution", "0.1"]) == 0
    marker = tmp_path / "killed"
    monkeypatch.setenv("IMAC_FLEET_TEST_KILL_ONCE", str(marker))
    out = tmp_path / "fleet.zarr"
    assert main(["build", str(a), str(b), "-o", str(out), "--resolution", "0.1",
                 "--engine", "dask", "--workers", "2", "--tile", "30"]) == 0
    assert marker.exists()  # a worker did die
    err = capsys.readouterr().err
    assert "dashboard" in err and "tiles" in err
    assert_same_cells(IMacMap.load(ref_path), IMacMap.load(out))
    assert (tmp_path / "fleet.config.json").exists()


def test_dask_scheduler_address_and_update(logs, tmp_path):
    """Joining a running scheduler (127.0.0.1) and updating a store there."""
    from dask.distributed import LocalCluster

    whole, a, b = logs
    ref = _one_machine([whole], tmp_path / "one.npz", MapConfig.robust().replace(
        resolution=0.1))
    out = tmp_path / "m.zarr"
    with LocalCluster(n_workers=2, threads_per_worker=1, host="127.0.0.1",
                      dashboard_address=None) as cluster:
        addr = cluster.scheduler_address
        assert main(["build", str(a), "-o", str(out), "--resolution", "0.1", "--engine",
                     "dask", "--scheduler", addr, "--tile", "30"]) == 0
        assert main(["build", str(b), "--update", str(out), "--resolution", "0.1",
                     "--engine", "dask", "--scheduler", addr]) == 0
    assert_same_cells(ref, IMacMap.load(out))


def test_cli_refuses_bad_combinations(logs, tmp_path, capsys):
    whole, _, _ = logs
    # usage errors exit 2, a missing store 1 (the CLI's codes)
    assert main(["build", str(whole), "-o", str(tmp_path / "m.npz"), "--engine", "dask"]) == 2
    assert main(["build", str(whole), "-o", str(tmp_path / "m.zarr"), "--workers", "2"]) == 2
    assert main(["build", str(whole), "--update", str(tmp_path / "none.zarr")]) == 1
    err = capsys.readouterr().err
    assert "Traceback" not in err and "Zarr store" in err and "none.zarr" in err
    # an address Dask cannot parse is a known error, not an internal one
    assert main(["build", str(whole), "-o", str(tmp_path / "g.zarr"), "--engine", "dask",
                 "--scheduler", "garbage"]) == 1
    err = capsys.readouterr().err
    assert "internal error" not in err and "garbage" in err


# --------------------------------------------------------------------- the tile property
@settings(max_examples=12, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), tile=st.integers(2, 40),
       effective=st.booleans(), exits_only=st.booleans(), radius=st.integers(0, 4))
def test_any_tile_of_a_random_scene_equals_the_whole(seed, tile, effective, exits_only,
                                                     radius):
    """Random awkward scenes (sensors on corners, beams along lines, NaN/inf/negative
    ranges): integrating each tile from the beams that reach it plus the halo gives that
    tile's cells of the whole map, for any tile size (20 of the tiles reached, at random)."""
    from _scenes import random_scans
    from imac.fleet.tiles import halo_cells, tile_counts, tiles_of_boxes
    from imac.io.sources import pack_scans

    rng = np.random.default_rng(seed)
    cfg = MapConfig(resolution=0.1, max_range=4.0, effective_events=effective,
                    effective_exits_only=exits_only, effective_radius=radius, n_limit=30.0)
    scans = random_scans(rng, 40, 24, res=0.1, spread=1.5)
    batch = pack_scans(scans)
    whole = IMacMap(cfg)
    whole.integrate_arrays(*batch.arrays())
    halo = halo_cells(cfg)
    boxes = scan_boxes(*batch.arrays(), cfg)
    reached = sorted(tile_counts(tiles_of_boxes(boxes, tile, halo)))
    for q in rng.permutation(len(reached))[:20]:
        ti, tj = reached[q]
        box = (ti * tile - halo, (ti + 1) * tile - 1 + halo, tj * tile - halo,
               (tj + 1) * tile - 1 + halo)
        part = IMacMap(cfg)
        # two calls, as chunks of the spool would come (results do not depend on batching)
        for lo, hi in ((0, 17), (17, batch.n_scans)):
            a, b = int(batch.offsets[lo]), int(batch.offsets[hi])
            sub = (batch.poses[lo:hi], batch.offsets[lo:hi + 1] - a, batch.angles[a:b],
                   batch.ranges[a:b], batch.range_min[lo:hi], batch.range_max[lo:hi])
            p, o, an, r, mn, mx, _ = select_beams(*sub, cfg, box)
            if p.shape[0]:
                part.integrate_arrays(p, o, an, r, mn, mx)
        tw = window_for_cells(ti * tile, (ti + 1) * tile - 1, tj * tile, (tj + 1) * tile - 1,
                              0.1)
        got, want = part.state.moved_to(tw), whole.state.moved_to(tw)
        for name in CellState.ARRAY_NAMES:
            assert np.array_equal(getattr(got, name), getattr(want, name)), (name, ti, tj)
