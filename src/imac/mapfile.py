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
events              int32 ``[E, 3]``              optional (version 2): the event record,
                                                  ``(lattice i, lattice j, scan)`` per change
==================  ===========================  ==========================================

Version 2 added ``events``; version-1 files load as maps without an event record.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import shutil
import socket
import tempfile
import zipfile
import zlib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .config import MapConfig
from .errors import ConfigError, MapFileError
from .geometry import GridWindow
from .state import COUNTER_NAMES, LOG_ODDS_SCALE, CellState

__all__ = ["FORMAT_VERSION", "READ_VERSIONS", "atomic_write", "fsync_dir", "load_map",
           "read_arrays", "remove_stale_temps", "save_map", "temp_prefix", "write_npz"]

FORMAT_VERSION = 2
#: versions this module reads (1: before the event record)
READ_VERSIONS = (1, 2)

#: the dtypes each per-cell array may have (from :class:`imac.state.CellState`'s fields)
_DTYPES: dict[str, tuple[str, ...]] = {
    name: tuple(sorted({CellState.array_dtypes(c)[name].name for c in ("float32", "float64")}))
    for name in CellState.ARRAY_NAMES
}


def temp_prefix(target: Path) -> str:
    """The prefix of the temporary files written beside ``target``: ``.NAME.HOST.PID.``.

    Naming the host and process lets a later write remove what a killed one left behind
    (:func:`remove_stale_temps`) without touching a write still in progress elsewhere.
    """
    return f".{target.name}.{_host()}.{os.getpid()}."


def _host() -> str:
    return socket.gethostname().replace(".", "_") or "host"


def remove_stale_temps(target: Path) -> int:
    """Remove temporary files or folders beside ``target`` that a killed process of this host
    left (its pid no longer runs); return how many. Best effort: errors are ignored."""
    folder = target.parent if str(target.parent) else Path(".")
    lead = f".{target.name}.{_host()}."
    removed = 0
    with contextlib.suppress(OSError):
        for entry in os.scandir(folder):
            name = entry.name
            if not (name.startswith(lead) and name.endswith(".tmp")):
                continue
            pid_text = name[len(lead):].split(".", 1)[0]
            if not pid_text.isdigit() or int(pid_text) == os.getpid() or _alive(int(pid_text)):
                continue
            with contextlib.suppress(OSError):
                if entry.is_dir(follow_symlinks=False):
                    shutil.rmtree(entry.path)
                else:
                    os.unlink(entry.path)
                removed += 1
    return removed


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # exists but is not ours
        return True
    return True


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike[str], mode: str = "wb") -> Any:
    """Open a temporary file beside ``path``; on success fsync it and rename it over ``path``.

    A crash at any moment leaves either the old file or the complete new one, never a part.
    A temporary file that a killed process left beside ``path`` is removed by the next write.
    """
    target = Path(path)
    folder = target.parent if str(target.parent) else Path(".")
    remove_stale_temps(target)
    fd, tmp = tempfile.mkstemp(prefix=temp_prefix(target), suffix=".tmp", dir=folder)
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
        fsync_dir(folder)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


#: config fields added after format version 1 was fixed, with the value that reproduces what
#: a map written before them meant (``door_occupancy`` 1.0: plain Table I, no door rule)
_FIELDS_ADDED_LATER: dict[str, Any] = {"door_occupancy": 1.0}


def _config_of_file(text: str) -> MapConfig:
    """The config stored in a map file; fields it predates take their old meaning."""
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ConfigError(f"config is not valid JSON: {exc}") from None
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
             events: np.ndarray | None = None) -> None:
    """Write a map file atomically (see the module docstring for its keys).

    The file is byte-for-byte deterministic: the same map gives the same bytes (zip members
    carry a fixed timestamp). ``events`` is the event record (``(E, 3)`` int32, optional);
    ``extra`` adds arrays under other keys (checkpoints use it);
    :func:`load_map` ignores keys it does not know.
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
    if events is not None:
        payload["events"] = np.ascontiguousarray(events, np.int32).reshape(-1, 3)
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


def load_map(path: str | os.PathLike[str]) -> tuple[CellState, MapConfig, int]:
    """Read and validate a map file; return ``(state, config, n_scans)``.

    Raises:
        MapFileError: the file is missing, not a map, of another version, or inconsistent.
    """
    p = Path(path)
    if not p.is_file():
        raise MapFileError(f"{p}: no such map file")
    try:
        data = _read_members(p)
    except MapFileError:
        raise
    except (zipfile.BadZipFile, zipfile.LargeZipFile, ValueError, OSError, EOFError,
            KeyError, zlib.error, NotImplementedError, MemoryError) as exc:
        raise MapFileError(f"{p}: not a map file ({type(exc).__name__}: {exc})") from None
    if "format_version" not in data:
        raise MapFileError(f"{p}: not an imac map file (no format_version)")
    version = _scalar(p, data, "format_version", np.integer)
    if version not in READ_VERSIONS:
        newer = " (written by a newer imac)" if version > FORMAT_VERSION else ""
        raise MapFileError(
            f"{p}: map format version {version}{newer} is not supported "
            f"(this imac reads version {FORMAT_VERSION})"
        )
    missing = [k for k in (*_DTYPES, "origin_cell", "resolution", "config") if k not in data]
    if missing:
        raise MapFileError(f"{p}: map file lacks {', '.join(missing)}")
    shape = data["alpha_entry"].shape
    if len(shape) != 2:
        raise MapFileError(f"{p}: alpha_entry must be 2-D, got shape {shape}")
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
    if n_scans < 0:
        raise MapFileError(f"{p}: n_scans {n_scans} is negative")
    window = GridWindow(int(origin[0]), int(origin[1]), shape[1], shape[0], resolution)
    state = CellState(window, **{k: np.ascontiguousarray(data[k]) for k in CellState.ARRAY_NAMES})
    return state, config, n_scans


_KNOWN_KEYS = (*_DTYPES, "log_odds_scale", "origin_cell", "resolution", "n_scans",
               "format_version", "config")
_MAX_CONFIG_BYTES = 1 << 20


def _memory_bytes() -> int:
    try:
        return int(os.sysconf("SC_PHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):  # pragma: no cover - not POSIX
        return 1 << 40


def read_arrays(path: str | os.PathLike[str], keys: Sequence[str]) -> dict[str, np.ndarray]:
    """Arrays ``keys`` of an ``.npz`` (those present), with the guards of :func:`load_map`."""
    p = Path(path)
    try:
        return _read_members(p, tuple(keys))
    except (zipfile.BadZipFile, ValueError, OSError, EOFError) as exc:
        raise MapFileError(f"{p}: not a map file ({type(exc).__name__}: {exc})") from None


def _read_members(p: Path, keys: tuple[str, ...] | None = None) -> dict[str, np.ndarray]:
    """The known arrays of a map file, each checked from its ``.npy`` header before loading.

    Guards against files that are data, not maps: members that would need pickle (object
    arrays), headers declaring arrays larger than the member holds (numpy allocates the
    declared size before reading), and totals beyond half this machine's memory (zip
    bombs). Members of unknown keys are not read.
    """
    with zipfile.ZipFile(p) as zf:
        infos = {i.filename: i for i in zf.infolist()}
        plan: list[tuple[str, zipfile.ZipInfo]] = []
        total = 0
        for key in _KNOWN_KEYS if keys is None else keys:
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
            plan.append((key, info))
        memory = _memory_bytes()
        if total > memory // 2:
            raise MapFileError(f"{p}: declares {total / 1e9:.1f} GB of arrays, more than half "
                               f"this machine's memory ({memory / 1e9:.1f} GB); refused")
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
        bad = arr < 0 if name.startswith("alpha") else arr <= 0
        if not np.all(np.isfinite(arr)) or np.any(bad):
            raise MapFileError(f"{p}: {name} holds non-finite or "
                               f"{'negative' if name.startswith('alpha') else 'non-positive'} "
                               "counts")
    last = data["last_state"]
    if np.any((last < -1) | (last > 1)):
        raise MapFileError(f"{p}: last_state holds values outside -1, 0, 1")
    if np.any((data["observations"] == 0) & (last != -1)):
        raise MapFileError(f"{p}: cells with a last state but no observation")
