"""Queries of the two-state chain (SPEC 2, 6): pure, vectorised functions over rate arrays.

``le = lambda_entry`` ~ P(occupied at t+1 | free at t), ``lx = lambda_exit`` ~ P(free at t+1 |
occupied at t); ``s = le + lx``; ``r = 1 - s`` is the chain's second eigenvalue. A distribution
is a row vector ``(P(free), P(occupied))`` along the last axis. One step is one scan.
Everything is float64 and broadcasts like numpy.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

__all__ = [
    "activity",
    "current_occupancy",
    "distance_to_stationary",
    "flicker_occupied",
    "log_odds_to_probability",
    "predict",
    "rates",
    "second_eigenvalue",
    "static_occupancy",
    "stationary_distribution",
    "steps_to_converge",
    "transition_matrix",
]

Array = npt.NDArray[np.float64]


def _f(a: npt.ArrayLike) -> Array:
    return np.asarray(a, dtype=np.float64)


def rates(alpha_entry: npt.ArrayLike, beta_entry: npt.ArrayLike, alpha_exit: npt.ArrayLike,
          beta_exit: npt.ArrayLike) -> tuple[Array, Array]:
    """``(lambda_entry, lambda_exit)``: ``alpha / beta`` of each state (Eq. 4)."""
    return _f(alpha_entry) / _f(beta_entry), _f(alpha_exit) / _f(beta_exit)


def transition_matrix(le: npt.ArrayLike, lx: npt.ArrayLike) -> Array:
    """``P = [[1 - le, le], [lx, 1 - lx]]`` (Eq. 6), shape ``(..., 2, 2)``; row 0 from free."""
    le, lx = np.broadcast_arrays(_f(le), _f(lx))
    p = np.empty((*le.shape, 2, 2))
    p[..., 0, 0] = 1.0 - le
    p[..., 0, 1] = le
    p[..., 1, 0] = lx
    p[..., 1, 1] = 1.0 - lx
    return p


def second_eigenvalue(le: npt.ArrayLike, lx: npt.ArrayLike) -> Array:
    """``r = 1 - le - lx``: the convergence factor of the chain (Eq. 13)."""
    return 1.0 - _f(le) - _f(lx)


def stationary_distribution(le: npt.ArrayLike, lx: npt.ArrayLike) -> Array:
    """``pi = (lx / s, le / s)`` (Eq. 10), shape ``(..., 2)``. Rates must be > 0."""
    le, lx = _f(le), _f(lx)
    s = le + lx
    return np.stack(np.broadcast_arrays(lx / s, le / s), axis=-1)


def _rpow(r: Array, n: npt.ArrayLike) -> Array:
    """``r ** n`` for real ``r`` (possibly negative) and whole ``n >= 0`` (possibly huge)."""
    n = np.asarray(n, dtype=np.float64)
    mag = np.abs(r) ** n
    odd = np.fmod(n, 2.0) == 1.0
    return np.where((r < 0) & odd, -mag, mag)


def predict(u: npt.ArrayLike, le: npt.ArrayLike, lx: npt.ArrayLike, n: npt.ArrayLike) -> Array:
    """The distribution ``u P^n`` after ``n`` steps from start ``u`` (Eq. 7 and 12).

    Closed form ``pi + (u - pi) r^n``. ``u`` has shape ``(..., 2)`` (broadcast against the
    rates), ``n`` is a whole number of steps >= 0. Returns shape ``(..., 2)``.
    """
    u = _f(u)
    pi = stationary_distribution(le, lx)
    rn = _rpow(second_eigenvalue(le, lx), n)[..., None]
    out = pi + (u - pi) * rn
    # the two entries of a distribution sum to 1 exactly
    out[..., 0] = 1.0 - out[..., 1]
    return out


def distance_to_stationary(le: npt.ArrayLike, lx: npt.ArrayLike, k: npt.ArrayLike) -> Array:
    """Distance ``(le / s) |r|^k`` of ``(1, 0) P^k`` from the stationary distribution (Eq. 13)."""
    le, lx = _f(le), _f(lx)
    return (le / (le + lx)) * np.abs(second_eigenvalue(le, lx)) ** _f(k)


def steps_to_converge(le: npt.ArrayLike, lx: npt.ArrayLike, eps: float = 0.01) -> Array:
    """Whole steps ``k`` until ``(1, 0) P^k`` is within ``eps`` of stationary (Eq. 14).

    ``k = ceil(ln(eps * s / le) / ln|r|)``; 0 when the start is already within ``eps``;
    ``r = 0`` converges in one step; ``|r| = 1`` (periodic, or absorbing in both states)
    never converges and gives ``inf``.
    """
    le, lx = _f(le), _f(lx)
    s = le + lx
    r = np.abs(second_eigenvalue(le, lx))  # the same rounding as distance_to_stationary
    d0 = le / s
    with np.errstate(divide="ignore", invalid="ignore"):
        k = np.ceil(np.log(eps / d0) / np.log(r))
    k = np.where(r == 0.0, 1.0, k)
    k = np.where(r >= 1.0, np.inf, k)
    k = np.where(d0 <= eps, 0.0, k)
    return np.maximum(k, 0.0)


def static_occupancy(le: npt.ArrayLike, lx: npt.ArrayLike) -> Array:
    """``P_static(occ) = [(0.5, 0.5) P]_occ = 0.5 (1 + le - lx)`` (Eq. 11)."""
    return 0.5 * (1.0 + _f(le) - _f(lx))


def flicker_occupied(le: npt.ArrayLike, lx: npt.ArrayLike, occupancy: float,
                     exit_rate: float) -> npt.NDArray[np.bool_]:
    """Cells that are occupied most of the time and leave the occupied state fast: the
    stationary occupancy ``le / (le + lx)`` is at or above ``occupancy`` (0..1) and
    ``lx`` at or above ``exit_rate`` (per scan).

    A wall face under pose and range noise: hit in most scans, observed free by a beam that
    grazes it or ends a few centimetres short in others, so its chain flickers on the timescale
    of scans. An object that stands and leaves (a pallet, a parked vehicle, a shut door) leaves
    the occupied state slowly (``lx`` of 1e-4..4e-3 per scan), a coin-flip cell is occupied half
    the time and a passer-by rarely; none of them pass both tests.
    """
    le, lx = _f(le), _f(lx)
    with np.errstate(invalid="ignore", divide="ignore"):
        stationary = le / (le + lx)
    return (stationary >= occupancy) & (lx >= exit_rate)


def current_occupancy(last_state: npt.ArrayLike, le: npt.ArrayLike, lx: npt.ArrayLike,
                      prior: float = 0.8) -> Array:
    """P(occupied) one step after the last observation (paper IV-C, Fig. 6 top).

    The start is ``(1 - prior, prior)`` after an occupied observation and ``(prior, 1 - prior)``
    after a free one; the result is ``[u P]_occ``. NaN where ``last_state`` is unknown (-1).
    """
    last = np.asarray(last_state)
    le, lx = _f(le), _f(lx)
    p_occ = np.where(last == 1, prior, 1.0 - prior)
    out = (1.0 - p_occ) * le + p_occ * (1.0 - lx)
    return np.where(last >= 0, out, np.nan)


def activity(le: npt.ArrayLike, lx: npt.ArrayLike, n: npt.ArrayLike) -> Array:
    """Timescale activity ``A_n`` (paper IV-D, Fig. 8).

    ``p1 = [(1,0) P^n]_free`` and ``p2 = [(0,1) P^n]_occ`` fused by the binary Bayes filter
    ``A = p1 p2 / (p1 p2 + (1-p1)(1-p2))``. Near 1: the cell keeps its state over ``n`` steps;
    0.5: the chain has converged (its state at ``t + n`` says nothing of ``t``); below 0.5: it
    alternates. The 0/0 case (``p1 = 0, p2 = 1`` or the reverse, reached only when ``r^n = 0``
    with one absorbing state) is the converged limit 0.5. The complements are computed in
    factored form (``1 - p1 = pi_occ (1 - r^n)``) to keep precision near 1.
    """
    le, lx = _f(le), _f(lx)
    s = le + lx
    pf = lx / s
    po = le / s
    rn = _rpow(1.0 - s, n)
    p1 = pf + po * rn
    p2 = po + pf * rn
    q1 = po * (1.0 - rn)
    q2 = pf * (1.0 - rn)
    num = p1 * p2
    den = num + q1 * q2
    with np.errstate(divide="ignore", invalid="ignore"):
        a = num / den
    return np.where(den > 0.0, a, 0.5)


def log_odds_to_probability(log_odds: npt.ArrayLike) -> Array:
    """``p = 1 - 1 / (1 + exp(l))`` for log-odds ``l`` in nats."""
    return 1.0 / (1.0 + np.exp(-_f(log_odds)))


def predict_through(u: npt.ArrayLike, rates: npt.ArrayLike, steps: npt.ArrayLike) -> Array:
    """The distribution after stepping through chains in turn: ``u P_1^{n_1} P_2^{n_2} ...``.

    ``rates`` is ``(M, 2)`` ``(lambda_entry, lambda_exit)`` of the chain of each segment (per
    scan), ``steps`` the ``(M,)`` whole numbers of scans spent in each; the time-of-day
    prediction steps the bins' chains this way. Returns shape ``(2,)``.
    """
    out = _f(u).reshape(2).copy()
    r = _f(rates).reshape(-1, 2)
    for (le, lx), n in zip(r, np.asarray(steps).reshape(-1), strict=True):
        out = predict(out, le, lx, int(n))
    return out
