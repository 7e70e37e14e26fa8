"""The build pipeline: logs and bags in, a saved map out (what ``imac build`` runs).

Reads the inputs through :mod:`imac.io` (a batch ahead, in a thread, when it may use a second
core), integrates them into an :class:`imac.IMacMap`, writes snapshots at given scan counts,
checkpoints periodically and on Ctrl-C (:mod:`imac.checkpoint`), resumes from a checkpoint,
and saves the (cropped) map.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .config import MapConfig
from .errors import ImacError, MapSizeError

if TYPE_CHECKING:
    from .map import IMacMap

__all__ = ["Interrupted", "build_map"]


class Interrupted(Exception):
    """Ctrl-C during a build, after the checkpoint (if any) was written."""


def build_map(paths: Sequence[Path], output: Path, config: MapConfig, *,
              reader_options: dict[str, Any], fmt: str | None = None,
              snapshots: Sequence[int] = (), crop: bool = True,
              progress: Callable[[int], None] | None = None,
              echo: Callable[[str], None] | None = None,
              warn: Callable[[str], None] | None = None, checkpoint: Path | None = None,
              checkpoint_every: int = 0, resume: Path | None = None) -> IMacMap:
    """Build a map from logs/bags and save it (and snapshots); the library side of ``build``.

    With ``checkpoint``, the whole state is saved there every ``checkpoint_every`` scans and
    on Ctrl-C (then :class:`Interrupted` is raised); ``resume`` continues from such a file and
    gives the byte-identical map of an uninterrupted build. ``progress`` is called with the
    scan count after every batch; ``echo`` receives the summary lines and ``warn`` (default:
    ``echo``) the readers' warnings.
    """
    import signal
    import threading
    import warnings

    from .checkpoint import input_identity, load_checkpoint, save_checkpoint
    from .io import iter_batches, open_many, prefetch
    from .map import IMacMap

    echo = echo or (lambda s: None)
    warn = warn or echo
    inputs = input_identity(paths)
    source = open_many([str(p) for p in paths], format=fmt, **reader_options)
    skip = 0
    if resume is not None:
        m, saved = load_checkpoint(resume)
        if saved != inputs:
            raise ImacError(f"{resume}: checkpoint of other inputs ({saved}), not {inputs}")
        if m.config != config:
            raise ImacError(f"{resume}: checkpoint was built with another config; resume "
                            "with the same options")
        skip = m.n_scans
        echo(f"resuming from {resume} after {skip:,} scans")
    else:
        m = IMacMap(config)
    t0 = time.perf_counter()
    pending = [s for s in snapshots if s > skip]
    written: list[Path] = []
    output.parent.mkdir(parents=True, exist_ok=True)
    stop = threading.Event()
    old_handler = None
    if checkpoint is not None and threading.current_thread() is threading.main_thread():
        # Ctrl-C only sets a flag: the batch in hand is finished, so the state stays whole
        old_handler = signal.signal(signal.SIGINT, lambda *_: stop.set())
    last_ckpt = m.n_scans
    seen = 0
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            # with a second core, parsing runs a batch ahead in a thread while the kernel (GIL
            # released) integrates; on one core that thread only adds switches (measured)
            batches = iter_batches(source)
            for batch in (prefetch(batches) if _usable_cpus() > 1 else batches):
                if seen + batch.n_scans <= skip:  # resuming: already in the checkpoint
                    seen += batch.n_scans
                    continue
                part = _split_at(batch, seen, [skip])[-1] if seen < skip else batch
                seen += batch.n_scans
                n0 = m.n_scans
                marks = sorted({*pending, *(
                    range((n0 // checkpoint_every + 1) * checkpoint_every,
                          n0 + part.n_scans + 1, checkpoint_every)
                    if checkpoint is not None and checkpoint_every > 0 else ())})
                for piece in _split_at(part, n0, marks):
                    m.integrate_arrays(*piece.arrays(), times=piece.times)
                    if pending and m.n_scans >= pending[0]:
                        snap = output.with_name(f"{output.stem}_scan{pending.pop(0)}.npz")
                        (m.cropped() if crop else m).save(snap)
                        written.append(snap)
                    if checkpoint is not None and (stop.is_set() or (
                            checkpoint_every > 0 and m.n_scans % checkpoint_every == 0
                            and m.n_scans != last_ckpt)):
                        save_checkpoint(checkpoint, m, inputs)
                        last_ckpt = m.n_scans
                    if stop.is_set():
                        raise Interrupted(f"interrupted after {m.n_scans:,} scans; checkpoint "
                                          f"{checkpoint} (resume with --resume {checkpoint})")
                if progress is not None:
                    progress(m.n_scans)
        except (MapSizeError, ValueError) as exc:
            _remove(written)  # a failed build leaves no output behind
            where = str(paths[0]) if len(paths) == 1 else "inputs " + ", ".join(map(str, paths))
            raise ImacError(f"{where}: {exc}") from None
        except ImacError:
            _remove(written)
            raise
        except KeyboardInterrupt:
            if checkpoint is not None:
                save_checkpoint(checkpoint, m, inputs)
                raise Interrupted(f"interrupted after {m.n_scans:,} scans; checkpoint "
                                  f"{checkpoint} (resume with --resume {checkpoint})") from None
            raise
        finally:
            if old_handler is not None:
                signal.signal(signal.SIGINT, old_handler)
        for w in caught:
            warn(f"imac: warning: {w.message}")
    if m.n_scans == 0:
        raise ImacError(f"{', '.join(map(str, paths))}: no usable scan")
    out = m.cropped() if crop else m
    out.save(output)
    dt = time.perf_counter() - t0
    stats = _source_stats(source)
    rows, cols = out.shape
    observed = int((out.layer("observations") > 0).sum())
    why = ", ".join(f"{k} {v}" for k, v in stats["reasons"].items())
    echo(f"read {stats['scans']:,} scans from {len(paths)} file(s) in {dt:.1f} s "
         f"({m.n_scans / max(dt, 1e-9):,.0f} scans/s); {stats['skipped']:,} bad lines/messages "
         f"skipped{f' ({why})' if why else ''}; {stats['ignored']:,} other messages ignored")
    if math.isfinite(stats["nohit_range"]):
        echo(f"no-hit cut-off {stats['nohit_range']:g} m: readings at or beyond it are no "
             "returns (--nohit-range to change it)")
    echo(f"map {cols} x {rows} cells at {out.resolution} m ({observed:,} observed), "
         f"extent x {out.extent[0]:.2f}..{out.extent[1]:.2f} m, "
         f"y {out.extent[2]:.2f}..{out.extent[3]:.2f} m -> {output}")
    for s in written:
        echo(f"snapshot -> {s}")
    if pending:
        echo(f"snapshots never reached (only {m.n_scans} scans): {pending}")
    return out


def _usable_cpus() -> int:
    """The CPUs this process may run on (its affinity mask, e.g. under ``taskset``)."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # not on Linux
        return os.cpu_count() or 1


def _remove(files: Sequence[Path]) -> None:
    for f in files:
        f.unlink(missing_ok=True)


def _split_at(batch: Any, done: int, marks: Sequence[int]) -> list[Any]:
    """Cut a packed batch so that every scan count in ``marks`` falls on a boundary."""
    from .io import Batch

    cuts = [c - done for c in marks if done < c < done + batch.n_scans]
    if not cuts:
        return [batch]
    parts = []
    lo = 0
    for hi in [*cuts, batch.n_scans]:
        a, b = int(batch.offsets[lo]), int(batch.offsets[hi])
        parts.append(Batch(batch.poses[lo:hi], batch.offsets[lo:hi + 1] - a,
                           batch.angles[a:b], batch.ranges[a:b], batch.range_min[lo:hi],
                           batch.range_max[lo:hi], batch.times[lo:hi]))
        lo = hi
    return parts


def _source_stats(source: Any) -> dict[str, Any]:
    """Scans read, bad lines/messages skipped (by reason) and other messages ignored."""
    st = source.stats
    benign = {"blank", "comment", "unknown"}
    bad = {k: int(v) for k, v in st.skipped.items()
           if k not in benign and not (k.isupper() and k.isalnum())}
    ignored = int(sum(st.skipped.values())) - sum(bad.values())
    return {"scans": int(st.scans), "skipped": sum(bad.values()), "reasons": bad,
            "ignored": ignored, "nohit_range": float(getattr(st, "nohit_range", math.inf))}
