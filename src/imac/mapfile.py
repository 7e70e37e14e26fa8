"""The map file: a versioned ``.npz`` readable with numpy alone (no pickle), written atomically.

Keys (arrays are ``[row, col]``, row 0 at the bottom):

==================  ===========================  ==========================================
key                 dtype / shape                meaning
==================  ===========================  ==========================================
alpha_entry ...     float32|float64 ``[H, W]``    the four iMac counters (SPEC 1)
last_state          int8 ``[H, W]``               -1 unknown, 0 free, 1 occupied
observations        uint32 ``[H, W]``             observations per cell
log_odds            int16 ``[H, W]``              baseline log-odds, ``nats * log_odds_scale``
log_odds_scale      float64 scalar                fixed-point scale of ``log_odds``
origin_cell         int64 ``[2]``                 lattice cell ``[i0, j0]`` of array ``[0, 0]``
resolution          float64 scalar                cell size in metres
n_scans             int64 scalar                  scans integrated
format_version      int64 scalar                  this module's :data:`FORMAT_VERSION`
config              str scalar                    the :class:`MapConfig` as JSON
time_cells          int64 ``[S]``                 (time bins) flat ``row * W + col`` of the
                                                  cells with per-bin counters, increasing
time_counts         counter dtype ``[S, K, 4]``   (time bins) their counters per bin:
                                                  ``alpha_entry, beta_entry, alpha_exit,
                                                  beta_exit``
time_pruned         int64 ``[P]``                 (time bins) flat cells whose bins were
                                                  dropped as alike (never slotted again)
time_scans          int64 ``[K]``                 (time bins) scans integrated per bin
time_span           float64 ``[2]``               (time bins) Unix times (s) of the first and
                                                  last scan (NaN when none)
time_seen           uint8 ``[H, W, ceil(K / 8)]``  (time bins, optional) bit ``b``: bin ``b``
                                                  observed the cell, which has no bins yet
                                                  (where its counters go when it gets bins;
                                                  absent: none marked)
events              int32 ``[E, 3]``              (event record) ``(lattice i, lattice j,
                                                  scan)`` per change of a cell
scan_origins        float64 ``[n_scans, 2]``      (event record, optional) the sensor's
                                                  ``(x, y)`` (m) of every scan: the
                                                  occlusion test of the objects
event_observations  uint32 ``[E]``                (event record, optional) the cell's
                                                  observations counted with the change's
                                                  own (the stays' lengths)
==================  ===========================  ==========================================

Version 2 added two optional key sets: the ``time_*`` keys (present when
``config.time_bins > 0``) and ``events`` (present when the map recorded its changes,
``config.record_events``). Files of version 1 (neither) still load, as maps without bins
and without an event record. Version 3 (session 8) added ``scan_origins`` beside the events
(version-2 files load, their objects skip the occlusion test) and the optional ``time_seen``,
and changed what the bins mean: a cell with events that one bin only observed has no bins
(its whole-day counters are that bin's; ``time_seen`` says which), so an imac that reads
version 2 only, and would take such a cell's history for one state's when it integrates on,
refuses the file as newer; files of version 2 still load (every cell with an event of theirs
has bins, no ``time_seen``: none marked). Version 3 also added ``event_observations``
beside ``events`` (files written before it still load: their stays are not known,
``IMacMap.event_observations()`` is None).
A checkpoint (:mod:`imac.checkpoint`) adds
``checkpoint_scans``, ``checkpoint_inputs`` and, with time bins, the open interval
``time_open``, ``time_last_bin``, ``time_obs0``, ``time_last0``, ``time_cells0``,
``time_cnt0``. A file holding any other member, or a grid without a cell (``0 x 0``), is
refused.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import secrets
import shutil
import tempfile
import zipfile
import zlib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .config import MapConfig
from .errors import ConfigError, MapFileError, MapSizeError
from .geometry import GridWindow
from .memory import PEAK_BYTES_PER_CELL, available_bytes
from .state import COUNTER_NAMES, LOG_ODDS_SCALE, CellState
from .timebins import TimeBins

__all__ = [
    "FORMAT_VERSION",
    "READABLE_VERSIONS",
    "atomic_write",
    "forget_temp",
    "fsync_dir",
    "load_map",
    "read_arrays",
    "register_temp",
    "remove_stale_temps",
    "save_map",
    "temp_prefix",
    "write_npz",
]

FORMAT_VERSION = 3
"""The version :func:`save_map` writes; :data:`READABLE_VERSIONS` are read."""

READABLE_VERSIONS = (1, 2, 3)

#: the dtypes each per-cell array may have (from :class:`imac.state.CellState`'s fields)
_DTYPES: dict[str, tuple[str, ...]] = {
    name: tuple(sorted({CellState.array_dtypes(c)[name].name for c in ("float32", "float64")}))
    for name in CellState.ARRAY_NAMES
}


def temp_prefix(target: Path) -> str:
    """The prefix of the temporary files written beside ``target``: ``.NAME.RANDOM.``.

    The 16 random hex digits make every writer's names its own, across processes, PID
    namespaces and hosts sharing a folder; each writer removes only the temporary files it
    made (:func:`remove_stale_temps` of its own, on failure, Ctrl-C or SIGTERM). What a
    killed (SIGKILL) process leaves stays, hidden (``.NAME.*.tmp``), for the user to remove:
    no writer can tell another's live temporary file from a dead one's.
    """
    return f".{target.name}.{secrets.token_hex(8)}."


_OWN_TEMPS: set[str] = set()
"""Temporary files and folders this process created and has not yet renamed or removed."""


def register_temp(path: str | os.PathLike[str]) -> None:
    """Note a temporary file or folder of this process (removed by :func:`remove_stale_temps`)."""
    _OWN_TEMPS.add(os.path.abspath(path))


def forget_temp(path: str | os.PathLike[str]) -> None:
    """The temporary file was renamed into place or removed."""
    _OWN_TEMPS.discard(os.path.abspath(path))


def remove_stale_temps(target: Path | None = None) -> int:
    """Remove this process's own temporary files (beside ``target``, or all of them when
    None); return how many. Other writers' temporary files are never touched."""
    folder = None if target is None else os.path.abspath(
        target.parent if str(target.parent) else Path("."))
    removed = 0
    for name in sorted(_OWN_TEMPS):
        if folder is not None and os.path.dirname(name) != folder:
            continue
        with contextlib.suppress(OSError):
            if os.path.isdir(name) and not os.path.islink(name):
                shutil.rmtree(name)
            else:
                os.unlink(name)
            removed += 1
        _OWN_TEMPS.discard(name)
    return removed


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike[str], mode: str = "wb") -> Any:
    """Open a temporary file beside ``path``; on success fsync it and rename it over ``path``.

    A crash at any moment leaves either the old file or the complete new one, never a part.
    A symlink at ``path`` is written through: the file it points to is replaced, the link
    stays. Errors name ``path``, never the temporary file.
    """
    target = Path(path)
    if target.is_symlink():
        target = Path(os.path.realpath(target))
    folder = target.parent if str(target.parent) else Path(".")
    try:
        fd, tmp = tempfile.mkstemp(prefix=temp_prefix(target), suffix=".tmp", dir=folder)
    except OSError as exc:
        raise OSError(exc.errno, exc.strerror, str(path)) from None
    register_temp(tmp)
    try:
        # mkstemp makes the file private (0600); give it the permissions open() would
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        with os.fdopen(fd, mode) as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, target)
        forget_temp(tmp)
        fsync_dir(folder)
    except OSError as exc:
        errno, why = exc.errno, exc.strerror or str(exc)
        if errno is None and _disk_full(folder):  # numpy's "N requested and M written"
            errno, why = 28, os.strerror(28)  # (checked before our file frees its blocks)
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        forget_temp(tmp)
        if exc.filename in (None, tmp):  # name the target, not the temporary file
            raise OSError(errno, why, str(path)) from None
        raise
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        forget_temp(tmp)
        raise


def _disk_full(folder: Path) -> bool:
    """True when the filesystem of ``folder`` has no block left for us (a short write's
    cause, which numpy's ``tofile`` reports without an errno)."""
    try:
        st = os.statvfs(folder)
    except OSError:
        return False
    return st.f_bavail == 0


#: config fields added after format version 1 was fixed, with the value that reproduces what
#: a map written before them meant (``door_occupancy`` 1.0: plain Table I, no door rule)
_FIELDS_ADDED_LATER: dict[str, Any] = {"door_occupancy": 1.0}


def _config_of_file(text: str) -> MapConfig:
    """The config stored in a map file; fields it predates take their old meaning."""
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ConfigError(f"config is not valid JSON: {exc}") from None
    except RecursionError:
        raise ConfigError("config JSON is nested too deeply") from None
    if isinstance(data, dict):
        for name, value in _FIELDS_ADDED_LATER.items():
            data.setdefault(name, value)
    return MapConfig.from_dict(data)


def fsync_dir(folder: str | os.PathLike[str]) -> None:
    """Make a rename in ``folder`` durable (best effort: some filesystems refuse)."""
    with contextlib.suppress(OSError):
        fd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def save_map(path: str | os.PathLike[str], state: CellState, config: MapConfig, n_scans: int,
             *, compress: bool = True, extra: dict[str, Any] | None = None,
             bins: TimeBins | None = None, events: np.ndarray | None = None,
             scan_origins: np.ndarray | None = None,
             event_obs: np.ndarray | None = None) -> None:
    """Write a map file atomically (see the module docstring for its keys).

    The file is byte-for-byte deterministic: the same map gives the same bytes (zip members
    carry a fixed timestamp). ``events`` is the event record (``(E, 3)`` int32, optional),
    ``scan_origins`` the sensor's position of every scan beside it (``(n_scans, 2)``);
    ``event_obs`` its observation counts (``(E,)`` uint32, optional, with ``events``);
    ``extra`` adds arrays under other keys (checkpoints use it);
    :func:`load_map` refuses keys other than the documented ones (module docstring).
    """
    w = state.window
    payload: dict[str, Any] = dict(state.arrays())
    payload.update(
        log_odds_scale=np.float64(LOG_ODDS_SCALE),
        origin_cell=np.array([w.i0, w.j0], dtype=np.int64),
        resolution=np.float64(w.resolution),
        n_scans=np.int64(n_scans),
        format_version=np.int64(FORMAT_VERSION),
        config=np.array(config.to_json()),
    )
    if bins is not None:
        flat = bins.slot.reshape(-1)
        cells = np.flatnonzero(flat >= 0)
        payload.update(
            time_cells=cells.astype(np.int64),
            time_counts=bins.counts[flat[cells]],
            time_pruned=np.flatnonzero(flat == -2).astype(np.int64),
            time_scans=bins.scans.astype(np.int64),
            time_span=np.array([bins.first_time, bins.last_time], np.float64),
            time_seen=bins.seen,
        )
    if events is not None:
        payload["events"] = np.ascontiguousarray(events, np.int32).reshape(-1, 3)
        if scan_origins is not None:
            payload["scan_origins"] = np.ascontiguousarray(scan_origins,
                                                           np.float64).reshape(-1, 2)
        if event_obs is not None:
            payload["event_observations"] = np.ascontiguousarray(event_obs,
                                                                 np.uint32).reshape(-1)
    for key, value in (extra or {}).items():
        if key in payload:
            raise ValueError(f"extra key {key!r} clashes with a map key")
        payload[key] = np.asarray(value)
    with atomic_write(path) as fh:
        write_npz(fh, payload, compress=compress)


def write_npz(fh: Any, arrays: dict[str, np.ndarray], *, compress: bool = True) -> None:
    """Write arrays as an ``.npz`` (what ``numpy.savez`` writes) with fixed zip timestamps."""
    method = zipfile.ZIP_DEFLATED if compress else zipfile.ZIP_STORED
    with zipfile.ZipFile(fh, mode="w", compression=method, allowZip64=True) as zf:
        for key, value in arrays.items():
            info = zipfile.ZipInfo(f"{key}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = method
            with zf.open(info, "w", force_zip64=True) as member:
                np.lib.format.write_array(member, np.asanyarray(value), allow_pickle=False)


def load_map(path: str | os.PathLike[str], *, with_bins: bool = False,
             with_events: bool = False, with_origins: bool = False) -> Any:
    """Read and validate a map file; return ``(state, config, n_scans)``, then with
    ``with_bins`` the :class:`TimeBins` (None for a map without bins), then with
    ``with_events`` the event record (``(E, 3)`` int32; None for a file without one) and its
    observation counts (``(E,)`` uint32; None for a file without them), then with
    ``with_origins`` the sensor's position of every scan (``(n_scans, 2)`` float64; None for a
    file without them).

    Raises:
        MapFileError: the file is missing, not a map, of another version, or inconsistent.
    """
    p = Path(path)
    if p.is_dir():
        raise MapFileError(f"{p}: is a folder, not a map file (.npz) or map store (.zarr)")
    if not p.is_file():
        raise MapFileError(f"{p}: no such map file")
    try:
        data = _read_members(p)
    except MapFileError:
        raise
    except (zipfile.BadZipFile, zipfile.LargeZipFile, ValueError, OSError, EOFError,
            KeyError, zlib.error, NotImplementedError, MemoryError, RuntimeError) as exc:
        # RuntimeError: an encrypted member
        raise MapFileError(f"{p}: not a map file ({type(exc).__name__}: {exc})") from None
    # arrays written on a big-endian machine (or crafted so): native order for the kernel
    data = {k: (v.astype(v.dtype.newbyteorder("=")) if v.dtype.byteorder not in ("=", "|")
                and v.dtype.byteorder != _NATIVE else v) for k, v in data.items()}
    if "format_version" not in data:
        raise MapFileError(f"{p}: not an imac map file (no format_version)")
    version = _scalar(p, data, "format_version", np.integer)
    if version not in READABLE_VERSIONS:
        newer = " (written by a newer imac)" if version > FORMAT_VERSION else ""
        raise MapFileError(
            f"{p}: map format version {version}{newer} is not supported "
            f"(this imac reads versions {', '.join(map(str, READABLE_VERSIONS))})"
        )
    missing = [k for k in (*_DTYPES, "origin_cell", "resolution", "config") if k not in data]
    if missing:
        raise MapFileError(f"{p}: map file lacks {', '.join(missing)}")
    shape = data["alpha_entry"].shape
    if len(shape) != 2:
        raise MapFileError(f"{p}: alpha_entry must be 2-D, got shape {shape}")
    if 0 in shape:
        raise MapFileError(f"{p}: an empty map ({shape[0]} x {shape[1]} cells); a map holds at "
                           "least one cell")
    if "events" in data:
        ev = data["events"]
        if ev.dtype != np.int32 or ev.ndim != 2 or ev.shape[1] != 3:
            raise MapFileError(f"{p}: events must be int32 [E, 3], got {ev.dtype} {ev.shape}")
    for name, allowed in _DTYPES.items():
        arr = data[name]
        if arr.dtype.name not in allowed:
            want = " or ".join(allowed)
            raise MapFileError(f"{p}: {name} has dtype {arr.dtype}, expected {want}")
        if arr.shape != shape:
            raise MapFileError(f"{p}: {name} has shape {arr.shape}, expected {shape}")
    if len({data[n].dtype for n in COUNTER_NAMES}) != 1:
        raise MapFileError(f"{p}: the four counters must share one dtype")
    origin = data["origin_cell"]
    if origin.shape != (2,) or not np.issubdtype(origin.dtype, np.integer):
        raise MapFileError(f"{p}: origin_cell must be two integers")
    resolution = float(_scalar(p, data, "resolution", np.floating))
    if data["config"].shape != () or data["config"].dtype.kind != "U":
        raise MapFileError(f"{p}: config must be a JSON string")
    try:
        config = _config_of_file(str(data["config"]))
    except ConfigError as exc:
        raise MapFileError(f"{p}: bad config in map file: {exc}") from None
    if not np.isclose(config.resolution, resolution, rtol=0, atol=1e-12):
        raise MapFileError(f"{p}: resolution {resolution} disagrees with its config")
    if "log_odds_scale" in data:
        scale = float(_scalar(p, data, "log_odds_scale", np.floating))
        if scale != LOG_ODDS_SCALE:
            raise MapFileError(f"{p}: log_odds_scale {scale} unsupported")
    _check_values(p, data)
    n_scans = int(_scalar(p, data, "n_scans", np.integer)) if "n_scans" in data else 0
    if not 0 <= n_scans <= _MAX_SCANS:
        raise MapFileError(f"{p}: n_scans {n_scans} outside 0..{_MAX_SCANS}")
    obs = data["observations"]
    if "n_scans" in data and obs.size and int(obs.max()) > n_scans:
        raise MapFileError(f"{p}: a cell holds {int(obs.max()):,} observations, more than the "
                           f"{n_scans:,} scans (one observation per cell and scan)")
    if not all(-_MAX_ORIGIN <= int(v) <= _MAX_ORIGIN for v in origin):
        raise MapFileError(f"{p}: origin_cell {origin.tolist()} outside +-2**40 cells")
    if not (_MIN_RESOLUTION <= resolution <= _MAX_RESOLUTION):
        raise MapFileError(f"{p}: resolution {resolution} m outside {_MIN_RESOLUTION:g}.."
                           f"{_MAX_RESOLUTION:g} m")
    window = GridWindow(int(origin[0]), int(origin[1]), shape[1], shape[0], resolution)
    state = CellState(window, **{k: np.ascontiguousarray(data[k]) for k in CellState.ARRAY_NAMES})
    bins = _bins_of(p, data, config, state) if config.time_bins > 0 else None
    out: tuple[Any, ...] = (state, config, n_scans)
    if with_bins:
        out += (bins,)
    if with_events:
        ev = data.get("events")
        if ev is not None:
            _check_events(p, ev, window, n_scans)
            ev = np.ascontiguousarray(ev)
        eo = data.get("event_observations") if ev is not None else None
        if eo is not None:
            if eo.dtype != np.uint32 or eo.shape != (ev.shape[0],):
                raise MapFileError(f"{p}: event_observations must be uint32 [{ev.shape[0]}] "
                                   f"(one per event), got {eo.dtype} {eo.shape}")
            eo = np.ascontiguousarray(eo)
        out += (ev, eo)
    if with_origins:
        org = data.get("scan_origins")
        if org is not None:
            if org.dtype != np.float64 or org.shape != (n_scans, 2) \
                    or not np.isfinite(org).all() or "events" not in data:
                raise MapFileError(f"{p}: scan_origins must be finite float64 [n_scans, 2] "
                                   f"beside events, got {org.dtype} {org.shape}")
            org = np.ascontiguousarray(org)
        out += (org,)
    return out


def _check_events(p: Path, ev: np.ndarray, window: GridWindow, n_scans: int) -> None:
    """The event record of a map file: int32 ``(E, 3)`` in the window and the scans."""
    if ev.dtype != np.int32 or ev.ndim != 2 or ev.shape[1] != 3:
        raise MapFileError(f"{p}: events must be int32 of shape (E, 3), got {ev.dtype} "
                           f"{ev.shape}")
    if ev.shape[0]:
        i, j, s = ev[:, 0], ev[:, 1], ev[:, 2]
        if (i.min() < window.i0 or i.max() >= window.i0 + window.width or j.min() < window.j0
                or j.max() >= window.j0 + window.height):
            raise MapFileError(f"{p}: events lie outside the map's window")
        if s.min() < 0 or s.max() >= max(n_scans, 1):
            raise MapFileError(f"{p}: events name scans outside 0..{n_scans - 1}")


_TIME_KEYS = ("time_cells", "time_counts", "time_pruned", "time_scans", "time_span")


def _bins_of(p: Path, data: dict[str, np.ndarray], config: MapConfig, state: CellState
             ) -> TimeBins:
    """The per-bin state of a map with ``time_bins > 0``, validated."""
    missing = [k for k in _TIME_KEYS if k not in data]
    if missing:
        raise MapFileError(f"{p}: config has time_bins={config.time_bins} but the file lacks "
                           f"{', '.join(missing)}")
    k = config.time_bins
    shape = state.window.shape
    cells, counts = data["time_cells"], data["time_counts"]
    scans, span = data["time_scans"], data["time_span"]
    n = cells.shape[0] if cells.ndim == 1 else -1
    if cells.dtype != np.int64 or n < 0 or counts.shape != (n, k, 4):
        raise MapFileError(f"{p}: time_cells / time_counts must be [S] int64 and "
                           f"[S, {k}, 4], got {cells.shape} and {counts.shape}")
    if counts.dtype != state.alpha_entry.dtype:
        raise MapFileError(f"{p}: time_counts has dtype {counts.dtype}, the counters "
                           f"{state.alpha_entry.dtype}")
    if n and (cells[0] < 0 or cells[-1] >= shape[0] * shape[1] or np.any(np.diff(cells) <= 0)):
        raise MapFileError(f"{p}: time_cells must be increasing cells of the window")
    if not np.all(np.isfinite(counts)) or np.any(counts[..., (0, 2)] < 0) or np.any(
            counts[..., (1, 3)] < 1.0 - 1e-6):
        raise MapFileError(f"{p}: time_counts holds non-finite or negative counts")
    if scans.shape != (k,) or not np.issubdtype(scans.dtype, np.integer) or np.any(scans < 0):
        raise MapFileError(f"{p}: time_scans must be {k} counts")
    if span.shape != (2,) or span.dtype != np.float64:
        raise MapFileError(f"{p}: time_span must be two float64 times")
    bins = TimeBins(k, config.time_period, config.time_utc_offset, shape,
                    state.alpha_entry.dtype.name, recency=config.recency,
                    n_limit=config.n_limit,
                    eta=(float(config.eta) if config.recency
                         and config.forgetting == "every_update" else 1.0),
                    limit_eta=float(config.eta))
    pruned = data["time_pruned"]
    if pruned.ndim != 1 or pruned.dtype != np.int64 or (pruned.size and (
            pruned.min() < 0 or pruned.max() >= shape[0] * shape[1])):
        raise MapFileError(f"{p}: time_pruned must be [P] int64 cells of the window")
    bins.slot.reshape(-1)[pruned] = -2
    bins.slot.reshape(-1)[cells] = np.arange(n, dtype=np.int32)
    bins.counts = np.ascontiguousarray(counts)
    bins.scans = scans.astype(np.int64)
    bins.first_time, bins.last_time = float(span[0]), float(span[1])
    seen = data.get("time_seen")  # absent in files of earlier builds: no bin marked
    if seen is not None:
        if seen.shape != bins.seen.shape or seen.dtype != np.uint8:
            raise MapFileError(f"{p}: time_seen must be {list(bins.seen.shape)} uint8, got "
                               f"{list(seen.shape)} {seen.dtype}")
        bins.seen = np.ascontiguousarray(seen)
    return bins


_KNOWN_KEYS = (*_DTYPES, "log_odds_scale", "origin_cell", "resolution", "n_scans",
               "format_version", "config", *_TIME_KEYS, "events", "scan_origins",
               "event_observations")
#: optional keys beyond the map's: what checkpoints add
_OPTIONAL_KEYS = ("checkpoint_scans", "checkpoint_inputs", "time_open", "time_last_bin",
                  "time_obs0", "time_last0", "time_cells0", "time_cnt0", "time_seen")
_MAX_CONFIG_BYTES = 1 << 20
_MAX_SCANS = 2**32 - 1  # observations are uint32 and grow by at most one per scan
_MAX_ORIGIN = 2**40
_MIN_RESOLUTION, _MAX_RESOLUTION = 1e-6, 1e6
_NATIVE = "<" if np.little_endian else ">"


def read_arrays(path: str | os.PathLike[str], keys: Sequence[str]) -> dict[str, np.ndarray]:
    """Arrays ``keys`` of an ``.npz`` (those present), with the guards of :func:`load_map`."""
    p = Path(path)
    try:
        return _read_members(p, tuple(keys))
    except (zipfile.BadZipFile, ValueError, OSError, EOFError, RuntimeError) as exc:
        raise MapFileError(f"{p}: not a map file ({type(exc).__name__}: {exc})") from None


def _refuse_newer(p: Path, zf: zipfile.ZipFile, infos: dict[str, zipfile.ZipInfo]) -> None:
    """Raise the version error when the file declares a version this reader does not read
    (its members unknown here are then a newer format's, not a sign of another file)."""
    info = infos.get("format_version.npy")
    if info is None or info.file_size > 1024:
        return
    try:
        with zf.open(info) as fh:
            v = np.lib.format.read_array(fh, allow_pickle=False)
        version = int(v) if v.shape == () and np.issubdtype(v.dtype, np.integer) else None
    except (ValueError, OSError, EOFError, zipfile.BadZipFile):
        return
    if version is not None and version not in READABLE_VERSIONS:
        newer = " (written by a newer imac)" if version > FORMAT_VERSION else ""
        raise MapFileError(
            f"{p}: map format version {version}{newer} is not supported "
            f"(this imac reads versions {', '.join(map(str, READABLE_VERSIONS))})")


def _read_members(p: Path, keys: tuple[str, ...] | None = None) -> dict[str, np.ndarray]:
    """The known arrays of a map file, each checked from its ``.npy`` header before loading.

    Guards against files that are data, not maps: members that would need pickle (object
    arrays), headers declaring arrays larger than the member holds (numpy allocates the
    declared size before reading), and totals beyond half this machine's memory (zip
    bombs). A whole map (``keys`` None) with a member of no documented key is refused;
    the members of optional keys other than ``events`` and ``time_seen`` are not read.
    """
    with zipfile.ZipFile(p) as zf:
        infos = {i.filename: i for i in zf.infolist()}
        if keys is None:  # a whole map: every member must be one of the documented keys
            unknown = sorted(set(infos) - {f"{k}.npy" for k in (*_KNOWN_KEYS, *_OPTIONAL_KEYS)})
            if unknown:
                _refuse_newer(p, zf, infos)  # a newer file's new keys: say it is newer
                more = f" and {len(unknown) - 3} more" if len(unknown) > 3 else ""
                raise MapFileError(f"{p}: unknown member{'s' if len(unknown) > 1 else ''} "
                                   f"{', '.join(unknown[:3])}{more}; not an imac map file")
        plan: list[tuple[str, zipfile.ZipInfo]] = []
        total = 0
        cells = 0
        for key in (*_KNOWN_KEYS, "events", "time_seen") if keys is None else keys:
            info = infos.get(key + ".npy")
            if info is None:
                continue
            with zf.open(info) as fh:
                try:
                    version = np.lib.format.read_magic(fh)
                except ValueError as exc:
                    raise MapFileError(f"{p}: member {info.filename} is not a .npy array "
                                       f"({exc})") from None
                if version == (1, 0):
                    shape, _, dtype = np.lib.format.read_array_header_1_0(fh)
                elif version == (2, 0):
                    shape, _, dtype = np.lib.format.read_array_header_2_0(fh)
                else:
                    raise MapFileError(f"{p}: member {info.filename} has unsupported .npy "
                                       f"format version {version}")
                offset = fh.tell()
            if dtype.hasobject:
                raise MapFileError(f"{p}: {key} is an object array (it would need pickle); "
                                   "refused")
            nbytes = math.prod(shape) * dtype.itemsize
            held = info.file_size - offset
            if nbytes != held:
                raise MapFileError(f"{p}: {key} declares shape {shape} ({nbytes:,} bytes) "
                                   f"but its member holds {max(held, 0):,} bytes")
            if key == "config" and nbytes > _MAX_CONFIG_BYTES:
                raise MapFileError(f"{p}: config is {nbytes:,} bytes, not a map config")
            total += nbytes
            if key == "alpha_entry":
                cells = math.prod(shape)
            plan.append((key, info))
        memory = available_bytes()
        need = max(total, cells * PEAK_BYTES_PER_CELL)
        if need > memory:
            raise MapSizeError(f"{p}: a map of {cells:,} cells needs about {need / 1e9:.1f} GB "
                               f"to load and use ({PEAK_BYTES_PER_CELL} bytes per cell), more "
                               f"than the {memory / 1e9:.1f} GB available; refused")
        data: dict[str, np.ndarray] = {}
        for key, info in plan:
            with zf.open(info) as fh:
                data[key] = np.lib.format.read_array(fh, allow_pickle=False)
    return data


def _scalar(p: Path, data: dict[str, np.ndarray], key: str, kind: type) -> Any:
    arr = data[key]
    if arr.shape != () or not np.issubdtype(arr.dtype, kind):
        raise MapFileError(f"{p}: {key} must be a scalar of kind {kind.__name__}")
    return arr.item()


def _check_values(p: Path, data: dict[str, np.ndarray]) -> None:
    for name in COUNTER_NAMES:
        arr = data[name]
        # an alpha may underflow to 0 under recency with a tiny n_limit (it shrinks by
        # n_limit / (n_limit + 1) per capped update, SPEC 4); a beta never falls below 1
        bad = arr < 0 if name.startswith("alpha") else arr < 1
        if not np.all(np.isfinite(arr)) or np.any(bad):
            raise MapFileError(f"{p}: {name} holds non-finite or "
                               f"{'negative' if name.startswith('alpha') else 'below 1'} "
                               "counts")
    last = data["last_state"]
    if np.any((last < -1) | (last > 1)):
        raise MapFileError(f"{p}: last_state holds values outside -1, 0, 1")
    if np.any((data["observations"] == 0) & (last != -1)):
        raise MapFileError(f"{p}: cells with a last state but no observation")
