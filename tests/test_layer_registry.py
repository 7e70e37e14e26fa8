"""The layer registry (imac.layers) and layers whose thresholds a test must pin down."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from imac import LAYER_NAMES, IMacMap, MapConfig, Scan
from imac.errors import UnknownLayerError
from imac.export import layer_kind, read_npy_layer, read_ros_map
from imac.export.formats import export_layers
from imac.layers import LAYERS, layer_spec

ROOT = Path(__file__).resolve().parents[1]


def beam_scans(ranges: list[float], res: float = 0.05) -> list[Scan]:
    """One beam along +x from the centre of cell (0, 0), one scan per range."""
    return [Scan(time=float(k), pose=(res / 2, res / 2, 0.0), angles=[0.0], ranges=[r])
            for k, r in enumerate(ranges)]


def test_revealed_free_counts_exactly_min_observations() -> None:
    """A state is revealed when seen ``min_observations`` times in it (not one more): the
    first observation of a cell only sets its state, each later free one counts."""
    gate = 5
    cfg = MapConfig(resolution=0.05, min_observations=gate, recency=False)
    for n_scans, want in ((gate, False), (gate + 1, True)):
        m = IMacMap(cfg)
        m.integrate_many(beam_scans([1.0] * n_scans))
        r, c = m.row_col(0.5, 0.025)  # a cell the beam passes, seen free in every scan
        assert m.layer("observations")[r, c] == n_scans
        assert bool(m.layer("revealed_free")[r, c]) is want, n_scans
        assert not m.layer("revealed_occupied")[r, c]
        re, ce = m.row_col(1.01, 0.025)  # the endpoint: occupied in every scan
        assert bool(m.layer("revealed_occupied")[re, ce]) is want, n_scans


def test_baseline_map_uses_map_savers_thresholds() -> None:
    """The baseline map thresholds P(occupied) of the log-odds grid as ROS map_saver does
    (occupied >= 0.65, free <= 0.196, unknown between; ../shared/CONVENTIONS.md)."""
    cfg = MapConfig(resolution=0.05)
    m = IMacMap(cfg)
    # scan 0 hits at 1 m; scans 1..5 pass through that cell and hit at 2 m
    m.integrate_many(beam_scans([1.0, 2.0, 2.0, 2.0, 2.0, 2.0]))
    base = m.layer("baseline_map")

    def expect(hits: int, misses: int) -> int:
        lo = min(max(hits * 0.85 - misses * 0.4, -2.0), 3.5)
        p = 1.0 / (1.0 + math.exp(-lo))
        return 100 if p >= 0.65 else 0 if p <= 0.196 else -1

    cases = {(1.01, 1, 5): "hit then 5 misses: p = 0.24",
             (2.01, 5, 0): "5 hits: p = 0.99",
             (0.5, 0, 6): "6 misses, clamped: p = 0.12"}
    for (x, hits, misses), why in cases.items():
        r, c = m.row_col(x, 0.025)
        assert base[r, c] == expect(hits, misses), why
    m2 = IMacMap(cfg)
    m2.integrate_many(beam_scans([1.0, 2.0]))
    r, c = m2.row_col(1.01, 0.025)  # hit then miss: p = 0.61, between the thresholds
    assert m2.layer("baseline_map")[r, c] == -1
    r, c = m2.row_col(1.5, 0.025)  # one miss: p = 0.40, between the thresholds
    assert m2.layer("baseline_map")[r, c] == -1
    r, c = m2.row_col(2.01, 0.025)  # one hit: p = 0.70
    assert m2.layer("baseline_map")[r, c] == 100


def test_baseline_map_equals_map_servers_reading_of_its_probabilities(tmp_path: Path) -> None:
    """Exporting log_odds_occupancy as a trinary map_server map and reading it back as nav2
    does gives the baseline map."""
    m = IMacMap(MapConfig(resolution=0.05))
    rng = np.random.default_rng(3)
    m.integrate_many(beam_scans(list(rng.uniform(0.3, 2.0, 40))))
    files = export_layers(m, ["log_odds_occupancy"], "ros", tmp_path / "lo")
    grid, _, _ = read_ros_map(files[0])
    np.testing.assert_array_equal(grid, m.layer("baseline_map"))
    assert set(np.unique(grid).tolist()) == {-1, 0, 100}  # all three outcomes occur


def test_every_registered_layer_has_its_declared_dtype_and_shape() -> None:
    m = IMacMap(MapConfig(resolution=0.1, min_observations=2))
    m.integrate_many(beam_scans([1.0, 2.0, 1.5], res=0.1))
    assert tuple(layer.name for layer in LAYERS) == LAYER_NAMES
    for spec in LAYERS:
        name = spec.name.replace("<N>", "7")
        a = m.layer(name)
        assert a.shape == m.shape, name
        assert a.dtype == np.dtype(spec.dtype), name
        assert layer_kind(name) == spec.kind
        assert layer_spec(name) is spec


@pytest.mark.parametrize("bad", ["activity_", "activity_x", "activity_-1", "activity_1.5",
                                 "activity_<N>", "Static_map", ""])
def test_unknown_layer_names_are_refused(bad: str) -> None:
    m = IMacMap()
    with pytest.raises(UnknownLayerError, match="unknown layer"):
        m.layer(bad)


def test_parametric_layer_takes_its_number() -> None:
    # an evidence gate the 24 scans pass (activity is NaN below it)
    m = IMacMap(MapConfig(resolution=0.1, min_observations=10))
    # a cell that changes state: hit at 1 m, then passed on the way to 2 m, and so on
    m.integrate_many(beam_scans([1.0, 1.0, 1.0, 2.0, 2.0, 2.0] * 4, res=0.1))
    r, c = m.row_col(1.05, 0.05)
    a1, a50 = m.layer("activity_1")[r, c], m.layer("activity_50")[r, c]
    # one scan ahead the state is still informative, 50 ahead the chain has converged (0.5)
    assert 0.5 <= a50 < a1 < 1.0
    assert a50 == pytest.approx(0.5, abs=1e-6)
    # activity_power_of_two: N means 2**N scans
    m.config = m.config.replace(activity_power_of_two=True)
    assert m.layer("activity_3")[r, c] == pytest.approx(
        _activity_plain(m, 8)[r, c], rel=1e-12)


def _activity_plain(m: IMacMap, n: int) -> np.ndarray:
    cfg = m.config
    m.config = cfg.replace(activity_power_of_two=False)
    try:
        return m.layer(f"activity_{n}")
    finally:
        m.config = cfg


def test_exports_read_units_and_modes_from_the_registry(tmp_path: Path) -> None:
    m = IMacMap(MapConfig(resolution=0.1, min_observations=1))
    m.integrate_many(beam_scans([1.0, 2.0, 1.5], res=0.1))
    for name, unit in (("alpha_entry", "count"), ("lambda_exit", "1/scan"),
                       ("occupancy", "probability"), ("activity_3", "probability")):
        export_layers(m, [name], "npy", tmp_path / name)
        _, meta = read_npy_layer(tmp_path / name)
        assert meta["units"] == unit, name
        assert meta["description"] == layer_spec(name).description
    y = export_layers(m, ["dynamics_cost"], "ros", tmp_path / "cost")[0]
    assert "mode: raw" in Path(y).read_text()
    y = export_layers(m, ["static_map"], "ros", tmp_path / "static")[0]
    assert "mode: trinary" in Path(y).read_text()


def test_readme_lists_every_layer() -> None:
    readme = (ROOT / "README.md").read_text()
    for spec in LAYERS:
        stem = spec.name.split("_")[0] + "_" if spec.name.startswith(("alpha", "beta")) \
            else spec.name
        assert f"`{stem}" in readme, spec.name


def test_dynamics_cost_is_the_change_rate_on_a_log_scale() -> None:
    """0..100 over 1e-4..1e-1 expected state changes per scan, ``2 le lx / (le + lx)``; 0
    where a state is unrevealed; -1 below the evidence gate (values set on the counters)."""
    m = IMacMap(MapConfig(resolution=0.1, min_observations=10))
    m.integrate_many(beam_scans([1.0] * 12, res=0.1))
    st = m.state
    cells = [(0, 1), (0, 2), (0, 3), (0, 4), (0, 5)]
    # (alpha_entry, beta_entry, alpha_exit, beta_exit): changes per scan
    counters = [(2.0, 201.0, 2.0, 21.0),     # le 0.00995, lx 0.0952 -> 0.018 -> 75.2
                (11.0, 101.0, 11.0, 101.0),  # 0.109 each -> 0.109 -> 100 (clipped)
                (1.0, 1001.0, 1.0, 1001.0),  # 1e-3 each -> 1e-3 -> 33.3
                (2.0, 101.0, 2.0, 1.5),      # occupied unrevealed (beta_exit - 1 < 1) -> 0
                (1.0, 1e5, 1.0, 1e5)]        # 1e-5 -> below the scale -> 0
    r0, c0 = m.row_col(0.5, 0.05)
    for (dr, dc), (ae, be, ax, bx) in zip(cells, counters, strict=True):
        r, c = r0 + dr, c0 + dc - 3
        st.alpha_entry[r, c], st.beta_entry[r, c] = ae, be
        st.alpha_exit[r, c], st.beta_exit[r, c] = ax, bx
        st.observations[r, c] = 500
    cost = m.layer("dynamics_cost")
    want = []
    for ae, be, ax, bx in counters:
        le, lx = ae / be, ax / bx
        ch = 2 * le * lx / (le + lx)
        revealed = be - 1 >= 10 and bx - 1 >= 1
        want.append(round(min(max((math.log10(ch) + 4) / 3, 0.0), 1.0) * 100) if revealed
                    else 0)
    got = [int(cost[r0 + dr, c0 + dc - 3]) for dr, dc in cells]
    assert got == want == [75, 100, 33, 0, 0]
    st.observations[r0, c0 - 2] = 9  # below the gate
    assert m.layer("dynamics_cost")[r0, c0 - 2] == -1
    assert np.isnan(m.layer("occupancy")[r0, c0 - 2])
    st.observations[r0, c0 - 2] = 10  # at the gate
    assert m.layer("dynamics_cost")[r0, c0 - 2] >= 0
    assert np.isfinite(m.layer("occupancy")[r0, c0 - 2])


def test_ros_export_obeys_each_layers_ros_mode(tmp_path: Path) -> None:
    """A layer with no ROS mode is no occupancy: raw with its values kept, or refused."""
    from imac.errors import ConfigError

    m = IMacMap(MapConfig(resolution=0.1, min_observations=1))
    m.integrate_many(beam_scans([1.0, 2.0, 1.5], res=0.1))
    cls = m.layer("classes")
    assert len(np.unique(cls)) >= 2
    y = export_layers(m, ["classes"], "ros", tmp_path / "classes")[0]
    assert "mode: raw" in Path(y).read_text()
    grid, _, _ = read_ros_map(y)
    assert np.array_equal(grid, cls.astype(np.int8))  # the class codes, not thresholds
    for spec in LAYERS:
        name = spec.name.replace("<N>", "3")
        if spec.ros_mode is not None:
            y = export_layers(m, [name], "ros", tmp_path / name)[0]
            assert f"mode: {spec.ros_mode}" in Path(y).read_text(), name
        elif spec.kind in ("rate", "count"):
            with pytest.raises(ConfigError, match="npy"):
                export_layers(m, [name], "ros", tmp_path / name)
            assert not list(tmp_path.glob(f"{name}.*")), name
        else:
            with pytest.raises(ConfigError, match="raw"):
                export_layers(m, [name], "ros", tmp_path / f"{name}_t", mode="trinary")
            y = export_layers(m, [name], "ros", tmp_path / name)[0]
            assert "mode: raw" in Path(y).read_text(), name
