"""imac.localization: the distance transform, the sensor kernel against a plain-Python
reference, the weights, drifting odometry, tracking, kidnapping, odometry jumps, TUM, CLI."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from imac import IMacMap, MapConfig, Scan
from imac.classes import CellClass
from imac.cli import main
from imac.errors import ConfigError, MapFileError
from imac.localization import (
    FILL_CLEARANCE,
    LOW_GATE,
    LocalizationConfig,
    ParticleFilter,
    SensorModel,
    distance_transform,
    localization_weight,
    localize,
    model_inputs,
    pose_errors,
    read_tum,
    relative_motion,
    valid_hits,
    write_tum,
)
from imac.sim import drifting_odometry, simulate, write_carmen
from imac.sim.laser import compose

MAP_SCANS = 1200
START = 1600
LENGTH = 250


@pytest.fixture(scope="module")
def scene():
    """A tiny warehouse: a map of its first scans, drifting odometry for a later stretch."""
    sim = simulate("tiny", seed=3, n_scans=START + LENGTH, laser_rate=10.0,
                   laser_range_noise=0.02)
    m = IMacMap(MapConfig.robust())
    m.integrate_arrays(*sim.packed(0, MAP_SCANS))
    odo = compose(drifting_odometry(sim.true_robot_poses[START:], seed=11), sim.laser.offset)
    return m, sim, odo


def _run(pf, sim, odo, n=LENGTH):
    est = []
    for i in range(n):
        a, r = valid_hits(sim.angles, sim.ranges[START + i], sim.laser.range_min,
                          sim.laser.max_range)
        est.append(pf.step(odo[i], a, r, time=float(sim.times[START + i])))
    return est


# ------------------------------------------------------------------ distance transform
@settings(max_examples=60, deadline=None)
@given(arrays(np.bool_, st.tuples(st.integers(1, 12), st.integers(1, 12))))
def test_distance_transform_equals_brute_force(mask):
    dist, rows, cols = distance_transform(mask)
    ii, jj = np.nonzero(mask)
    for i in range(mask.shape[0]):
        for j in range(mask.shape[1]):
            if ii.size == 0:
                assert math.isinf(dist[i, j]) and rows[i, j] == -1
                continue
            best = np.sqrt(np.min((ii - i) ** 2 + (jj - j) ** 2))
            assert dist[i, j] == pytest.approx(best, abs=1e-9)
            assert mask[rows[i, j], cols[i, j]]
            assert math.hypot(rows[i, j] - i, cols[i, j] - j) == pytest.approx(best, abs=1e-9)


# ------------------------------------------------------------------ sensor kernel
def _reference_loglik(sensor, pose, angles, ranges, with_fit=False):
    """The beam score of the module docstring, computed directly (exp and log per beam),
    and with ``with_fit`` the fit: explained weight over counted weight, where a weight-0
    endpoint on an unknown cell or off the grid counts as one unexplained beam."""
    cfg = sensor.config
    h, w = sensor.dist.shape
    x0, y0 = sensor.origin
    res = sensor.resolution
    total = 0.0
    good = counted = 0.0
    for a, r in zip(angles, ranges):
        ex = pose[0] + r * math.cos(pose[2] + a)
        ey = pose[1] + r * math.sin(pose[2] + a)
        u, v = (ex - x0) / res, (ey - y0) / res
        j, i = math.floor(u), math.floor(v)
        inside = 0 <= i < h and 0 <= j < w
        wt = sensor.weight[i, j] if inside else sensor.w_outside
        if wt <= 0:
            total += sensor.neutral
            counted += 1.0 if (not inside or sensor.unknown[i, j]) else 0.0
            continue
        uc, vc = u - 0.5, v - 0.5
        j0, i0 = math.floor(uc), math.floor(vc)
        if 0 <= j0 < w - 1 and 0 <= i0 < h - 1:
            fa, fb = uc - j0, vc - i0
            dd = sensor.dist
            d = ((1 - fa) * (1 - fb) * dd[i0, j0] + fa * (1 - fb) * dd[i0, j0 + 1]
                 + (1 - fa) * fb * dd[i0 + 1, j0] + fa * fb * dd[i0 + 1, j0 + 1])
        else:
            d = cfg.max_dist
        ll = math.log(cfg.z_hit * math.exp(-0.5 * (d / cfg.sigma_hit) ** 2) + cfg.z_rand)
        total += wt * ll + (1 - wt) * sensor.neutral
        counted += wt
        good += wt if d <= cfg.fit_dist else 0.0
    if with_fit:
        return total, (good / counted if counted > 0 else 0.0)
    return total


def test_kernel_equals_reference():
    rng = np.random.default_rng(5)
    structure = rng.random((40, 50)) < 0.05
    weight = rng.choice([0.0, 0.25, 1.0], size=structure.shape).astype(np.float32)
    unknown = rng.random(structure.shape) < 0.5
    sensor = SensorModel(structure, weight, ~structure, (-1.0, -0.5), 0.05, None,
                         LocalizationConfig(max_dist=0.4), w_outside=0.0, unknown=unknown)
    # unknown only where an endpoint keeps weight 0 (not near structure)
    assert sensor.unknown.any() and not np.any(sensor.unknown & (sensor.weight > 0))
    angles = np.linspace(-2.0, 2.0, 37)
    ranges = rng.uniform(0.05, 2.5, angles.size)
    poses = np.column_stack([rng.uniform(-1, 1.5, 20), rng.uniform(-0.5, 1.5, 20),
                             rng.uniform(-3, 3, 20)])
    ll, fit = sensor.log_likelihoods(poses, angles, ranges)
    assert np.all((fit >= 0) & (fit <= 1))
    for p, got, got_fit in zip(poses, ll, fit):
        want, want_fit = _reference_loglik(sensor, p, angles, ranges, with_fit=True)
        # the kernel tabulates the beam score every 0.5 mm: within a beam's table error
        assert got == pytest.approx(want, abs=0.02 * angles.size)
        assert got_fit == pytest.approx(want_fit, abs=1e-6)


def test_likelihood_peaks_at_the_true_pose(scene):
    m, sim, _ = scene
    sensor = SensorModel.from_map(m, "imac")
    k = START + 10
    a, r = valid_hits(sim.angles, sim.ranges[k], sim.laser.range_min, sim.laser.max_range)
    true = sim.true_poses[k]
    offsets = [(0, 0, 0), (0.1, 0, 0), (0, -0.1, 0), (0, 0, 0.05), (-0.2, 0.2, -0.05)]
    ll, fit = sensor.log_likelihoods(true + np.array(offsets), a, r)
    assert np.argmax(ll) == 0
    assert fit[0] > 0.7 and fit[0] > fit[-1]


# ------------------------------------------------------------------ weights
def test_weight_orders_static_above_what_moves():
    codes = np.array([c.value for c in CellClass], np.uint8)
    w = localization_weight(codes, np.full(codes.size, 1000), 100)
    by = dict(zip((CellClass(c) for c in codes), w))
    assert by[CellClass.STATIC_OCCUPIED] == 1.0
    assert by[CellClass.STATIC_OCCUPIED] > by[CellClass.SEMI_STATIC] > by[CellClass.DYNAMIC]
    assert by[CellClass.UNKNOWN] == 0.0
    few = localization_weight(codes, np.full(codes.size, 10), 100)
    assert np.all(few <= w) and few[CellClass.STATIC_OCCUPIED] < 1.0


def test_imac_sensor_discounts_dynamic_cells(scene):
    m, _, _ = scene
    s_imac = SensorModel.from_map(m, "imac")
    s_base = SensorModel.from_map(m, "baseline")
    dyn = m.layer("classes") == CellClass.DYNAMIC
    far = s_imac.dist > s_imac.config.assoc_dist
    assert np.all(s_imac.weight[dyn & far] == 0.0)
    assert np.all(s_base.weight == 1.0)
    with pytest.raises(ConfigError):
        SensorModel.from_map(m, "nonsense")


# ------------------------------------------------------------------ odometry
def test_drifting_odometry_keeps_increments_close_but_drifts():
    sim = simulate("tiny", seed=1, n_scans=3000)
    g = sim.true_robot_poses
    odo = drifting_odometry(g, seed=2, start=(5.0, -3.0, 1.0))
    assert np.allclose(odo[0], (5.0, -3.0, 1.0))
    moved = 0.0
    for k in range(1, 3000, 97):
        t = relative_motion(g[k - 1], g[k])
        o = relative_motion(odo[k - 1], odo[k])
        d = math.hypot(t[0], t[1])
        moved += d
        assert math.hypot(o[0] - t[0], o[1] - t[1]) <= 0.03 * d + 1e-9 + 0.05 * d
    aligned = odo - odo[0] + g[0]  # same start, no rotation: the drift shows as error
    err = pose_errors(aligned, g)
    assert err["max_m"] > 1.0  # dead reckoning drifts metres off over a few minutes
    exact = drifting_odometry(g, seed=0, scale_error=0.0, rotation_scale_error=0.0,
                              heading_bias=0.0, translation_noise=0.0, rotation_noise=0.0,
                              rotation_noise_per_m=0.0, start=tuple(g[0]))
    assert np.allclose(exact[:, :2], g[:, :2], atol=1e-6)


# ------------------------------------------------------------------ filter
def test_tracks_a_changed_world_with_drifting_odometry(scene):
    m, sim, odo = scene
    cfg = LocalizationConfig(particles=200)
    pf = ParticleFilter(SensorModel.from_map(m, "imac", cfg), tuple(sim.true_poses[START]), cfg)
    est = _run(pf, sim, odo)
    err = pose_errors([e.pose for e in est], sim.true_poses[START:START + LENGTH])
    assert err["rmse_m"] < 0.05 and err["max_m"] < 0.2 and err["heading_rmse_deg"] < 1.0
    assert not any(e.lost for e in est)


def test_kidnapped_start_recovers_or_says_lost(scene):
    m, sim, odo = scene
    cfg = LocalizationConfig(particles=200, global_particles=8000, lost_scans=10)
    wrong = sim.true_poses[START] + np.array([2.0, 0.0, 0.0])
    pf = ParticleFilter(SensorModel.from_map(m, "imac", cfg), tuple(wrong), cfg)
    est = _run(pf, sim, odo)
    truth = sim.true_poses[START:START + LENGTH]
    err = np.hypot(*(np.array([e.pose[:2] for e in est]) - truth[:, :2]).T)
    said_lost = any(e.lost for e in est)
    recovered = bool(np.all(err[-30:] < 0.15))
    assert said_lost or recovered
    # hardly ever confidently wrong: scans more than 0.5 m off are flagged unsure
    off = [e.unsure for e, d in zip(est, err) if d > 0.5]
    assert not off or np.mean(off) >= 0.9


def test_odometry_jump_is_survived(scene):
    m, sim, odo = scene
    jumped = odo.copy()
    jumped[100:, 0] += 25.0  # the log's odometry jumps 25 m between two scans
    jumped[150, :] = np.nan  # and one pose is unreadable
    cfg = LocalizationConfig(particles=200)
    pf = ParticleFilter(SensorModel.from_map(m, "imac", cfg), tuple(sim.true_poses[START]), cfg)
    est = _run(pf, sim, jumped)
    assert est[100].jumped and est[100].unsure and not est[99].jumped
    err = pose_errors([e.pose for e in est[200:]], sim.true_poses[START + 200:START + LENGTH])
    assert err["max_m"] < 0.2


@pytest.mark.parametrize("turn", [2.5, -1.0])
def test_odometry_rotation_jump_is_detected(scene, turn):
    m, sim, odo = scene
    # the odometry frame turns (rigidly, about the pose of scan 100) between two scans: 2.5
    # rad is beyond jump_rotation, 1 rad below it (the simulator's own corners turn up to
    # pi / 2 between two scans), where only the scan can tell
    jumped = odo.copy()
    c, s_ = math.cos(turn), math.sin(turn)
    rel = odo[100:, :2] - odo[100, :2]
    jumped[100:, 0] = odo[100, 0] + c * rel[:, 0] - s_ * rel[:, 1]
    jumped[100:, 1] = odo[100, 1] + s_ * rel[:, 0] + c * rel[:, 1]
    jumped[100:, 2] = odo[100:, 2] + turn
    assert LocalizationConfig().jump_rotation < math.pi  # a wrapped turn can exceed it
    cfg = LocalizationConfig(particles=200)
    pf = ParticleFilter(SensorModel.from_map(m, "imac", cfg), tuple(sim.true_poses[START]), cfg)
    est = _run(pf, sim, jumped, n=200)
    assert est[100].jumped, [i for i, e in enumerate(est) if e.jumped]
    assert not any(e.jumped for e in est[101:]), [i for i, e in enumerate(est) if e.jumped]
    err = pose_errors([e.pose for e in est[150:]], sim.true_poses[START + 150:START + 200])
    assert err["max_m"] < 0.2 and err["heading_rmse_deg"] < 2.0


def test_odometry_gap_is_a_new_reference(scene):
    m, sim, odo = scene
    gap = odo.copy()
    gap[100:105] = np.nan  # five unreadable poses while the robot moves
    cfg = LocalizationConfig(particles=200)
    pf = ParticleFilter(SensorModel.from_map(m, "imac", cfg), tuple(sim.true_poses[START]), cfg)
    est = _run(pf, sim, gap, n=200)
    moved = np.hypot(*(sim.true_poses[START + 105, :2] - sim.true_poses[START + 99, :2]))
    assert moved > 0.2  # the gap spans real motion, which the first pose after it must not add
    assert all(e.jumped for e in est[100:106]) and not any(e.jumped for e in est[106:])
    truth = sim.true_poses[START:START + 200]
    err = np.hypot(*(np.array([e.pose[:2] for e in est]) - truth[:, :2]).T)
    assert err[105:].max() < 0.2, (err[104:112], err[105:].max())
    assert not any(e.ambiguous for e in est[:100])  # tracking from a given pose


def test_jump_rotation_of_pi_or_more_is_refused():
    with pytest.raises(ConfigError, match="jump_rotation"):
        LocalizationConfig(jump_rotation=math.pi)
    LocalizationConfig(jump_rotation=3.1)


def test_unsettled_cloud_keeps_a_light_hypothesis():
    cfg = LocalizationConfig(particles=50, global_particles=1000, hypothesis_min_particles=20)
    pf = ParticleFilter(_flat_sensor(True, cfg), (0.5, 0.5, 0.0), cfg)
    pf.converged = False  # a global start that has not settled yet
    heavy = np.tile([0.5, 0.5, 0.0], (990, 1))
    light = np.tile([1.6, 0.4, 0.0], (10, 1))  # another place, 2 m^2 away
    pf.particles = np.vstack([heavy, light])
    w = np.concatenate([np.full(990, 0.999 / 990), np.full(10, 0.001 / 10)])
    w[0] += 0.5  # skewed: the effective sample size is below half, so this step resamples
    pf.weights = w / w.sum()
    e = pf.step((0.0, 0.0, 0.0), np.array([]), np.array([]))
    assert e.ambiguous and e.n_particles == 1000
    near_light = np.hypot(pf.particles[:, 0] - 1.6, pf.particles[:, 1] - 0.4) < 0.5
    # hypothesis by hypothesis: the light place keeps its floor of particles (plain
    # resampling would leave it about one)
    assert near_light.sum() >= cfg.hypothesis_min_particles
    assert pf.weights[near_light].sum() == pytest.approx(0.001 / (1.5), rel=0.05)


def test_rarely_seen_cells_beside_walls_do_not_thicken_them(scene):
    m, _, _ = scene
    inp = model_inputs(m, "imac")
    obs = m.layer("observations")
    so = np.nan_to_num(m.layer("static_occupancy"))
    st_ = np.nan_to_num(m.layer("stationary_occupied"))
    mostly = (so >= m.config.static_threshold) | (st_ >= 0.5)
    gate = max(float(m.config.min_observations), 1.0)
    gated = (obs >= gate) & mostly
    low = (obs >= min(gate, LOW_GATE)) & (obs < gate) & mostly
    dg, _, _ = distance_transform(gated)
    beside = low & (dg * m.resolution <= FILL_CLEARANCE)
    assert beside.any()  # the map has such cells, so the rule is exercised
    assert not np.any(inp.structure & beside)
    assert np.array_equal(inp.structure, gated | (low & ~beside))


@pytest.mark.parametrize(("seed", "start", "length", "drift_seed"),
                         [(4, 6250, 6370, 77), (6, 6189, 6700, 91)])
def test_a_real_fast_turn_is_not_a_jump(seed: int, start: int, length: int, drift_seed: int):
    """The hospital's robot turns pi in place between two scans (beyond ``jump_rotation``):
    scored by the scan, the turn fits and is kept; dropping it left the heading 180 deg off.
    Seed 6's odometry turns 0.07 rad short: scored at a single point, the turn looked like a
    jump (a reviewer's case); each hypothesis is scored at its best within the odometry's
    error."""
    n = 120
    sim = simulate("hospital", seed=seed, n_scans=length, laser_rate=10.0,
                   laser_range_noise=0.02)
    truth = sim.true_poses[start:start + n]
    turn = np.abs(np.angle(np.exp(1j * np.diff(truth[:, 2]))))
    k = int(np.argmax(turn)) + 1
    assert turn[k - 1] > LocalizationConfig().jump_rotation and 10 < k < n - 40
    m = IMacMap(MapConfig.robust())
    for s in range(0, 4000, 2000):
        m.integrate_arrays(*sim.packed(s, s + 2000))
    odo = compose(drifting_odometry(sim.true_robot_poses[start:start + n], seed=drift_seed),
                  sim.laser.offset)
    cfg = LocalizationConfig(particles=200)
    pf = ParticleFilter(SensorModel.from_map(m, "imac", cfg), tuple(truth[0]), cfg)
    est = []
    for i in range(n):
        a, r = valid_hits(sim.angles, sim.ranges[start + i], sim.laser.range_min,
                          sim.laser.max_range)
        est.append(pf.step(odo[i], a, r))
    assert not any(e.jumped for e in est), [i for i, e in enumerate(est) if e.jumped]
    err = pose_errors([e.pose for e in est[k:]], truth[k:])
    assert err["max_m"] < 0.3 and err["heading_max_deg"] < 5.0, err


def test_global_start_standing_still_settles(scene):
    m, sim, _ = scene
    cfg = LocalizationConfig(particles=200, global_particles=4000, global_candidates=40_000)
    assert cfg.global_settle_scans < 100
    pf = ParticleFilter(SensorModel.from_map(m, "imac", cfg), None, cfg)
    k = START + 10
    a, r = valid_hits(sim.angles, sim.ranges[k], sim.laser.range_min, sim.laser.max_range)
    est = [pf.step((0.0, 0.0, 0.0), a, r) for _ in range(cfg.global_settle_scans + 40)]
    assert est[0].ambiguous  # it cannot know at first
    # it never moves, yet the hypotheses collapse to one place and it settles there
    assert not est[-1].ambiguous and est[-1].n_particles == cfg.particles
    d = math.hypot(est[-1].pose[0] - sim.true_poses[k, 0], est[-1].pose[1] - sim.true_poses[k, 1])
    assert d < 0.15 or est[-1].unsure


def test_no_free_space_tracks_no_worse_than_without_recovery(scene):
    _, sim, odo = scene
    few = IMacMap(MapConfig.robust())
    few.integrate_arrays(*sim.packed(0, 30))  # too few scans for any cell to be known free
    errs = {}
    for recover in (True, False):
        cfg = LocalizationConfig(particles=200, recover=recover, lost_scans=10)
        sensor = SensorModel.from_map(few, "imac", cfg)
        assert not sensor.free.any()
        est = _run(ParticleFilter(sensor, tuple(sim.true_poses[START]), cfg), sim, odo, n=200)
        errs[recover] = pose_errors([e.pose for e in est], sim.true_poses[START:START + 200])
        lost = sum(e.lost for e in est)
    assert lost > 0  # its fit is low on such a map: it says lost (and searching drifted)
    assert errs[True]["rmse_m"] <= 1.1 * errs[False]["rmse_m"] + 0.01, errs


def _flat_sensor(free: bool, cfg: LocalizationConfig | None = None) -> SensorModel:
    structure = np.zeros((40, 40), np.bool_)
    structure[5, 5:35] = True
    inside = ~structure
    inside[20:30, 20:30] = False  # a block a particle may not stand in
    return SensorModel(structure, np.zeros(structure.shape, np.float32),
                       np.full(structure.shape, free) & inside, (0.0, 0.0), 0.05, inside,
                       cfg or LocalizationConfig(particles=2, global_particles=10))


def test_a_particle_off_the_known_free_space_loses_the_penalty():
    cfg = LocalizationConfig(particles=2, global_particles=10)
    pf = ParticleFilter(_flat_sensor(True, cfg), (0.5, 0.5, 0.0), cfg)
    pf.particles = np.array([[0.5, 0.5, 0.0], [1.25, 1.25, 0.0]])  # free, inside the block
    pf.weights = np.full(2, 0.5)
    pf.update(np.array([0.0, 0.5]), np.array([0.3, 0.3]))  # beams of weight 0: neutral
    assert pf.weights[1] == pytest.approx(pf.weights[0] * math.exp(-cfg.off_map_penalty),
                                          rel=1e-6)


def test_no_free_space_searches_locally_or_refuses_a_global_start():
    sensor = _flat_sensor(False)
    with pytest.raises(MapFileError, match="initial pose"):
        ParticleFilter(sensor, None)
    pf = ParticleFilter(sensor, (0.5, 0.5, 0.0))
    pf.reset_global()  # what a filter lost twice does: no free space, so a local search
    assert not pf.converged and pf.particles.shape[0] == sensor.config.global_particles
    e = pf.step((0.0, 0.0, 0.0), np.array([0.0]), np.array([0.3]))
    assert np.all(np.isfinite(e.pose))


def test_few_scans_weigh_seen_cells_and_mark_unknown(scene):
    _, sim, _ = scene
    few = IMacMap(MapConfig.robust())
    few.integrate_arrays(*sim.packed(0, 40))  # every cell far below the evidence gate
    sensor = SensorModel.from_map(few, "imac")
    classes = few.layer("classes")
    assert np.all(classes == CellClass.UNKNOWN)
    # cells seen a few times count (no class can say otherwise), else nothing would
    assert np.mean(sensor.weight[few.layer("observations") >= 3] > 0) > 0.9
    # a hit where the map never saw anything occupied is unexplained (counts against fit)
    never = (few.layer("beta_exit") < 2.0) & (sensor.weight <= 0)
    assert never.any() and np.array_equal(sensor.unknown, never & (sensor.dist > 0.3))


def test_localize_iterator_and_global_start(scene):
    m, sim, odo = scene
    logged = dataclasses.replace(sim, poses=np.vstack([sim.poses[:START], odo]))
    scans = list(logged.scans())[START:START + LENGTH]
    cfg = LocalizationConfig(particles=200, global_particles=6000)
    est = list(localize(m, scans, config=cfg))
    assert len(est) == LENGTH and est[0].n_particles != cfg.particles
    truth = sim.true_poses[START:START + LENGTH]
    err = np.hypot(*(np.array([e.pose[:2] for e in est]) - truth[:, :2]).T)
    # global localisation on a small warehouse: converged and right by the end, or unsure
    assert np.all(err[-50:] < 0.15) or all(e.unsure for e in est[-50:])


# ------------------------------------------------------------------ TUM and CLI
def test_tum_round_trip(tmp_path):
    t = np.array([0.0, 0.1, 0.2])
    p = np.array([[1.0, 2.0, 0.5], [1.1, 2.0, -3.0], [0.0, 0.0, 3.1]])
    path = write_tum(tmp_path / "t.tum", t, p)
    first = path.read_text().splitlines()[0].split()
    assert len(first) == 8 and float(first[3]) == 0.0
    t2, p2 = read_tum(path)
    assert np.allclose(t2, t) and np.allclose(p2[:, :2], p[:, :2])
    assert np.allclose(np.angle(np.exp(1j * (p2[:, 2] - p[:, 2]))), 0.0, atol=1e-6)


def test_cli_localize(scene, tmp_path, capsys):
    m, sim, odo = scene
    map_path = tmp_path / "map.npz"
    m.save(map_path)
    odo_j = odo.copy()
    odo_j[120:, 1] -= 40.0  # a jump: no traceback, counted in the summary
    logged = dataclasses.replace(sim, poses=np.vstack([sim.poses[:START], odo_j]),
                                 robot_poses=np.vstack([sim.robot_poses[:START], odo_j]))
    log = tmp_path / "later.log"
    write_carmen(log, logged, start=START, stop=START + 200)
    out = tmp_path / "traj.tum"
    x, y, th = sim.true_poses[START]
    code = main(["localize", str(map_path), str(log), "-o", str(out), "--particles", "150",
                 f"--initial-pose={x},{y},{th}"])
    err = capsys.readouterr().err
    assert code == 0, err
    assert "200 scans localised" in err and "1 odometry jump" in err and "wall time" in err
    t, p = read_tum(out)
    assert t.size == 200
    e = pose_errors(p, sim.true_poses[START:START + 200])
    assert e["rmse_m"] < 0.1
    assert main(["localize", str(map_path), str(log), "-o", str(out), "--model", "x"]) == 2
    assert main(["localize", str(map_path), str(log), "-o", str(out),
                 "--jump-translation=-1"]) == 2
    capsys.readouterr()
    # a heading change is at most pi: a threshold of pi or more could never detect a jump
    assert main(["localize", str(map_path), str(log), "-o", str(out),
                 "--jump-rotation=3.2"]) == 2
    assert "--jump-rotation" in capsys.readouterr().err
    assert main(["localize", str(map_path), str(log), "-o", str(out),
                 "--scan-topic=/scan"]) == 2
    assert "--scan-topic" in capsys.readouterr().err
    assert main(["localize", str(map_path), str(tmp_path / "none.log"), "-o", str(out)]) == 1
    assert "none.log" in capsys.readouterr().err


def test_localization_weight_layer_of_a_map_without_structure_is_zero():
    empty = IMacMap(MapConfig.robust())
    empty.integrate(Scan(time=0.0, pose=(0.0, 0.0, 0.0), angles=np.array([0.0, 0.5]),
                         ranges=np.array([np.inf, np.inf])))  # free space seen, no hit
    layer = empty.layer("localization_weight")
    assert layer.size > 0 and np.all(layer == 0.0)
    with pytest.raises(MapFileError, match="no occupied structure"):
        SensorModel.from_map(empty, "imac")


def test_localization_weight_layer_is_the_filters_weight(scene, tmp_path):
    m, _, _ = scene
    layer = m.layer("localization_weight")
    sensor = SensorModel.from_map(m, "imac")
    # exactly what the filter weighs an endpoint in each cell by, wall rule included
    assert np.array_equal(layer, sensor.weight.astype(np.float64))
    assert layer.min() >= 0.0 and layer.max() == 1.0
    inp = model_inputs(m, "imac")
    cls_w = localization_weight(m.layer("classes"), m.layer("observations"),
                                m.config.min_observations)
    st = np.nan_to_num(m.layer("stationary_occupied"))
    # structure the classes underweight (a flickering face called semi-static or noise)
    # weighs its stationary occupancy in the layer as in the filter
    raised = inp.structure & (cls_w < st - 0.05)
    assert raised.any()
    assert np.all(layer[raised] >= st[raised] - 1e-6)
    # a dynamic cell far from structure weighs nothing
    dyn = (m.layer("classes") == CellClass.DYNAMIC) & (sensor.dist >= 0.35)
    assert dyn.any() and np.all(layer[dyn] == 0.0)
    map_path = tmp_path / "m.npz"
    m.save(map_path)
    for fmt, out in (("npy", tmp_path / "w"), ("ros", tmp_path / "wr"),
                     ("png", tmp_path / "w.png")):
        assert main(["export", str(map_path), "--layer", "localization_weight", "--format", fmt,
                     "-o", str(out)]) == 0
    assert np.array_equal(np.load(tmp_path / "w.npy"), layer, equal_nan=True)
