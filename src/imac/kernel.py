"""The hot path: numba kernels that integrate scans into the cell state (SPEC 0, 3, 4, 5).

Three steps, all serial and compiled once (``cache=True``):

1. :func:`prepare_beams` applies the beam rules of SPEC 3 (drop / hit / no-hit, cut at the
   limit) and computes every endpoint and the cell bounding box a batch of scans touches, so
   the caller can grow the window before anything is written.
2. :func:`trace_beam` is the one exact grid traversal (Amanatides and Woo, 2-D): it lists the
   flat indices of the cells a segment passes through, sensor cell first, endpoint cell last.
3. :func:`integrate_prepared` traverses every beam of a scan, de-duplicates the scan's
   observations (one per cell, occupied wins) in a scratch byte array, then applies the update
   rule, recency weighting and effective events to each observed cell, writing the update inline
   (a helper taking the count arrays in the inner loop was measured 5-7x slower). The beams
   are walked two at a time in lock step (:func:`_observe_pair`, the same steps as
   :func:`trace_beam` through :func:`_dda_start` / :func:`_dda_step`), de-duplicating as they
   go: two independent dependency chains that the processor overlaps (1.08-1.21x). Which
   cells a scan observes, and how, does not depend on the order the beams are walked in.

The common observation, a free cell seen free again, is *deferred*: instead of touching
``observations``, ``log_odds`` and ``beta_entry`` it only counts itself in ``last_state``
(values ``2 .. 126`` mean "free, with ``value - 1`` free observations pending"), right in the
walk (:func:`_observe_pair_deferring`: the scan's hit endpoints are marked first, so a cell the
walk meets unmarked is free in this scan), so that such cells never enter the list of cells to
update (1.4-1.5x); scratch marks carry the scan (``gen``) and are cleared by rows. The pending
observations are applied, in order and with the very same arithmetic (:func:`_flush_free` where
a closed form is exact, else :func:`_replay_free`) before the cell's next event, when the count
would overflow, and for every cell at the end of each call, so that outside
:func:`integrate_prepared` ``last_state`` is always -1 / 0 / 1 and the counters are exactly
those of the undeferred update (the reference tests check it bit for bit). It halves the arrays
the common update touches: 1.4-1.8x on batches of hundreds of scans (docs/PERFORMANCE.md). At
recency's limit (cells seen ``n_limit`` times, nearly all of them on a long log) a run has no
closed form; such runs are replayed step by step by :func:`_replay_free`, many cells in lock
step so that their chains of dependent operations overlap (1.6x on a map whose cells are at the
limit). A call with fewer than :data:`DEFER_MIN_SCANS` scans (the online case, one scan at a
time) does not defer: its cells would all be flushed at once, for nothing.

Arithmetic is float64; counts are stored in the state's dtype (float32 by default). The
plain-Python mirror in :mod:`imac.reference` follows the same operation order so that the two
agree bit for bit.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

__all__ = [
    "BEAM_DROP",
    "BEAM_HIT",
    "BEAM_NOHIT",
    "integrate_prepared",
    "prepare_beams",
    "trace_beam",
    "traverse_only",
]

BEAM_DROP = 0
BEAM_HIT = 1
BEAM_NOHIT = 2

#: calls with fewer scans update every observation at once (no deferral, see the module doc)
DEFER_MIN_SCANS = 16
#: cells replayed in lock step by :func:`_replay_free`
_REPLAY_GROUP = 16

_JIT = {"cache": True, "nogil": True, "fastmath": False, "error_model": "numpy"}


@nb.njit(**_JIT)
def prepare_beams(poses, offsets, angles, ranges, range_min, limit, resolution, ex, ey, kind):
    """Classify beams and compute endpoints; return the touched cell box and the largest scan.

    Args:
        poses: ``(K, 3)`` sensor poses (m, m, rad).
        offsets: ``(K + 1,)`` int64; beams of scan ``k`` are ``offsets[k]:offsets[k+1]``.
        angles, ranges: ``(B,)`` beam bearings (rad, sensor frame) and ranges (m).
        range_min, limit: ``(K,)`` per-scan minimum range and no-hit limit (m).
        resolution: cell size (m).
        ex, ey, kind: ``(B,)`` outputs: endpoint (m) and BEAM_DROP / BEAM_HIT / BEAM_NOHIT.

    Returns:
        ``(imin, imax, jmin, jmax, max_steps)``: the inclusive lattice box of every sensor cell
        and endpoint cell of kept beams, and the largest per-scan sum of traversal lengths
        (an upper bound of the cells one scan observes). An empty batch gives ``imin > imax``.
    """
    imin = np.int64(2**62)
    jmin = np.int64(2**62)
    imax = -np.int64(2**62)
    jmax = -np.int64(2**62)
    max_steps = np.int64(0)
    for k in range(poses.shape[0]):
        x = poses[k, 0]
        y = poses[k, 1]
        th = poses[k, 2]
        ci = np.int64(math.floor(x / resolution))
        cj = np.int64(math.floor(y / resolution))
        steps = np.int64(0)
        used = False
        for b in range(offsets[k], offsets[k + 1]):
            r = ranges[b]
            if not (r >= range_min[k]) or r < 0.0:
                kind[b] = BEAM_DROP
                ex[b] = x
                ey[b] = y
                continue
            if r >= limit[k]:
                r = limit[k]
                kind[b] = BEAM_NOHIT
            else:
                kind[b] = BEAM_HIT
            a = th + angles[b]
            px = x + r * math.cos(a)
            py = y + r * math.sin(a)
            ex[b] = px
            ey[b] = py
            ei = np.int64(math.floor(px / resolution))
            ej = np.int64(math.floor(py / resolution))
            imin = min(imin, ei)
            imax = max(imax, ei)
            jmin = min(jmin, ej)
            jmax = max(jmax, ej)
            steps += abs(ei - ci) + abs(ej - cj) + 1
            used = True
        if used:
            imin = min(imin, ci)
            imax = max(imax, ci)
            jmin = min(jmin, cj)
            jmax = max(jmax, cj)
        max_steps = max(max_steps, steps)
    return imin, imax, jmin, jmax, max_steps


@nb.njit(inline="always")
def _dda_start(x0, y0, x1, y1, resolution, i0, j0, width):
    """Start of the exact traversal of ``(x0, y0) -> (x1, y1)`` (see :func:`trace_beam`).

    Returns ``(idx, rx, ry, sx, syw, tmx, tmy, tdx, tdy)``: the flat index of the sensor's
    cell, the x and y steps left, the flat increments of an x and a y step, the parameters of
    the next x and y cell boundaries and their increments (lattice units).
    """
    u0 = x0 / resolution
    v0 = y0 / resolution
    u1 = x1 / resolution
    v1 = y1 / resolution
    ci = np.int64(math.floor(u0))
    cj = np.int64(math.floor(v0))
    ei = np.int64(math.floor(u1))
    ej = np.int64(math.floor(v1))
    rx = abs(ei - ci)
    ry = abs(ej - cj)
    dx = u1 - u0
    dy = v1 - v0
    if dx > 0.0:
        sx = 1
        tmx = ((ci + 1) - u0) / dx
        tdx = 1.0 / dx
    elif dx < 0.0:
        sx = -1
        tmx = (ci - u0) / dx
        tdx = -1.0 / dx
    else:
        sx = 0
        tmx = math.inf
        tdx = math.inf
    if dy > 0.0:
        sy = 1
        tmy = ((cj + 1) - v0) / dy
        tdy = 1.0 / dy
    elif dy < 0.0:
        sy = -1
        tmy = (cj - v0) / dy
        tdy = -1.0 / dy
    else:
        sy = 0
        tmy = math.inf
        tdy = math.inf
    idx = (cj - j0) * width + (ci - i0)
    return idx, rx, ry, sx, sy * width, tmx, tmy, tdx, tdy


@nb.njit(inline="always")
def _dda_step(idx, rx, ry, sx, syw, tmx, tmy, tdx, tdy):
    """One step of the traversal: to the x neighbour if its boundary comes first, else to the
    y neighbour (y first on a tie). Returns ``(idx, rx, ry, tmx, tmy)``."""
    if rx > 0 and (ry == 0 or tmx < tmy):
        return idx + sx, rx - 1, ry, tmx + tdx, tmy
    return idx + syw, rx, ry - 1, tmx, tmy + tdy


@nb.njit(**_JIT)
def trace_beam(x0, y0, x1, y1, resolution, i0, j0, width, out, n):
    """Append the flat indices of the cells the segment ``(x0, y0) -> (x1, y1)`` passes through.

    Exact 2-D grid traversal in lattice coordinates ``u = x / resolution``: the sensor's cell
    first, the endpoint's cell last, each step to a 4-neighbour. Where the segment passes
    exactly through a cell corner (a tie of the two crossing parameters) the y step is taken
    first, as in Amanatides and Woo's pseudo-code and OctoMap's ``computeRayKeys``. The number
    of steps is fixed by the two end cells, so the walk always ends in the endpoint's cell
    whatever the rounding. :func:`_observe_pair` and :func:`_touch_pair` walk the very same
    steps (:func:`_dda_start`, :func:`_dda_step`), two beams at a time.

    Args:
        x0, y0, x1, y1: segment ends in metres (the window must hold both end cells).
        resolution: cell size (m); ``i0, j0``: the window's origin cell; ``width``: its columns.
        out: int64 buffer; indices are written from position ``n``.

    Returns:
        The new fill position of ``out``.
    """
    idx, rx, ry, sx, syw, tmx, tmy, tdx, tdy = _dda_start(x0, y0, x1, y1, resolution, i0, j0,
                                                         width)
    out[n] = idx
    n += 1
    for _ in range(rx + ry):
        idx, rx, ry, tmx, tmy = _dda_step(idx, rx, ry, sx, syw, tmx, tmy, tdx, tdy)
        out[n] = idx
        n += 1
    return n


@nb.njit(**_JIT)
def _observe_pair(x0, y0, xa, ya, xb, yb, resolution, i0, j0, width, mark, touched, n, fr, oa,
                  ob):
    """Traverse two beams of a scan in lock step and record their observations in ``mark``.

    The scan's marks are ``fr`` (free) and ``fr + 1`` (occupied); a smaller mark is an earlier
    scan's. Every traversed cell is marked at least free and appended to ``touched`` if it had
    no mark of this scan (branch-free: the candidate is always written, the fill position
    advances only for a new cell); then each endpoint's mark is raised to its beam's
    observation ``oa`` / ``ob`` (``fr + 1`` for a hit, ``fr`` for a no-hit), so occupied wins
    over free. Used by calls that do not defer (see :func:`_observe_pair_deferring`). The two
    walks are independent dependency chains, which the processor overlaps (1.15-1.2x over one
    beam at a time, docs/PERFORMANCE.md). Passing the same beam twice observes it once.

    Returns:
        The new fill position of ``touched``.
    """
    ia, rxa, rya, sxa, sya, tmxa, tmya, tdxa, tdya = _dda_start(x0, y0, xa, ya, resolution, i0,
                                                                 j0, width)
    ib, rxb, ryb, sxb, syb, tmxb, tmyb, tdxb, tdyb = _dda_start(x0, y0, xb, yb, resolution, i0,
                                                                 j0, width)
    na = rxa + rya
    nb_ = rxb + ryb
    v = mark[ia]
    touched[n] = ia
    n += v < fr
    mark[ia] = max(v, fr)
    v = mark[ib]
    touched[n] = ib
    n += v < fr
    mark[ib] = max(v, fr)
    common = min(na, nb_)
    for _ in range(common):
        ia, rxa, rya, tmxa, tmya = _dda_step(ia, rxa, rya, sxa, sya, tmxa, tmya, tdxa, tdya)
        v = mark[ia]
        touched[n] = ia
        n += v < fr
        mark[ia] = max(v, fr)
        ib, rxb, ryb, tmxb, tmyb = _dda_step(ib, rxb, ryb, sxb, syb, tmxb, tmyb, tdxb, tdyb)
        v = mark[ib]
        touched[n] = ib
        n += v < fr
        mark[ib] = max(v, fr)
    for _ in range(common, na):
        ia, rxa, rya, tmxa, tmya = _dda_step(ia, rxa, rya, sxa, sya, tmxa, tmya, tdxa, tdya)
        v = mark[ia]
        touched[n] = ia
        n += v < fr
        mark[ia] = max(v, fr)
    for _ in range(common, nb_):
        ib, rxb, ryb, tmxb, tmyb = _dda_step(ib, rxb, ryb, sxb, syb, tmxb, tmyb, tdxb, tdyb)
        v = mark[ib]
        touched[n] = ib
        n += v < fr
        mark[ib] = max(v, fr)
    mark[ia] = max(mark[ia], oa)
    mark[ib] = max(mark[ib], ob)
    return n


#: :func:`_deferred` as a table over the byte of ``last_state`` (-1 is 255): one load instead
#: of a chain of data-dependent branches, 1.06-1.08x on the integration (fourth session)
_DEFERRED = np.zeros(256, np.int8)
_DEFERRED[0] = 2
_DEFERRED[2:126] = np.arange(3, 127)


@nb.njit(inline="always")
def _deferred(s):
    """``last_state`` after one more deferred free observation of a cell whose ``last_state``
    is ``s`` (free: 0, or 2..125 with pending ones), or 0 where it cannot be deferred (unknown,
    occupied, or a full run of 126 that must be applied first)."""
    return _DEFERRED[np.uint8(s)]


@nb.njit(**_JIT)
def _observe_pair_deferring(x0, y0, xa, ya, xb, yb, resolution, i0, j0, width, mark, touched, n,
                            fr, last_state):
    """The walk of :func:`_observe_pair` for calls that defer, deferring as it walks.

    The scan's hit endpoints are already marked occupied (``fr + 1``) and listed, so a cell
    this walk meets without a mark of this scan is observed free in this scan. If the cell is
    free with fewer than 126 pending observations, the observation is deferred right here
    (``last_state`` counts it) and the cell is not listed; otherwise (unknown, occupied, or
    126 pending) it is listed in ``touched`` for the update. Most cells of a scan never enter
    the list, which is what makes this walk 1.4-1.5x faster than walking, listing and updating
    them afterwards. The blocks are written out for both beams (a helper taking the arrays
    per cell costs more than the work, see the module doc).

    Returns:
        ``(n, d)``: the new fill position of ``touched`` and the observations deferred.
    """
    ia, rxa, rya, sxa, sya, tmxa, tmya, tdxa, tdya = _dda_start(x0, y0, xa, ya, resolution, i0,
                                                                 j0, width)
    ib, rxb, ryb, sxb, syb, tmxb, tmyb, tdxb, tdyb = _dda_start(x0, y0, xb, yb, resolution, i0,
                                                                 j0, width)
    na = rxa + rya
    nb_ = rxb + ryb
    d = 0
    if mark[ia] < fr:
        mark[ia] = fr
        t = _deferred(last_state[ia])
        if t:
            last_state[ia] = t
            d += 1
        else:
            touched[n] = ia
            n += 1
    if mark[ib] < fr:
        mark[ib] = fr
        t = _deferred(last_state[ib])
        if t:
            last_state[ib] = t
            d += 1
        else:
            touched[n] = ib
            n += 1
    common = min(na, nb_)
    for _ in range(common):
        ia, rxa, rya, tmxa, tmya = _dda_step(ia, rxa, rya, sxa, sya, tmxa, tmya, tdxa, tdya)
        if mark[ia] < fr:
            mark[ia] = fr
            t = _deferred(last_state[ia])
            if t:
                last_state[ia] = t
                d += 1
            else:
                touched[n] = ia
                n += 1
        ib, rxb, ryb, tmxb, tmyb = _dda_step(ib, rxb, ryb, sxb, syb, tmxb, tmyb, tdxb, tdyb)
        if mark[ib] < fr:
            mark[ib] = fr
            t = _deferred(last_state[ib])
            if t:
                last_state[ib] = t
                d += 1
            else:
                touched[n] = ib
                n += 1
    for _ in range(common, na):
        ia, rxa, rya, tmxa, tmya = _dda_step(ia, rxa, rya, sxa, sya, tmxa, tmya, tdxa, tdya)
        if mark[ia] < fr:
            mark[ia] = fr
            t = _deferred(last_state[ia])
            if t:
                last_state[ia] = t
                d += 1
            else:
                touched[n] = ia
                n += 1
    for _ in range(common, nb_):
        ib, rxb, ryb, tmxb, tmyb = _dda_step(ib, rxb, ryb, sxb, syb, tmxb, tmyb, tdxb, tdyb)
        if mark[ib] < fr:
            mark[ib] = fr
            t = _deferred(last_state[ib])
            if t:
                last_state[ib] = t
                d += 1
            else:
                touched[n] = ib
                n += 1
    return n, d


@nb.njit(**_JIT)
def _touch_pair(x0, y0, xa, ya, xb, yb, resolution, i0, j0, width, touched_bytes):
    """The ceiling's walk: two beams in lock step as in :func:`_observe_pair`, one byte
    written per traversed cell, nothing else. Returns the cells traversed by the two."""
    ia, rxa, rya, sxa, sya, tmxa, tmya, tdxa, tdya = _dda_start(x0, y0, xa, ya, resolution, i0,
                                                                 j0, width)
    ib, rxb, ryb, sxb, syb, tmxb, tmyb, tdxb, tdyb = _dda_start(x0, y0, xb, yb, resolution, i0,
                                                                 j0, width)
    na = rxa + rya
    nb_ = rxb + ryb
    touched_bytes[ia] = 1
    touched_bytes[ib] = 1
    common = min(na, nb_)
    for _ in range(common):
        ia, rxa, rya, tmxa, tmya = _dda_step(ia, rxa, rya, sxa, sya, tmxa, tmya, tdxa, tdya)
        touched_bytes[ia] = 1
        ib, rxb, ryb, tmxb, tmyb = _dda_step(ib, rxb, ryb, sxb, syb, tmxb, tmyb, tdxb, tdyb)
        touched_bytes[ib] = 1
    for _ in range(common, na):
        ia, rxa, rya, tmxa, tmya = _dda_step(ia, rxa, rya, sxa, sya, tmxa, tmya, tdxa, tdya)
        touched_bytes[ia] = 1
    for _ in range(common, nb_):
        ib, rxb, ryb, tmxb, tmyb = _dda_step(ib, rxb, ryb, sxb, syb, tmxb, tmyb, tdxb, tdyb)
        touched_bytes[ib] = 1
    return na + nb_ + 2


@nb.njit(**_JIT)
def _sum_is_exact(b, p, recency, n_limit, forget_every_update):
    """Whether ``p`` free observations may be applied to ``beta_entry = b`` as one sum ``b + p``.

    True when no step would reach recency's limit or forget the other pair, and ``b`` is an
    integer whose sums stay below 2**24, where float32 (and float64) add integers exactly, so
    one addition equals ``p`` additions of 1.
    """
    return (not forget_every_update and b == math.floor(b) and b + p < 16777216.0
            and (not recency or b + p <= n_limit))


@nb.njit(**_JIT)
def _flush_free(c, p, beta_entry, observations, log_odds, recency, n_limit, forget_every_update,
                lo_miss, lo_min):
    """Apply ``p`` deferred free observations of a cell in the free state, if a closed form
    is exact; return whether it did (otherwise nothing is changed, see :func:`_replay_free`).

    Each of them is the update of SPEC 3 for ``s = o = free`` (``observations + 1``, a log-odds
    miss, ``beta_entry + 1`` with recency's limit and forgetting). The closed forms: the clamped
    log-odds of ``p`` misses (a negative increment), and ``beta_entry + p`` for an integer count
    that stays below the limit and below 2**24 (where float32 sums of integers are exact).
    """
    b = beta_entry[c]
    if not _sum_is_exact(b, p, recency, n_limit, forget_every_update):
        return False
    observations[c] += p
    # p clamped misses of a value in [lo_min, lo_max], lo_miss < 0 (MapConfig enforces it)
    log_odds[c] = max(log_odds[c] + p * lo_miss, lo_min)
    beta_entry[c] = b + p
    return True


@nb.njit(**_JIT)
def _replay_free(cells, counts, m, order, ga, gb, gx, gy, alpha_entry, beta_entry, alpha_exit,
                 beta_exit, observations, log_odds, recency, n_limit, eta, forget_every_update,
                 lo_miss, lo_min):
    """Apply ``counts[i]`` deferred free observations to each of the distinct ``cells[:m]``.

    The steps of SPEC 3 for a free observation of a free cell, one by one, for runs that have
    no exact closed form (:func:`_flush_free`; at recency's limit every step rescales
    ``alpha_entry`` and forgets the exit pair: a chain of dependent float operations). One cell
    at a time, that chain is the cost (about 11 ns a step here); :data:`_REPLAY_GROUP` cells in
    lock step overlap their chains (about 3.5 ns). Cells are ordered by count (a counting sort)
    so that a group's runs are of similar length; ``ga .. gy`` hold a group's four counters in
    the state's dtype, so every step rounds as the one-cell update does.
    """
    hist = np.zeros(128, np.int64)
    for i in range(m):
        hist[counts[i]] += 1
    pos = 0
    for v in range(128):
        h = hist[v]
        hist[v] = pos
        pos += h
    for i in range(m):
        order[hist[counts[i]]] = i
        hist[counts[i]] += 1
    group = ga.size
    for g0 in range(0, m, group):
        k = min(group, m - g0)
        longest = 0
        for q in range(k):
            c = cells[order[g0 + q]]
            p = counts[order[g0 + q]]
            observations[c] += p
            # p clamped misses of a value in [lo_min, lo_max], lo_miss < 0 (as _flush_free)
            log_odds[c] = max(log_odds[c] + p * lo_miss, lo_min)
            ga[q] = alpha_entry[c]
            gb[q] = beta_entry[c]
            gx[q] = alpha_exit[c]
            gy[q] = beta_exit[c]
            longest = max(longest, p)
        for step in range(longest):
            for q in range(k):
                if step < counts[order[g0 + q]]:
                    bn = gb[q] + 1.0
                    forget = recency and forget_every_update
                    if recency and bn > n_limit:
                        an = (ga[q] + 0.0) * n_limit / bn
                        bn = n_limit
                        forget = True
                        ga[q] = an
                    gb[q] = bn
                    if forget:
                        gx[q] = 1.0 + (gx[q] - 1.0) * eta
                        gy[q] = 1.0 + (gy[q] - 1.0) * eta
        for q in range(k):
            c = cells[order[g0 + q]]
            alpha_entry[c] = ga[q]
            beta_entry[c] = gb[q]
            alpha_exit[c] = gx[q]
            beta_exit[c] = gy[q]


@nb.njit(**_JIT)
def integrate_prepared(
    alpha_entry, beta_entry, alpha_exit, beta_exit, last_state, observations, log_odds,
    mark, touched, live,
    i0, j0, width, height, resolution,
    poses, offsets, ex, ey, kind,
    recency, n_limit, eta, forget_every_update,
    effective, sigma, radius,
    lo_hit, lo_miss, lo_min, lo_max,
    effective_exits_only=False,
):
    """Integrate prepared scans into the flat cell-state arrays, in order.

    Args:
        alpha_entry, beta_entry, alpha_exit, beta_exit: flat float32/float64 counters.
        last_state: flat int8, -1 unknown / 0 free / 1 occupied on entry and on return
            (inside the call, 2..126 count deferred free observations; see the module doc).
        observations: flat uint32, observations per cell (recency does not shrink it).
        log_odds: flat int16, the baseline clamped log-odds grid fed the same observations,
            in fixed point (units of 1/1000 nat; see :data:`imac.state.LOG_ODDS_SCALE`).
        mark: flat uint8 scratch, all zero on entry and on return (inside: a scan's marks are
            ``gen`` free and ``gen + 1`` occupied, see the loop).
        touched: int64 scratch of at least the largest per-scan step count plus one.
        live: int64 scratch of at least the largest beam count of a scan.
        i0, j0, width, height, resolution: the window.
        poses, offsets, ex, ey, kind: as produced by :func:`prepare_beams`.
        recency, n_limit, eta, forget_every_update: recency weighting (SPEC 4).
        effective, sigma, radius: effective events (SPEC 5), sigma in m, radius in cells.
        lo_hit, lo_miss, lo_min, lo_max: baseline log-odds increments and clamps (int, fixed
            point like ``log_odds``).

    Returns:
        The number of cell observations applied.
    """
    total = np.int64(0)
    # deferring pays when cells are seen in many scans of the call (not for one scan at a time)
    defer = poses.shape[0] >= DEFER_MIN_SCANS
    cmin = np.int64(2**62)
    cmax = np.int64(-1)
    # cells whose deferred observations are replayed step by step (see _replay_free)
    cap = touched.size if defer else 1
    rc = np.empty(cap, np.int64)
    rp = np.empty(cap, np.int64)
    order = np.empty(cap, np.int64)
    nr = 0
    ga = np.empty(_REPLAY_GROUP, alpha_entry.dtype)
    gb = np.empty(_REPLAY_GROUP, alpha_entry.dtype)
    gx = np.empty(_REPLAY_GROUP, alpha_entry.dtype)
    gy = np.empty(_REPLAY_GROUP, alpha_entry.dtype)
    one_c = np.empty(1, np.int64)  # a single run replayed at once (before an event)
    one_p = np.empty(1, np.int64)
    one_o = np.empty(1, np.int64)
    sigma2 = sigma * sigma
    r2max = radius * radius
    res2 = resolution * resolution
    # Marks are stamped with the scan: free ``gen``, occupied ``gen + 1``, smaller is an earlier
    # scan's. Calls that do not defer clear the scan's cells after it (gen stays 2); calls
    # that defer do not list every cell, so they clear the rows marked since the last clear
    # when gen would overflow and at the end.
    gen = np.int64(2)
    row_lo = np.int64(2**62)
    row_hi = np.int64(-1)
    for k in range(poses.shape[0]):
        sxm = poses[k, 0]
        sym = poses[k, 1]
        n = np.int64(0)
        fr = np.uint8(gen)
        occ = np.uint8(gen + 1)
        # the scan's kept beams, walked two at a time (an odd last one is passed twice); a
        # beam's cells lie between the rows of its two ends
        srow = np.int64(math.floor(sym / resolution)) - j0
        row_lo = min(row_lo, srow)
        row_hi = max(row_hi, srow)
        nl = 0
        for b in range(offsets[k], offsets[k + 1]):
            if kind[b] != BEAM_DROP:
                live[nl] = b
                nl += 1
                erow = np.int64(math.floor(ey[b] / resolution)) - j0
                row_lo = min(row_lo, erow)
                row_hi = max(row_hi, erow)
        if defer:
            # hits first (occupied wins), so that what the walk meets unmarked is free
            for p in range(nl):
                b = live[p]
                if kind[b] == BEAM_HIT:
                    # the endpoint's cell, as _dda_start computes it
                    e = ((np.int64(math.floor(ey[b] / resolution)) - j0) * width
                         + np.int64(math.floor(ex[b] / resolution)) - i0)
                    v = mark[e]
                    touched[n] = e
                    n += v < fr
                    mark[e] = occ
            for p in range(0, nl, 2):
                ba = live[p]
                bb = live[min(p + 1, nl - 1)]
                n, d = _observe_pair_deferring(sxm, sym, ex[ba], ey[ba], ex[bb], ey[bb],
                                               resolution, i0, j0, width, mark, touched, n, fr,
                                               last_state)
                total += d
        else:
            for p in range(0, nl, 2):
                ba = live[p]
                bb = live[min(p + 1, nl - 1)]
                n = _observe_pair(sxm, sym, ex[ba], ey[ba], ex[bb], ey[bb], resolution, i0, j0,
                                  width, mark, touched, n, fr,
                                  occ if kind[ba] == BEAM_HIT else fr,
                                  occ if kind[bb] == BEAM_HIT else fr)
        total += n
        for t in range(n):
            c = touched[t]
            o = mark[c] - gen
            s = last_state[c]
            if defer and o == 0 and s == 126:
                # free seen with 125 pending (the walk deferred every other free-in-free
                # observation): the run is full, apply the 126 now
                last_state[c] = 0
                if not _flush_free(c, 126, beta_entry, observations, log_odds, recency,
                                   n_limit, forget_every_update, lo_miss, lo_min):
                    # no closed form (at recency's limit): replayed after this scan's loop,
                    # with the others (a cell is seen once per scan: the order is kept)
                    rc[nr] = c
                    rp[nr] = 126
                    nr += 1
                continue
            if s >= 2:
                # the pending run goes first (an event, or an observation that was not deferred)
                if not _flush_free(c, s - 1, beta_entry, observations, log_odds, recency,
                                   n_limit, forget_every_update, lo_miss, lo_min):
                    one_c[0] = c
                    one_p[0] = s - 1
                    _replay_free(one_c, one_p, 1, one_o, ga, gb, gx, gy, alpha_entry,
                                 beta_entry, alpha_exit, beta_exit, observations, log_odds,
                                 recency, n_limit, eta, forget_every_update, lo_miss, lo_min)
                s = 0
                last_state[c] = 0
            observations[c] += 1
            if o == 1:
                lo = log_odds[c] + lo_hit
            else:
                lo = log_odds[c] + lo_miss
            log_odds[c] = min(max(lo, lo_min), lo_max)
            if s >= 0:
                w = 1.0
                if effective and o != s and (s == 1 or not effective_exits_only):
                    # nearest cell of this scan observed in the state being left
                    row = c // width
                    col = c - row * width
                    best = r2max + 1
                    for di in range(-radius, radius + 1):
                        rr = row + di
                        if rr < 0 or rr >= height:
                            continue
                        for dj in range(-radius, radius + 1):
                            cc = col + dj
                            d2 = di * di + dj * dj
                            if cc < 0 or cc >= width or d2 == 0 or d2 > r2max:
                                continue
                            if mark[rr * width + cc] == gen + s and d2 < best:
                                best = d2
                    if best <= r2max:
                        w = 1.0 - math.exp(-(best * res2) / sigma2)
                # the common case (no event, below the limit) touches beta only
                if s == 0:
                    bn = beta_entry[c] + 1.0
                    forget = recency and forget_every_update
                    capped = recency and bn > n_limit
                    if o == 1 or capped:
                        an = alpha_entry[c] + w if o == 1 else alpha_entry[c] + 0.0
                        if capped:
                            an = an * n_limit / bn
                            bn = n_limit
                            forget = True
                        alpha_entry[c] = an
                    beta_entry[c] = bn
                    if forget:
                        alpha_exit[c] = 1.0 + (alpha_exit[c] - 1.0) * eta
                        beta_exit[c] = 1.0 + (beta_exit[c] - 1.0) * eta
                else:
                    bn = beta_exit[c] + 1.0
                    forget = recency and forget_every_update
                    capped = recency and bn > n_limit
                    if o == 0 or capped:
                        an = alpha_exit[c] + w if o == 0 else alpha_exit[c] + 0.0
                        if capped:
                            an = an * n_limit / bn
                            bn = n_limit
                            forget = True
                        alpha_exit[c] = an
                    beta_exit[c] = bn
                    if forget:
                        alpha_entry[c] = 1.0 + (alpha_entry[c] - 1.0) * eta
                        beta_entry[c] = 1.0 + (beta_entry[c] - 1.0) * eta
            if s != o:
                last_state[c] = o
        if nr > 0:
            _replay_free(rc, rp, nr, order, ga, gb, gx, gy, alpha_entry, beta_entry, alpha_exit,
                         beta_exit, observations, log_odds, recency, n_limit, eta,
                         forget_every_update, lo_miss, lo_min)
            nr = 0
        if defer:
            gen += 2
            if gen > 254:
                mark[row_lo * width:(row_hi + 1) * width] = 0
                cmin = min(cmin, row_lo * width)  # the final flush covers these rows
                cmax = max(cmax, (row_hi + 1) * width - 1)
                gen = np.int64(2)
                row_lo = np.int64(2**62)
                row_hi = np.int64(-1)
        else:
            for t in range(n):
                mark[touched[t]] = 0
    if defer and row_hi >= 0:
        mark[row_lo * width:(row_hi + 1) * width] = 0
        cmin = min(cmin, row_lo * width)
        cmax = max(cmax, (row_hi + 1) * width - 1)
    if defer:
        # apply what is still pending, over the flat range of every cell the call observed:
        # the common closed form inline (a call per cell costs more than the update), the
        # rest (at recency's limit) collected and replayed many cells at a time
        for c in range(cmin, cmax + 1):
            s = last_state[c]
            if s >= 2:
                p = s - 1
                b = beta_entry[c]
                if _sum_is_exact(b, p, recency, n_limit, forget_every_update):
                    observations[c] += p
                    log_odds[c] = max(log_odds[c] + p * lo_miss, lo_min)
                    beta_entry[c] = b + p
                else:
                    rc[nr] = c
                    rp[nr] = p
                    nr += 1
                    if nr == rc.size:
                        _replay_free(rc, rp, nr, order, ga, gb, gx, gy, alpha_entry,
                                     beta_entry, alpha_exit, beta_exit, observations, log_odds,
                                     recency, n_limit, eta, forget_every_update, lo_miss,
                                     lo_min)
                        nr = 0
                last_state[c] = 0
        if nr > 0:
            _replay_free(rc, rp, nr, order, ga, gb, gx, gy, alpha_entry, beta_entry, alpha_exit,
                         beta_exit, observations, log_odds, recency, n_limit, eta,
                         forget_every_update, lo_miss, lo_min)
    return total


@nb.njit(**_JIT)
def traverse_only(touched_bytes, live, i0, j0, width, resolution, poses, offsets, ex, ey, kind):
    """Benchmark ceiling: the same traversal, one byte written per traversed cell, nothing else.

    Beams are walked two at a time as in :func:`integrate_prepared`; ``live`` is int64 scratch
    of at least the largest beam count of a scan. Returns the number of cells traversed.
    """
    total = np.int64(0)
    for k in range(poses.shape[0]):
        nl = 0
        for b in range(offsets[k], offsets[k + 1]):
            if kind[b] != BEAM_DROP:
                live[nl] = b
                nl += 1
        for p in range(0, nl - 1, 2):
            ba = live[p]
            bb = live[p + 1]
            total += _touch_pair(poses[k, 0], poses[k, 1], ex[ba], ey[ba], ex[bb], ey[bb],
                                 resolution, i0, j0, width, touched_bytes)
        if nl % 2 == 1:
            ba = live[nl - 1]
            total += (_touch_pair(poses[k, 0], poses[k, 1], ex[ba], ey[ba], ex[ba], ey[ba],
                                  resolution, i0, j0, width, touched_bytes) // 2)
    return total
