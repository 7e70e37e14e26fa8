"""Time of day: per-bin chain counters of the cells that saw events (the one owner of them).

The paper's future work ("the dynamics during the night time differs from the one during the
day time ... several models, that will be active for certain time periods"). With
``MapConfig.time_bins = K > 0`` a scan at Unix time ``t`` falls in bin
``floor(((t + time_utc_offset) mod time_period) / (time_period / K))``.

How the bins are filled without widening the kernel: :meth:`IMacMap.integrate_arrays` cuts
every batch at bin boundaries, so each kernel call holds scans of one bin (the kernel flushes
its deferred work at the end of a call, so the state between calls is complete). The whole-day
chain is integrated as it always is. :class:`TimeBins` opens an *interval* when a bin starts
(a snapshot of the observation count and last state of every cell and of the whole-day
counters of the cells that already have bins) and closes it when the bin changes: the change
of the whole-day counters over the interval is what the bin's observations added, and is
added to the bin's counters. Queries and saves count the open interval in a copy
(:meth:`TimeBins.closed`), window growth moves the snapshot with its cells, and checkpoints
save it (:meth:`TimeBins.interval_arrays`), so an interval's boundary depends on the scan
times only. A map file holds the bins with the open interval counted, not the interval:
integrating on from a loaded map file starts a new interval at the load, so a cell whose
first event comes after it, seen before it in the loaded bin and in another, gets its earlier
observations in equal shares (as any cell seen in two bins before its first event; a random
test harness of the reviewer's found that in 4 of 100 small logs); a checkpoint resumes
exactly.

- Only cells that saw an event (both states observed) in a day that at least two bins
  observed get per-bin state ("slots"): a cell that was only ever seen in one state cannot
  differ between bins, and one that only one bin ever observed has that bin's counters as
  its whole-day counters, so in both cases the whole-day chain answers for it at every time
  (for the one-bin cell that is exactly its bin's own chain; a 2-minute log gives no slots).
  Every cell without a slot keeps one bit per bin (``seen``: the bin observed it). A cell gets
  its slot when an interval ends that observed it, after which it has events and at least two
  bins marked (the interval's included). If its first event fell in that interval, its
  counters before it follow from its observation count and last state (it was seen in one
  state only), so that interval is counted exactly, and its observations in earlier
  intervals (all in that one state) go to the bins marked in equal shares (exact when one bin
  saw them or each equally often; the whole-day chain has them exactly either way). If it saw
  events before, one bin observed it all along: that bin gets the counts of its whole history
  (the whole-day counters at the interval's start read as one interval from the prior, the
  forgetting undone as for any interval: exact without forgetting), and the interval's bin
  what the interval added.
- Exactness: without forgetting (``recency=False`` or ``forgetting="at_limit"``) a bin's
  counters equal what counting the bin's observations alone would give while the cell's
  whole-day pairs are below ``n_limit``. With the default forgetting of the inactive pair on
  every update (``eta``) a pair's change is no count: the interval's observations of each
  state and its events are solved from both pairs' forgetting (:meth:`TimeBins._unforget`:
  exact where the interval saw the cell in one state, close where it changed; always counts
  of the interval). Where a whole-day pair is at (or within a forgetting step of) the
  limit, its ``beta`` stays there and is no count: the interval's observations of each state
  solve the ``beta`` equation of the other pair (with its forgetting), or, where both pairs
  are at the limit, agree with the chain's alternation (entries minus exits follow from the
  last states); the events follow from each pair's ``alpha``, which forgetting and rescaling
  shrink as they shrink ``beta`` (:meth:`TimeBins._increments_at_limit`; close to counting
  the bin's observations, measured in tests/test_timebins.py at a small ``n_limit``). Every
  path keeps events within 0..observations, so in every bin, under every config,
  ``alpha <= beta`` and the rates stay within 0..1. Recency then applies per bin: a bin's
  active pair is rescaled to ``n_limit`` when its ``beta`` passes it (the inactive pair's
  forgetting is not replayed per bin).
- Memory: once per period (when the bins wrap around) the slots of cells whose bins look
  alike with plenty of evidence over most of the period (:data:`PRUNE_MIN_OBS`,
  :data:`PRUNE_MIN_BINS`, :data:`PRUNE_P`) are freed (marked -2: the whole-day chain answers
  for them at every time), so per-bin state stays where bins differ or may still turn out to.
  A pruned cell gets a fresh slot when an interval's observations of it differ from what its
  whole-day chain expects (:data:`REVIVE_Z`: a pallet that starts standing there at night);
  its bins then fill again from that interval on (a bin not yet observed falls back to the
  whole-day chain), and the next period end may prune it again.
- Which answer a time gets (borrowing strength from the whole-day chain): per cell, a G-test
  of homogeneity of the occupied fraction ``o_b / (o_b + f_b)`` over the observed bins
  (``o_b``, ``f_b``: the bin's observations from the occupied / free state); if the bins do
  not differ at level ``time_split_p``, every bin answers with the whole-day chain (no extra
  noise where hours are alike), otherwise each observed bin answers with its own counters and
  their priors (a bin that never observed the cell falls back to the whole-day chain).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .state import CellState

__all__ = ["PRUNE_MIN_BINS", "PRUNE_MIN_OBS", "PRUNE_P", "REVIVE_MIN_OBS", "REVIVE_Z",
           "BinnedCounters", "TimeBins", "bin_of",
           "chi2_quantile"]

#: a cell's bins are dropped (its slot freed for good, the whole-day chain answers) once it has
#: this many observations per observed bin, at least ``PRUNE_MIN_BINS`` of the bins observed it
#: (hours never seen cannot be judged alike: a pallet face slotted at 22 h and seen only in the
#: night's bins before the first midnight looks alike there) and its bins look alike: the G
#: statistic below the upper ``PRUNE_P`` quantile (0.5: below the median of what identical bins
#: would give)
PRUNE_MIN_OBS = 20.0
PRUNE_MIN_BINS = 0.5
PRUNE_P = 0.5
#: a pruned cell gets bins again when one interval's observations (at least
#: ``REVIVE_MIN_OBS``) differ from what its whole-day chain expects: the occupied count off
#: its stationary share by more than ``REVIVE_Z`` standard deviations (of a Markov chain with
#: those rates: ``n p (1 - p) (2 - s) / s``, ``s = lambda_entry + lambda_exit``)
REVIVE_MIN_OBS = 20.0
REVIVE_Z = 4.0


def bin_of(times: np.ndarray | float, bins: int, period: float, utc_offset: float
           ) -> np.ndarray:
    """Bin index (int64) of Unix times ``times`` (s): ``floor(((t + off) mod P) / (P / K))``."""
    t = np.asarray(times, np.float64)
    phase = np.mod(t + utc_offset, period)
    b = np.floor(phase / (period / bins)).astype(np.int64)
    return np.clip(b, 0, bins - 1)


def chi2_quantile(df: np.ndarray, p: float) -> np.ndarray:
    """Upper ``p`` quantile of chi-square with ``df`` degrees of freedom (Wilson-Hilferty)."""
    z = _normal_upper(p)
    d = np.maximum(np.asarray(df, np.float64), 1.0)
    return d * (1.0 - 2.0 / (9.0 * d) + z * np.sqrt(2.0 / (9.0 * d))) ** 3


def _normal_upper(p: float) -> float:
    """``z`` with ``P(Z > z) = p`` (bisection on erfc; p in (0, 1])."""
    if p >= 1.0:
        return -math.inf
    lo, hi = -10.0, 10.0
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        if 0.5 * math.erfc(mid / math.sqrt(2.0)) > p:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


@dataclass(frozen=True)
class BinnedCounters:
    """Dense counters answering for one bin (arrays shaped like the window).

    ``alpha_entry ... beta_exit`` are the bin's own counters where the bin answers and the
    whole-day counters elsewhere; ``observations`` the bin's observation count where it
    answers (for the evidence gate) and the whole-day count elsewhere; ``fallback`` True where
    the whole-day chain answers.
    """

    alpha_entry: np.ndarray
    beta_entry: np.ndarray
    alpha_exit: np.ndarray
    beta_exit: np.ndarray
    observations: np.ndarray
    fallback: np.ndarray


class TimeBins:
    """Per-bin chain counters of the cells that saw events, and the interval bookkeeping.

    Attributes:
        bins, period, utc_offset: the binning (count, s, s).
        slot: ``(H, W)`` int32 per cell of the window: its row in ``counts``, -1 (no bins)
            or -2 (bins dropped: alike; revived when later evidence differs).
        seen: ``(H, W, ceil(K / 8))`` uint8 bit ``b`` set where a cell without a slot was
            observed in bin ``b`` (the bins its observations before its first event are
            attributed to when it gets a slot; cleared then).
        counts: ``(S, K, 4)`` counters (``alpha_entry, beta_entry, alpha_exit, beta_exit``,
            prior 1) of the ``S`` slotted cells in each of the ``K`` bins.
        scans: ``(K,)`` int64 scans integrated per bin.
        first_time, last_time: Unix times (s) of the first and last scan integrated (NaN
            before any).
    """

    def __init__(self, bins: int, period: float, utc_offset: float, shape: tuple[int, int],
                 count_dtype: str = "float32", *, recency: bool = True,
                 n_limit: float = 10000.0, eta: float = 1.0,
                 limit_eta: float | None = None) -> None:
        self.bins = int(bins)
        self.period = float(period)
        self.utc_offset = float(utc_offset)
        self.dtype = np.dtype(count_dtype)
        self.recency = recency
        self.n_limit = float(n_limit)
        self.eta = float(eta)
        #: forgetting of the inactive pair on updates where the active pair is at ``n_limit``
        #: (``eta`` under ``every_update``; the config's ``eta`` under ``at_limit``)
        self.limit_eta = float(eta if limit_eta is None else limit_eta)
        self.slot = np.full(shape, -1, np.int32)
        self.seen = np.zeros((*shape, (self.bins + 7) // 8), np.uint8)
        self.counts = np.ones((0, self.bins, 4), self.dtype)
        self.scans = np.zeros(self.bins, np.int64)
        self.first_time = math.nan
        self.last_time = math.nan
        self._open = -1
        self._last_bin = -1
        self._obs0: np.ndarray | None = None
        self._last0: np.ndarray | None = None
        self._cnt0: np.ndarray | None = None
        self._cells0: np.ndarray | None = None

    # ------------------------------------------------------------ integration
    def bin_of(self, times: np.ndarray | float) -> np.ndarray:
        """Bin of Unix times ``times`` (s)."""
        return bin_of(times, self.bins, self.period, self.utc_offset)

    def runs(self, times: np.ndarray) -> list[tuple[int, int, int]]:
        """``(lo, hi, bin)`` runs of consecutive scans of one bin (the batch cuts)."""
        b = self.bin_of(times)
        if b.size == 0:
            return []
        cut = np.flatnonzero(np.diff(b)) + 1
        edges = [0, *cut.tolist(), b.size]
        return [(edges[n], edges[n + 1], int(b[edges[n]])) for n in range(len(edges) - 1)]

    def begin(self, state: CellState, b: int, t: float | None = None) -> None:
        """Open an interval of bin ``b`` for scans from Unix time ``t`` (s) on (closing the
        open one of another bin first). A period ended (the alike bins are dropped) when ``t``
        lies in a later period than the last scan integrated; a time stamp that steps back over
        a bin boundary ends none. Without ``t``, a bin below the last one ends a period."""
        if self._open == b:
            return
        self.close(state)
        if t is None:
            wrapped = 0 <= b < self._last_bin
        else:
            wrapped = not math.isnan(self.last_time) and math.floor(
                (t + self.utc_offset) / self.period) > math.floor(
                (self.last_time + self.utc_offset) / self.period)
        if wrapped:
            self.prune()
        self._last_bin = b
        self._open = b
        self._obs0 = state.observations.copy()
        self._last0 = state.last_state.copy()
        # the slotted cells, the pruned ones (whose interval may revive their bins) and the
        # cells that saw events in one bin only (a second bin's interval gives them a slot)
        cells = np.flatnonzero((self.slot.reshape(-1) != -1) | _eventful(state))
        self._cells0 = cells
        self._cnt0 = _gather(state, cells)

    def count_scans(self, b: int, times: np.ndarray) -> None:
        """Record ``times`` (s) as scans of bin ``b``."""
        self.scans[b] += times.size
        if times.size:
            if math.isnan(self.first_time):
                self.first_time = float(times[0])
            self.last_time = float(times[-1])

    def close(self, state: CellState) -> None:
        """Close the open interval: add the whole-day counters' change to its bin. A cell
        without a slot that saw events gets one here once a second bin observed it (until
        then its one bin's counters are its whole-day counters)."""
        if self._open < 0:
            return
        b = self._open
        assert self._obs0 is not None and self._last0 is not None
        assert self._cnt0 is not None and self._cells0 is not None
        flat_slot = self.slot.reshape(-1)
        known = np.zeros(flat_slot.size, bool)
        known[self._cells0] = True
        # cells whose first event fell in this interval
        new = np.flatnonzero((flat_slot == -1) & _eventful(state) & ~known)
        cells = np.concatenate([self._cells0, new])
        n0 = self._cells0.size
        before = np.concatenate([self._cnt0, self._unslotted_before(new)])
        after = _gather(state, cells)
        obs_flat = state.observations.reshape(-1)
        obs0 = self._obs0.reshape(-1)[cells].astype(np.float64)
        d_obs = obs_flat[cells].astype(np.float64) - obs0
        observed = d_obs > 0
        # the first observation of a never-seen cell steps no pair
        d_obs -= (obs0 == 0) & (d_obs > 0)
        last0 = self._last0.reshape(-1)[cells].astype(np.int64)
        last1 = state.last_state.reshape(-1)[cells].astype(np.int64)
        # entries minus exits over the interval: +1 free -> occupied, -1 back, else 0
        turn = np.where((last0 >= 0) & (last1 >= 0), last1 - last0, 0).astype(np.float64)
        add = self._increments(before, after, d_obs, turn)
        self._revive(cells, before, add)
        seen = self.seen.reshape(-1, self.seen.shape[-1])
        # a cell with events and no slot gets one once a second bin observed it
        waiting = np.flatnonzero((flat_slot[cells] == -1) & observed)
        bits = np.unpackbits(seen[cells[waiting]], axis=1, bitorder="little")[:, :self.bins]
        others = bits.sum(axis=1) - bits[:, b]
        slot_now = waiting[others >= 1]
        if slot_now.size:
            start = self.counts.shape[0]
            flat_slot[cells[slot_now]] = np.arange(start, start + slot_now.size,
                                                   dtype=np.int32)
            self.counts = np.concatenate(
                [self.counts, np.ones((slot_now.size, self.bins, 4), self.dtype)])
            old = slot_now[slot_now < n0]  # events before this interval, in one bin
            if old.size:
                self._attribute_counters(cells[old], before[old])
        rows = flat_slot[cells]
        live = rows >= 0
        rows, add = rows[live], add[live]
        cur = self.counts[rows, b, :].astype(np.float64) + add
        if self.recency:
            for a, bb in ((0, 1), (2, 3)):
                over = cur[:, bb] > self.n_limit
                cur[over, a] *= self.n_limit / cur[over, bb]
                cur[over, bb] = self.n_limit
        self.counts[rows, b, :] = cur.astype(self.dtype)
        first = slot_now[slot_now >= n0]  # first events in this interval
        if first.size:
            self._attribute_before(cells[first], flat_slot[cells[first]])
        # the cells still without a slot that this interval observed: mark its bin
        marked = np.flatnonzero((flat_slot == -1) & (obs_flat != self._obs0.reshape(-1)))
        if marked.size:
            seen[marked, b >> 3] |= np.uint8(1 << (b & 7))
        self._open = -1
        self._obs0 = self._last0 = self._cnt0 = self._cells0 = None

    def _attribute_counters(self, cells: np.ndarray, before: np.ndarray) -> None:
        """Give newly slotted ``cells`` that saw events before this interval the counts of
        their whole history (the whole-day counters at its start, ``before``, as one interval
        from the prior: :meth:`_increments`, which undoes forgetting as for any interval) as
        the counters of the bins their ``seen`` bits mark: one bin saw them all along (else
        they would have had a slot), so that bin's counts are the whole day's, events included
        (exact without forgetting; under forgetting counts like every other bin's, not the
        forgotten counters, which the G-test would read as fewer, other observations;
        several bits, which only a map of another rule can hold, share them equally).
        Clears the bits."""
        assert self._obs0 is not None
        seen = self.seen.reshape(-1, self.seen.shape[-1])
        bits = np.unpackbits(seen[cells], axis=1, bitorder="little")[:, :self.bins]
        seen[cells] = 0
        k = bits.sum(axis=1)
        ok = k > 0
        rows = self.slot.reshape(-1)[cells[ok]]
        upd = np.maximum(self._obs0.reshape(-1)[cells[ok]].astype(np.float64) - 1.0, 0.0)
        hist = self._increments(np.ones_like(before[ok]), before[ok], upd)
        share = hist / k[ok, None]
        cur = 1.0 + bits[ok][:, :, None] * share[:, None, :]
        self.counts[rows, :, :] = cur.astype(self.dtype)

    def _revive(self, cells: np.ndarray, before: np.ndarray, add: np.ndarray) -> None:
        """Give the pruned ``cells`` whose interval counts ``add`` differ from their whole-day
        chain at the interval's start (``before``) a fresh slot (see :data:`REVIVE_Z`): its
        bins start at the prior, so until a bin observes the cell again the whole-day chain
        answers there."""
        flat_slot = self.slot.reshape(-1)
        pr = flat_slot[cells] == -2
        if not pr.any():
            return
        b0 = before[pr]
        le = b0[:, 0] / np.maximum(b0[:, 1], 1e-12)
        lx = b0[:, 2] / np.maximum(b0[:, 3], 1e-12)
        ssum = np.clip(le + lx, 1e-3, 1.0)
        p = np.clip(le / np.maximum(le + lx, 1e-12), 0.01, 0.99)
        o, n = add[pr, 3], add[pr, 1] + add[pr, 3]
        var = n * p * (1.0 - p) * (2.0 - ssum) / ssum
        back = (n >= REVIVE_MIN_OBS) & (np.abs(o - n * p) > REVIVE_Z * np.sqrt(var))
        if not back.any():
            return
        idx = cells[pr][back]
        start = self.counts.shape[0]
        flat_slot[idx] = np.arange(start, start + idx.size, dtype=np.int32)
        self.counts = np.concatenate([self.counts, np.ones((idx.size, self.bins, 4), self.dtype)])

    def _attribute_before(self, cells: np.ndarray, rows: np.ndarray) -> None:
        """Add the observations of newly slotted ``cells`` before the interval that gave them
        their slot (``n - 1`` updates of the one state's pair for ``n`` observations: the first
        steps no pair) to the bins their ``seen`` bits mark, in equal shares; clear the bits."""
        assert self._obs0 is not None and self._last0 is not None
        seen = self.seen.reshape(-1, self.seen.shape[-1])
        bits = np.unpackbits(seen[cells], axis=1, bitorder="little")[:, :self.bins]
        seen[cells] = 0
        n = self._obs0.reshape(-1)[cells].astype(np.float64)
        last = self._last0.reshape(-1)[cells]
        k = bits.sum(axis=1)
        # all of them, also past n_limit: each bin's own recency caps what it holds
        upd = np.maximum(n - 1.0, 0.0)
        ok = (k > 0) & (upd > 0) & (last >= 0)
        if not ok.any():
            return
        share = np.where(ok, upd / np.maximum(k, 1), 0.0)
        col = np.where(last == 1, 3, 1)
        add = bits * share[:, None]
        cur = self.counts[rows, :, :].astype(np.float64)
        idx = np.arange(cells.size)
        cur[idx, :, col] = cur[idx, :, col] + add
        if self.recency:
            for a, bb in ((0, 1), (2, 3)):
                over = cur[:, :, bb] > self.n_limit
                cur[:, :, a][over] *= self.n_limit / cur[:, :, bb][over]
                cur[:, :, bb][over] = self.n_limit
        self.counts[rows, :, :] = cur.astype(self.dtype)

    def _unslotted_before(self, cells: np.ndarray) -> np.ndarray:
        """Whole-day counters at the interval's start of cells that had no slot then: seen
        ``n`` times, always in one state (they saw no event), so only that state's pair moved:
        ``beta = n`` (capped at ``n_limit``; ``alpha`` rescaled as recency does)."""
        assert self._obs0 is not None and self._last0 is not None
        out = np.ones((cells.size, 4))
        n = self._obs0.reshape(-1)[cells].astype(np.float64)
        last = self._last0.reshape(-1)[cells]
        beta = np.maximum(n, 1.0)
        alpha = np.ones(cells.size)
        if self.recency:
            over = beta > self.n_limit
            alpha[over] = (self.n_limit / (self.n_limit + 1.0)) ** (beta[over] - self.n_limit)
            beta[over] = self.n_limit
        free = last == 0
        occ = last == 1
        out[free, 0], out[free, 1] = alpha[free], beta[free]
        out[occ, 2], out[occ, 3] = alpha[occ], beta[occ]
        return out

    def _increments(self, before: np.ndarray, after: np.ndarray, d_obs: np.ndarray,
                    turn: np.ndarray | None = None) -> np.ndarray:
        """What the interval's observations added to each pair (see the module docstring;
        ``turn``: entries minus exits over the interval, from the last states)."""
        if turn is None:
            turn = np.zeros(d_obs.shape)
        d = after - before
        if not self.recency:
            return np.maximum(d, 0.0)
        # a pair at the limit at the interval's start or end (or within the few observations
        # one forgetting step takes off it) had updates that a rescale, not a count, shows
        slack = 2.0 * (1.0 + (self.n_limit - 1.0) * (1.0 - min(self.eta, self.limit_eta)))
        lim = self.n_limit * (1.0 - 1e-6) - slack
        at_e = np.maximum(before[:, 1], after[:, 1]) >= lim
        at_x = np.maximum(before[:, 3], after[:, 3]) >= lim
        if self.eta < 1.0:
            out = np.zeros_like(before)
            seen = d_obs > 0  # a cell the interval did not observe added nothing
            out[seen] = self._unforget(before[seen], after[seen], d_obs[seen])
            at = (at_e | at_x) & seen
            if not at.any():
                return out
            out[at] = self._increments_at_limit(before[at], after[at], d_obs[at], turn[at],
                                                at_e[at], at_x[at])
            return out
        out = np.maximum(d, 0.0)  # no forgetting below the limit: the change is the count
        at = (at_e | at_x) & (d_obs > 0)
        if at.any():
            out[at] = self._increments_at_limit(before[at], after[at], d_obs[at], turn[at],
                                                at_e[at], at_x[at])
        return out

    def _unforget(self, before: np.ndarray, after: np.ndarray, d_obs: np.ndarray
                  ) -> np.ndarray:
        """The interval's counts when the inactive pair forgets on every update
        (``x <- 1 + (x - 1) eta``): the change of a pair is then no count. With ``k_e`` free-
        and ``k_x`` occupied-state updates (``k_e + k_x`` the cell's new observations), a
        pair's excess over the prior 1 is ``before eta^k_other + added g(k_other)``, ``g`` the
        mean forgetting of an update spread evenly over the interval; ``k_e`` solves both
        pairs' ``beta`` equations (bisection: the misfit grows with ``k_e``), and the events
        follow from the ``alpha`` equations, kept within ``0..k``. Exact when the interval saw
        the cell in one state; the counts are always observations and events of the interval
        (so every bin's rates stay within 0..1)."""
        lg = math.log(self.eta)
        yb0, yb1 = before - 1.0, after - 1.0
        n = np.maximum(d_obs, 0.0)

        def shrink(k: np.ndarray) -> np.ndarray:
            return np.exp(lg * k)

        def mean_shrink(k: np.ndarray) -> np.ndarray:
            with np.errstate(invalid="ignore", divide="ignore"):
                g = (1.0 - np.exp(lg * k)) / (-lg * k)
            return np.where(k > 1e-9, g, 1.0)

        lo = np.zeros_like(n)
        hi = n.copy()
        for _ in range(26):  # within n / 2**26 observations
            k_e = 0.5 * (lo + hi)
            k_x = n - k_e
            r = ((yb0[:, 1] * shrink(k_x) + k_e * mean_shrink(k_x) - yb1[:, 1])
                 - (yb0[:, 3] * shrink(k_e) + k_x * mean_shrink(k_e) - yb1[:, 3]))
            up = r < 0
            lo = np.where(up, k_e, lo)
            hi = np.where(up, hi, k_e)
        k_e = 0.5 * (lo + hi)
        k_x = n - k_e
        e_e = (yb1[:, 0] - yb0[:, 0] * shrink(k_x)) / mean_shrink(k_x)
        e_x = (yb1[:, 2] - yb0[:, 2] * shrink(k_e)) / mean_shrink(k_e)
        out = np.empty_like(before)
        out[:, 0] = np.clip(e_e, 0.0, k_e)
        out[:, 1] = k_e
        out[:, 2] = np.clip(e_x, 0.0, k_x)
        out[:, 3] = k_x
        return out

    def _increments_at_limit(self, before: np.ndarray, after: np.ndarray, d_obs: np.ndarray,
                             turn: np.ndarray, at_e: np.ndarray, at_x: np.ndarray
                             ) -> np.ndarray:
        """The interval's counts where a whole-day pair is at ``n_limit`` (its ``beta`` then
        stays near the limit and is no count). Per pair, an update of the other state
        forgets it by ``f`` (``eta``; under ``at_limit`` forgetting ``limit_eta`` while the
        other pair is at the limit, else 1) and an update of its own state at the limit
        rescales it; forgetting and rescaling shrink ``alpha`` as they shrink ``beta``. The
        interval's free-state updates ``k_e`` (``k_x = n - k_e``, ``n`` its new observations)
        solve the ``beta`` equation of the pair not at the limit; each pair's events follow
        from its ``alpha`` equation, with the shrink its ``beta`` equation gives at the limit.
        Where both pairs are at the limit, ``k_e`` is the one whose events agree with the
        chain's alternation (entries minus exits = ``turn``). Events are kept within
        ``0..k``: the counts are always observations and events of the interval, so
        ``alpha <= beta`` in every bin."""
        n = np.maximum(d_obs, 0.0)
        lg_lim = math.log(self.limit_eta) if self.limit_eta < 1.0 else 0.0
        lg_eta = math.log(self.eta) if self.eta < 1.0 else 0.0
        # log forgetting per other-state update: of the free pair, of the occupied pair
        lf_e = np.where(at_x, lg_lim, lg_eta)
        lf_x = np.where(at_e, lg_lim, lg_eta)
        y0, y1 = before - 1.0, after - 1.0
        k_e = np.zeros_like(n)
        one = at_e ^ at_x
        if one.any():  # the beta equation of the pair below the limit
            k_e[one] = _solve_k_free(y0[one], y1[one], n[one], lf_e[one], lf_x[one],
                                     ~at_e[one], ~at_x[one])
        both = at_e & at_x
        if both.any():  # entries - exits grows with k_e
            nb, tb = n[both], turn[both]
            args = (y0[both], y1[both], at_e[both], at_x[both], lf_e[both], lf_x[both])
            lo = np.zeros_like(nb)
            hi = nb.copy()
            for _ in range(30):
                mid = 0.5 * (lo + hi)
                ee, ex = _limit_events(*args, mid, nb - mid)
                up = np.clip(ee, 0.0, mid) - np.clip(ex, 0.0, nb - mid) < tb
                lo = np.where(up, mid, lo)
                hi = np.where(up, hi, mid)
            k_e[both] = 0.5 * (lo + hi)
        k_x = n - k_e
        e_e, e_x = _limit_events(y0, y1, at_e, at_x, lf_e, lf_x, k_e, k_x)
        out = np.empty_like(before)
        out[:, 0] = np.clip(e_e, 0.0, k_e)
        out[:, 1] = k_e
        out[:, 2] = np.clip(e_x, 0.0, k_x)
        out[:, 3] = k_x
        return out

    def prune(self) -> int:
        """Free the slots of cells whose bins look alike with plenty of evidence (see the
        module docstring); return how many. No interval may be open."""
        assert self._open < 0
        if self.n_slots == 0:
            return 0
        f = np.maximum(self.counts[:, :, 1].astype(np.float64) - 1.0, 0.0)
        o = np.maximum(self.counts[:, :, 3].astype(np.float64) - 1.0, 0.0)
        n = f + o
        seen = (n > 0).sum(axis=1)
        g, df = _g_statistic(o, f)
        enough = max(2, math.ceil(PRUNE_MIN_BINS * self.bins))
        alike = (seen >= enough) & (n.sum(axis=1) >= PRUNE_MIN_OBS * seen) & (
            g < chi2_quantile(df, PRUNE_P))
        if not alike.any():
            return 0
        flat = self.slot.reshape(-1)
        cells = np.flatnonzero(flat >= 0)
        rows = flat[cells]
        flat[cells[alike[rows]]] = -2
        keep = np.flatnonzero(~alike)
        remap = np.full(self.n_slots, -1, np.int32)
        remap[keep] = np.arange(keep.size, dtype=np.int32)
        live = cells[~alike[rows]]
        flat[live] = remap[flat[live]]
        self.counts = np.ascontiguousarray(self.counts[keep])
        return int(alike.sum())

    def moved_to(self, old: CellState, new_window: object) -> None:
        """Follow the cell state into another window (grow, or crop with no interval open):
        the slots, and an open interval's snapshot, move with their cells."""
        from .geometry import GridWindow

        w: GridWindow = new_window  # type: ignore[assignment]
        o = old.window
        if self._open >= 0:
            assert self._obs0 is not None and self._last0 is not None
            assert self._cells0 is not None
            di, dj = o.i0 - w.i0, o.j0 - w.j0
            assert di >= 0 and dj >= 0 and di + o.width <= w.width and dj + o.height <= w.height
            obs0 = np.zeros(w.shape, self._obs0.dtype)
            last0 = np.full(w.shape, -1, self._last0.dtype)
            obs0[dj:dj + o.height, di:di + o.width] = self._obs0
            last0[dj:dj + o.height, di:di + o.width] = self._last0
            self._obs0, self._last0 = obs0, last0
            rows, cols = np.divmod(self._cells0, max(o.width, 1))
            self._cells0 = (rows + dj) * w.width + cols + di
        slot = np.full(w.shape, -1, np.int32)
        seen = np.zeros((*w.shape, self.seen.shape[-1]), np.uint8)
        i_lo, i_hi = max(o.i0, w.i0), min(o.i0 + o.width, w.i0 + w.width)
        j_lo, j_hi = max(o.j0, w.j0), min(o.j0 + o.height, w.j0 + w.height)
        if i_lo < i_hi and j_lo < j_hi:
            slot[j_lo - w.j0:j_hi - w.j0, i_lo - w.i0:i_hi - w.i0] = self.slot[
                j_lo - o.j0:j_hi - o.j0, i_lo - o.i0:i_hi - o.i0]
            seen[j_lo - w.j0:j_hi - w.j0, i_lo - w.i0:i_hi - w.i0] = self.seen[
                j_lo - o.j0:j_hi - o.j0, i_lo - o.i0:i_hi - o.i0]
        self.seen = seen
        keep = np.unique(slot[slot >= 0])
        if keep.size != self.counts.shape[0]:  # cropped: renumber the slots kept
            remap = np.full(self.counts.shape[0], -1, np.int32)
            remap[keep] = np.arange(keep.size, dtype=np.int32)
            self.counts = self.counts[keep]
            slot = np.where(slot >= 0, remap[np.maximum(slot, 0)], slot).astype(np.int32)
        self.slot = slot

    def copy(self) -> TimeBins:
        """A deep copy (an open interval stays open in the copy, sharing its snapshot, which
        neither changes)."""
        out = TimeBins(self.bins, self.period, self.utc_offset, self.slot.shape,
                       self.dtype.name, recency=self.recency, n_limit=self.n_limit,
                       eta=self.eta, limit_eta=self.limit_eta)
        out.slot = self.slot.copy()
        out.seen = self.seen.copy()
        out.counts = self.counts.copy()
        out.scans = self.scans.copy()
        out.first_time, out.last_time = self.first_time, self.last_time
        out._last_bin = self._last_bin
        out._open = self._open
        out._obs0, out._last0 = self._obs0, self._last0
        out._cnt0, out._cells0 = self._cnt0, self._cells0
        return out

    def closed(self, state: CellState) -> TimeBins:
        """The bins as they are now, the open interval counted, in a copy: reading the bins
        (queries, saves) never moves an interval's boundary, so it cannot change what later
        scans add."""
        if self._open < 0:
            return self
        out = self.copy()
        out.close(state)
        return out

    def interval_arrays(self) -> dict[str, np.ndarray]:
        """The open interval (for a checkpoint: resuming continues the build exactly; the
        ``seen`` bits are a key of every map file with bins, ``time_seen``)."""
        if self._open < 0:
            return {"time_open": np.int64(-1), "time_last_bin": np.int64(self._last_bin)}
        assert self._obs0 is not None and self._last0 is not None
        assert self._cnt0 is not None and self._cells0 is not None
        return {"time_open": np.int64(self._open), "time_last_bin": np.int64(self._last_bin),
                "time_obs0": self._obs0, "time_last0": self._last0,
                "time_cells0": self._cells0.astype(np.int64), "time_cnt0": self._cnt0}

    def restore_interval(self, data: dict[str, np.ndarray]) -> None:
        """Reopen the interval :meth:`interval_arrays` saved."""
        if "time_last_bin" in data:
            self._last_bin = int(data["time_last_bin"])
        seen = data.get("time_seen")
        if seen is not None:
            if seen.shape != self.seen.shape or seen.dtype != np.uint8:
                raise ValueError(f"time_seen must be {self.seen.shape} uint8, got "
                                 f"{seen.shape} {seen.dtype}")
            self.seen = np.ascontiguousarray(seen)
        b = int(data["time_open"]) if "time_open" in data else -1
        if b < 0:
            return
        self._open = b
        self._obs0 = np.ascontiguousarray(data["time_obs0"])
        self._last0 = np.ascontiguousarray(data["time_last0"])
        self._cells0 = np.ascontiguousarray(data["time_cells0"], np.int64)
        self._cnt0 = np.ascontiguousarray(data["time_cnt0"], np.float64)

    # ---------------------------------------------------------------- queries
    @property
    def n_slots(self) -> int:
        """Cells holding per-bin counters."""
        return int(self.counts.shape[0])

    def nbytes(self) -> int:
        """Bytes of the per-bin state (slot map and counters)."""
        return int(self.slot.nbytes + self.seen.nbytes + self.counts.nbytes
                   + self.scans.nbytes)

    def split_cells(self, p: float) -> np.ndarray:
        """``(S,)`` bool per slot: its bins differ (G-test of homogeneity at level ``p``)."""
        if self.n_slots == 0:
            return np.zeros(0, bool)
        f = np.maximum(self.counts[:, :, 1].astype(np.float64) - 1.0, 0.0)
        o = np.maximum(self.counts[:, :, 3].astype(np.float64) - 1.0, 0.0)
        g, df = _g_statistic(o, f)
        if p >= 1.0:
            return df >= 0
        return (df >= 1) & (g > chi2_quantile(df, p))

    def counters_at(self, state: CellState, b: int, p: float) -> BinnedCounters:
        """The counters answering for bin ``b`` (whole-day where the bin does not)."""
        ae = state.alpha_entry.astype(np.float64)
        be = state.beta_entry.astype(np.float64)
        ax = state.alpha_exit.astype(np.float64)
        bx = state.beta_exit.astype(np.float64)
        obs = state.observations.astype(np.int64)
        fallback = np.ones(state.window.shape, bool)
        if self.n_slots:
            flat = self.slot.reshape(-1)
            cells = np.flatnonzero(flat >= 0)
            rows = flat[cells]
            c = self.counts[rows, b, :].astype(np.float64)
            seen = (c[:, 1] + c[:, 3]) > 2.0
            use = self.split_cells(p)[rows] & seen
            cells, c = cells[use], c[use]
            for arr, k in ((ae, 0), (be, 1), (ax, 2), (bx, 3)):
                arr.reshape(-1)[cells] = c[:, k]
            obs.reshape(-1)[cells] = np.rint(c[:, 1] + c[:, 3] - 2.0).astype(np.int64)
            fallback.reshape(-1)[cells] = False
        return BinnedCounters(ae, be, ax, bx, obs, fallback)

    def cell_rates(self, state: CellState, row: int, col: int, p: float) -> np.ndarray:
        """``(K, 2)`` rates ``(lambda_entry, lambda_exit)`` answering in each bin for one cell."""
        whole = np.array([state.alpha_entry[row, col] / state.beta_entry[row, col],
                          state.alpha_exit[row, col] / state.beta_exit[row, col]], np.float64)
        out = np.tile(whole, (self.bins, 1))
        s = int(self.slot[row, col])
        if s >= 0 and self.split_cells(p)[s]:
            c = self.counts[s].astype(np.float64)
            seen = (c[:, 1] + c[:, 3]) > 2.0
            out[seen, 0] = c[seen, 0] / c[seen, 1]
            out[seen, 1] = c[seen, 2] / c[seen, 3]
        return out


def _g_statistic(o: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """G statistic of homogeneity of ``o / (o + f)`` over the bins (axis 1) and its degrees
    of freedom (observed bins - 1), per row."""
    n = f + o
    tot = n.sum(axis=1, keepdims=True)
    p_occ = o.sum(axis=1, keepdims=True) / np.maximum(tot, 1e-12)
    with np.errstate(divide="ignore", invalid="ignore"):
        g_o = np.where(o > 0, o * np.log(o / (n * p_occ)), 0.0)
        g_f = np.where(f > 0, f * np.log(f / (n * (1.0 - p_occ))), 0.0)
    return 2.0 * (g_o + g_f).sum(axis=1), (n > 0).sum(axis=1) - 1


def _eventful(state: CellState) -> np.ndarray:
    """Flat bool per cell: it was seen in both states (it saw an event). A cell seen in one
    state only has the other state's pair at the prior ``(1, 1)`` exactly (no update ever
    touched it; forgetting keeps the prior) and its own pair's ``alpha`` at most 1 (no event
    added to it; only rescaling moved it); every other observed cell saw an event, also one
    whose first event was its last observation (the pair it left counts it, the pair of its
    new state is still the prior: both pairs updated is no test of that)."""
    last = state.last_state.reshape(-1)
    ae, be = state.alpha_entry.reshape(-1), state.beta_entry.reshape(-1)
    ax, bx = state.alpha_exit.reshape(-1), state.beta_exit.reshape(-1)
    free_only = (last == 0) & (ax == 1.0) & (bx == 1.0) & (ae <= 1.0)
    occupied_only = (last == 1) & (ae == 1.0) & (be == 1.0) & (ax <= 1.0)
    return (last >= 0) & ~free_only & ~occupied_only


def _gather(state: CellState, cells: np.ndarray) -> np.ndarray:
    """``(n, 4)`` float64 whole-day counters of flat cells ``cells``."""
    return np.stack([state.alpha_entry.reshape(-1)[cells], state.beta_entry.reshape(-1)[cells],
                     state.alpha_exit.reshape(-1)[cells], state.beta_exit.reshape(-1)[cells]],
                    axis=1).astype(np.float64)


def bin_segments(t_now: float, t_future: float, bins: int, period: float, utc_offset: float
                 ) -> list[tuple[int, float]]:
    """The bins between Unix times ``t_now`` and ``t_future`` (s) as ``(bin, seconds)`` in
    order (the time spent in each bin visited; a bin visited twice appears twice)."""
    out: list[tuple[int, float]] = []
    width = period / bins
    t = float(t_now)
    while t < t_future:
        b = int(bin_of(t, bins, period, utc_offset))
        phase = (t + utc_offset) % period
        end = t + ((b + 1) * width - phase)
        if end <= t:  # rounding at a boundary
            end = t + width * 1e-9
        step = min(end, t_future) - t
        if out and out[-1][0] == b:
            out[-1] = (b, out[-1][1] + step)
        else:
            out.append((b, step))
        t += step
    return out


def _mean_shrink(lg_total: np.ndarray) -> np.ndarray:
    """Mean of ``exp`` over an even spread of ``lg_total..0`` (1 at 0)."""
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        g = (1.0 - np.exp(lg_total)) / (-lg_total)
    return np.where(lg_total < -1e-12, g, 1.0)


def _solve_k_free(y0: np.ndarray, y1: np.ndarray, n: np.ndarray, lf_e: np.ndarray,
                  lf_x: np.ndarray, use_e: np.ndarray, use_x: np.ndarray) -> np.ndarray:
    """Free-state updates ``k_e`` of ``n`` solving the ``beta`` equations of the pairs marked
    ``use_e`` / ``use_x`` (excesses ``y0 -> y1`` over the prior; ``lf_*`` log forgetting per
    other-state update): bisection, the free one's misfit grows with ``k_e``, the occupied
    one's falls."""
    lo = np.zeros_like(n)
    hi = n.copy()
    for _ in range(30):  # within n / 2**30 observations
        k_e = 0.5 * (lo + hi)
        k_x = n - k_e
        r_e = y0[:, 1] * np.exp(lf_e * k_x) + k_e * _mean_shrink(lf_e * k_x) - y1[:, 1]
        r_x = y0[:, 3] * np.exp(lf_x * k_e) + k_x * _mean_shrink(lf_x * k_e) - y1[:, 3]
        up = np.where(use_e, r_e, 0.0) - np.where(use_x, r_x, 0.0) < 0
        lo = np.where(up, k_e, lo)
        hi = np.where(up, hi, k_e)
    return 0.5 * (lo + hi)


def _limit_shrink(yb0: np.ndarray, yb1: np.ndarray, k: np.ndarray) -> np.ndarray:
    """Log shrink ``L`` of a pair at the limit over ``k`` own updates: solves
    ``yb1 = yb0 e^L + k mean(e^(L..0))`` (increasing in ``L``; the rescales' offsets of
    ``1 / n_limit`` per update are left out)."""
    lo = np.full_like(k, -60.0)
    hi = np.zeros_like(k)
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        up = yb0 * np.exp(mid) + k * _mean_shrink(mid) - yb1 < 0
        lo = np.where(up, mid, lo)
        hi = np.where(up, hi, mid)
    return 0.5 * (lo + hi)


def _limit_events(y0: np.ndarray, y1: np.ndarray, at_e: np.ndarray, at_x: np.ndarray,
                  lf_e: np.ndarray, lf_x: np.ndarray, k_e: np.ndarray, k_x: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Entries and exits of an interval with ``k_e`` / ``k_x`` updates per state: ``alpha``
    shrinks as ``beta`` does (by the other state's forgetting below the limit; at the limit
    by what keeps ``beta`` there, :func:`_limit_shrink`), events spread evenly."""
    l_e = np.where(at_e, _limit_shrink(y0[:, 1], y1[:, 1], k_e), lf_e * k_x)
    l_x = np.where(at_x, _limit_shrink(y0[:, 3], y1[:, 3], k_x), lf_x * k_e)
    return ((y1[:, 0] - y0[:, 0] * np.exp(l_e)) / _mean_shrink(l_e),
            (y1[:, 2] - y0[:, 2] * np.exp(l_x)) / _mean_shrink(l_x))
