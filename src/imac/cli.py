"""The ``imac`` command: build maps from logs, inspect, export, draw, simulate, evaluate, demo.

Exit codes: 0 ok, 1 a known error (one line on stderr), 2 usage, 130 interrupted (Ctrl-C).
Heavy imports (numpy, numba, matplotlib, rosbags) happen inside the commands so that
``imac --help`` stays fast.
"""

from __future__ import annotations

import inspect
import json
import math
import os
import sys
import time
from collections.abc import Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any, Optional

import typer

from .build import Interrupted
from .config import MapConfig
from .errors import ConfigError, ImacError, OutputError

if TYPE_CHECKING:
    from .map import IMacMap

__all__ = ["app", "main"]

app = typer.Typer(
    name="imac",
    help="iMac: occupancy grid maps of a changing world, every cell a two-state Markov chain.\n\n"
    "Examples:\n\n"
    "  imac demo -o demo_output\n\n"
    "  imac build fr079_corrected.log.gz -o fr079.npz --preset paper\n\n"
    "  imac export fr079.npz --layer static_map --format ros -o fr079_static\n\n"
    "  imac localize fr079.npz later.log -o trajectory.tum\n\n"
    "  imac figures fr079.npz -o figures/",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
)


class CliError(ImacError):
    """A usage-level problem found after parsing (bad value combinations)."""


def _fail(message: str, code: int = 1) -> None:
    typer.echo(f"imac: error: {message}", err=True)
    raise typer.Exit(code)


_DEBUG = {"on": False}

#: exit status when the reader of stdout left (``| head``): what a shell reports for a
#: process ended by SIGPIPE (128 + 13), as ``cat`` is
_EXIT_PIPE = 141


def _debug() -> bool:
    return _DEBUG["on"] or bool(os.environ.get("IMAC_DEBUG"))


@contextmanager
def _known_errors() -> Any:
    """Turn the project's errors (:class:`imac.errors.ImacError`) and OS errors into one
    line and exit 1, bad option values (:class:`CliError`, :class:`ConfigError`) into exit 2,
    Ctrl-C and SIGTERM into exit 130; anything else is a bug: one line, or the traceback with
    ``imac --debug``."""
    try:
        yield
    except KeyboardInterrupt:
        typer.echo("imac: interrupted", err=True)
        raise typer.Exit(130) from None
    except Interrupted as exc:
        typer.echo(f"imac: {exc}", err=True)
        raise typer.Exit(130) from None
    except (CliError, ConfigError) as exc:
        if _debug():
            raise
        _fail(str(exc), 2)
    except ImacError as exc:
        if _debug():
            raise
        _fail(str(exc))
    except BrokenPipeError:  # the reader of our stdout left (`| head`): stop quietly
        _silence_stdout()
        raise typer.Exit(_EXIT_PIPE) from None
    except FileNotFoundError as exc:
        _fail(f"{exc.filename}: no such file or directory")
    except PermissionError as exc:
        _fail(f"{exc.filename}: permission denied")
    except OSError as exc:
        name = f"{exc.filename}: " if getattr(exc, "filename", None) else ""
        _fail(f"{name}{exc.strerror or exc}")
    except typer.Exit:
        raise
    except Exception as exc:  # a bug: one line, the traceback only on request
        if _debug():
            raise
        _fail(f"internal error: {type(exc).__name__}: {exc} (run with imac --debug for the "
              "traceback; please report it)")


@app.callback()
def _main_options(debug: bool = typer.Option(False, "--debug", help="show the traceback of "
                                             "any error (for reporting bugs)")) -> None:
    _DEBUG["on"] = debug


def _progress_enabled() -> bool:
    return sys.stderr.isatty() and not os.environ.get("CI")


def _parse_pose(text: str | None, flag: str = "--pose") -> tuple[float, float, float] | None:
    if text is None:
        return None
    try:
        x, y, th = (float(v) for v in text.split(","))
    except ValueError:
        raise CliError(f"{flag} must be X,Y,THETA (m, m, rad), got {text!r}") from None
    if not all(math.isfinite(v) for v in (x, y, th)):
        raise CliError(f"{flag} must be finite X,Y,THETA (m, m, rad), got {text!r}")
    if abs(th) > 2 * math.pi:
        typer.echo(f"imac: warning: {flag} theta {th:g} is more than 2 pi: it is in radians "
                   f"(did you mean {math.radians(th):.4f}?)", err=True)
    return (x, y, th)


def _check_number(value: float | None, flag: str, *, low: float | None = None,
                  above: bool = False, unit: str = "") -> None:
    """A bad option value is a usage error (exit 2): ``value`` must be finite and at least
    ``low`` (above it with ``above``); None (not given) passes."""
    if value is None:
        return
    ok = math.isfinite(value) and (low is None or (value > low if above else value >= low))
    if not ok:
        bound = "" if low is None else f" {'>' if above else '>='} {low:g}"
        kind = "an integer" if isinstance(value, int) else "a finite number"
        raise CliError(f"{flag} must be {kind}{bound}{f' {unit}' if unit else ''}, "
                       f"got {value!r}")


def _parse_counts(text: str | None) -> list[int]:
    if not text:
        return []
    try:
        counts = sorted({int(v) for v in text.split(",") if v.strip()})
    except ValueError:
        raise CliError(f"--snapshots must be scan counts like 20000,100000, got {text!r}") from None
    if any(c <= 0 for c in counts):
        raise CliError("--snapshots counts must be positive")
    return counts


#: the largest YAML config file read (a config has 26 short fields)
_MAX_CONFIG_FILE_BYTES = 1 << 20


def _load_yaml_config(path: Path) -> dict[str, Any]:
    """The fields of a YAML config file; numbers written as YAML 1.1 leaves them as strings
    (``1e-3``) are read as the numbers they are. Errors are one line naming the file."""
    import yaml

    from .config import _FIELD_TYPES

    if not path.is_file():
        raise ConfigError(f"{path}: not a regular file (a YAML config file is expected)")
    if path.stat().st_size > _MAX_CONFIG_FILE_BYTES:
        raise ConfigError(f"{path}: {path.stat().st_size:,} bytes, too large for a config "
                          f"file (at most {_MAX_CONFIG_FILE_BYTES:,})")
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: not UTF-8 text (byte {exc.start})") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f":{mark.line + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ConfigError(f"{path}{where}: not valid YAML: {problem}") from None
    except RecursionError:
        raise ConfigError(f"{path}: YAML nested too deeply") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: a config file must be a mapping of field: value")
    for key, value in list(data.items()):
        if _FIELD_TYPES.get(key) in (float, int) and isinstance(value, str):
            try:
                data[key] = float(value)
            except ValueError:
                raise ConfigError(f"{path}: {key} must be a number, got {value!r}") from None
    return data


# ---------------------------------------------------------------------------------- build
#: the preset `imac build` starts from: the setting measured to help (docs/EVALUATION.md)
DEFAULT_PRESET = "robust"
_PANEL = f"Map configuration (defaults of --preset {DEFAULT_PRESET})"



def _config_options() -> list[inspect.Parameter]:
    """One ``--field`` option per :class:`MapConfig` field (None = not given); the help text
    and unit come from the field's metadata, the type from its annotation."""
    import dataclasses

    from .config import _FIELD_TYPES

    params = []
    shown = MapConfig.preset(DEFAULT_PRESET)  # the defaults of `imac build`
    for f in dataclasses.fields(MapConfig):
        default = getattr(shown, f.name)
        kind: Any = _FIELD_TYPES[f.name]
        flag = f.name.replace("_", "-")
        unit = f.metadata.get("unit", "")
        text = (f.metadata.get("help", f"config field {f.name}")
                + (f" [{unit}]" if unit else "") + f" [default: {default}]")
        decls = [f"--{flag}/--no-{flag}"] if kind is bool else [f"--{flag}"]
        opt = typer.Option(None, *decls, help=text, rich_help_panel=_PANEL, show_default=False)
        params.append(inspect.Parameter(f"cfg_{f.name}", inspect.Parameter.KEYWORD_ONLY,
                                        default=opt, annotation=Optional[kind]))  # noqa: UP045
    return params


def _effective_config(preset: str, config_file: Path | None, overrides: dict[str, Any]
                      ) -> MapConfig:
    values: dict[str, Any] = MapConfig.preset(preset).to_dict()
    if config_file is not None:
        values.update(_load_yaml_config(config_file))
    values.update({k: v for k, v in overrides.items() if v is not None})
    return MapConfig.from_dict(values)


def _reader_options(pose: str | None, scan_topic: str | None, fixed_frame: str | None,
                    odom_topic: str | None, nohit_range: float | None, strict: bool,
                    fmt: str | None) -> dict[str, Any]:
    opts: dict[str, Any] = {}
    p = _parse_pose(pose)
    if p is not None:
        opts["pose"] = p
    if scan_topic:
        opts["topic"] = scan_topic
    if fixed_frame:
        opts["fixed_frame"] = fixed_frame
    if odom_topic:
        opts["odom_topic"] = odom_topic
    if nohit_range is not None:
        opts["nohit_range"] = nohit_range
    if strict:
        opts["strict"] = True
    return opts


_OPTION_FLAGS = {"pose": "--pose", "topic": "--scan-topic", "fixed_frame": "--fixed-frame",
                 "odom_topic": "--odom-topic", "nohit_range": "--nohit-range",
                 "strict": "--strict"}
"""The command-line flag of each reader option (for error messages)."""


def _flags(names: Sequence[str]) -> str:
    return ", ".join(_OPTION_FLAGS.get(n, n) for n in names)


def _split_for_bag_options(paths: Sequence[Path], fmt: str | None, opts: dict[str, Any]
                           ) -> dict[str, Any]:
    """Drop options that the chosen reader does not take, refusing ones given in error."""
    from .io import detect_format, reader_options

    kinds = {fmt or detect_format(p) for p in paths}
    # which reader takes which option: from the readers' signatures
    bag_only = reader_options("rosbag") - reader_options("carmen")
    log_only = reader_options("carmen") - reader_options("rosbag")
    if kinds == {"carmen"}:
        bad = sorted(bag_only & set(opts))
        if bad:
            raise CliError(f"option(s) {_flags(bad)} apply to ROS bags, not CARMEN logs")
    if kinds == {"rosbag"}:
        bad = sorted(log_only & set(opts))
        if bad:
            raise CliError(f"option(s) {_flags(bad)} apply to CARMEN logs, not ROS bags")
    if len(kinds) > 1 and set(opts) & (bag_only | log_only):
        raise CliError("reader options cannot be combined with a mix of logs and bags")
    return opts


def _bytes_read() -> int | None:
    """Bytes this process has read so far (Linux ``/proc/self/io`` rchar), or None."""
    try:
        with open("/proc/self/io", "rb") as fh:
            for line in fh:
                if line.startswith(b"rchar:"):
                    return int(line.split()[1])
    except (OSError, ValueError):
        return None
    return None


class _Progress:
    """A rich progress line on stderr (scans, scans/s, ETA); silent when not a TTY.

    The ETA comes from the process's read counter: the bytes read per scan since the first
    update (after any detection pre-pass of a reader) give the scans in the inputs' total
    size. It needs no cooperation from the readers; it is an estimate.
    """

    def __init__(self, enabled: bool, total_bytes: int = 0) -> None:
        self._p = None
        if enabled:
            from rich.console import Console
            from rich.progress import Progress, SpinnerColumn, TextColumn, TimeElapsedColumn

            self._p = Progress(SpinnerColumn(), TextColumn("{task.completed:,} scans"),
                               TextColumn("{task.fields[rate]}"), TimeElapsedColumn(),
                               TextColumn("{task.fields[eta]}"),
                               console=Console(stderr=True, no_color=bool(os.environ.get(
                                   "NO_COLOR"))), transient=True)
            self._task = self._p.add_task("build", total=None, rate="", eta="")
            self._t0 = time.perf_counter()
            self._total = total_bytes
            self._first: tuple[int, int] | None = None
            self._p.start()

    def update(self, n: int) -> None:
        if self._p is not None:
            dt = max(time.perf_counter() - self._t0, 1e-9)
            eta = ""
            now = _bytes_read()
            if now is not None and self._first is None:
                self._first = (n, now)
            elif now is not None and self._first is not None and self._total > 0:
                n1, r1 = self._first
                if n > n1 and now > r1:
                    scans_total = self._total * (n - n1) / (now - r1)
                    left = max(scans_total - n, 0.0) / (n / dt)
                    eta = f"ETA {int(left // 60)}:{int(left % 60):02d}"
            self._p.update(self._task, completed=n, rate=f"{n / dt:,.0f} scans/s", eta=eta)

    def close(self) -> None:
        if self._p is not None:
            self._p.stop()


def _build_command(
    logs: list[Path] = typer.Argument(..., help="CARMEN logs (.log/.clf[.gz]) or ROS bags "
                                      "(.bag, ROS2 folder, .mcap), read in order"),
    output: Optional[Path] = typer.Option(None, "-o", "--output",  # noqa: UP045
                                          help="map to write: a .npz file, or a .zarr map "
                                          "store"),
    preset: str = typer.Option(DEFAULT_PRESET, "--preset",
                               help="config preset: robust (exits-only effective events, the "
                               "calibrated setting), default (the basic model, as "
                               "MapConfig()) or paper"),
    config_file: Optional[Path] = typer.Option(None, "--config",  # noqa: UP045
                                               help="YAML file of config fields"),
    fmt: Optional[str] = typer.Option(None, "--format",  # noqa: UP045
                                      help="force the reader: carmen or rosbag"),
    pose: Optional[str] = typer.Option(None, "--pose",  # noqa: UP045
                                       help="fixed sensor pose X,Y,THETA for a laser that "
                                       "does not move (bags without TF)"),
    scan_topic: Optional[str] = typer.Option(None, "--scan-topic",  # noqa: UP045
                                             help="LaserScan topic (bags)"),
    fixed_frame: Optional[str] = typer.Option(None, "--fixed-frame",  # noqa: UP045
                                              help="TF fixed frame (bags; default map, else "
                                              "odom)"),
    odom_topic: Optional[str] = typer.Option(None, "--odom-topic",  # noqa: UP045
                                             help="nav_msgs/Odometry topic for the pose"),
    nohit_range: Optional[float] = typer.Option(None, "--nohit-range",  # noqa: UP045
                                                help="CARMEN: readings at or above this are "
                                                "no-hits [m] (default: detect)"),
    laser_offset: Optional[str] = typer.Option(None, "--laser-offset",  # noqa: UP045
                                               help="pose X,Y,THETA of the laser on the robot "
                                               "[m, m, rad] (bags without a base->laser "
                                               "transform; CARMEN FLASER lines whose pose is "
                                               "the robot's)"),
    tf_tolerance: Optional[float] = typer.Option(None, "--tf-tolerance",  # noqa: UP045
                                                 help="bags: accept scans up to this far "
                                                 "outside the TF time range [s]"),
    stamp: Optional[str] = typer.Option(None, "--stamp",  # noqa: UP045
                                        help="bags: time a scan by its 'header' stamp "
                                        "(default) or when it was 'receive'd (for header "
                                        "stamps of 0)"),
    strict: bool = typer.Option(False, "--strict", help="malformed lines are errors"),
    snapshots: Optional[str] = typer.Option(None, "--snapshots",  # noqa: UP045
                                            help="also save the map after these scan counts, "
                                            "e.g. 20000,100000,250000 (Fig. 4)"),
    crop: bool = typer.Option(True, "--crop/--no-crop",
                              help="crop the saved map to the observed cells"),
    checkpoint: Optional[Path] = typer.Option(None, "--checkpoint",  # noqa: UP045
                                              help="save the build state here every "
                                              "--checkpoint-every scans and on Ctrl-C"),
    checkpoint_every: int = typer.Option(50000, "--checkpoint-every",
                                         help="scans between checkpoints"),
    resume: Optional[Path] = typer.Option(None, "--resume",  # noqa: UP045
                                          help="continue a build from its checkpoint (same "
                                          "inputs and options)"),
    engine: str = typer.Option("local", "--engine", help="local (one process, the default) "
                               "or dask (tile by tile on a Dask cluster; needs -o MAP.zarr)"),
    workers: Optional[int] = typer.Option(None, "--workers",  # noqa: UP045
                                          help="dask: start a LocalCluster of N worker "
                                          "processes (default 2)"),
    scheduler: Optional[str] = typer.Option(None, "--scheduler",  # noqa: UP045
                                            help="dask: join the running scheduler at this "
                                            "address (tcp://HOST:PORT)"),
    tile: Optional[int] = typer.Option(None, "--tile",  # noqa: UP045
                                       help="tile side in cells of a .zarr store (default "
                                       "512)"),
    update: Optional[Path] = typer.Option(None, "--update",  # noqa: UP045
                                          help="add these logs to an existing MAP.zarr "
                                          "(their scans must be later than its last)"),
    rerun: bool = typer.Option(False, "--rerun", help="stream the layers, pose and scan to "
                               "a Rerun viewer while building (needs rerun-sdk)"),
    rerun_save: Optional[Path] = typer.Option(None, "--rerun-save",  # noqa: UP045
                                              help="write that stream to FILE.rrd (alone: "
                                              "no viewer is started)"),
    rerun_every: int = typer.Option(1000, "--rerun-every", min=1,
                                    help="scans between two logs of the layers"),
    quiet: bool = typer.Option(False, "-q", "--quiet", help="no summary"),
    **cfg: Any,
) -> None:
    """Build an iMac map from laser logs with known poses.

    Examples:

      imac build fr079_corrected.log.gz -o fr079.npz --resolution 0.05

      imac build people.bag -o people.npz --pose 0,0,0 --no-recency

      imac build warehouse.log.gz -o wh.npz --preset paper --snapshots 20000,100000

      imac build long.log.gz -o long.npz --checkpoint long.ckpt.npz   # Ctrl-C, then:

      imac build long.log.gz -o long.npz --checkpoint long.ckpt.npz --resume long.ckpt.npz

      imac build robot1.log.gz robot2.log.gz -o fleet.zarr --engine dask --workers 2

      imac build day2.log.gz --update fleet.zarr --engine dask --scheduler tcp://127.0.0.1:8786

      imac build fr079_corrected.log.gz -o fr079.npz --rerun --rerun-save fr079.rrd
    """
    with _known_errors():
        _check_number(nohit_range, "--nohit-range", low=0, above=True, unit="m")
        _check_number(tf_tolerance, "--tf-tolerance", low=0, unit="s")
        _check_number(workers, "--workers", low=1)
        _check_number(tile, "--tile", low=1, unit="cells")
        _check_number(checkpoint_every, "--checkpoint-every", low=0, unit="scans")
        overrides = {k[len("cfg_"):]: v for k, v in cfg.items()}
        config = _effective_config(preset, config_file, overrides)
        opts = _reader_options(pose, scan_topic, fixed_frame, odom_topic, nohit_range, strict,
                               fmt)
        if laser_offset is not None:
            opts["laser_offset"] = _parse_pose(laser_offset, "--laser-offset")
        if tf_tolerance is not None:
            opts["tf_tolerance"] = tf_tolerance
        if stamp is not None:
            if stamp not in ("header", "receive"):
                raise CliError(f"--stamp must be header or receive, got {stamp!r}")
            opts["stamp"] = stamp
        opts = _split_for_bag_options(logs, fmt, opts)
        if update is not None:
            if output is not None and output != update:
                raise CliError(f"--update {update} writes that store; -o {output} differs")
            output = update
        if output is None:
            raise CliError("give the map to write with -o MAP.npz (or MAP.zarr)")
        if output.suffix not in (".npz", ".zarr"):
            raise CliError(f"output {output} must end in .npz or .zarr")
        if engine not in ("local", "dask"):
            raise CliError(f"--engine must be local or dask, got {engine!r}")
        tiled = engine == "dask" or update is not None
        if engine == "dask" and output.suffix != ".zarr":
            raise CliError(f"--engine dask writes a Zarr store: -o {output.with_suffix('.zarr')}")
        if update is not None and update.suffix != ".zarr":
            raise CliError(f"--update takes a .zarr map store, not {update}")
        if engine != "dask" and (workers is not None or scheduler is not None):
            raise CliError("--workers / --scheduler need --engine dask")
        if tile is not None and output.suffix != ".zarr":
            raise CliError("--tile applies to a .zarr store")
        if config.time_bins > 0 and output.suffix == ".zarr":
            raise CliError("--time-bins needs a .npz map (a Zarr store, and so --engine dask "
                           f"and --update, holds no time bins): -o {output.with_suffix('.npz')}")
        if tiled and (snapshots or checkpoint or resume or rerun or rerun_save):
            raise CliError("--snapshots / --checkpoint / --resume / --rerun are for the local "
                           "engine")
        if config_file is not None:  # an input: never the config file written beside the map
            from .paths import same_path

            for written in (output, output.with_suffix(".config.json")):
                if same_path(config_file, written):
                    raise OutputError(f"{written}: the output is the --config file "
                                      f"{config_file}; refusing to overwrite an input")
        if tiled:
            _build_tiled(logs, output, config, opts, fmt, engine, workers, scheduler, tile,
                         update is not None, quiet)
            return
        from .build import build_map
        from .checkpoint import input_identity

        def stderr(s: str) -> None:
            typer.echo(s, err=True)

        if rerun_save is not None:
            _refuse_collisions([("--rerun-save recording", rerun_save), ("output", output)],
                               logs)
            if not rerun_save.absolute().parent.is_dir():
                raise CliError(f"{rerun_save}: cannot write the recording: "
                               f"{rerun_save.absolute().parent} is not a folder")
        live = _live_stream(rerun, rerun_save)
        bar = _Progress(_progress_enabled(), sum(int(i["size"]) for i in input_identity(logs)))
        try:
            build_map(logs, output, config, reader_options=opts, fmt=fmt,
                      snapshots=_parse_counts(snapshots), crop=crop, progress=bar.update,
                      echo=None if quiet else stderr, warn=stderr, checkpoint=checkpoint,
                      checkpoint_every=checkpoint_every, resume=resume,
                      observer=live, observe_every=rerun_every, tile=tile,
                      read_files=[config_file] if config_file is not None else [])
        finally:
            bar.close()
            if live is not None:
                live.close()
                if rerun_save is not None and not quiet:
                    stderr(f"rerun recording ({live.logs} logs) -> {rerun_save}")


def _live_stream(rerun: bool, save: Path | None) -> Any:
    """The Rerun stream of ``--rerun`` / ``--rerun-save`` (None without either)."""
    if not rerun and save is None:
        return None
    if save is not None and save.suffix != ".rrd":
        raise CliError(f"--rerun-save {save} must end in .rrd")
    from .live import RerunStream

    return RerunStream(save=save, spawn=rerun)


def _build_tiled(logs: list[Path], output: Path, config: MapConfig, opts: dict[str, Any],
                 fmt: str | None, engine: str, workers: int | None, scheduler: str | None,
                 tile: int | None, update: bool, quiet: bool) -> None:
    """``imac build`` with ``--engine dask`` or ``--update``: the tiled build (imac.fleet)."""
    from .build import Interrupted
    from .fleet import DaskExecutor, SerialExecutor, build_tiled

    def stderr(s: str) -> None:
        typer.echo(s, err=True)

    echo = (lambda s: None) if quiet else stderr
    executor = (DaskExecutor(workers=workers, scheduler=scheduler) if engine == "dask"
                else SerialExecutor())
    bar = _TileProgress(_progress_enabled())
    try:
        r = build_tiled(logs, output, config, reader_options=opts, fmt=fmt, tile=tile,
                        executor=executor, update=update, progress=bar.update, echo=echo,
                        warn=stderr)
    except KeyboardInterrupt:
        raise Interrupted("interrupted; the cluster was stopped and no store written "
                          f"({output} is unchanged)") from None
    finally:
        bar.close()
    from .mapfile import atomic_write

    with atomic_write(output.with_suffix(".config.json"), "w") as fh:
        json.dump(config.to_dict(), fh, indent=2, sort_keys=True)
        fh.write("\n")
    rate = r.n_scans / max(r.parse_seconds + r.tile_seconds, 1e-9)
    echo(f"{r.n_scans:,} scans into {r.tiles} tiles ({r.duplication:.2f} tile scans per scan) "
         f"in {r.parse_seconds + r.tile_seconds:.1f} s ({rate:,.0f} scans/s; parse "
         f"{r.parse_seconds:.1f} s, tiles {r.tile_seconds:.1f} s) -> {output}")


class _TileProgress:
    """Tiles done, tile scans per second, on stderr (silent when not a TTY)."""

    def __init__(self, enabled: bool) -> None:
        self._p = None
        if enabled:
            from rich.console import Console
            from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

            self._p = Progress(TextColumn("tiles"), BarColumn(),
                               TextColumn("{task.completed}/{task.total}"),
                               TextColumn("{task.fields[rate]}"), TimeElapsedColumn(),
                               console=Console(stderr=True), transient=True)
            self._task = self._p.add_task("tiles", total=None, rate="")
            self._p.start()

    def update(self, done: int, total: int, scans: int, seconds: float) -> None:
        if self._p is not None:
            self._p.update(self._task, completed=done, total=total,
                           rate=f"{scans / max(seconds, 1e-9):,.0f} tile scans/s")

    def close(self) -> None:
        if self._p is not None:
            self._p.stop()


# One --FIELD option per MapConfig field, generated so that a new field needs no CLI edit.
# Typer reads a command's options only from its signature (typer.main.get_params_from_function
# calls inspect.signature), and offers no hook to add parameters to one command; the
# Click-level alternative (a TyperCommand subclass appending click.Options) would bypass
# Typer's type conversion and help panels for these options. So the signature is set here,
# once, before registration: **cfg receives them as cfg_FIELD.
_build_command.__signature__ = inspect.Signature(  # type: ignore[attr-defined]
    [p for p in inspect.signature(_build_command).parameters.values()
     if p.kind is not inspect.Parameter.VAR_KEYWORD] + _config_options())
app.command("build")(_build_command)


# ----------------------------------------------------------------------------------- info
@app.command("info")
def info(map_path: Path = typer.Argument(..., help="map file (.npz) or store (.zarr)"),
         as_json: bool = typer.Option(False, "--json", help="print JSON")) -> None:
    """Size, extent, counts, configuration and class histogram of a map.

    Example:

      imac info fr079.npz
    """
    with _known_errors():
        from .classes import CLASS_NAMES

        summary = _load(map_path).summary()
        if as_json:
            typer.echo(json.dumps(summary, indent=2))
            return
        typer.echo(f"map          {map_path}")
        typer.echo(f"grid         {summary['width']} x {summary['height']} cells at "
                   f"{summary['resolution']} m ({summary['cells']:,} cells)")
        e = summary["extent_m"]
        typer.echo(f"extent       x {e[0]:.3f} .. {e[1]:.3f} m, y {e[2]:.3f} .. {e[3]:.3f} m")
        typer.echo(f"origin cell  {summary['origin_cell']}")
        typer.echo(f"scans        {summary['scans']:,}")
        typer.echo(f"observed     {summary['observed_cells']:,} cells "
                   f"({summary['gated_cells']:,} with >= {summary['min_observations']} "
                   f"observations); max {summary['max_observations']:,} per cell")
        typer.echo(f"memory       {summary['bytes_per_cell']:.1f} bytes per cell")
        tb = summary.get("time_bins")
        if tb:
            width = tb["period_s"] / tb["bins"]
            typer.echo(f"time bins    {tb['bins']} of {width:g} s over a period of "
                       f"{tb['period_s']:g} s, local time UTC{tb['utc_offset_s'] / 3600:+g} h; "
                       f"{tb['cells_with_bins']:,} cells with bins "
                       f"({tb['cells_whose_bins_differ']:,} whose bins differ)")
            scans = tb["scans_per_bin"]
            for b0 in range(0, len(scans), 6):
                row = "  ".join(f"{b:>3}: {n:>8,}" for b, n in
                                enumerate(scans[b0:b0 + 6], start=b0))
                typer.echo(f"  scans      {row}")
        typer.echo("classes      (cells with enough observations)")
        for name, n in summary["classes"].items():
            if name != CLASS_NAMES[0]:  # "unknown": the cells below the gate, counted above
                typer.echo(f"  {name:<30} {n:>10,}")
        typer.echo("config")
        for k, v in summary["config"].items():
            typer.echo(f"  {k:<22} {v}")


def _refuse_collisions(outputs: list[tuple[str, Path]], inputs: Sequence[Path]) -> None:
    """Refuse, as a usage error (exit 2), an output that is an input or cannot be written,
    before anything is read: :func:`imac.paths.check_outputs`, as ``imac build`` checks."""
    from .paths import check_outputs

    try:
        check_outputs(outputs, inputs=inputs)
    except OutputError as exc:
        raise CliError(str(exc)) from None


def _load(path: Path) -> IMacMap:
    from .map import IMacMap

    return IMacMap.load(path)


# ------------------------------------------------------------------------------- localize
def _localize_command(
    map_path: Path = typer.Argument(..., help="map file (.npz) to localise against"),
    log: Path = typer.Argument(..., help="CARMEN log or ROS bag; its poses are read as "
                               "odometry (only their increments are used)"),
    output: Path = typer.Option(..., "-o", "--output", help="trajectory to write (TUM: "
                                "t x y z qx qy qz qw, one line per scan)"),
    initial_pose: Optional[str] = typer.Option(None, "--initial-pose",  # noqa: UP045
                                               help="X,Y,THETA: the laser pose of the first "
                                               "scan in the map (m, m, rad); default: global "
                                               "localisation over the map's free space"),
    model: str = typer.Option("imac", "--model", help="imac (beam weights from the cell "
                              "chains) or baseline (the log-odds grid, uniform weights)"),
    particles: int = typer.Option(400, "--particles", help="particles while tracking"),
    fmt: Optional[str] = typer.Option(None, "--format",  # noqa: UP045
                                      help="carmen or rosbag (default: from the name)"),
    seed: int = typer.Option(0, "--seed", help="seed of the filter's random generator"),
    pose: Optional[str] = typer.Option(None, "--pose",  # noqa: UP045
                                       help="fixed sensor pose X,Y,THETA for a laser that "
                                       "does not move (bags without TF), as in build"),
    scan_topic: Optional[str] = typer.Option(None, "--scan-topic",  # noqa: UP045
                                             help="LaserScan topic (bags)"),
    jump_translation: float = typer.Option(1.0, "--jump-translation",
                                           help="odometry increments longer than this are "
                                           "jumps [m] (raise it for logs of keyframes, "
                                           "e.g. 5 for Intel)"),
    jump_rotation: float = typer.Option(2.0, "--jump-rotation",
                                        help="odometry turns larger than this between two "
                                        "scans are suspected jumps, scored by the scan "
                                        "[rad], below pi"),
) -> None:
    """Track the laser's pose in a map: Monte Carlo localisation, TUM trajectory out.

    Examples:

      imac localize map.npz later_run.log -o traj.tum --initial-pose 1.5,2.0,0.0

      imac localize map.npz later_run.log -o traj.tum            # global start

      imac localize map.npz later_run.log -o base.tum --model baseline
    """
    with _known_errors():
        start = _parse_pose(initial_pose, "--initial-pose")
        if model not in ("imac", "baseline"):
            raise CliError(f"--model must be imac or baseline, got {model!r}")
        if particles < 1:
            raise CliError(f"--particles must be at least 1, got {particles}")
        from .localization import LocalizationConfig, localize_file

        _refuse_collisions([("trajectory output", output)], [map_path, log])
        _check_number(jump_translation, "--jump-translation", low=0, above=True, unit="m")
        _check_number(jump_rotation, "--jump-rotation", low=0, above=True, unit="rad")
        if jump_rotation >= math.pi:
            raise CliError(f"--jump-rotation must be below pi (an increment's heading change is "
                           f"at most pi, so it could never detect a jump), got {jump_rotation!r}")
        opts = _split_for_bag_options([log], fmt, _reader_options(
            pose, scan_topic, None, None, None, False, fmt))
        cfg = LocalizationConfig(particles=particles, seed=seed,
                                 jump_translation=jump_translation, jump_rotation=jump_rotation)
        bar = _Progress(_progress_enabled())
        try:
            s = localize_file(map_path, log, output, initial_pose=start, model=model,
                              config=cfg, fmt=fmt, progress=bar.update, reader_options=opts)
        finally:
            bar.close()
        typer.echo(f"{s['scans']:,} scans localised ({s['model']} model, "
                   f"{'global start' if s['global'] else 'initial pose given'}) in "
                   f"{s['seconds']:.1f} s wall time: {s['realtime']:.1f}x real time; unsure on "
                   f"{100 * s['unsure']:.1f} % of scans (ambiguous on "
                   f"{100 * s['ambiguous']:.1f} %), lost {s['lost']} time(s), "
                   f"{s['jumps']} odometry jump(s); wrote {s['output']}", err=True)


app.command("localize")(_localize_command)


# --------------------------------------------------------------------------------- export
@app.command("export")
def export(
    map_path: Path = typer.Argument(..., help="map file (.npz) or store (.zarr)"),
    layer: Optional[str] = typer.Option(None, "--layer",  # noqa: UP045
                                        help="layer name (default static_map), e.g. "
                                        "occupancy, baseline_map, lambda_entry, activity_32, "
                                        "classes; costmap masks are made from dynamics_cost"),
    fmt: str = typer.Option("ros", "--format", help="ros (YAML+PGM), npy (+YAML), png, bag "
                            "(ROS 2 MCAP, OccupancyGrid), costmap (nav2 filter mask), or the "
                            "whole map as npz / zarr (lossless)"),
    output: Path = typer.Option(..., "-o", "--output", help="output prefix (or path for "
                                "png/bag)"),
    mode: Optional[str] = typer.Option(None, "--mode",  # noqa: UP045
                                       help="ros: trinary, raw or scale"),
    kind: str = typer.Option("speed", "--kind", help="costmap: speed or keepout"),
    threshold: int = typer.Option(50, "--threshold", help="costmap keepout: dynamics cost "
                                  "(0..100) at or above which a cell is kept out"),
    scale: int = typer.Option(1, "--scale", help="png: pixels per cell"),
    at_time: Optional[str] = typer.Option(None, "--time",  # noqa: UP045
                                          help="the layer at this time (a map built with "
                                          "--time-bins): ISO 8601 with a zone, e.g. "
                                          "2026-03-02T14:00:00Z, or Unix seconds"),
) -> None:
    """Export a layer for ROS/nav2, numpy, a quick-look PNG or a ROS 2 bag.

    Examples:

      imac export map.npz --layer static_map --format ros -o maps/static

      imac export map.npz --layer dynamics_cost --format ros --mode raw -o maps/cost

      imac export map.npz --format costmap --kind keepout -o maps/keepout

      imac export map.npz --layer lambda_exit --format npy -o layers/lambda_exit

      imac export map.npz --layer static_map,occupancy --format bag -o maps/layers_bag

      imac export fleet.zarr --format npz -o fleet.npz   # and back: --format zarr

      imac export map.npz --layer static_map --time 2026-03-02T14:00:00Z --format ros -o day
    """
    with _known_errors():
        if fmt in ("npz", "zarr"):
            target = output if output.suffix == f".{fmt}" else output.with_suffix(f".{fmt}")
            _refuse_collisions([("output", target)], [map_path])
        m: Any = _load(map_path)
        if fmt in ("npz", "zarr"):
            # the whole map, losslessly, in the other file format
            target.parent.mkdir(parents=True, exist_ok=True)
            try:
                m.save(target)
            except ValueError as exc:  # what a store cannot hold (time bins)
                raise CliError(str(exc)) from None
            typer.echo(str(target))
            return
        if fmt == "costmap" and layer not in (None, "dynamics_cost"):
            raise CliError(f"--format costmap makes its mask from dynamics_cost, not {layer} "
                           "(drop --layer)")
        if at_time is not None:
            if m.time_bins is None:
                raise CliError(f"{map_path}: --time needs a map built with --time-bins "
                               "(this one has none)")
            m = m.at(parse_time(at_time))
        names = [n.strip() for n in (layer or "static_map").split(",") if n.strip()]
        if fmt != "bag" and len(names) != 1:
            raise CliError("only --format bag takes several layers")
        if fmt != "costmap":
            for n in names:
                m.layer(n)  # an unknown name fails here, before anything is written
        from .export.formats import export_layers

        written = export_layers(m, names, fmt, output, mode=mode, kind=kind,
                                threshold=threshold, scale=scale, inputs=[map_path])
        for p in written:
            typer.echo(str(p))


def parse_time(text: str) -> float:
    """Unix seconds of ``text``: a number (s) or ISO 8601 with a zone (``Z`` or ``+01:00``)."""
    import datetime as dt

    try:
        v = float(text)
    except ValueError:
        pass
    else:
        if not math.isfinite(v):
            raise CliError(f"--time {text!r} is not finite (Unix seconds or ISO 8601)")
        return v
    try:
        t = dt.datetime.fromisoformat(text.replace("Z", "+00:00").replace("z", "+00:00"))
    except ValueError:
        raise CliError(f"--time {text!r}: not Unix seconds nor ISO 8601 "
                       "(e.g. 2026-03-02T14:00:00Z)") from None
    if t.tzinfo is None:
        raise CliError(f"--time {text!r} has no time zone; add Z (UTC) or an offset "
                       "such as +01:00")
    return t.timestamp()


def _parse_box(text: str | None) -> tuple[float, float, float, float] | None:
    if text is None:
        return None
    try:
        v = [float(x) for x in text.split(",")]
    except ValueError:
        v = []
    if len(v) == 2:
        return (v[0], v[1], v[0], v[1])
    if len(v) != 4 or v[0] > v[2] or v[1] > v[3]:
        raise CliError(f"--cell {text!r}: expected X,Y or X0,Y0,X1,Y1 (m) with X0 <= X1, "
                       "Y0 <= Y1")
    return (v[0], v[1], v[2], v[3])


# -------------------------------------------------------------------------------- figures
@app.command("figures")
def figures(
    map_path: Path = typer.Argument(..., help="map file (.npz) or store (.zarr)"),
    output: Path = typer.Option(..., "-o", "--output", help="folder for the PNGs"),
    snapshot: list[Path] = typer.Option([], "--snapshot", help="maps of the same run at "
                                        "earlier points, for Fig. 4 (repeat)"),
    without_recency: Optional[Path] = typer.Option(None, "--without-recency",  # noqa: UP045
                                                   help="the same log built with "
                                                   "--no-recency, for Fig. 7"),
    dpi: int = typer.Option(150, "--dpi", min=10, max=1200,
                            help="resolution of the PNGs (10..1200)"),
    hourly: Optional[str] = typer.Option(None, "--hourly",  # noqa: UP045
                                         help="a map with time bins: draw this layer bin by "
                                         "bin (e.g. stationary_occupied: 24 small multiples)"),
    cell: Optional[str] = typer.Option(None, "--cell",  # noqa: UP045
                                       help="with --hourly: the per-bin curve of the cell at "
                                       "X,Y or the mean over the region X0,Y0,X1,Y1 (m)"),
) -> None:
    """Draw the paper's figures 4 to 8 and the class map as PNGs.

    A --snapshot is refused when it has another resolution or configuration, more scans
    than the map, or a cell observed outside the map or more often than in it; a map of a
    later stretch of the same log passes these checks (use the MAP_scanN.npz files that
    build --snapshots writes).

    Examples:

      imac figures wh.npz -o figs --snapshot wh_scan20000.npz --without-recency wh_norec.npz

      imac figures days.npz -o figs --hourly stationary_occupied --cell 12.5,23.9
    """
    with _known_errors():
        from .plotting import FIGURE_STEMS, write_figures
        from .snapshots import same_scans_mismatch, snapshot_mismatch

        _refuse_collisions([("figure", output / f"{stem}.png") for stem in FIGURE_STEMS],
                           [map_path, *snapshot, *([without_recency] if without_recency
                                                   else [])])
        m = _load(map_path)
        if hourly is not None:
            from .plotting import write_hourly_figures

            if m.time_bins is None:
                raise CliError(f"{map_path}: --hourly needs a map built with --time-bins")
            box = _parse_box(cell)
            if box is not None:
                x0, x1, y0, y1 = m.window.extent
                if not (x0 <= box[0] and box[2] < x1 and y0 <= box[1] and box[3] < y1):
                    raise CliError(f"--cell {cell}: lies outside the map ({x0:g}..{x1:g} x "
                                   f"{y0:g}..{y1:g} m)")
            for p in write_hourly_figures(m, hourly, output, box=box, dpi=dpi):
                typer.echo(str(p))
            return
        snaps = [_load(p) for p in snapshot] + [m] if snapshot else None
        for path, snap in zip(snapshot, snaps or []):
            why = snapshot_mismatch(m, snap)
            if why:
                raise ImacError(f"{path}: not an earlier snapshot of {map_path}: {why}")
        labels = ([f"after {s.n_scans:,} scans" for s in snaps] if snaps else None)
        norec = _load(without_recency) if without_recency else None
        why = same_scans_mismatch(m, norec) if norec is not None else None
        if why:
            raise ImacError(f"{without_recency}: not the scans of {map_path} without recency: "
                            f"{why}")
        out = write_figures(m, output, snapshots=snaps, snapshot_labels=labels,
                            without_recency=norec, dpi=dpi)
        for p in out.values():
            typer.echo(str(p))


# ------------------------------------------------------------------------------- simulate
@app.command("simulate")
def simulate(
    preset: str = typer.Argument(..., help="tiny, demo, warehouse, warehouse_b, "
                                 "warehouse_busy, hospital / hospital_b (a hospital floor "
                                 "of its own generator), or daily / daily_b (3 days on "
                                 "wall-clock schedules, Unix times; truth per hour of day)"),
    output: Path = typer.Option(..., "-o", "--output", help="folder to write into"),
    seed: int = typer.Option(0, "--seed", help="random seed"),
    scans: Optional[int] = typer.Option(None, "--scans",  # noqa: UP045
                                        help="number of scans (default: the preset's)"),
    resolution: float = typer.Option(0.05, "--resolution", help="truth lattice cell size [m]"),
    pose_noise: Optional[float] = typer.Option(None, "--pose-noise",  # noqa: UP045
                                               help="std of logged pose noise [m]"),
) -> None:
    """Simulate a dynamic warehouse: a CARMEN log and the per-cell ground truth.

    Writes OUTPUT/PRESET.log.gz (ROBOTLASER1) and OUTPUT/PRESET_truth.npz.

    Example:

      imac simulate demo -o sim && imac build sim/demo.log.gz -o sim/demo.npz
    """
    with _known_errors():
        from .sim import PRESETS as SIM_PRESETS
        from .sim.daily import DAILY_PRESETS
        from .sim.files import simulate_to

        if preset not in SIM_PRESETS and preset not in DAILY_PRESETS:
            known = ", ".join([*SIM_PRESETS, *DAILY_PRESETS])
            raise CliError(f"unknown preset {preset!r} (known: {known})")
        _check_number(seed, "--seed", low=0)
        _check_number(scans, "--scans", low=1)
        _check_number(resolution, "--resolution", low=0, above=True, unit="m")
        _check_number(pose_noise, "--pose-noise", low=0, unit="m")

        logp, truthp = simulate_to(preset, output, seed=seed, scans=scans,
                                   resolution=resolution, pose_noise=pose_noise)
        typer.echo(str(logp))
        typer.echo(str(truthp))


# ------------------------------------------------------------------------------- evaluate
@app.command("evaluate")
def evaluate(
    map_path: Path = typer.Argument(..., help="map file (.npz)"),
    truth_path: Path = typer.Argument(..., help="truth file from imac simulate (.npz)"),
    json_out: Optional[Path] = typer.Option(None, "--json",  # noqa: UP045
                                            help="also write the result as JSON"),
) -> None:
    """Score a map against simulated ground truth (static map, ghosts, classes).

    Example:

      imac evaluate sim/demo.npz sim/demo_truth.npz --json eval.json
    """
    with _known_errors():
        from .evaluate import evaluate as run

        if json_out is not None:
            _refuse_collisions([("--json output", json_out)], [map_path, truth_path])

        result = run(_load(map_path), truth_path)
        typer.echo(result.format_table())
        if json_out is not None:
            from .mapfile import atomic_write

            with atomic_write(json_out, "w") as fh:
                fh.write(result.to_json())


# ----------------------------------------------------------------------------------- view
@app.command("view")
def view(map_path: Path = typer.Argument(..., help="map file (.npz)"),
         html_out: Optional[Path] = typer.Option(None, "--html",  # noqa: UP045
                                                 help="write the page to this file and exit "
                                                 "(no server, no browser)"),
         port: int = typer.Option(0, "--port", min=0, max=65535,
                                  help="port on 127.0.0.1 (0: a free one)"),
         no_browser: bool = typer.Option(False, "--no-browser",
                                         help="serve without opening a browser")) -> None:
    """Look at a map in the browser: every layer, pan and zoom, a cell inspector.

    One self-contained HTML page (it loads nothing from the network), served on
    127.0.0.1 until Ctrl-C and opened in the default browser, or written with --html.

    Examples:

      imac view fr079.npz

      imac view fr079.npz --html fr079.html
    """
    with _known_errors():
        from .viewer import serve_viewer, viewer_html, write_viewer

        if html_out is not None:
            _refuse_collisions([("--html output", html_out)], [map_path])
        m = _load(map_path)
        if html_out is not None:
            path = write_viewer(m, html_out, title=map_path.name)
            typer.echo(f"viewer page ({path.stat().st_size / 1e6:.1f} MB) -> {path}")
            return
        page = viewer_html(m, title=map_path.name)
        serve_viewer(page, port=port, open_browser=not no_browser,
                     ready=lambda url: typer.echo(f"serving {map_path} on {url} "
                                                  "(Ctrl-C to stop)", err=True))


# ----------------------------------------------------------------------------------- demo
@app.command("demo")
def demo(output: Path = typer.Option(Path("demo_output"), "-o", "--output",
                                     help="folder for everything the demo writes"),
         scans: Optional[int] = typer.Option(None, "--scans",  # noqa: UP045
                                             help="scans to simulate (default: the demo "
                                             "preset's)"),
         seed: int = typer.Option(7, "--seed", help="simulation seed")) -> None:
    """The main job on built-in data: simulate, build, evaluate, export, draw, report.

    Example:

      imac demo -o demo_output && xdg-open demo_output/report.md
    """
    with _known_errors():
        from .demo import run_demo

        _check_number(scans, "--scans", low=1)
        _check_number(seed, "--seed", low=0)

        report = run_demo(output, scans=scans, seed=seed,
                          echo=lambda s: typer.echo(s, err=True))
        typer.echo(str(report))


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``imac`` console script; returns the exit code.

    Usage errors exit 2 (click's convention); known errors inside a command exit 1 with one
    line; Ctrl-C exits 130; a closed stdout pipe (``| head``) exits 141 without a message.
    """
    import signal
    import threading

    old = None
    if threading.current_thread() is threading.main_thread():
        old = signal.signal(signal.SIGTERM, _sigterm)  # SIGTERM unwinds like Ctrl-C
    try:
        try:
            app(args=list(argv) if argv is not None else None, prog_name="imac")
        finally:
            sys.stdout.flush()  # a closed pipe shows here, not at interpreter exit
    except SystemExit as exc:
        code = exc.code
        return code if isinstance(code, int) else (0 if code is None else 1)
    except BrokenPipeError:
        # `imac info m.npz | head -1`: the reader left; stop quietly as cat does, with the
        # status a shell reports for a process ended by SIGPIPE (128 + 13)
        _silence_stdout()
        return _EXIT_PIPE
    except KeyboardInterrupt:
        typer.echo("imac: interrupted", err=True)
        return 130
    finally:
        if old is not None:
            signal.signal(signal.SIGTERM, old)
    return 0


def _silence_stdout() -> None:
    """Point stdout at /dev/null, so that no later flush (at exit) hits the closed pipe."""
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):  # not a real file (tests redirect it)
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, fd)
    finally:
        os.close(devnull)


def _sigterm(*_: Any) -> None:
    raise KeyboardInterrupt


if __name__ == "__main__":
    sys.exit(main())
