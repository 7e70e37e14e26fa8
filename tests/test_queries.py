"""Closed forms of the chain against matrix powers, an independent Markov-chain package, and
the paper's worked example; hypothesis invariants."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from imac import queries as q

rate = st.floats(min_value=1e-6, max_value=1.0, allow_nan=False)


def test_paper_worked_example() -> None:
    # P = [[0.999, 0.001], [0.0001, 0.9999]] (paper III-A)
    le, lx = 0.001, 0.0001
    np.testing.assert_allclose(q.transition_matrix(le, lx), [[0.999, 0.001], [0.0001, 0.9999]])
    pi = q.stationary_distribution(le, lx)
    np.testing.assert_allclose(pi, [1 / 11, 10 / 11])
    assert round(pi[0], 2) == 0.09 and round(pi[1], 2) == 0.91
    assert q.static_occupancy(le, lx) == pytest.approx(0.50045)
    u_o = np.array([0.5, 0.5]) @ q.transition_matrix(le, lx)
    np.testing.assert_allclose(u_o, [0.49955, 0.50045])


@given(rate, rate, st.integers(min_value=0, max_value=60),
       st.floats(min_value=0.0, max_value=1.0))
@settings(max_examples=200, deadline=None)
def test_prediction_equals_matrix_power(le: float, lx: float, n: int, u0: float) -> None:
    p = q.transition_matrix(le, lx)
    u = np.array([u0, 1.0 - u0])
    want = u @ np.linalg.matrix_power(p, n)
    got = q.predict(u, le, lx, n)
    np.testing.assert_allclose(got, want, atol=1e-9)
    assert got.sum() == pytest.approx(1.0, abs=1e-15)
    assert np.all(got >= -1e-12) and np.all(got <= 1 + 1e-12)


@given(rate, rate, st.integers(min_value=0, max_value=40))
@settings(max_examples=100, deadline=None)
def test_eq12_eq13_against_matrix_power(le: float, lx: float, k: int) -> None:
    p = np.linalg.matrix_power(q.transition_matrix(le, lx), k)
    uk = np.array([1.0, 0.0]) @ p
    pi = q.stationary_distribution(le, lx)
    # Eq. 13: |u_k(0) - pi_0| = (le / s) |r|^k
    assert abs(uk[0] - pi[0]) == pytest.approx(float(q.distance_to_stationary(le, lx, k)),
                                               abs=1e-9)


@given(rate, rate)
@settings(max_examples=100, deadline=None)
def test_stationary_is_fixed_point(le: float, lx: float) -> None:
    pi = q.stationary_distribution(le, lx)
    np.testing.assert_allclose(pi @ q.transition_matrix(le, lx), pi, atol=1e-12)
    assert pi.sum() == pytest.approx(1.0)


def test_against_quantecon() -> None:
    qe = pytest.importorskip("quantecon")
    rng = np.random.default_rng(0)
    for le, lx in rng.uniform(0.001, 0.999, (50, 2)):
        p = q.transition_matrix(le, lx)
        mc = qe.MarkovChain(p)
        np.testing.assert_allclose(mc.stationary_distributions[0],
                                   q.stationary_distribution(le, lx), atol=1e-12)
    # a slow chain: the package's simulated occupancy fraction agrees with pi
    le, lx = 0.02, 0.1
    mc = qe.MarkovChain(q.transition_matrix(le, lx))
    path = mc.simulate(ts_length=400_000, init=0, random_state=1)
    assert path.mean() == pytest.approx(q.stationary_distribution(le, lx)[1], abs=0.01)


@given(rate, rate, st.floats(min_value=1e-6, max_value=0.5))
@settings(max_examples=200, deadline=None)
def test_steps_to_converge(le: float, lx: float, eps: float) -> None:
    k = float(q.steps_to_converge(le, lx, eps))
    d = lambda n: float(q.distance_to_stationary(le, lx, n))  # noqa: E731
    if math.isinf(k):
        assert abs(1 - le - lx) >= 1.0
        return
    assert d(k) <= eps * (1 + 1e-9)
    if k >= 1:
        assert d(k - 1) > eps * (1 - 1e-9)


def test_steps_to_converge_edge_cases() -> None:
    assert q.steps_to_converge(0.5, 0.5, 0.01) == 1.0  # r = 0
    assert q.steps_to_converge(0.3, 0.7, 0.01) == 1.0
    assert math.isinf(q.steps_to_converge(1.0, 1.0, 0.01))  # periodic, |r| = 1
    assert q.steps_to_converge(0.001, 0.9, 0.01) == 0.0  # already within eps


def test_activity_limits() -> None:
    # a converged chain gives 0.5; a chain keeping its state over n steps gives ~1
    assert q.activity(0.5, 0.5, 1) == pytest.approx(0.5)
    assert q.activity(0.2, 0.3, 500) == pytest.approx(0.5)
    assert q.activity(1e-5, 1e-5, 8) > 0.99
    # periodic chain: even n returns to the start (1), odd n alternates (0)
    assert q.activity(1.0, 1.0, 8) == pytest.approx(1.0)
    assert q.activity(1.0, 1.0, 7) == pytest.approx(0.0)
    # the 0/0 limit: r^n = 0 with an absorbing state (le + lx = 1, lx = 0) is defined as 0.5
    assert q.activity(1.0, 0.0, 3) == 0.5
    assert q.activity(0.0, 1.0, 3) == 0.5
    # huge horizons (the authors' 2^N) do not overflow or give NaN for negative r
    a = q.activity(np.array([0.9, 0.6, 1e-9]), np.array([0.9, 0.7, 1e-9]), 2.0**32)
    assert np.all(np.isfinite(a))


@given(rate, rate, st.integers(min_value=1, max_value=30))
@settings(max_examples=200, deadline=None)
def test_activity_matches_definition(le: float, lx: float, n: int) -> None:
    pn = np.linalg.matrix_power(q.transition_matrix(le, lx), n)
    p1, p2 = pn[0, 0], pn[1, 1]
    den = p1 * p2 + (1 - p1) * (1 - p2)
    want = p1 * p2 / den
    assert float(q.activity(le, lx, n)) == pytest.approx(want, abs=1e-7)
    assert 0.0 <= float(q.activity(le, lx, n)) <= 1.0


def test_current_occupancy() -> None:
    last = np.array([1, 0, -1])
    le = np.array([0.1, 0.1, 0.1])
    lx = np.array([0.2, 0.2, 0.2])
    got = q.current_occupancy(last, le, lx, 0.8)
    want_occ = (np.array([0.2, 0.8]) @ q.transition_matrix(0.1, 0.2))[1]
    want_free = (np.array([0.8, 0.2]) @ q.transition_matrix(0.1, 0.2))[1]
    assert got[0] == pytest.approx(want_occ)
    assert got[1] == pytest.approx(want_free)
    assert math.isnan(got[2])


@given(rate, rate)
def test_static_occupancy_formula(le: float, lx: float) -> None:
    u = np.array([0.5, 0.5]) @ q.transition_matrix(le, lx)
    assert float(q.static_occupancy(le, lx)) == pytest.approx(u[1])


@settings(max_examples=200, deadline=None)
@given(st.floats(1e-6, 1.0), st.floats(1e-6, 1.0), st.floats(0.5, 1.0), st.floats(1e-4, 1.0))
def test_flicker_occupied_is_its_two_tests(le: float, lx: float, occ: float, ex: float) -> None:
    """The flicker rule against its definition through the stationary distribution (Eq. 10),
    not the closed form: occupied most of the time and leaving the occupied state fast."""
    p = q.stationary_distribution(np.array(le), np.array(lx))[..., 1]
    want = bool(p >= occ - 1e-12) and lx >= ex
    got = bool(q.flicker_occupied(le, lx, occ, ex))
    if abs(float(p) - occ) > 1e-9:  # away from the boundary, exact
        assert got == want


def test_flicker_rule_keeps_wall_faces_and_drops_slow_objects() -> None:
    """Rates measured on FR079's wall faces (le 0.21, lx 0.09: out of Eq. 11's static map)
    pass; a pallet slot (1e-4, 3e-5), a door shut most of the time (1/20, 1/280), a coin-flip
    cell (0.5, 0.5) and a passer-by (1/27, 1/3) do not."""
    le = np.array([0.21, 1e-4, 1 / 20, 0.5, 1 / 27])
    lx = np.array([0.09, 3e-5, 1 / 280, 0.5, 1 / 3])
    assert (q.static_occupancy(le, lx)[0] < 0.6)
    assert q.flicker_occupied(le, lx, 0.6, 0.01).tolist() == [True, False, False, False, False]
    # monotone in both thresholds
    assert not q.flicker_occupied(le, lx, 0.75, 0.01)[0]
    assert not q.flicker_occupied(le, lx, 0.6, 0.1)[0]
