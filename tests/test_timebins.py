"""Time of day: per-bin chains (imac.timebins) through the public API."""

from __future__ import annotations

import datetime as dt
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from imac import IMacMap, MapConfig, Scan
from imac.queries import transition_matrix
from imac.reference import ReferenceMap
from imac.timebins import bin_of, bin_segments, chi2_quantile

DATA = Path(__file__).parent / "data"
T0 = 1772409600.0  # 2026-03-02 00:00:00 UTC


def _scans(seed: int, n_first: int = 40, n_rest: int = 400, period: float = 86400.0,
           bins: int = 24) -> list[Scan]:
    """One beam along +x; its range toggles between three ends in the first hour (every
    toggling cell sees its first events there), then follows an hour-dependent pattern
    (hours 8-17 long: the cells before the far end free; else random) over two days."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n_first):
        out.append(Scan(time=T0 + 30.0 * k, pose=(0.05, 0.05, 0.0), angles=[0.0],
                        ranges=[[0.3, 0.5, 0.7][k % 3]]))
    ts = np.sort(rng.uniform(T0 + 3600.0, T0 + 2 * period, n_rest))
    for t in ts:
        hour = int(bin_of(t, bins, period, 0.0))
        r = 0.7 if (8 <= hour < 18 and rng.random() < 0.97) else float(rng.choice([0.3, 0.5,
                                                                                 0.7]))
        out.append(Scan(time=float(t), pose=(0.05, 0.05, 0.0), angles=[0.0], ranges=[r]))
    return out


def _per_bin_reference(cfg: MapConfig, scans: list[Scan]) -> dict[tuple[int, int], np.ndarray]:
    """Counting every cell's observations bin by bin in plain Python: ``(K, 4)`` counters
    (prior 1) per lattice cell, the active pair being that of the previous state."""
    ref = ReferenceMap(cfg)
    last: dict[tuple[int, int], int] = {}
    out: dict[tuple[int, int], np.ndarray] = {}
    for s in scans:
        b = int(bin_of(s.time, cfg.time_bins, cfg.time_period, cfg.time_utc_offset))
        for key, o in ref.observations_of(s).items():
            prev = last.get(key, -1)
            c = out.setdefault(key, np.ones((cfg.time_bins, 4)))
            if prev == 0:
                c[b, 1] += 1
                c[b, 0] += o == 1
            elif prev == 1:
                c[b, 3] += 1
                c[b, 2] += o == 0
            last[key] = o
    return out


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_bin_counters_equal_counting_each_bins_observations(seed: int) -> None:
    cfg = MapConfig(resolution=0.1, recency=False, time_bins=24)
    scans = _scans(seed)
    m = IMacMap(cfg)
    m.integrate_many(scans)
    ref = _per_bin_reference(cfg, scans)
    bins = m.time_bins
    assert bins is not None
    assert _check_against_reference(m, ref) >= 2
    assert bins.scans.sum() == len(scans)


def _check_against_reference(m: IMacMap, ref: dict[tuple[int, int], np.ndarray]) -> int:
    """Every cell of ``ref``: without events no per-bin state; with events and bins, its bins
    equal the reference; with events and no bins, one bin observed it and that bin's
    reference is its whole-day counters. Returns how many have bins."""
    bins = m.time_bins
    assert bins is not None
    st_ = m.state
    slotted = 0
    for (i, j), counts in ref.items():
        r, c = j - m.origin_cell[1], i - m.origin_cell[0]
        s = int(bins.slot[r, c])
        events = counts[:, (0, 2)].sum() - 2 * bins.bins
        if events == 0:
            assert s == -1  # never changed: no per-bin state
            continue
        if s == -1:  # one bin saw it: that bin is its whole day
            observed = np.flatnonzero(counts[:, (1, 3)].sum(axis=1) > 2.0)
            assert observed.size == 1
            whole = [a[r, c] for a in (st_.alpha_entry, st_.beta_entry, st_.alpha_exit,
                                       st_.beta_exit)]
            np.testing.assert_array_equal(np.array(whole, np.float64), counts[observed[0]])
            continue
        slotted += 1
        np.testing.assert_array_equal(bins.counts[s].astype(np.float64), counts)
    return slotted


def test_whole_day_chain_is_the_same_with_and_without_bins() -> None:
    scans = _scans(5)
    plain = IMacMap(MapConfig(resolution=0.1))
    plain.integrate_many(scans)
    binned = IMacMap(MapConfig(resolution=0.1, time_bins=24))
    binned.integrate_many(scans)
    for name, arr in plain.state.arrays().items():
        np.testing.assert_array_equal(arr, binned.state.arrays()[name], err_msg=name)
    for name in ("stationary_occupied", "classes", "static_map"):
        np.testing.assert_array_equal(plain.layer(name), binned.layer(name))


def _scene_map(**over: object) -> tuple[IMacMap, list[Scan]]:
    cfg = MapConfig(resolution=0.1, time_bins=24, **over)  # type: ignore[arg-type]
    scans = _scans(3, n_rest=1500)
    m = IMacMap(cfg)
    m.integrate_many(scans)
    return m, scans


def test_a_cell_whose_hours_differ_answers_by_hour_and_a_static_one_by_the_day() -> None:
    m, _ = _scene_map()
    day = T0 + 12.5 * 3600.0
    night = T0 + 2.5 * 3600.0
    r, c = m.row_col(0.55, 0.05)  # free by day, changing at night
    assert not m.layer("time_fallback", time=day)[r, c]
    p_day = m.layer("stationary_occupied", time=day)[r, c]
    p_night = m.layer("stationary_occupied", time=night)[r, c]
    assert p_day < 0.2 < p_night
    assert abs(m.layer("stationary_occupied")[r, c] - p_night) > 0.05
    r0, c0 = m.row_col(0.15, 0.05)  # always free: the whole-day chain answers
    assert m.layer("time_fallback", time=day)[r0, c0]
    assert m.layer("stationary_occupied", time=day)[r0, c0] == m.layer(
        "stationary_occupied")[r0, c0]


def test_time_as_aware_datetime_equals_unix_seconds_and_naive_is_refused() -> None:
    m, _ = _scene_map()
    t = dt.datetime(2026, 3, 2, 14, 0, tzinfo=dt.timezone(dt.timedelta(hours=1)))
    a = m.layer("lambda_entry", time=t)
    b = m.layer("lambda_entry", time=t.timestamp())
    np.testing.assert_array_equal(a, b)
    with pytest.raises(ValueError, match="time zone"):
        m.layer("lambda_entry", time=dt.datetime(2026, 3, 2, 14, 0))


def test_a_time_on_a_map_without_bins_is_a_clear_error() -> None:
    m = IMacMap(MapConfig(resolution=0.1))
    m.integrate_many(_scans(0, n_rest=10))
    with pytest.raises(ValueError, match="without time bins"):
        m.layer("static_map", time=T0)
    with pytest.raises(ValueError, match="needs a time"):
        m.layer("time_fallback")


def test_integrating_without_times_on_a_binned_map_is_refused() -> None:
    m = IMacMap(MapConfig(resolution=0.1, time_bins=24))
    with pytest.raises(ValueError, match="times"):
        m.integrate_arrays(np.zeros((1, 3)), np.array([0, 1]), np.zeros(1), np.ones(1),
                           np.zeros(1), np.full(1, np.inf))


def test_bin_formula_with_utc_offset_and_week() -> None:
    assert int(bin_of(0.0, 24, 86400.0, 3600.0)) == 1  # 01:00 local in UTC+1
    assert int(bin_of(86399.0, 24, 86400.0, 0.0)) == 23
    # 1970-01-01 was a Thursday: hour 0 of a week of hours starting then
    assert int(bin_of(3 * 86400.0 + 7200.0, 168, 604800.0, 0.0)) == 74


def test_bin_segments_cover_the_span() -> None:
    segs = bin_segments(T0 + 1800.0, T0 + 3 * 3600.0 + 600.0, 24, 86400.0, 0.0)
    assert [b for b, _ in segs] == [0, 1, 2, 3]
    np.testing.assert_allclose([s for _, s in segs], [1800.0, 3600.0, 3600.0, 600.0])


def test_predict_at_equals_products_of_the_bins_transition_matrices() -> None:
    m, scans = _scene_map()
    chain = m.cell(0.55, 0.05)
    assert chain.bin_rates is not None
    rate = 0.01  # scans per second
    now = T0 + 5.25 * 3600.0
    future = now + 5 * 3600.0 + 120.0
    got = chain.predict_at(future, start=[1.0, 0.0], now=now, scans_per_second=rate)
    u = np.array([1.0, 0.0])
    # 0.75 h, 4 full hours, 0.25 h + 120 s: whole scans of the rounded running total
    steps = {5: 27, 6: 36, 7: 36, 8: 36, 9: 36, 10: 10}
    assert sum(steps.values()) == round((future - now) * rate)
    for b, n in steps.items():
        p = transition_matrix(*chain.bin_rates[b])
        u = u @ np.linalg.matrix_power(p, n)
    np.testing.assert_allclose(got, u, rtol=0, atol=1e-12)
    # without bins it is an error
    flat = IMacMap(MapConfig(resolution=0.1))
    flat.integrate_many(scans)
    with pytest.raises(ValueError, match="time_bins"):
        flat.cell(0.55, 0.05).predict_at(future)


def test_save_load_and_crop_keep_the_bins(tmp_path: Path) -> None:
    m, _ = _scene_map()
    p = tmp_path / "m.npz"
    m.save(p)
    back = IMacMap.load(p)
    crop = m.cropped()
    for t in (T0 + 3 * 3600.0, T0 + 13 * 3600.0):
        a = m.layer("stationary_occupied", time=t)
        np.testing.assert_array_equal(a, back.layer("stationary_occupied", time=t))
        # the cropped window holds the same cells at the same lattice places
        i0 = crop.origin_cell[0] - m.origin_cell[0]
        j0 = crop.origin_cell[1] - m.origin_cell[1]
        h, w = crop.shape
        np.testing.assert_array_equal(a[j0:j0 + h, i0:i0 + w],
                                      crop.layer("stationary_occupied", time=t))
    assert back.time_bins is not None
    np.testing.assert_array_equal(back.time_bins.scans, m.time_bins.scans)
    assert back.summary()["time_bins"]["cells_with_bins"] == m.time_bins.n_slots


def test_a_map_of_format_version_1_still_loads() -> None:
    m = IMacMap.load(DATA / "map_v1.npz")
    want = np.load(DATA / "map_v1_expected.npz")
    assert m.time_bins is None
    for name in want.files:
        np.testing.assert_array_equal(m.layer(name), want[name], err_msg=name)


def test_chi2_quantile_is_close_to_the_table() -> None:
    # chi-square upper quantiles: df 1 p 0.05 -> 3.841, df 23 p 0.001 -> 49.73
    assert abs(float(chi2_quantile(np.array(23), 1e-3)) - 49.73) < 0.5
    assert abs(float(chi2_quantile(np.array(10), 0.05)) - 18.31) < 0.2


def test_cli_build_info_export_figures_with_time_bins(tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    from imac.cli import main
    from imac.sim import write_carmen
    from imac.sim.daily import simulate_daily

    sim = simulate_daily("daily", seed=4, days=0.04, scan_period=4.0)  # 12:00-12:58 UTC
    log = tmp_path / "d.log.gz"
    write_carmen(log, sim)
    out = tmp_path / "d.npz"
    assert main(["build", str(log), "-o", str(out), "--time-bins", "24", "--resolution",
                 "0.2", "-q"]) == 0
    m = IMacMap.load(out)
    assert m.config.time_bins == 24 and m.time_bins is not None
    assert m.time_bins.scans[12] == sim.n_scans and m.time_bins.scans.sum() == sim.n_scans
    capsys.readouterr()
    assert main(["info", str(out)]) == 0
    text = capsys.readouterr().out
    assert "time bins    24 of 3600 s" in text and "bytes per cell" in text
    assert f"12: {sim.n_scans:>8,}" in text
    assert main(["export", str(out), "--layer", "static_map", "--time",
                 "2026-03-02T12:30:00Z", "--format", "npy", "-o", str(tmp_path / "a")]) == 0
    at = np.load(tmp_path / "a.npy")
    np.testing.assert_array_equal(at, m.layer("static_map", time=T0 + 12.5 * 3600.0))
    assert main(["export", str(out), "--layer", "static_map", "--time", "2026-03-02T12:30",
                 "--format", "npy", "-o", str(tmp_path / "b")]) == 2  # a usage error
    assert "time zone" in capsys.readouterr().err
    assert main(["figures", str(out), "-o", str(tmp_path / "f"), "--hourly",
                 "stationary_occupied", "--cell", "10,10,14,12"]) == 0
    assert (tmp_path / "f" / "hourly_stationary_occupied.png").stat().st_size > 0
    assert (tmp_path / "f" / "hourly_stationary_occupied_curve.png").stat().st_size > 0
    capsys.readouterr()
    assert main(["export", str(out), "--layer", "static_map", "--time", "nan", "--format",
                 "npy", "-o", str(tmp_path / "n")]) == 2  # a usage error, not an internal one
    assert "not finite" in capsys.readouterr().err
    assert main(["figures", str(out), "-o", str(tmp_path / "g"), "--hourly",
                 "stationary_occupied", "--cell", "99,99"]) == 2
    assert "outside the map" in capsys.readouterr().err
    flat = tmp_path / "flat.npz"
    assert main(["build", str(log), "-o", str(flat), "--resolution", "0.2", "-q"]) == 0
    capsys.readouterr()
    assert main(["export", str(flat), "--layer", "static_map", "--time", "1772454600",
                 "--format", "npy", "-o", str(tmp_path / "c")]) == 2
    assert "--time-bins" in capsys.readouterr().err


def test_queries_and_checkpoints_mid_bin_do_not_change_the_bins(tmp_path: Path) -> None:
    from imac.checkpoint import load_checkpoint, save_checkpoint

    scans = _scans(7, n_rest=600)
    cfg = MapConfig(resolution=0.1, time_bins=24)
    whole = IMacMap(cfg)
    whole.integrate_many(scans)
    # the same scans one by one, with a query, a checkpoint and a resume in the middle of a bin
    part = IMacMap(cfg)
    cut = 300
    for s in scans[:cut]:
        part.integrate(s)
        if s is scans[150]:
            part.layer("stationary_occupied", time=s.time)
    save_checkpoint(tmp_path / "ck.npz", part, {"inputs": [], "options": {}, "scan_hash": ""})
    resumed, _ = load_checkpoint(tmp_path / "ck.npz")
    resumed.integrate_many(scans[cut:])
    whole, resumed = whole.cropped(), resumed.cropped()  # windows grow by batch: compare cells
    assert whole.origin_cell == resumed.origin_cell
    a, b = whole.time_bins, resumed.time_bins
    assert a is not None and b is not None
    np.testing.assert_array_equal(a.slot >= 0, b.slot >= 0)
    sel = a.slot >= 0
    np.testing.assert_array_equal(a.counts[a.slot[sel]], b.counts[b.slot[sel]])
    np.testing.assert_array_equal(a.scans, b.scans)
    for name, arr in whole.state.arrays().items():
        np.testing.assert_array_equal(arr, resumed.state.arrays()[name], err_msg=name)


def test_window_growth_inside_a_bin_keeps_its_counts() -> None:
    """Scans far apart grow the window in the middle of a bin's interval (hour 1's: the near
    cells, seen in hours 0 and 1, have bins then; the far ones get theirs in hour 2)."""
    rng = np.random.default_rng(3)
    scans = []
    for k in range(300):
        x = 0.05 + (20.0 if k > 150 else 0.0)  # the second half far away: the window grows
        scans.append(Scan(time=T0 + 2400.0 + 20.0 * k, pose=(x, 0.05, 0.0), angles=[0.0],
                          ranges=[float(rng.choice([0.3, 0.5, 0.7]))]))
    cfg = MapConfig(resolution=0.1, recency=False, time_bins=24)
    m = IMacMap(cfg)
    for s in scans:  # one by one: growth within the interval
        m.integrate(s)
    ref = _per_bin_reference(cfg, scans)
    assert _check_against_reference(m, ref) >= 4


def _pre_event_scans(free_hours: dict[int, int], event_hour: int) -> list[Scan]:
    """One beam along +x: ``free_hours[h]`` scans of range 0.7 in hour ``h`` (the cell at
    0.35 m seen free only), then, in ``event_hour``, ranges alternating 0.35 / 0.7 (its
    first events)."""
    out = []
    for h, n in sorted(free_hours.items()):
        out += [Scan(time=T0 + h * 3600.0 + 60.0 * k, pose=(0.05, 0.05, 0.0), angles=[0.0],
                     ranges=[0.7]) for k in range(n)]
    out += [Scan(time=T0 + event_hour * 3600.0 + 60.0 * k, pose=(0.05, 0.05, 0.0),
                 angles=[0.0], ranges=[[0.35, 0.7][k % 2]]) for k in range(8)]
    return out


def test_observations_before_a_cells_first_event_fall_in_their_bin() -> None:
    """A cell seen free only in hour 3, its first event in hour 7: hour 3's bin counts those
    free observations (before: they fell in no bin, and hour 3 read its prior)."""
    cfg = MapConfig(resolution=0.1, recency=False, time_bins=24)
    scans = _pre_event_scans({3: 12}, 7)
    m = IMacMap(cfg)
    m.integrate_many(scans)
    ref = _per_bin_reference(cfg, scans)
    bins = m.time_bins
    assert bins is not None
    r, c = m.row_col(0.35, 0.05)
    i, j = c + m.origin_cell[0], r + m.origin_cell[1]
    s = int(bins.slot[r, c])
    assert s >= 0
    assert ref[(i, j)][3, 1] == 12.0  # the reference: 11 free updates in hour 3 (+ prior)
    np.testing.assert_array_equal(bins.counts[s].astype(np.float64), ref[(i, j)])


@settings(max_examples=25, deadline=None)
@given(st.dictionaries(st.integers(0, 23), st.integers(1, 30), min_size=1, max_size=5),
       st.integers(0, 23))
def test_bins_hold_every_observation_of_the_whole_day(free: dict[int, int], event: int) -> None:
    """Without recency, a slotted cell's bins sum to its whole-day counters (each bin of the
    hours before its first event gets a share of them; exact when one bin saw it)."""
    cfg = MapConfig(resolution=0.1, recency=False, time_bins=24)
    scans = _pre_event_scans(free, event)
    scans.sort(key=lambda s: s.time)
    m = IMacMap(cfg)
    m.integrate_many(scans)
    bins = m.time_bins
    assert bins is not None
    st_ = m.state
    cells = np.flatnonzero(bins.slot.reshape(-1) >= 0)
    # one bin saw the cell: it has no bins (that bin is its whole day); else it has them
    assert (cells.size == 0) if set(free) <= {event} else (cells.size >= 1)
    whole = np.stack([a.reshape(-1)[cells] for a in (st_.alpha_entry, st_.beta_entry,
                                                     st_.alpha_exit, st_.beta_exit)], axis=1)
    per_bin = bins.counts[bins.slot.reshape(-1)[cells]].astype(np.float64) - 1.0
    np.testing.assert_allclose(per_bin.sum(axis=1), whole - 1.0, rtol=1e-6, atol=1e-4)


def test_a_cell_seen_only_in_two_alike_bins_keeps_them_across_the_first_midnight() -> None:
    """A cell first seen at 22 h, flickering in hours 22 and 23 (alike), then free by day and
    flickering again the next night: the first midnight must not drop its bins (only 2 of 24
    hours seen; before, they were dropped for good and the day hours read the whole day)."""
    scans = []
    for k, t in enumerate(np.arange(T0 + 22 * 3600.0, T0 + 24 * 3600.0, 60.0)):  # night 1
        scans.append(Scan(time=float(t), pose=(0.05, 0.05, 0.0), angles=[0.0],
                          ranges=[0.3 if k % 2 else 0.7]))  # the same in both hours
    for t in np.arange(T0 + 24 * 3600.0, T0 + 46 * 3600.0, 120.0):  # day 2: free
        scans.append(Scan(time=float(t), pose=(0.05, 0.05, 0.0), angles=[0.0], ranges=[0.7]))
    for k, t in enumerate(np.arange(T0 + 46 * 3600.0, T0 + 48 * 3600.0 + 600.0, 60.0)):
        scans.append(Scan(time=float(t), pose=(0.05, 0.05, 0.0), angles=[0.0],
                          ranges=[0.3 if k % 2 else 0.7]))  # night 2
    m = IMacMap(MapConfig(resolution=0.1, time_bins=24))
    m.integrate_many(scans)
    r, c = m.row_col(0.35, 0.05)
    bins = m.time_bins
    assert bins is not None
    assert bins.slot[r, c] >= 0
    day = m.layer("stationary_occupied", time=T0 + 12.5 * 3600.0)[r, c]
    night = m.layer("stationary_occupied", time=T0 + 22.5 * 3600.0)[r, c]
    assert day < 0.05 and night > 0.3


def test_a_night_pallets_face_keeps_its_bins_and_reads_occupied_at_night() -> None:
    """The night-pallet case of the 3-day runs: a face seen free from 12 h (no event yet), a
    pallet from 22 h to 06 h (its first events at 22 h), then free again. Before, its bins
    held only hours 22-23 at the first midnight, looked alike and were dropped for good: the
    whole-day chain (about a third occupied) answered at night."""
    scans = []
    t_end = T0 + 2 * 86400.0 + 12 * 3600.0
    for t in np.arange(T0 + 12 * 3600.0, t_end, 90.0):
        hour = int(bin_of(t, 24, 86400.0, 0.0))
        pallet = hour >= 22 or hour < 6
        scans.append(Scan(time=float(t), pose=(0.05, 0.05, 0.0), angles=[0.0],
                          ranges=[0.3 if pallet else 0.7]))
    m = IMacMap(MapConfig(resolution=0.1, time_bins=24))
    m.integrate_many(scans)
    r, c = m.row_col(0.35, 0.05)
    assert m.time_bins is not None and m.time_bins.slot[r, c] >= 0
    for h in (23, 2, 4):
        assert m.layer("stationary_occupied", time=T0 + (h + 0.5) * 3600.0)[r, c] > 0.9
    for h in (9, 15, 20):
        assert m.layer("stationary_occupied", time=T0 + (h + 0.5) * 3600.0)[r, c] < 0.1


def test_classes_and_whole_day_layers_at_a_time() -> None:
    """``classes`` at a time are Table I's from the bin's counters (before: AttributeError);
    layers that do not depend on the time (objects, localization_weight) are the whole day's;
    ``observations`` keeps its dtype."""
    from imac.classes import ClassThresholds, classify

    m, _ = _scene_map(record_events=True)
    t = T0 + 12.5 * 3600.0
    bins = m.time_bins
    assert bins is not None
    c = bins.counters_at(m.state, m.time_bin(t), m.config.time_split_p)
    want = classify(c.alpha_entry, c.beta_entry, c.alpha_exit, c.beta_exit, c.observations,
                    ClassThresholds.from_config(m.config))
    np.testing.assert_array_equal(m.layer("classes", time=t), want)
    for name in ("objects", "object_class", "localization_weight"):
        np.testing.assert_array_equal(m.layer(name, time=t), m.layer(name))
    assert m.layer("observations", time=t).dtype == m.layer("observations").dtype


def test_a_time_stamp_stepping_back_over_a_bin_boundary_ends_no_period(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """Two scans at 09:00 arrive swapped (08:59:59.5 after 09:00:00.5): before, the bin going
    down counted as the bins wrapping and dropped alike bins mid-day."""
    from imac.timebins import TimeBins

    calls: list[float] = []
    real = TimeBins.prune

    def spy(self: TimeBins) -> int:
        calls.append(self.last_time)
        return real(self)

    monkeypatch.setattr(TimeBins, "prune", spy)
    ts = list(np.arange(T0 + 8 * 3600.0, T0 + 9 * 3600.0 - 1.0, 60.0))
    ts += [T0 + 9 * 3600.0 + 0.5, T0 + 9 * 3600.0 - 0.5]  # swapped
    ts += list(np.arange(T0 + 9 * 3600.0 + 60.0, T0 + 10 * 3600.0, 60.0))
    m = IMacMap(MapConfig(resolution=0.1, time_bins=24))
    for k, t in enumerate(ts):
        m.integrate(Scan(time=float(t), pose=(0.05, 0.05, 0.0), angles=[0.0],
                         ranges=[[0.3, 0.5, 0.7][k % 3]]))
    assert calls == []
    m.integrate(Scan(time=T0 + 86400.0 + 60.0, pose=(0.05, 0.05, 0.0), angles=[0.0],
                     ranges=[0.3]))  # the next day: one period ended
    assert len(calls) == 1


def _door_scans(days: float = 2.0, step: float = 90.0) -> list[Scan]:
    """One beam along +x; the cell at 0.35 m is a door shut 07-19 h (the beam ends there) and
    open otherwise (the beam ends at 0.7 m), from midnight."""
    out = []
    for t in np.arange(T0, T0 + days * 86400.0, step):
        hour = int(bin_of(t, 24, 86400.0, 0.0))
        out.append(Scan(time=float(t), pose=(0.05, 0.05, 0.0), angles=[0.0],
                        ranges=[0.3 if 7 <= hour < 19 else 0.7]))
    return out


def test_bins_under_every_update_forgetting_hold_counts_and_rates_stay_probabilities() -> None:
    """The default recency forgets the inactive pair on every update, so a pair's change over
    an interval is no count. Before, the door's opening hour got lambda_entry 2.96 and
    predict_at diverged; now every bin's counters are observations and events of its hours:
    equal to counting them where the hour saw one state, close in the hours the door moves."""
    cfg = MapConfig(resolution=0.1, time_bins=24)  # recency on, forgetting every update
    assert cfg.recency and cfg.forgetting == "every_update" and cfg.eta < 1.0
    scans = _door_scans()
    m = IMacMap(cfg)
    m.integrate_many(scans)
    ref = _per_bin_reference(cfg, scans)
    bins = m.time_bins
    assert bins is not None
    r, c = m.row_col(0.35, 0.05)
    s = int(bins.slot[r, c])
    assert s >= 0
    got = bins.counts[s].astype(np.float64)
    want = ref[(c + m.origin_cell[0], r + m.origin_cell[1])]
    assert np.all(got[:, 0] <= got[:, 1] + 1e-6) and np.all(got[:, 2] <= got[:, 3] + 1e-6)
    steady = [h for h in range(24) if h not in (7, 19)]
    # (hours 0-6 of the first day come before the first event: equal shares, the first
    # observation, which steps no pair, shared among them)
    np.testing.assert_allclose(got[steady], want[steady], rtol=1e-4, atol=1.0)
    # the hours the door moves: the observations add up, one event each way
    moving = [7, 19]
    np.testing.assert_allclose(got[moving, 1] + got[moving, 3],
                               want[moving, 1] + want[moving, 3], rtol=1e-4)
    np.testing.assert_allclose(got[moving][:, [0, 2]].sum(axis=1),
                               want[moving][:, [0, 2]].sum(axis=1), atol=0.6)
    for t in (T0 + 7.2 * 3600.0, T0 + 19.2 * 3600.0):
        le = m.layer("lambda_entry", time=t)[r, c]
        lx = m.layer("lambda_exit", time=t)[r, c]
        assert 0.0 <= le <= 1.0 and 0.0 <= lx <= 1.0
    p = m.cell(0.35, 0.05).predict_at(T0 + 86400.0 + 12 * 3600.0, start=[1.0, 0.0],
                                      now=T0 + 86400.0 + 5 * 3600.0, scans_per_second=1 / 90)
    assert np.all(np.isfinite(p)) and np.all(p >= -1e-9) and abs(p.sum() - 1.0) < 1e-9
    assert p[1] > 0.9  # shut at noon


def test_a_cell_whose_bins_are_alike_is_answered_by_the_whole_day() -> None:
    """The per-cell G-test: a cell flickering the same way in hours 3 and 4 (bins kept: no
    period ended) answers with the whole-day chain at both hours; one whose hours differ
    answers with each bin's own chain."""
    scans = []
    for k, t in enumerate(np.arange(T0 + 3 * 3600.0, T0 + 5 * 3600.0, 30.0)):
        hour = int(bin_of(t, 24, 86400.0, 0.0))
        near = [0.3, 0.7][k % 2]  # the cell at 0.35 m: the same in both hours
        far = 1.1 if hour == 3 else [0.9, 1.1][k % 2]  # at 0.95 m: free at 3 h, flicker at 4 h
        scans.append(Scan(time=float(t), pose=(0.05, 0.05, 0.0), angles=[0.0, 0.0],
                          ranges=[near, far]))
    m = IMacMap(MapConfig(resolution=0.1, time_bins=24))
    m.integrate_many(scans)
    bins = m.time_bins
    assert bins is not None
    alike, apart = m.row_col(0.35, 0.05), m.row_col(0.95, 0.05)
    assert bins.slot[alike] >= 0 and bins.slot[apart] >= 0
    split = bins.split_cells(m.config.time_split_p)
    assert not split[bins.slot[alike]] and split[bins.slot[apart]]
    for h in (3, 4):
        t = T0 + (h + 0.5) * 3600.0
        assert m.layer("time_fallback", time=t)[alike]
        assert not m.layer("time_fallback", time=t)[apart]
        assert m.layer("stationary_occupied", time=t)[alike] == m.layer(
            "stationary_occupied")[alike]
    p3 = m.layer("stationary_occupied", time=T0 + 3.5 * 3600.0)[apart]
    p4 = m.layer("stationary_occupied", time=T0 + 4.5 * 3600.0)[apart]
    assert p3 < 0.1 and p4 > 0.3


def _limit_scans(seed: int, step: float = 20.0, days: float = 1.0) -> tuple[list[Scan], np.ndarray,
                                                                            np.ndarray]:
    """One beam whose end cell (2.05, 0.05) is occupied with probability 0.95 in hours 7-18
    and 0.6 otherwise, a scan every ``step`` s for ``days``: both of its whole-day pairs pass
    a small ``n_limit`` while each bin's stay below it. Returns the scans, the cell's state
    per scan (1 occupied) and the bin of each scan."""
    rng = np.random.default_rng(seed)
    t = T0 + np.arange(int(days * 86400.0 / step)) * step
    b = bin_of(t, 24, 86400.0, 0.0)
    occ = rng.random(t.size) < np.where((b >= 7) & (b < 19), 0.95, 0.6)
    scans = [Scan(time=float(tt), pose=(0.0, 0.0, 0.0), angles=[0.0],
                  ranges=[2.0 if o else float("inf")], range_max=5.0)
             for tt, o in zip(t, occ, strict=True)]
    return scans, occ.astype(int), b


@pytest.mark.parametrize("over", [{}, {"forgetting": "at_limit"}, {"eta": 0.999, "n_limit": 200.0}],
                         ids=["every_update", "at_limit", "eta0.999"])
def test_bins_of_a_cell_at_n_limit_count_each_bins_observations(over: dict) -> None:
    """A cell whose whole-day pairs reached ``n_limit`` (so their change over an interval is
    no count): every bin's counters are the bin's observations and events (``alpha <= beta``),
    close to counting them; the bins hold the cell's observations; predict_at is a
    distribution."""
    scans, occ, b = _limit_scans(3)
    cfg = MapConfig(**{"time_bins": 24, "resolution": 0.1, "n_limit": 300.0, **over})
    m = IMacMap(cfg)
    m.integrate_many(scans)
    r, c = m.row_col(2.05, 0.05)
    st_ = m.state
    assert max(st_.beta_exit[r, c], st_.beta_entry[r, c]) >= cfg.n_limit - 1.0  # at the limit
    tb = m.time_bins
    s = int(tb.slot[r, c])
    assert s >= 0
    cnt = tb.counts[s].astype(np.float64) - 1.0
    assert np.all(cnt[:, 0] <= cnt[:, 1] + 1e-3) and np.all(cnt[:, 2] <= cnt[:, 3] + 1e-3)
    assert np.all(cnt >= -1e-6)
    prev, cur, hb = occ[:-1], occ[1:], b[1:]
    want = np.zeros((24, 4))
    for k in range(24):
        sel = hb == k
        want[k] = [((prev == 0) & (cur == 1) & sel).sum(), ((prev == 0) & sel).sum(),
                   ((prev == 1) & (cur == 0) & sel).sum(), ((prev == 1) & sel).sum()]
    # observations of each state: within 7 % of the bin's (and the whole day's in total)
    np.testing.assert_allclose(cnt[:, [1, 3]], want[:, [1, 3]], rtol=0.07, atol=3.0)
    assert abs(cnt[:, [1, 3]].sum() - (occ.size - 1)) <= 0.01 * occ.size
    # events: within 10 % of the bin's count
    np.testing.assert_allclose(cnt[:, [0, 2]], want[:, [0, 2]], rtol=0.1, atol=4.0)
    ch = m.cell(2.05, 0.05)
    for dt_s in (3600.0, 6 * 3600.0, 3 * 86400.0):
        p = np.asarray(ch.predict_at(ch.last_time + dt_s))
        assert np.all(p >= 0.0) and np.all(p <= 1.0) and abs(p.sum() - 1.0) < 1e-9


def test_a_pruned_cell_gets_bins_again_when_a_pallet_starts_standing_there_at_night() -> None:
    """Day 1 the robot passes the cell only 06-20 h and it flickers 50/50 in every hour: its
    bins look alike and are pruned at the first midnight. Days 2-4 a pallet stands there
    22-06 h: the cell gets bins again and reads occupied by night, half by day."""
    rng = np.random.default_rng(3)
    first, rest = [], []
    for day in range(4):
        for k in range(1440):
            t = T0 + day * 86400.0 + k * 60.0
            h = (t - T0) % 86400.0 / 3600.0
            if day == 0 and not 6 <= h < 20:
                continue
            night = h >= 22 or h < 6
            occ = (night and day >= 1) or rng.random() < 0.5
            (first if day == 0 else rest).append(Scan(
                time=t, pose=(0.0, 0.0, 0.0), angles=[0.0], ranges=[2.0 if occ else float("inf")],
                range_max=5.0))
    m = IMacMap(MapConfig(time_bins=24, resolution=0.1))
    m.integrate_many(first)
    r, c = m.row_col(2.05, 0.05)
    m.integrate_many(rest[:1])  # past the first midnight: the period ended
    tb = m.time_bins
    assert tb is not None and tb.slot[r, c] == -2  # pruned: its bins looked alike
    m.integrate_many(rest[1:])
    assert m.time_bins.slot[r, c] >= 0
    at = [float(m.layer("stationary_occupied", time=T0 + h * 3600.0 + 1800.0)[r, c])
          for h in range(24)]
    assert min(at[22:] + at[:6]) > 0.9
    assert all(0.35 < v < 0.65 for v in at[7:21])


def test_a_cell_seen_past_n_limit_before_its_first_event_keeps_all_its_observations() -> None:
    """Hours 0-2 the cell is only ever occupied (180 observations, past ``n_limit`` = 100),
    hour 3 it flickers: its bins hold every observation (60 in each of hours 0-2: below each
    bin's own limit), not the whole-day pair's capped 100."""
    rng = np.random.default_rng(0)
    scans = [Scan(time=T0 + 60.0 * k, pose=(0.0, 0.0, 0.0), angles=[0.0],
                  ranges=[2.0 if (k < 180 or rng.random() < 0.5) else float("inf")],
                  range_max=5.0) for k in range(240)]
    m = IMacMap(MapConfig(time_bins=24, resolution=0.1, n_limit=100.0))
    m.integrate_many(scans)
    r, c = m.row_col(2.05, 0.05)
    m.integrate_many([Scan(time=T0 + 4 * 3600.0 + 1.0, pose=(0.0, 0.0, 0.0), angles=[0.0],
                           ranges=[2.0], range_max=5.0)])  # closes hour 3's interval
    tb = m.time_bins
    s = int(tb.slot[r, c])
    assert s >= 0
    cnt = tb.counts[s].astype(np.float64) - 1.0
    np.testing.assert_allclose(cnt[:3, 3], 60.0, atol=1.5)
    assert abs(cnt[:, [1, 3]].sum() - 239.0) <= 2.5


def _toggle_scans(hour: float, n: int, day: int = 0) -> list[Scan]:
    """``n`` scans a minute apart from ``hour`` of day ``day``: one beam whose range toggles
    between 0.35 and 0.7 (the cell at 0.35 m sees events)."""
    t0 = T0 + day * 86400.0 + hour * 3600.0
    return [Scan(time=t0 + 60.0 * k, pose=(0.05, 0.05, 0.0), angles=[0.0],
                 ranges=[[0.35, 0.7][k % 2]]) for k in range(n)]


def test_a_short_log_in_one_bin_gives_no_cell_bins() -> None:
    """A 2-minute log (one bin) of cells that see events: no cell gets per-bin counters
    (their one bin is their whole day), so the map costs little more than without bins and
    every time answers with the whole-day chain, which is the bin's own. Before, each cell
    with an event got all 24 bins' counters (5.8x the bytes per cell on a real log)."""
    rng = np.random.default_rng(0)
    ang = np.linspace(-1.0, 1.0, 41)
    scans = [Scan(time=T0 + 14 * 3600.0 + 0.5 * k, pose=(0.0, 0.0, 0.0), angles=ang,
                  ranges=np.where(rng.random(41) < 0.5, 1.0, 2.0)) for k in range(240)]
    plain = IMacMap(MapConfig(resolution=0.1))
    plain.integrate_many(scans)
    m = IMacMap(MapConfig(resolution=0.1, time_bins=24))
    m.integrate_many(scans)
    bins = m.time_bins
    assert bins is not None and bins.n_slots == 0
    cells = m.shape[0] * m.shape[1]
    assert m.nbytes() / cells <= 1.5 * plain.nbytes() / cells
    assert m.summary()["bytes_per_cell"] == m.nbytes() / cells
    for h in (14, 3):
        np.testing.assert_array_equal(m.layer("stationary_occupied", time=T0 + h * 3600.0),
                                      m.layer("stationary_occupied"))


@pytest.mark.parametrize("second", ["free", "events", "same_bin_next_day"])
def test_a_cell_gets_bins_when_a_second_bin_observes_it(second: str) -> None:
    """Events in hour 3 only: no bins (hour 3's counters are the whole day's). A second bin
    observing it (seen free only in hour 5, or seeing events there) gives it bins, hour 3's
    exactly what counting its observations gives, events included; the same bin on the next
    day gives none."""
    scans = _toggle_scans(3, 9)
    tail = {"free": [Scan(time=T0 + 5 * 3600.0 + 60.0 * k, pose=(0.05, 0.05, 0.0),
                          angles=[0.0], ranges=[0.7]) for k in range(6)],
            "events": _toggle_scans(5, 7),
            "same_bin_next_day": _toggle_scans(3, 7, day=1)}[second]
    cfg = MapConfig(resolution=0.1, recency=False, time_bins=24)
    m = IMacMap(cfg)
    m.integrate_many(scans)
    r, c = m.row_col(0.35, 0.05)
    assert m.time_bins is not None and m.time_bins.slot[r, c] == -1
    m.integrate_many(tail)
    ref = _per_bin_reference(cfg, scans + tail)
    bins = m.time_bins
    assert bins is not None
    s = int(bins.slot[r, c])
    if second == "same_bin_next_day":
        assert s == -1
        want = ref[(c + m.origin_cell[0], r + m.origin_cell[1])][3]
        st_ = m.state
        got = [st_.alpha_entry[r, c], st_.beta_entry[r, c], st_.alpha_exit[r, c],
               st_.beta_exit[r, c]]
        np.testing.assert_array_equal(np.array(got, np.float64), want)
        return
    assert s >= 0
    np.testing.assert_array_equal(bins.counts[s].astype(np.float64),
                                  ref[(c + m.origin_cell[0], r + m.origin_cell[1])])


def test_a_loaded_map_continues_with_the_bins_that_saw_its_cells(tmp_path: Path) -> None:
    """A map saved while a cell's events were seen in hour 3 only (no bins yet), loaded and
    integrated on with hour 5: the file keeps which bins saw the cell (``time_seen``), so its
    bins are those of an uninterrupted build (before, the loaded map forgot it and never gave
    the cell bins: hour 3's observations were in no bin)."""
    cfg = MapConfig(resolution=0.1, recency=False, time_bins=24)
    first, then = _toggle_scans(3, 9), _toggle_scans(5, 7)
    whole = IMacMap(cfg)
    whole.integrate_many(first + then)
    part = IMacMap(cfg)
    part.integrate_many(first)
    part.save(tmp_path / "m.npz")
    m = IMacMap.load(tmp_path / "m.npz")
    m.integrate_many(then)
    r, c = m.row_col(0.35, 0.05)
    a, b = whole.time_bins, m.time_bins
    assert a is not None and b is not None and a.slot[r, c] >= 0
    np.testing.assert_array_equal(b.slot, a.slot)
    np.testing.assert_array_equal(b.counts, a.counts)
    np.testing.assert_array_equal(b.seen, a.seen)


@pytest.mark.parametrize("recency", [False, True])
def test_a_first_event_at_a_bins_last_observation_stays_in_that_bin(recency: bool) -> None:
    """Seen free 10 times in hour 14, occupied at 14:50 (its first event, its last observation
    of the hour), occupied all of hour 15: hour 14's bin holds the free pair and the entry,
    hour 15's the occupied pair (before, both pairs updated was the test of an event, which
    that cell passed only in hour 15: its history was rebuilt as all occupied, and the two
    bins swapped: 0.92 occupied at 14:30, 0.15 at 15:30; found by the reviewer)."""
    def beam(t: float, r: float) -> Scan:
        return Scan(time=t, pose=(0.05, 0.05, 0.0), angles=[0.0], ranges=[r])

    scans = [beam(T0 + 14 * 3600.0 + 60.0 * k, 0.7) for k in range(10)]
    scans.append(beam(T0 + 14 * 3600.0 + 3000.0, 0.35))
    scans += [beam(T0 + 15 * 3600.0 + 60.0 * k, 0.35) for k in range(10)]
    cfg = MapConfig(resolution=0.1, recency=recency, time_bins=24, time_split_p=1.0)
    m = IMacMap(cfg)
    m.integrate_many(scans)
    ref = _per_bin_reference(cfg, scans)
    r, c = m.row_col(0.35, 0.05)
    bins = m.time_bins
    assert bins is not None and bins.slot[r, c] >= 0
    want = ref[(c + m.origin_cell[0], r + m.origin_cell[1])]
    np.testing.assert_allclose(bins.counts[bins.slot[r, c]].astype(np.float64), want,
                               rtol=1e-6)
    assert m.layer("stationary_occupied", time=T0 + 14.5 * 3600.0)[r, c] < 0.2
    assert m.layer("stationary_occupied", time=T0 + 15.5 * 3600.0)[r, c] > 0.9
    if not recency:
        assert _check_against_reference(m, ref) >= 1


def test_a_map_with_bins_of_format_version_2_still_loads(tmp_path: Path) -> None:
    """Version 3 changed what the bins mean (a cell one bin only saw has none), so a reader of
    version 2 refuses the files it writes as newer; version-2 files (no ``time_seen``) load,
    with the same bins and no bin marked."""
    from imac.mapfile import FORMAT_VERSION, write_npz

    assert FORMAT_VERSION == 3
    m, _ = _scene_map()
    m.save(tmp_path / "m.npz")
    with np.load(tmp_path / "m.npz") as z:
        data = {k: z[k] for k in z.files if k != "time_seen"}
    assert int(data["format_version"]) == 3
    data["format_version"] = np.int64(2)
    with open(tmp_path / "v2.npz", "wb") as fh:
        write_npz(fh, data)
    old = IMacMap.load(tmp_path / "v2.npz")
    a, b = m.time_bins, old.time_bins
    assert a is not None and b is not None
    np.testing.assert_array_equal(b.slot, a.slot)
    np.testing.assert_array_equal(b.counts, a.counts)
    assert not b.seen.any()
    t = T0 + 2.5 * 3600.0
    np.testing.assert_array_equal(old.layer("stationary_occupied", time=t),
                                  m.layer("stationary_occupied", time=t))


def test_a_first_event_as_the_very_last_observation_gives_bins() -> None:
    """Seen free in hours 14 and 15, occupied once at 15:50 and never again: its first event
    is its last observation (one pair updated), two bins saw it, so it has bins, equal to
    counting (before, it never got bins: both pairs updated was the test)."""
    scans = [Scan(time=T0 + h * 3600.0 + 60.0 * k, pose=(0.05, 0.05, 0.0), angles=[0.0],
                  ranges=[0.7]) for h in (14, 15) for k in range(5)]
    scans.append(Scan(time=T0 + 15 * 3600.0 + 3000.0, pose=(0.05, 0.05, 0.0), angles=[0.0],
                      ranges=[0.35]))
    scans.append(Scan(time=T0 + 16 * 3600.0, pose=(0.05, 0.05, 0.0), angles=[0.0],
                      ranges=[0.2]))  # closes hour 15; the cell at 0.35 m is not observed
    cfg = MapConfig(resolution=0.1, recency=False, time_bins=24)
    m = IMacMap(cfg)
    m.integrate_many(scans)
    r, c = m.row_col(0.35, 0.05)
    bins = m.time_bins
    assert bins is not None and bins.slot[r, c] >= 0
    ref = _per_bin_reference(cfg, scans)
    np.testing.assert_array_equal(bins.counts[bins.slot[r, c]].astype(np.float64),
                                  ref[(c + m.origin_cell[0], r + m.origin_cell[1])])


@pytest.mark.parametrize("extra", [[], ["--engine", "dask", "--workers", "1"]])
def test_cli_time_bins_into_a_zarr_store_is_a_clean_error(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], extra: list[str]) -> None:
    """A Zarr store holds no time bins: ``--time-bins`` with ``-o X.zarr`` (local or dask) is a
    usage error naming the .npz to write (before: "internal error: ValueError", reviewer)."""
    from imac.cli import main

    log = tmp_path / "a.log"
    log.write_text("FLASER 1 0.5 0 0 0 0 0 0 0 1.0 host 0.0\n")
    capsys.readouterr()
    assert main(["build", str(log), "-o", str(tmp_path / "m.zarr"), "--time-bins", "24",
                 "-q", *extra]) == 2
    err = capsys.readouterr().err
    assert "--time-bins needs a .npz map" in err and "internal error" not in err
    assert not (tmp_path / "m.zarr").exists()


def test_alike_hours_of_a_cell_one_bin_saw_for_days_are_answered_by_the_whole_day() -> None:
    """20 % occupied at 14 h for three days, then the same at 15 h on day 4, under the default
    forgetting: when the cell gets bins, hour 14's are the counts of its history (before, the
    forgotten whole-day counters: occupied fraction 0.12 against 0.20, and the G-test split
    the alike hours; reviewer)."""
    rng = np.random.default_rng(1)
    scans = [Scan(time=T0 + d * 86400.0 + h * 3600.0 + 2.0 * k, pose=(0.05, 0.05, 0.0),
                  angles=[0.0], ranges=[0.35 if rng.random() < 0.2 else 0.7])
             for d, h in ((0, 14), (1, 14), (2, 14), (3, 15)) for k in range(1800)]
    cfg = MapConfig.robust(resolution=0.1, time_bins=24)
    assert cfg.forgetting == "every_update" and cfg.eta < 1.0
    m = IMacMap(cfg)
    m.integrate_many(scans)
    r, c = m.row_col(0.35, 0.05)
    bins = m.time_bins
    assert bins is not None and bins.slot[r, c] >= 0
    cnt = bins.counts[bins.slot[r, c]].astype(np.float64) - 1.0
    n14 = cnt[14, 1] + cnt[14, 3]
    assert abs(n14 - (3 * 1800 - 1)) <= 5  # every update of hour 14, not the forgotten ones
    assert abs(cnt[14, 3] / n14 - cnt[15, 3] / (cnt[15, 1] + cnt[15, 3])) < 0.02
    assert not bins.split_cells(cfg.time_split_p)[bins.slot[r, c]]
    for h in (14, 15):
        assert m.layer("time_fallback", time=T0 + h * 3600.0 + 1800.0)[r, c]
