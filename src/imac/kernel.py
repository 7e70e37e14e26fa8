"""The hot path: numba kernels that integrate scans into the cell state (SPEC 0, 3, 4, 5).

Three steps, all serial and compiled once (``cache=True``):

1. :func:`prepare_beams` applies the beam rules of SPEC 3 (drop / hit / no-hit, cut at the
   limit) and computes every endpoint and the cell bounding box a batch of scans touches, so
   the caller can grow the window before anything is written.
2. :func:`trace_beam` is the one exact grid traversal (the cells of Amanatides and Woo's
   2-D walk, y first at an exact corner): it lists the flat indices of the cells a segment
   passes through, sensor cell first, endpoint cell last. Along the segment's minor axis its
   cells are one run per lattice line (rows for an x-major segment, columns otherwise), and
   every line crossing is computed from the segment itself (:func:`_beam_frame`), in absolute
   lattice coordinates so that a cell never depends on the window.
3. :func:`integrate_prepared` observes, per scan, the union of its beams' cells (one
   observation per cell, occupied wins), then applies the update rule, recency weighting and
   effective events to each observed cell, writing the update inline (a helper taking the count
   arrays in the inner loop was measured 5-7x slower). The hit endpoints are marked occupied
   first; :func:`_scan_intervals` then merges the runs of all beams line by line into
   intervals (beams close in angle cross the same lines with overlapping runs: about half of
   the 67,000-79,000 cells 541 beams of the bench pass repeat a cell), and every interval
   cell without a mark of this scan is observed free. A scratch byte per cell (``mark``)
   records the scan's observations. Which cells a scan observes, and how, does not depend
   on the order of its beams or of the intervals.

The common observation, a free cell seen free again, is *deferred*: instead of touching
``observations``, ``log_odds`` and ``beta_entry`` it only counts itself in ``last_state``
(values ``2 .. 126`` mean "free, with ``value - 1`` free observations pending"), right where
the interval's cell is marked (the table :data:`_DEFERRED`), so that such cells never enter the
list of cells to update (1.4-1.5x); scratch marks carry the scan (``gen``) and are cleared by
rows. The pending observations are applied, in order and with the very same arithmetic
(:func:`_flush_free` where a closed form is exact, else :func:`_replay_free`) before the cell's
next event, when the count would overflow, and for every cell at the end of each call, so that
outside :func:`integrate_prepared` ``last_state`` is always -1 / 0 / 1 and the counters are
exactly those of the undeferred update (the reference tests check it bit for bit), unless the
caller asks to keep them pending (``keep_pending``: the online path, one scan a call, applies
them with :func:`apply_pending` when the state is read). It halves
the arrays the common update touches: 1.4-1.8x on batches of hundreds of scans
(docs/PERFORMANCE.md). At recency's limit (cells seen ``n_limit`` times, nearly all of them on
a long log) a run has no closed form; such runs are replayed step by step by
:func:`_replay_free`, many cells in lock step so that their chains of dependent operations
overlap (1.6x on a map whose cells are at the limit). A call with fewer than
:data:`DEFER_MIN_SCANS` scans that does not keep them pending does not defer
(:data:`_NOT_DEFERRED`): its cells would all be flushed at once, for nothing.

Arithmetic is float64; counts are stored in the state's dtype (float32 by default). The
plain-Python mirror in :mod:`imac.reference` follows the same operation order so that the two
agree bit for bit.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, NamedTuple

import numba as nb
import numpy as np

from .state import LOG_ODDS_SCALE

if TYPE_CHECKING:
    from .config import MapConfig

__all__ = [
    "BEAM_DROP",
    "BEAM_HIT",
    "BEAM_NOHIT",
    "Beams",
    "EventRecord",
    "Params",
    "Scratch",
    "Window",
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


# The kernels take their arguments in typed bundles (module-level NamedTuples: numba compiles
# them in nopython mode and caches them on disk, which jitclass and structref do not both do).
# The state bundle is :class:`imac.state.StateView`, made by ``CellState.kernel_view()``.
class Scratch(NamedTuple):
    """Scratch arrays the caller keeps between calls (sizes: see :func:`integrate_prepared`)."""

    mark: np.ndarray  #: flat uint8, one byte per cell, all below ``stamp[0]`` between calls
    touched: np.ndarray  #: int64, at least the largest per-scan step count plus one
    live: np.ndarray  #: int64, at least the largest beam count of a scan
    #: int64 ``[gen, row_lo, row_hi]``: the next scan's mark and the rows marked since the
    #: marks were last cleared (``[2, 2**62, -1]`` with a zeroed ``mark``); kept across
    #: calls that keep observations pending, so that they clear marks as rarely as batches
    stamp: np.ndarray


class Window(NamedTuple):
    """The window of the lattice the flat arrays cover."""

    i0: int  #: lattice column of array column 0
    j0: int  #: lattice row of array row 0
    width: int  #: columns
    height: int  #: rows
    resolution: float  #: cell size (m)


class Beams(NamedTuple):
    """A batch of scans as :func:`prepare_beams` leaves it."""

    poses: np.ndarray  #: ``(K, 3)`` float64 sensor poses (m, m, rad)
    offsets: np.ndarray  #: ``(K + 1,)`` int64; scan ``k`` owns beams ``offsets[k]:offsets[k+1]``
    ex: np.ndarray  #: ``(B,)`` float64 endpoint x in lattice coordinates (``x / resolution``)
    ey: np.ndarray  #: ``(B,)`` float64 endpoint y in lattice coordinates
    kind: np.ndarray  #: ``(B,)`` int8 BEAM_DROP / BEAM_HIT / BEAM_NOHIT


class EventRecord(NamedTuple):
    """The event record :func:`integrate_prepared` fills (optional; see its ``events``)."""

    cell: np.ndarray  #: int64, flat cell of each change
    scan: np.ndarray  #: int32, scan of each change, counted in the call
    state: np.ndarray  #: int64 ``[2]``: changes written, scans integrated
    #: uint32, the cell's observations counted with the change's own (so the differences
    #: of a cell's successive values are the lengths, in observations, of its stays)
    obs: np.ndarray


class Params(NamedTuple):
    """The model's parameters as the kernels use them (built once per
    :class:`imac.MapConfig` by :meth:`from_config`)."""

    recency: bool  #: recency weighting (SPEC 4)
    n_limit: float  #: recency's limit (observations)
    eta: float  #: forgetting factor of the other pair (dimensionless)
    forget_every_update: bool  #: forget on every update, not only at the limit
    effective: bool  #: effective events (SPEC 5)
    effective_exits_only: bool  #: weight exits only
    sigma: float  #: effective events' length scale (m)
    radius: int  #: effective events' search radius (cells)
    lo_hit: int  #: baseline log-odds increment of a hit (fixed point, 1/1000 nat)
    lo_miss: int  #: ... of a miss (negative)
    lo_min: int  #: baseline log-odds clamps (fixed point)
    lo_max: int

    @classmethod
    def from_config(cls, cfg: MapConfig) -> Params:
        """The kernel parameters of a :class:`imac.MapConfig`."""
        s = LOG_ODDS_SCALE
        return cls(cfg.recency, float(cfg.n_limit), float(cfg.eta),
                   cfg.forgetting == "every_update", cfg.effective_events,
                   cfg.effective_exits_only, float(cfg.effective_sigma),
                   int(cfg.effective_radius), round(cfg.log_odds_hit * s),
                   round(cfg.log_odds_miss * s), round(cfg.log_odds_min * s),
                   round(cfg.log_odds_max * s))


@nb.njit(**_JIT)
def prepare_beams(poses, offsets, angles, ranges, range_min, limit, resolution, ex, ey, kind):
    """Classify beams and compute endpoints; return the touched cell box and the largest scan.

    Args:
        poses: ``(K, 3)`` sensor poses (m, m, rad).
        offsets: ``(K + 1,)`` int64; beams of scan ``k`` are ``offsets[k]:offsets[k+1]``.
        angles, ranges: ``(B,)`` beam bearings (rad, sensor frame) and ranges (m).
        range_min, limit: ``(K,)`` per-scan minimum range and no-hit limit (m).
        resolution: cell size (m).
        ex, ey, kind: ``(B,)`` outputs: endpoint in lattice coordinates (``x / resolution``,
            so the kernels never divide again) and BEAM_DROP / BEAM_HIT / BEAM_NOHIT.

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
                ex[b] = x / resolution
                ey[b] = y / resolution
                continue
            if r >= limit[k]:
                r = limit[k]
                kind[b] = BEAM_NOHIT
            else:
                kind[b] = BEAM_HIT
            a = th + angles[b]
            eu = (x + r * math.cos(a)) / resolution
            ev = (y + r * math.sin(a)) / resolution
            ex[b] = eu
            ey[b] = ev
            ei = np.int64(math.floor(eu))
            ej = np.int64(math.floor(ev))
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
def _beam_frame(u0, v0, u1, v1, i0, j0):
    """A segment in lattice coordinates ``(u0, v0) -> (u1, v1)`` in the frame of its runs.

    The segment's cells are, along its minor axis, one run per lattice line it crosses: a row
    for an *x-major* segment (``|du| >= |dv|``), a column otherwise. Between the sensor's
    line and the endpoint's it crosses ``nq`` line boundaries; at boundary ``m`` (lattice
    coordinate ``qb + m * sq``) the run of one line ends and the next begins in the cell
    ``c = floor(Pz + (qb + m * sq - Q0) * k) * fs + fo`` along the major axis (window index).
    ``Pz, Q0, qb`` are absolute lattice coordinates, so a cell never depends on the window.
    ``fs = -1`` turns ``floor`` into ``ceil(P) - 1`` where a corner tie must resolve towards
    the lower cell: a corner is crossed y first (see :func:`trace_beam`).

    Returns ``(xmajor, cP, eP, cQ, nq, sq, qb, Q0, Pz, k, fs, fo, Flo, Fhi, clamp)``: the
    sensor's and the endpoint's major index and the sensor's minor index (window), the
    crossing parameters, and the bounds of ``floor`` that keep every crossing within the
    segment's box; ``clamp`` says whether any crossing needs them (rounding at a box corner;
    the crossings are monotone in ``m``, so the first and the last decide).
    """
    ci = np.int64(math.floor(u0))
    cj = np.int64(math.floor(v0))
    ei = np.int64(math.floor(u1))
    ej = np.int64(math.floor(v1))
    du = u1 - u0
    dv = v1 - v0
    xmajor = abs(du) >= abs(dv)
    if xmajor:
        cP, eP, cQ, eQ, poff, qoff = ci, ei, cj, ej, i0, j0
        Pz, Q0, dP, dQ = u0, v0, du, dv
        # a corner crossed y first leaves the row in the column left of it, going right
        neg = du > 0.0
    else:
        cP, eP, cQ, eQ, poff, qoff = cj, ej, ci, ei, j0, i0
        Pz, Q0, dP, dQ = v0, u0, dv, du
        # ... and enters the next column in the row below it, going down
        neg = dv < 0.0
    nq = abs(eQ - cQ)
    sq = 1 if eQ > cQ else -1
    qb = float(cQ + (1 if sq > 0 else 0))
    k = dP / dQ if nq > 0 else 0.0
    if not abs(k) < 1e300:  # a line crossed by a segment shorter than 1e-300 cells
        k = 1e300 if k > 0.0 else -1e300
    # ceil(P) - 1 = -floor(-P) - 1
    fs = np.int64(-1) if neg else np.int64(1)
    fo = (np.int64(-1) if neg else np.int64(0)) - poff
    if neg:
        Pz = -Pz
        k = -k
    lo = float(min(cP, eP) - poff - fo) * fs
    hi = float(max(cP, eP) - poff - fo) * fs
    Flo = min(lo, hi)
    Fhi = max(lo, hi)
    clamp = False
    if nq > 0:
        f1 = math.floor(Pz + (qb - Q0) * k)
        f2 = math.floor(Pz + ((qb + (nq - 1) * sq) - Q0) * k)
        clamp = not (Flo <= f1 <= Fhi and Flo <= f2 <= Fhi)
    return (xmajor, cP - poff, eP - poff, cQ - qoff, nq, sq, qb, Q0, Pz, k, fs, fo, Flo, Fhi,
            clamp)


@nb.njit(inline="always")
def _crossing(Pz, qb, Q0, k, fs, fo, Flo, Fhi, clamp):
    """The major index (window) where a segment crosses the line boundary ``qb``: the one
    formula of the traversal. Callers pass ``clamp`` as a literal where the loop is hot (a
    runtime flag in the loop measured 1.05-1.14x slower)."""
    f = math.floor(Pz + (qb - Q0) * k)
    if clamp:
        f = min(max(f, Flo), Fhi)
    return np.int64(f) * fs + fo


@nb.njit(**_JIT)
def trace_beam(x0, y0, x1, y1, resolution, i0, j0, width, out, n):
    """Append the flat indices of the cells the segment ``(x0, y0) -> (x1, y1)`` passes through.

    Exact 2-D grid traversal in lattice coordinates ``u = x / resolution``: the cells of
    Amanatides and Woo's walk, sensor's cell first, endpoint's cell last, each step to a
    4-neighbour. Where the segment passes exactly through a cell corner the y step is taken
    first (as in their pseudo-code and OctoMap's ``computeRayKeys``). Rather than
    accumulating the crossing parameters step by step, each line crossing is computed from
    the segment directly (:func:`_beam_frame`): the same cells wherever rounding does not
    decide a corner tie, and the tie rule kept where an accumulating walk's rounding would
    break it. The number of cells is fixed by the two end cells
    (``|ei - ci| + |ej - cj| + 1``), so the walk always ends in the endpoint's cell.

    Args:
        x0, y0, x1, y1: segment ends in metres (the window must hold both end cells).
        resolution: cell size (m); ``i0, j0``: the window's origin cell; ``width``: its columns.
        out: int64 buffer; indices are written from position ``n``.

    Returns:
        The new fill position of ``out``.
    """
    xmajor, cP, eP, cQ, nq, sq, qb, Q0, Pz, k, fs, fo, Flo, Fhi, clamp = _beam_frame(
        x0 / resolution, y0 / resolution, x1 / resolution, y1 / resolution, i0, j0)
    lw = width if xmajor else 1  # flat step of a line and of a major step
    cw = 1 if xmajor else width
    start = cP
    q = cQ
    for m in range(nq + 1):
        c = eP if m == nq else _crossing(Pz, qb + m * sq, Q0, k, fs, fo, Flo, Fhi, clamp)
        step = 1 if c >= start else -1
        for p in range(start, c + step, step):
            out[n] = q * lw + p * cw
            n += 1
        start = c
        q += sq
    return n


#: The deferral rule as a table over the byte of ``last_state`` (-1 is 255): the value after
#: one more deferred free observation of a cell whose ``last_state`` is ``s`` (free: 0, or
#: 2..125 with pending ones), or 0 where it cannot be deferred (unknown, occupied, or a full
#: run of 126 that must be applied first). One load instead of a chain of data-dependent
#: branches, 1.06-1.08x on the integration.
_DEFERRED = np.zeros(256, np.int8)
_DEFERRED[0] = 2
_DEFERRED[2:126] = np.arange(3, 127)

#: a table like :data:`_DEFERRED` that defers nothing (calls of few scans)
_NOT_DEFERRED = np.zeros(256, np.int8)

#: an empty line of :func:`_scan_intervals` (no run yet)
_EMPTY_LO = np.int64(1) << 40
_EMPTY_HI = -(np.int64(1) << 40)


@nb.njit(inline="always")
def _covered_lines(ka, kb, kc, sq, nb_, na, nc, t0, Pz):
    """How many of beam b's lines, from the sensor's on, lie in the union of the runs of the
    beams a and c (same frame, crossings ``floor(Pz + (qb_m - Q0) * k)``, ``t0 = qb_0 - Q0``).

    If ``k_b`` lies between ``k_a`` and ``k_c``, b's crossing at every boundary lies between
    theirs (rounding is monotone, and the three share ``Pz`` and the boundaries), so b's run in
    a line lies within the hull of theirs, and within their union where their runs touch. In
    the sensor's line every run starts in the sensor's cell. In line ``m >= 1`` they touch if
    the two crossings bounding the gap between them differ by less than one, which holds for
    ``|t_(m-1)| * |k_c - k_a| < 1 + min(|k_a|, |k_c|)`` (``|t_(m-1)| = |t0| + m - 1``), with
    a margin ``eps`` for the rounding of the float crossings. Only lines before the last of
    each of the three count (the last run ends at the endpoint, not at a crossing). Returns 0
    when nothing is covered.

    The bound needs the three slopes of one sign and ``|k| >= 1``: the frame key of
    :func:`_scan_intervals` (orientation, both directions) guarantees both; with slopes of
    opposite signs the runs would touch only for a gap below 1 - min(|k|), not 1 + min(|k|).
    """
    a = ka * sq
    b = kb * sq
    c = kc * sq
    if not (min(a, c) <= b <= max(a, c)):
        return 0
    m_end = min(nb_, na, nc)  # lines 0 .. m_end - 1 end at a crossing for all three
    kmin = min(abs(a), abs(c))
    dk = abs(c - a)
    eps = 1e-15 * (16.0 * ((abs(t0) + max(nb_, na, nc)) * max(abs(a), abs(c)) + abs(Pz))
                   + 16.0)
    num = 1.0 - eps + kmin
    if dk * (m_end + 2.0) <= num:
        return m_end
    x = 1.0 + num / dk - abs(t0)  # lines m < x are covered
    x -= 1e-9 * (1.0 + abs(x))
    return max(min(np.int64(math.ceil(x)), m_end), 1)


@nb.njit(**_JIT)
def _scan_intervals(x0, y0, live, nl, ex, ey, resolution, i0, j0, width, lo_r, hi_r, lo_c,
                    hi_c, ivb, ivn, bkey, bk, bnq):
    """The cells the scan's beams pass through, as row and column intervals.

    Each beam's cells are runs along its minor axis (:func:`_beam_frame`): rows of x-major
    beams, columns of the others. Beams close in angle run over the same lines with
    overlapping runs, so each line keeps one open interval (``lo_* / hi_*``, window indices)
    that grows while the next run touches it and is written out when one does not. Most of a
    scan's cells are passed by several beams (about half of the 67,000-79,000 steps of 541
    beams repeat a cell); the union lists most of them once. A cell can still appear twice (in a row
    and a column interval, or where runs arrive out of order): the caller's marks decide.

    Near the sensor most runs need not even be computed (:func:`_covered_lines`): a beam
    between two others of the same frame whose runs touch in a line passes only cells of
    theirs there. Beam ``p`` is bracketed by ``p - h`` and ``p + h``, ``h`` the lowest set bit
    of ``p``, so every bracket is a beam of a coarser level and the union is that of all runs.

    Args:
        x0, y0: the sensor (m); ``live[:nl]``: the scan's kept beams, ``ex, ey`` their ends
            in lattice coordinates (:func:`prepare_beams`).
        lo_r, hi_r, lo_c, hi_c: int64 line states (window rows / columns), all empty
            (:data:`_EMPTY_LO`, :data:`_EMPTY_HI`) on entry and again on return.
        ivb, ivn: int64 outputs, first flat cell and cell count of each interval.
        bkey, bk, bnq: scratch of at least ``nl`` (int64, float64, int64): each beam's frame
            key, crossing slope and line count, for the brackets.

    Returns:
        ``(nr, nc)``: row intervals ``ivb[:nr]`` (step 1) and column intervals
        ``ivb[cap - nc:]`` (step ``width``), ``cap = ivb.size``. There are at most as many
        intervals as runs (each run opens at most one interval); if the scan has more runs
        than ``cap``, nothing is written and ``(-1, runs)`` is returned, for the caller to
        call again with larger buffers.
    """
    cap = ivb.size
    nr = 0
    nc = 0
    u0 = x0 / resolution
    v0 = y0 / resolution
    rmin = rmax = np.int64(math.floor(v0)) - j0
    cmin = cmax = np.int64(math.floor(u0)) - i0
    runs = 0
    for p in range(nl):
        bm = live[p]
        xmajor, cP, eP, cQ, nq, sq, qb, Q0, Pz, k, fs, fo, Flo, Fhi, clamp = _beam_frame(
            u0, v0, ex[bm], ey[bm], i0, j0)
        # beams share runs only in the same frame: orientation, both directions, no clamp
        bkey[p] = -1 if (clamp or nq == 0) else ((2 if xmajor else 0) + (1 if sq > 0 else 0)
                                                 + (4 if fs < 0 else 0))
        bk[p] = k
        bnq[p] = nq
        runs += nq + 1
    if runs > cap:
        return np.int64(-1), runs
    for p in range(nl):
        bm = live[p]
        # the frame again (about 15 ns a beam) rather than fifteen scratch arrays
        xmajor, cP, eP, cQ, nq, sq, qb, Q0, Pz, k, fs, fo, Flo, Fhi, clamp = _beam_frame(
            u0, v0, ex[bm], ey[bm], i0, j0)
        eQ = cQ + nq * sq
        if xmajor:
            st_lo = lo_r
            st_hi = hi_r
            lw = width
            cw = 1
            pos = nr
            dpos = 1
            rmin = min(rmin, eQ)
            rmax = max(rmax, eQ)
        else:
            st_lo = lo_c
            st_hi = hi_c
            lw = 1
            cw = width
            pos = cap - 1 - nc
            dpos = -1
            cmin = min(cmin, eQ)
            cmax = max(cmax, eQ)
        start = cP
        q = cQ
        h = p & -p
        if p > 0 and p + h < nl and bkey[p] >= 0 and bkey[p - h] == bkey[p] == bkey[p + h]:
            skip = _covered_lines(bk[p - h], k, bk[p + h], sq, nq, bnq[p - h], bnq[p + h],
                                  qb - Q0, Pz)
            if skip > 0:
                # lines 0 .. skip - 1 are covered: start at the crossing that ends them
                qb += (skip - 1) * sq
                start = _crossing(Pz, qb, Q0, k, fs, fo, Flo, Fhi, False)
                qb += sq
                q += skip * sq
                nq -= skip
        # lines 0 .. nq - 1 end at a crossing, line nq at the endpoint. The first loop is
        # the common case; the rare beam that needs the clamp (and every beam's last line)
        # takes the second: a clamp test in the first loop costs 1.05x the integration.
        mfast = 0 if clamp else nq
        for _ in range(mfast):
            c = _crossing(Pz, qb, Q0, k, fs, fo, Flo, Fhi, False)
            qb += sq
            a = min(start, c)
            b = max(start, c)
            lo = st_lo[q]
            hi = st_hi[q]
            if (a <= hi + 1) & (b >= lo - 1):
                st_lo[q] = min(lo, a)
                st_hi[q] = max(hi, b)
            else:
                if hi >= lo:
                    ivb[pos] = q * lw + lo * cw
                    ivn[pos] = hi - lo + 1
                    pos += dpos
                st_lo[q] = a
                st_hi[q] = b
            start = c
            q += sq
        for m in range(mfast, nq + 1):
            if m == nq:
                c = eP
            else:
                c = _crossing(Pz, qb, Q0, k, fs, fo, Flo, Fhi, True)
            qb += sq
            a = min(start, c)
            b = max(start, c)
            lo = st_lo[q]
            hi = st_hi[q]
            if (a <= hi + 1) & (b >= lo - 1):
                st_lo[q] = min(lo, a)
                st_hi[q] = max(hi, b)
            else:
                if hi >= lo:
                    ivb[pos] = q * lw + lo * cw
                    ivn[pos] = hi - lo + 1
                    pos += dpos
                st_lo[q] = a
                st_hi[q] = b
            start = c
            q += sq
        if xmajor:
            nr = pos
        else:
            nc = cap - 1 - pos
    for q in range(rmin, rmax + 1):
        if hi_r[q] >= lo_r[q]:
            ivb[nr] = q * width + lo_r[q]
            ivn[nr] = hi_r[q] - lo_r[q] + 1
            nr += 1
        lo_r[q] = _EMPTY_LO
        hi_r[q] = _EMPTY_HI
    for q in range(cmin, cmax + 1):
        if hi_c[q] >= lo_c[q]:
            ivb[cap - 1 - nc] = q + lo_c[q] * width
            ivn[cap - 1 - nc] = hi_c[q] - lo_c[q] + 1
            nc += 1
        lo_c[q] = _EMPTY_LO
        hi_c[q] = _EMPTY_HI
    return nr, nc


@nb.njit(**_JIT)
def _touch_beam(x0, y0, u1, v1, resolution, i0, j0, width, touched_bytes):
    """The ceiling's walk: the cells of :func:`trace_beam` from the sensor ``(x0, y0)`` (m) to
    the lattice point ``(u1, v1)``, one byte written per cell, nothing else. Returns the number
    of cells."""
    xmajor, cP, eP, cQ, nq, sq, qb, Q0, Pz, k, fs, fo, Flo, Fhi, clamp = _beam_frame(
        x0 / resolution, y0 / resolution, u1, v1, i0, j0)
    lw = width if xmajor else 1
    cw = 1 if xmajor else width
    start = cP
    base = cQ * lw
    for m in range(nq + 1):
        if m == nq:
            c = eP
        elif clamp:
            c = _crossing(Pz, qb, Q0, k, fs, fo, Flo, Fhi, True)
        else:
            c = _crossing(Pz, qb, Q0, k, fs, fo, Flo, Fhi, False)
        qb += sq
        if xmajor:
            touched_bytes[base + min(start, c):base + max(start, c) + 1] = 1
        else:
            for p in range(min(start, c), max(start, c) + 1):
                touched_bytes[base + p * cw] = 1
        start = c
        base += sq * lw
    return abs(eP - cP) + nq + 1


@nb.njit(**_JIT)
def _sum_is_exact(b, p, par, ax, bx):
    """Whether ``p`` free observations may be applied to ``beta_entry = b`` as one sum ``b + p``.

    True when no step would reach recency's limit or change the other pair, and ``b`` is an
    integer whose sums stay below 2**24, where float32 (and float64) add integers exactly, so
    one addition equals ``p`` additions of 1. Forgetting on every update leaves an exit pair
    ``(ax, bx)`` at the prior ``(1, 1)`` exactly as it is (``1 + 0 * eta``): the cells never
    seen occupied, most of a map, keep the closed form under ``forgetting="every_update"``.
    """
    return ((not par.forget_every_update or (ax == 1.0 and bx == 1.0))
            and b == math.floor(b) and b + p < 16777216.0
            and (not par.recency or b + p <= par.n_limit))


@nb.njit(**_JIT)
def _flush_free(c, p, beta_entry, observations, log_odds, alpha_exit, beta_exit, par):
    """Apply ``p`` deferred free observations of a cell in the free state, if a closed form
    is exact; return whether it did (otherwise nothing is changed, see :func:`_replay_free`).

    Each of them is the update of SPEC 3 for ``s = o = free`` (``observations + 1``, a log-odds
    miss, ``beta_entry + 1`` with recency's limit and forgetting). The closed forms: the clamped
    log-odds of ``p`` misses (a negative increment), and ``beta_entry + p`` for an integer count
    that stays below the limit and below 2**24 (where float32 sums of integers are exact).
    It takes the arrays it reads and writes rather than the state bundle: numba
    reference-counts every array an uninlined call is passed, and this one is called per
    pending run.
    """
    b = beta_entry[c]
    if not _sum_is_exact(b, p, par, alpha_exit[c], beta_exit[c]):
        return False
    observations[c] += p
    # p clamped misses of a value in [lo_min, lo_max], lo_miss < 0 (MapConfig enforces it)
    log_odds[c] = max(log_odds[c] + p * par.lo_miss, par.lo_min)
    beta_entry[c] = b + p
    return True


@nb.njit(**_JIT)
def _replay_free(cells, counts, m, order, grp, st, par):
    """Apply ``counts[i]`` deferred free observations to each of the distinct ``cells[:m]``.

    The steps of SPEC 3 for a free observation of a free cell, one by one, for runs that have
    no exact closed form (:func:`_flush_free`; at recency's limit every step rescales
    ``alpha_entry`` and forgets the exit pair: a chain of dependent float operations). One cell
    at a time, that chain is the cost (about 11 ns a step here); :data:`_REPLAY_GROUP` cells in
    lock step overlap their chains (about 3.5 ns). Cells are ordered by count (a counting sort,
    into ``order``) so that a group's runs are of similar length; ``grp = (ga, gb, gx, gy)``
    holds a group's four counters in the state's dtype, so every step rounds as the one-cell
    update does. ``st`` is the state (:class:`imac.state.StateView`), ``par`` the
    :class:`Params`.
    """
    ga, gb, gx, gy = grp
    alpha_entry = st.alpha_entry
    beta_entry = st.beta_entry
    alpha_exit = st.alpha_exit
    beta_exit = st.beta_exit
    observations = st.observations
    log_odds = st.log_odds
    recency = par.recency
    n_limit = par.n_limit
    eta = par.eta
    forget_every_update = par.forget_every_update
    lo_miss = par.lo_miss
    lo_min = par.lo_min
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
def integrate_prepared(st, scratch, win, beams, par, keep_pending=False, events=None):
    """Integrate prepared scans into the flat cell-state arrays, in order.

    Args:
        st: the state (:class:`imac.state.StateView`, from ``CellState.kernel_view()``):
            ``alpha_entry .. beta_exit`` flat float32/float64 counters; ``last_state`` flat
            int8, -1 unknown / 0 free / 1 occupied on entry and on return (inside the call,
            2..126 count deferred free observations; see the module doc); ``observations``
            flat uint32 (recency does not shrink it); ``log_odds`` flat int16, the baseline
            clamped log-odds grid fed the same observations, in fixed point (1/1000 nat, see
            :data:`imac.state.LOG_ODDS_SCALE`).
        scratch: :class:`Scratch`. ``mark`` is all below ``stamp[0]`` on entry (inside: a
            scan's marks are ``gen`` free and ``gen + 1`` occupied, see the loop), and all
            zero on return unless ``keep_pending``. (Per call,
            the kernel also allocates the line states of :func:`_scan_intervals`, 16 bytes
            per row and column of the window, and two interval buffers the size of
            ``touched``, grown for a scan with more runs.)
        win: the :class:`Window` of the flat arrays.
        beams: :class:`Beams`, as produced by :func:`prepare_beams`.
        par: :class:`Params` (recency SPEC 4, effective events SPEC 5, the baseline's
            fixed-point log-odds increments and clamps).
        keep_pending: defer free observations of free cells even in a call of few scans, and
            leave them pending in ``last_state`` on return (the online path, one scan a
            call: they are applied by a later call's events or by :func:`apply_pending`).
        events: an :class:`EventRecord` or ``None`` (the record compiled out). Every change
            of a cell between known states (free <-> occupied) appends the flat cell to
            ``events.cell``, the scan's index in the call to ``events.scan`` and the cell's
            ``observations`` (this one counted) to ``events.obs`` at ``events.state[0]``
            (events written; ``state[1]``: scans integrated). A scan
            starts only if ``touched.size`` more events fit (a scan changes at most the
            cells it lists); otherwise the call stops before it, as if the batch ended there
            (``state[1]`` says where; the caller empties the record and continues).

    Returns:
        ``(observations, lo, hi)``: the number of cell observations applied, and the flat
        range of cells that may hold pending observations on return (``lo > hi``: none; only
        with ``keep_pending``).
    """
    alpha_entry = st.alpha_entry
    beta_entry = st.beta_entry
    alpha_exit = st.alpha_exit
    beta_exit = st.beta_exit
    last_state = st.last_state
    observations = st.observations
    log_odds = st.log_odds
    mark = scratch.mark
    touched = scratch.touched
    live = scratch.live
    i0 = win.i0
    j0 = win.j0
    width = win.width
    height = win.height
    resolution = win.resolution
    poses = beams.poses
    offsets = beams.offsets
    ex = beams.ex
    ey = beams.ey
    kind = beams.kind
    recency = par.recency
    n_limit = par.n_limit
    eta = par.eta
    forget_every_update = par.forget_every_update
    effective = par.effective
    effective_exits_only = par.effective_exits_only
    sigma = par.sigma
    radius = par.radius
    lo_hit = par.lo_hit
    lo_miss = par.lo_miss
    lo_min = par.lo_min
    lo_max = par.lo_max
    total = np.int64(0)
    if events is not None:
        ev_cell = events.cell
        ev_scan = events.scan
        ev_obs = events.obs
        ev_state = events.state
        ev_state[1] = poses.shape[0]
    # deferring pays when cells are seen in many scans of the call (not for one scan at a time)
    defer = keep_pending or poses.shape[0] >= DEFER_MIN_SCANS
    cmin = np.int64(2**62)
    cmax = np.int64(-1)
    # cells whose deferred observations are replayed step by step (see _replay_free)
    cap = touched.size if defer else 1
    rc = np.empty(cap, np.int64)
    rp = np.empty(cap, np.int64)
    order = np.empty(cap, np.int64)
    nr = 0
    grp = (np.empty(_REPLAY_GROUP, alpha_entry.dtype), np.empty(_REPLAY_GROUP, alpha_entry.dtype),
           np.empty(_REPLAY_GROUP, alpha_entry.dtype), np.empty(_REPLAY_GROUP, alpha_entry.dtype))
    one_c = np.empty(1, np.int64)  # a single run replayed at once (before an event)
    one_p = np.empty(1, np.int64)
    one_o = np.empty(1, np.int64)
    sigma2 = sigma * sigma
    r2max = radius * radius
    res2 = resolution * resolution
    # Marks are stamped with the scan: free ``gen``, occupied ``gen + 1``, smaller is an earlier
    # scan's (or an earlier call's: ``scratch.stamp``). Calls that do not defer clear the
    # scan's cells after it (gen stays); calls
    # that defer do not list every cell, so they clear the rows marked since the last clear
    # when gen would overflow and at the end (calls that keep observations pending: only
    # when gen would overflow, as a batch does).
    table = _DEFERRED if defer else _NOT_DEFERRED
    lo_r = np.full(height, _EMPTY_LO, np.int64)
    hi_r = np.full(height, _EMPTY_HI, np.int64)
    lo_c = np.full(width, _EMPTY_LO, np.int64)
    hi_c = np.full(width, _EMPTY_HI, np.int64)
    # a scan lists at most one interval per run; more runs than this are rare (the buffers
    # grow, see below)
    ivb = np.empty(touched.size, np.int64)
    ivn = np.empty(touched.size, np.int64)
    bkey = np.empty(live.size, np.int64)
    bk = np.empty(live.size, np.float64)
    bnq = np.empty(live.size, np.int64)
    gen = scratch.stamp[0]
    row_lo = scratch.stamp[1]
    row_hi = scratch.stamp[2]
    for k in range(poses.shape[0]):
        if events is not None and ev_state[0] + touched.size > ev_cell.size:
            ev_state[1] = k
            break
        sxm = poses[k, 0]
        sym = poses[k, 1]
        n = np.int64(0)
        fr = np.uint8(gen)
        occ = np.uint8(gen + 1)
        # the scan's kept beams; a beam's cells lie between the rows of its two ends
        srow = np.int64(math.floor(sym / resolution)) - j0
        row_lo = min(row_lo, srow)
        row_hi = max(row_hi, srow)
        nl = 0
        for b in range(offsets[k], offsets[k + 1]):
            if kind[b] != BEAM_DROP:
                live[nl] = b
                nl += 1
                erow = np.int64(math.floor(ey[b])) - j0
                row_lo = min(row_lo, erow)
                row_hi = max(row_hi, erow)
        # hits first (occupied wins), so that a cell the intervals reach unmarked is free
        for p in range(nl):
            b = live[p]
            if kind[b] == BEAM_HIT:
                # the endpoint's cell, as _beam_frame computes it
                e = ((np.int64(math.floor(ey[b])) - j0) * width
                     + np.int64(math.floor(ex[b])) - i0)
                v = mark[e]
                touched[n] = e
                n += v < fr
                mark[e] = occ
        nri, nci = _scan_intervals(sxm, sym, live, nl, ex, ey, resolution, i0, j0, width,
                                   lo_r, hi_r, lo_c, hi_c, ivb, ivn, bkey, bk, bnq)
        if nri < 0:
            # more runs than the buffers hold (many beams on a small window, out of order)
            ivb = np.empty(nci, np.int64)
            ivn = np.empty(nci, np.int64)
            nri, nci = _scan_intervals(sxm, sym, live, nl, ex, ey, resolution, i0, j0, width,
                                       lo_r, hi_r, lo_c, hi_c, ivb, ivn, bkey, bk, bnq)
        # every cell of the scan not yet marked is observed free: deferred where the table
        # says so (the common case), else listed for the update below. Rows and columns have
        # a loop each (contiguous / strided): one loop choosing the step per interval measured
        # 0.975x
        for q in range(nri):
            for c in range(ivb[q], ivb[q] + ivn[q]):
                if mark[c] < fr:
                    mark[c] = fr
                    t = table[np.uint8(last_state[c])]
                    if t:
                        last_state[c] = t
                        total += 1
                    else:
                        touched[n] = c
                        n += 1
        for q in range(ivb.size - nci, ivb.size):
            c = ivb[q]
            for _ in range(ivn[q]):
                if mark[c] < fr:
                    mark[c] = fr
                    t = table[np.uint8(last_state[c])]
                    if t:
                        last_state[c] = t
                        total += 1
                    else:
                        touched[n] = c
                        n += 1
                c += width
        total += n
        for t in range(n):
            c = touched[t]
            o = mark[c] - gen
            s = last_state[c]
            if defer and o == 0 and s == 126:
                # free seen with 125 pending (the intervals deferred every other free-in-free
                # observation): the run is full, apply the 126 now
                last_state[c] = 0
                if not _flush_free(c, 126, beta_entry, observations, log_odds, alpha_exit,
                                   beta_exit, par):
                    # no closed form (at recency's limit): replayed after this scan's loop,
                    # with the others (a cell is seen once per scan: the order is kept)
                    rc[nr] = c
                    rp[nr] = 126
                    nr += 1
                continue
            if s >= 2:
                # the pending run goes first (an event, or an observation that was not deferred)
                if not _flush_free(c, s - 1, beta_entry, observations, log_odds, alpha_exit,
                                   beta_exit, par):
                    one_c[0] = c
                    one_p[0] = s - 1
                    _replay_free(one_c, one_p, 1, one_o, grp, st, par)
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
                if events is not None and s >= 0:
                    ne = ev_state[0]
                    ev_cell[ne] = c
                    ev_scan[ne] = k
                    ev_obs[ne] = observations[c]
                    ev_state[0] = ne + 1
                last_state[c] = o
        if nr > 0:
            _replay_free(rc, rp, nr, order, grp, st, par)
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
    if row_hi >= 0:
        if defer:
            cmin = min(cmin, row_lo * width)
            cmax = max(cmax, (row_hi + 1) * width - 1)
        if not keep_pending:
            mark[row_lo * width:(row_hi + 1) * width] = 0
            gen = np.int64(2)
            row_lo = np.int64(2**62)
            row_hi = np.int64(-1)
    scratch.stamp[0] = gen
    scratch.stamp[1] = row_lo
    scratch.stamp[2] = row_hi
    if defer and not keep_pending:
        _apply_pending(st, par, cmin, cmax, rc, rp, order, grp)
        cmin = np.int64(2**62)
        cmax = np.int64(-1)
    return total, cmin, cmax


@nb.njit(**_JIT)
def _apply_pending(st, par, cmin, cmax, rc, rp, order, grp):
    """Apply every deferred free observation of the flat cells ``cmin .. cmax``, leaving
    their ``last_state`` 0: the common closed form inline (a call per cell costs more than the
    update), the rest (at recency's limit) collected in ``rc, rp`` and replayed many cells at
    a time (:func:`_replay_free`, ``order`` and ``grp`` its scratch)."""
    last_state = st.last_state
    nr = 0
    for c in range(cmin, cmax + 1):
        s = last_state[c]
        if s >= 2:
            p = s - 1
            b = st.beta_entry[c]
            if _sum_is_exact(b, p, par, st.alpha_exit[c], st.beta_exit[c]):
                st.observations[c] += p
                st.log_odds[c] = max(st.log_odds[c] + p * par.lo_miss, par.lo_min)
                st.beta_entry[c] = b + p
            else:
                rc[nr] = c
                rp[nr] = p
                nr += 1
                if nr == rc.size:
                    _replay_free(rc, rp, nr, order, grp, st, par)
                    nr = 0
            last_state[c] = 0
    if nr > 0:
        _replay_free(rc, rp, nr, order, grp, st, par)


@nb.njit(**_JIT)
def apply_pending(st, par, cmin, cmax):
    """Apply the deferred free observations that calls of :func:`integrate_prepared` with
    ``keep_pending`` left in the flat cells ``cmin .. cmax`` (the range they returned), so
    that ``last_state`` is -1 / 0 / 1 again and the counters are those of the undeferred
    update."""
    cap = 4096
    rc = np.empty(cap, np.int64)
    rp = np.empty(cap, np.int64)
    order = np.empty(cap, np.int64)
    dt = st.alpha_entry.dtype
    grp = (np.empty(_REPLAY_GROUP, dt), np.empty(_REPLAY_GROUP, dt),
           np.empty(_REPLAY_GROUP, dt), np.empty(_REPLAY_GROUP, dt))
    _apply_pending(st, par, max(cmin, 0), min(cmax, st.last_state.size - 1), rc, rp, order,
                   grp)


@nb.njit(**_JIT)
def traverse_only(touched_bytes, live, i0, j0, width, resolution, poses, offsets, ex, ey, kind):
    """Benchmark ceiling: the same traversal, one byte written per traversed cell, nothing else.

    Each kept beam is traversed on its own (the integrator takes the union of the runs
    instead, see :func:`_scan_intervals`); ``live`` is int64 scratch of at least the largest
    beam count of a scan; ``ex, ey`` in lattice coordinates as :func:`prepare_beams` writes
    them. Returns the number of cells traversed.
    """
    total = np.int64(0)
    for k in range(poses.shape[0]):
        nl = 0
        for b in range(offsets[k], offsets[k + 1]):
            if kind[b] != BEAM_DROP:
                live[nl] = b
                nl += 1
        for p in range(nl):
            b = live[p]
            total += _touch_beam(poses[k, 0], poses[k, 1], ex[b], ey[b], resolution, i0, j0,
                                 width, touched_bytes)
    return total
