"""The build pipeline: logs and bags in, a saved map out (what ``imac build`` runs).

Reads the inputs through :mod:`imac.io` (a batch ahead, in a thread, when it may use a second
core), integrates them into an :class:`imac.IMacMap`, writes snapshots at given scan counts,
checkpoints periodically and on Ctrl-C (:mod:`imac.checkpoint`), resumes from a checkpoint,
and saves the (cropped) map.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import shutil
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .config import MapConfig
from .errors import ConfigError, ImacError, MapSizeError, OutputError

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
              checkpoint_every: int = 0, resume: Path | None = None,
              write_config: bool = True,
              observer: Callable[[IMacMap, Any, Any], None] | None = None,
              observe_every: int = 0, tile: int | None = None,
              read_files: Sequence[Path] = ()) -> IMacMap:
    """Build a map from logs/bags and save it (and snapshots); the library side of ``build``.

    Outputs are all or none: the map, its effective configuration ``MAP.config.json``
    (``write_config``) and the snapshots ``MAP_scanN.npz`` are staged under temporary names
    and renamed into place together at the end; a failure or interruption leaves none of
    them (and no temporary file). Before the first scan is read every output path is checked:
    none may be an input or another output, and each must be writable
    (:func:`imac.paths.check_outputs`).

    With ``checkpoint``, the whole state is saved there every ``checkpoint_every`` scans and
    on Ctrl-C or SIGTERM (then :class:`Interrupted` is raised); ``resume`` continues from such
    a file and gives the byte-identical map of an uninterrupted build. The checkpoint holds
    the config, the reader options, the format, the inputs' names and sizes and a hash of
    the scans integrated so far; a resume that differs in any of them is refused.
    ``progress`` is called with the scan count after every batch; ``echo`` receives the
    summary lines and ``warn`` (default: ``echo``) the readers' warnings.
    ``read_files`` are further files the command read (``--config FILE``): no output may be
    one of them.
    ``observer(map, poses, batch)`` is called every ``observe_every`` scans (and after the
    last one) with the live map, the ``(K, 3)`` poses integrated since its previous call and
    the packed batch that ends with the latest scan (``imac build --rerun``,
    :mod:`imac.live`).

    Raises:
        OutputError: an output path collides with an input or another output, or cannot be
            written.
        ImacError: unreadable inputs, a map beyond its budget, a checkpoint of other inputs
            or options.
    """
    import signal
    import threading
    import warnings

    from .checkpoint import input_identity, load_checkpoint, save_checkpoint
    from .io import iter_batches, open_many, read_ahead
    from .map import IMacMap
    from .mapfile import forget_temp, register_temp, temp_prefix
    from .paths import check_outputs, resolved_target

    echo = echo or (lambda s: None)
    warn = warn or echo
    paths = [Path(p) for p in paths]
    output = Path(output)
    if checkpoint_every < 0:
        raise ConfigError(f"checkpoint_every must be >= 0 scans, got {checkpoint_every}")
    if any(int(s) <= 0 for s in snapshots):
        raise ConfigError(f"snapshot counts must be positive, got {list(snapshots)}")
    cfg_path = output.with_suffix(".config.json")
    snap_paths = {int(s): output.with_name(f"{output.stem}_scan{int(s)}.npz")
                  for s in snapshots}
    outs: list[tuple[str, Path]] = [("output", output)]
    if write_config:
        outs.append(("config file", cfg_path))
    outs += [(f"snapshot {s}", p) for s, p in sorted(snap_paths.items())]
    if checkpoint is not None:
        outs.append(("checkpoint", Path(checkpoint)))
    if resume is not None:
        outs.append(("resume", Path(resume)))
    # the resume file is read, and may be the checkpoint it continues; nothing else
    check_outputs([o for o in outs if o[0] != "resume"],
                  inputs=[*paths, *(Path(f) for f in read_files)])
    if resume is not None:
        for role, p in outs:
            if role not in ("resume", "checkpoint") and _same(p, resume):
                raise OutputError(f"{p}: the {role} is the resume file {resume}")
        for q in paths:
            if _same(q, resume):
                raise OutputError(f"{resume}: the resume file is the input {q}")
    inputs = input_identity(paths)
    options = _normalized_options(reader_options, fmt)
    source = open_many([str(p) for p in paths], format=fmt, **reader_options)
    hashing = checkpoint is not None or resume is not None
    digest = _ScanHash()
    skip = 0
    expect_hash = ""
    if resume is not None:
        m, saved = load_checkpoint(resume)
        if saved.get("inputs") != inputs:
            raise ImacError(f"{resume}: checkpoint of other inputs ({saved.get('inputs')}), "
                            f"not {inputs}")
        if saved.get("options") != options:
            raise ImacError(f"{resume}: checkpoint was built with other reader options "
                            f"({saved.get('options')}, now {options}); resume with the same "
                            "options")
        if m.config != config:
            raise ImacError(f"{resume}: checkpoint was built with another config; resume "
                            "with the same options")
        skip = m.n_scans
        expect_hash = str(saved.get("scan_hash", ""))
        echo(f"resuming from {resume} after {skip:,} scans")
    else:
        m = IMacMap(config)
    t0 = time.perf_counter()
    last_time = None  # of the last scan integrated (a Zarr store keeps it for --update)
    pending = [s for s in sorted(snap_paths) if s > skip]
    staged: list[tuple[Path, Path]] = []  # (temporary file, target), renamed at the end
    output.parent.mkdir(parents=True, exist_ok=True)
    resolved_target(output).parent.mkdir(parents=True, exist_ok=True)

    if checkpoint is not None:
        Path(checkpoint).parent.mkdir(parents=True, exist_ok=True)

    def stage(target: Path) -> Path:
        # beside the file a symlinked target leads to: the final rename stays on one device
        real = resolved_target(target)
        tmp = real.parent / f"{temp_prefix(real)}staged.tmp"
        register_temp(tmp)
        staged.append((tmp, target))
        return tmp

    from .zarrstore import is_store, save_store

    def save_staged(mm: IMacMap, target: Path) -> None:
        try:
            if is_store(target):  # a Zarr store (a folder) of ``tile``-cell chunks
                from .fleet.engine import DEFAULT_TILE

                save_store(stage(target), mm.state, mm.config, mm.n_scans,
                           tile=tile or DEFAULT_TILE, last_time=last_time,
                           events=mm.events() if mm.has_events else None,
                           scan_origins=mm.scan_origins(),
                           event_obs=mm.event_observations() if mm.has_events else None)
                return
            mm.save(stage(target))
        except OSError as exc:  # name the target, not the staged file
            raise OSError(exc.errno, exc.strerror or str(exc), str(target)) from None

    stop = threading.Event()
    old_handlers: dict[int, Any] = {}
    if threading.current_thread() is threading.main_thread():
        if checkpoint is not None:
            # Ctrl-C / SIGTERM only set a flag: the batch in hand is finished, so the state
            # stays whole and is checkpointed
            for sig in (signal.SIGINT, signal.SIGTERM):
                old_handlers[sig] = signal.signal(sig, lambda *_: stop.set())
        else:
            old_handlers[signal.SIGTERM] = signal.signal(signal.SIGTERM, _raise_interrupt)
    last_ckpt = m.n_scans
    seen = 0
    verified = skip == 0
    since: list[Any] = []  # poses integrated since the observer's last call
    piece = None

    def check_hash() -> None:
        if expect_hash and digest.hexdigest() != expect_hash:
            raise ImacError(f"{resume}: the inputs' first {skip:,} scans differ from the ones "
                            "the checkpoint was built from (edited file?); rebuild without "
                            "--resume")

    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                # with a second core, parsing runs a batch ahead in a thread while the kernel
                # (GIL released) integrates; on one core that thread only adds switches
                batches = iter_batches(source)
                for batch in (read_ahead(batches) if _usable_cpus() > 1 else batches):
                    if seen + batch.n_scans <= skip:  # resuming: already in the checkpoint
                        seen += batch.n_scans
                        if hashing:
                            digest.update(batch)
                        if seen == skip:
                            check_hash()
                            verified = True
                        continue
                    if seen < skip:
                        head, part = _split_at(batch, seen, [skip])
                        if hashing:
                            digest.update(head)
                        check_hash()
                        verified = True
                    else:
                        part = batch
                    if part.n_scans:  # a Zarr store keeps it, for --update
                        last_time = float(part.times[-1])
                    seen += batch.n_scans
                    n0 = m.n_scans
                    marks = sorted({*pending, *(
                        range((n0 // checkpoint_every + 1) * checkpoint_every,
                              n0 + part.n_scans + 1, checkpoint_every)
                        if checkpoint is not None and checkpoint_every > 0 else ()), *(
                        range((n0 // observe_every + 1) * observe_every,
                              n0 + part.n_scans + 1, observe_every)
                        if observer is not None and observe_every > 0 else ())})
                    for piece in _split_at(part, n0, marks):
                        if hashing:
                            digest.update(piece)
                        m.integrate_arrays(*piece.arrays(), times=piece.times)
                        if observer is not None:
                            since.append(piece.poses)
                            if observe_every > 0 and m.n_scans % observe_every == 0:
                                observer(m, _stacked(since), piece)
                                since.clear()
                        if pending and m.n_scans >= pending[0]:
                            snap = snap_paths[pending.pop(0)]
                            save_staged(m.cropped() if crop else m, snap)
                        if checkpoint is not None and (stop.is_set() or (
                                checkpoint_every > 0 and m.n_scans % checkpoint_every == 0
                                and m.n_scans != last_ckpt)):
                            save_checkpoint(checkpoint, m, _identity(inputs, options, digest))
                            last_ckpt = m.n_scans
                        if stop.is_set():
                            raise Interrupted(
                                f"interrupted after {m.n_scans:,} scans; checkpoint "
                                f"{checkpoint} (resume with --resume {checkpoint})")
                    if progress is not None:
                        progress(m.n_scans)
                if not verified:
                    raise ImacError(f"{resume}: the inputs hold {seen:,} scans, fewer than "
                                    f"the {skip:,} the checkpoint was built from")
            except (MapSizeError, ValueError) as exc:
                if isinstance(exc, ImacError) and not isinstance(exc, MapSizeError):
                    raise
                where = (str(paths[0]) if len(paths) == 1
                         else "inputs " + ", ".join(map(str, paths)))
                raise ImacError(f"{where}: {exc}") from None
            except KeyboardInterrupt:
                if checkpoint is not None:
                    save_checkpoint(checkpoint, m, _identity(inputs, options, digest))
                    raise Interrupted(f"interrupted after {m.n_scans:,} scans; checkpoint "
                                      f"{checkpoint} (resume with --resume {checkpoint})"
                                      ) from None
                raise
            finally:
                for sig, h in old_handlers.items():
                    signal.signal(sig, h)
            if observer is not None and since:
                observer(m, _stacked(since), piece)
            for w in caught:
                warn(f"imac: warning: {w.message}")
        if m.n_scans == 0:
            raise ImacError(f"{', '.join(map(str, paths))}: no usable scan")
        if m.layer("observations").max(initial=0) == 0:
            raise ImacError(f"{', '.join(map(str, paths))}: {m.n_scans:,} scans but no "
                            "usable reading (all readings 0, NaN or below range_min?); "
                            "no map written")
        out = m.cropped() if crop else m
        save_staged(out, output)
        if write_config:
            from .mapfile import atomic_write

            with atomic_write(stage(cfg_path), "w") as fh:
                json.dump(out.config.to_dict(), fh, indent=2, sort_keys=True)
                fh.write("\n")
        # all renamed, or (on failure) all removed below: the map last
        staged.sort(key=lambda st: st[1] == output)
        _commit_all(staged, roles={p: r for r, p in outs})
    except BaseException:
        for tmp, _ in staged:
            if not os.path.lexists(tmp):
                forget_temp(tmp)
                continue
            if tmp.is_dir():
                shutil.rmtree(tmp, ignore_errors=True)
            with contextlib.suppress(OSError):
                os.unlink(tmp)
            forget_temp(tmp)
        raise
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
    for s in sorted(snap_paths):
        if s <= m.n_scans and s > skip:
            echo(f"snapshot -> {snap_paths[s]}")
    if pending:
        echo(f"snapshots never reached (only {m.n_scans} scans): {pending}")
    if checkpoint is not None and Path(checkpoint).exists():
        # kept on purpose: it is the build's last periodic state, and --resume from it
        # reproduces this map byte for byte (what the resume guarantees are tested with)
        echo(f"checkpoint {checkpoint} kept (the state at its last periodic save; "
             "the map is complete: delete it when no longer needed)")
    return out


def _same(a: Path, b: Path) -> bool:
    from .paths import same_path

    return same_path(a, b)


def _raise_interrupt(*_: Any) -> None:
    """SIGTERM without a checkpoint: unwind like Ctrl-C (temporary files removed)."""
    raise KeyboardInterrupt


def _normalized_options(options: dict[str, Any], fmt: str | None) -> dict[str, Any]:
    """The reader options as JSON would store them (tuples become lists), with the format."""
    out = json.loads(json.dumps(options, sort_keys=True, default=str))
    out["format"] = fmt
    return out


def _identity(inputs: list[dict[str, Any]], options: dict[str, Any], digest: _ScanHash
              ) -> dict[str, Any]:
    return {"inputs": inputs, "options": options, "scan_hash": digest.hexdigest()}


class _ScanHash:
    """A hash of the scans integrated so far, independent of how they were batched: one
    stream per array (poses, beam counts, angles, ranges after the cut-off, limits)."""

    def __init__(self) -> None:
        import hashlib

        self._h = [hashlib.blake2b(digest_size=16) for _ in range(6)]

    def update(self, batch: Any) -> None:
        import numpy as np

        arrays = (batch.poses, np.diff(batch.offsets), batch.angles, batch.ranges,
                  batch.range_min, batch.range_max)
        for h, a in zip(self._h, arrays, strict=True):
            h.update(np.ascontiguousarray(a).tobytes())

    def hexdigest(self) -> str:
        return "".join(h.hexdigest() for h in self._h)


def _usable_cpus() -> int:
    """The CPUs this process may run on (its affinity mask, e.g. under ``taskset``)."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # not on Linux
        return os.cpu_count() or 1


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


def _stacked(poses: Sequence[Any]) -> Any:
    import numpy as np

    return np.concatenate(poses) if len(poses) > 1 else poses[0]


def _source_stats(source: Any) -> dict[str, Any]:
    """Scans read, bad lines/messages skipped (by reason) and other messages ignored."""
    st = source.stats
    benign = {"blank", "comment", "unknown"}
    bad = {k: int(v) for k, v in st.skipped.items()
           if k not in benign and not (k.isupper() and k.isalnum())}
    ignored = int(sum(st.skipped.values())) - sum(bad.values())
    return {"scans": int(st.scans), "skipped": sum(bad.values()), "reasons": bad,
            "ignored": ignored, "nohit_range": float(getattr(st, "nohit_range", math.inf))}


def _commit_all(staged: list[tuple[Path, Path]], roles: dict[Path, str]) -> None:
    """Rename staged files over their targets, all or none.

    Every target is checked again first (it may have changed since the check before the first
    scan: a folder made where a file goes). Each old version is renamed aside (a hidden
    temporary name beside it) before the new one takes its place; the old versions are
    removed only after every rename succeeded, and a failed rename puts back what was done.
    Errors name the target, never a temporary file.
    """
    from .mapfile import forget_temp, fsync_dir, register_temp, temp_prefix
    from .paths import resolved_target
    from .zarrstore import is_store

    plan = []
    for tmp, target in staged:
        role = roles.get(target, "output")
        real = resolved_target(target)
        store = tmp.is_dir()
        if real.is_dir() and not (store and is_store(real)):
            raise OutputError(f"{target}: cannot write the {role}: it is a folder now")
        if os.path.lexists(real) and not real.is_dir() and store:
            raise OutputError(f"{target}: cannot write the {role}: a file is there now")
        if not real.parent.is_dir() or not os.access(real.parent, os.W_OK | os.X_OK):
            raise OutputError(f"{target}: cannot write the {role}: {real.parent} is not a "
                              "writable folder")
        plan.append((tmp, target, real, role))
    done: list[tuple[Path, Path | None]] = []  # (target renamed into place, its old version)
    try:
        for tmp, target, real, role in plan:
            old = None
            try:
                if os.path.lexists(real):
                    old = real.parent / f"{temp_prefix(real)}old.tmp"
                    register_temp(old)
                    os.replace(real, old)
                os.replace(tmp, real)
            except OSError as exc:
                if old is not None and os.path.lexists(old) and not os.path.lexists(real):
                    with contextlib.suppress(OSError):
                        os.replace(old, real)
                        forget_temp(old)
                raise OutputError(f"{target}: cannot write the {role}: "
                                  f"{exc.strerror or exc}") from None
            forget_temp(tmp)
            done.append((real, old))
    except BaseException:
        for real, old in reversed(done):  # put back the old versions (or no file)
            with contextlib.suppress(OSError):
                if real.is_dir() and not real.is_symlink():
                    shutil.rmtree(real)
                else:
                    os.unlink(real)
                if old is not None:
                    os.replace(old, real)
                    forget_temp(old)
        raise
    for _, old in done:
        if old is not None:
            with contextlib.suppress(OSError):
                if old.is_dir() and not old.is_symlink():
                    shutil.rmtree(old)
                else:
                    os.unlink(old)
            forget_temp(old)
    for folder in {real.parent for real, _ in done}:
        with contextlib.suppress(OSError):
            fsync_dir(folder)
