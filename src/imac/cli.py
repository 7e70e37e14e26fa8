"""The ``imac`` command: build maps from logs, inspect, export, draw, simulate, evaluate, demo.

Exit codes: 0 ok, 1 a known error (one line on stderr), 2 usage, 130 interrupted (Ctrl-C).
Heavy imports (numpy, numba, matplotlib, rosbags) happen inside the commands so that
``imac --help`` stays fast.
"""

from __future__ import annotations

import inspect
import json
import os
import sys
import time
from collections.abc import Callable, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any, Optional

import typer

from .config import MapConfig
from .errors import ConfigError, ImacError, MapSizeError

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


@contextmanager
def _known_errors() -> Any:
    """Turn known failures into one line and exit 1; Ctrl-C into exit 130."""
    try:
        yield
    except KeyboardInterrupt:
        typer.echo("imac: interrupted", err=True)
        raise typer.Exit(130) from None
    except Interrupted as exc:
        typer.echo(f"imac: {exc}", err=True)
        raise typer.Exit(130) from None
    except (ImacError, ValueError) as exc:
        _fail(str(exc))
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
        if os.environ.get("IMAC_DEBUG"):
            raise
        _fail(f"internal error: {type(exc).__name__}: {exc} (set IMAC_DEBUG=1 for the "
              "traceback; please report it)")


def _progress_enabled() -> bool:
    return sys.stderr.isatty() and not os.environ.get("CI")


def _parse_pose(text: str | None) -> tuple[float, float, float] | None:
    if text is None:
        return None
    try:
        x, y, th = (float(v) for v in text.split(","))
    except ValueError:
        raise CliError(f"--pose must be X,Y,THETA (m, m, rad), got {text!r}") from None
    return (x, y, th)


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


def _load_yaml_config(path: Path) -> dict[str, Any]:
    import yaml

    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML: {exc}") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: a config file must be a mapping of field: value")
    return data


# ---------------------------------------------------------------------------------- build
_CONFIG_HELP = {
    "resolution": "cell size [m]",
    "max_range": "readings at or beyond this are no-hits [m]",
    "recency": "recency weighting (paper Eq. 15-16)",
    "n_limit": "recency: observation limit of the active state",
    "eta": "recency: forgetting factor of the inactive state",
    "forgetting": "recency: inactive pair forgets 'at_limit' or 'every_update'",
    "effective_events": "weight events by distance to same-state cells (pose noise)",
    "effective_sigma": "effective events: sigma [m]",
    "effective_radius": "effective events: search radius [cells]",
    "min_observations": "evidence gate for occupancy / classes / revealed rates",
    "static_threshold": "static map: occupied at or above this static occupancy",
    "last_state_prior": "current occupancy: prior of the last observed state",
    "activity_power_of_two": "activity_N uses 2**N steps (the authors' code)",
    "count_dtype": "counter dtype: float32 or float64",
    "max_cells": "refuse to grow the map beyond this many cells",
}


def _config_options() -> list[inspect.Parameter]:
    """One ``--field`` option per :class:`MapConfig` field (None = not given)."""
    import dataclasses

    params = []
    for f in dataclasses.fields(MapConfig):
        default = f.default
        kind: Any = type(default)
        flag = f.name.replace("_", "-")
        if kind is bool:
            opt = typer.Option(None, f"--{flag}/--no-{flag}",
                               help=_CONFIG_HELP.get(f.name, f"config field {f.name}")
                               + f" [default: {default}]", rich_help_panel="Map configuration",
                               show_default=False)
        else:
            opt = typer.Option(None, f"--{flag}",
                               help=_CONFIG_HELP.get(f.name, f"config field {f.name}")
                               + f" [default: {default}]", rich_help_panel="Map configuration",
                               show_default=False)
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


def _split_for_bag_options(paths: Sequence[Path], fmt: str | None, opts: dict[str, Any]
                           ) -> dict[str, Any]:
    """Drop options that the chosen reader does not take, refusing ones given in error."""
    from .io import detect_format

    kinds = {fmt or detect_format(p) for p in paths}
    bag_only = {"pose", "topic", "fixed_frame", "odom_topic"}
    log_only = {"nohit_range"}
    if kinds == {"carmen"}:
        bad = sorted(bag_only & set(opts))
        if bad:
            raise CliError(f"option(s) {', '.join(bad)} apply to ROS bags, not CARMEN logs")
    if kinds == {"rosbag"}:
        bad = sorted(log_only & set(opts))
        if bad:
            raise CliError(f"option(s) {', '.join(bad)} apply to CARMEN logs, not ROS bags")
    if len(kinds) > 1 and set(opts) & (bag_only | log_only):
        raise CliError("reader options cannot be combined with a mix of logs and bags")
    return opts


class Interrupted(Exception):
    """Ctrl-C during a build, after the checkpoint (if any) was written."""


def build_map(paths: Sequence[Path], output: Path, config: MapConfig, *,
              reader_options: dict[str, Any], fmt: str | None = None,
              snapshots: Sequence[int] = (), crop: bool = True, progress: bool = False,
              echo: Callable[[str], None] | None = None, checkpoint: Path | None = None,
              checkpoint_every: int = 0, resume: Path | None = None) -> IMacMap:
    """Build a map from logs/bags and save it (and snapshots); the library side of ``build``.

    With ``checkpoint``, the whole state is saved there every ``checkpoint_every`` scans and
    on Ctrl-C (then :class:`Interrupted` is raised); ``resume`` continues from such a file and
    gives the byte-identical map of an uninterrupted build.
    """
    import signal
    import threading
    import warnings

    from .checkpoint import input_identity, load_checkpoint, save_checkpoint
    from .io import iter_batches, open_many, prefetch
    from .map import IMacMap

    echo = echo or (lambda s: None)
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
    bar = _Progress(progress, sum(int(i["size"]) for i in inputs))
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
            # parsing runs a batch ahead in a thread while the kernel (GIL released) integrates
            for batch in prefetch(iter_batches(source)):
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
                    m.integrate_arrays(*piece.arrays())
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
                bar.update(m.n_scans)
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
            bar.close()
            if old_handler is not None:
                signal.signal(signal.SIGINT, old_handler)
        for w in caught:
            typer.echo(f"imac: warning: {w.message}", err=True)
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
    echo(f"map {cols} x {rows} cells at {out.resolution} m ({observed:,} observed), "
         f"extent x {out.extent[0]:.2f}..{out.extent[1]:.2f} m, "
         f"y {out.extent[2]:.2f}..{out.extent[3]:.2f} m -> {output}")
    for s in written:
        echo(f"snapshot -> {s}")
    if pending:
        echo(f"snapshots never reached (only {m.n_scans} scans): {pending}")
    return out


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
            "ignored": ignored}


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
    output: Path = typer.Option(..., "-o", "--output", help="map file to write (.npz)"),
    preset: str = typer.Option("default", "--preset", help="config preset: default or paper"),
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
    """
    with _known_errors():
        overrides = {k[len("cfg_"):]: v for k, v in cfg.items()}
        config = _effective_config(preset, config_file, overrides)
        opts = _reader_options(pose, scan_topic, fixed_frame, odom_topic, nohit_range, strict,
                               fmt)
        opts = _split_for_bag_options(logs, fmt, opts)
        if output.suffix != ".npz":
            raise CliError(f"output {output} must end in .npz")
        echo = (lambda s: None) if quiet else (lambda s: typer.echo(s, err=True))
        m = build_map(logs, output, config, reader_options=opts, fmt=fmt,
                      snapshots=_parse_counts(snapshots), crop=crop,
                      progress=_progress_enabled(), echo=echo, checkpoint=checkpoint,
                      checkpoint_every=checkpoint_every, resume=resume)
        cfg_path = output.with_suffix(".config.json")
        from .mapfile import atomic_write

        with atomic_write(cfg_path, "w") as fh:
            json.dump(m.config.to_dict(), fh, indent=2, sort_keys=True)
            fh.write("\n")


_build_command.__signature__ = inspect.Signature(  # type: ignore[attr-defined]
    [p for p in inspect.signature(_build_command).parameters.values()
     if p.kind is not inspect.Parameter.VAR_KEYWORD] + _config_options())
app.command("build")(_build_command)


# ----------------------------------------------------------------------------------- info
@app.command("info")
def info(map_path: Path = typer.Argument(..., help="map file (.npz)"),
         as_json: bool = typer.Option(False, "--json", help="print JSON")) -> None:
    """Size, extent, counts, configuration and class histogram of a map.

    Example:

      imac info fr079.npz
    """
    with _known_errors():
        summary = map_summary(_load(map_path))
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
        typer.echo("classes      (cells with enough observations)")
        for name, n in summary["classes"].items():
            typer.echo(f"  {name:<30} {n:>10,}")
        typer.echo("config")
        for k, v in summary["config"].items():
            typer.echo(f"  {k:<22} {v}")


def map_summary(m: IMacMap) -> dict[str, Any]:
    """A JSON-able summary of a map (what ``imac info`` prints)."""
    import numpy as np

    from .classes import CLASS_NAMES

    obs = m.layer("observations")
    classes = m.layer("classes")
    hist = np.bincount(classes.ravel(), minlength=len(CLASS_NAMES))
    h, w = m.shape
    return {
        "width": w, "height": h, "cells": w * h, "resolution": m.resolution,
        "extent_m": list(m.extent), "origin_cell": list(m.origin_cell), "scans": m.n_scans,
        "observed_cells": int((obs > 0).sum()),
        "gated_cells": int((obs >= max(m.config.min_observations, 1)).sum()),
        "min_observations": m.config.min_observations,
        "max_observations": int(obs.max()) if obs.size else 0,
        "classes": {CLASS_NAMES[i]: int(hist[i]) for i in range(len(CLASS_NAMES))},
        "config": m.config.to_dict(),
    }


def _load(path: Path) -> IMacMap:
    from .map import IMacMap

    return IMacMap.load(path)


# --------------------------------------------------------------------------------- export
@app.command("export")
def export(
    map_path: Path = typer.Argument(..., help="map file (.npz)"),
    layer: str = typer.Option("static_map", "--layer", help="layer name, e.g. static_map, "
                              "occupancy, baseline_map, lambda_entry, activity_32, classes"),
    fmt: str = typer.Option("ros", "--format", help="ros (YAML+PGM), npy (+YAML), png, bag "
                            "(ROS 2 MCAP, OccupancyGrid), costmap (nav2 filter mask)"),
    output: Path = typer.Option(..., "-o", "--output", help="output prefix (or path for "
                                "png/bag)"),
    mode: Optional[str] = typer.Option(None, "--mode",  # noqa: UP045
                                       help="ros: trinary, raw or scale"),
    kind: str = typer.Option("speed", "--kind", help="costmap: speed or keepout"),
    threshold: int = typer.Option(50, "--threshold", help="costmap keepout: dynamics cost "
                                  "(0..100) at or above which a cell is kept out"),
    scale: int = typer.Option(1, "--scale", help="png: pixels per cell"),
) -> None:
    """Export a layer for ROS/nav2, numpy, a quick-look PNG or a ROS 2 bag.

    Examples:

      imac export map.npz --layer static_map --format ros -o maps/static

      imac export map.npz --layer dynamics_cost --format ros --mode raw -o maps/cost

      imac export map.npz --format costmap --kind keepout -o maps/keepout

      imac export map.npz --layer lambda_exit --format npy -o layers/lambda_exit

      imac export map.npz --layer static_map,occupancy --format bag -o maps/layers_bag
    """
    with _known_errors():
        m = _load(map_path)
        names = [n.strip() for n in layer.split(",") if n.strip()]
        if fmt != "bag" and len(names) != 1:
            raise CliError("only --format bag takes several layers")
        if fmt != "costmap":
            for n in names:
                m.layer(n)  # an unknown name fails here, before anything is written
        written = export_layers(m, names, fmt, output, mode=mode, kind=kind,
                                threshold=threshold, scale=scale)
        for p in written:
            typer.echo(str(p))


def export_layers(m: IMacMap, names: Sequence[str], fmt: str, output: Path, *,
                  mode: str | None = None, kind: str = "speed", threshold: int = 50,
                  scale: int = 1) -> list[Path]:
    """Write layers in one of the export formats; return the files written."""
    output.parent.mkdir(parents=True, exist_ok=True)
    if fmt == "ros":
        from .export import write_ros_map_layer

        if mode not in (None, "trinary", "raw", "scale"):
            raise CliError(f"--mode must be trinary, raw or scale, got {mode!r}")
        y = write_ros_map_layer(m, names[0], str(output), mode=mode)  # type: ignore[arg-type]
        return [Path(y), *sorted(Path(y).parent.glob(Path(y).stem + ".p*m"))]
    if fmt == "npy":
        from .export import write_npy_layer

        units = {"lambda_entry": "1/scan", "lambda_exit": "1/scan",
                 "observations": "count"}.get(names[0], "dimensionless")
        return [Path(p) for p in write_npy_layer(
            m.layer(names[0]), str(output), resolution=m.resolution, origin=m.origin,
            layer_name=names[0], units=units)]
    if fmt == "png":
        from .export import write_png_map_layer

        path = output if output.suffix == ".png" else output.with_suffix(".png")
        return [Path(write_png_map_layer(m, names[0], str(path), scale=scale))]
    if fmt == "bag":
        from .export import write_map_bag

        return [Path(write_map_bag(m, str(output), layer_names=tuple(names), overwrite=True))]
    if fmt == "costmap":
        from .export import write_costmap_mask

        if kind not in ("speed", "keepout"):
            raise CliError(f"--kind must be speed or keepout, got {kind!r}")
        return [Path(p) for p in write_costmap_mask(m, str(output),
                                                    kind=kind,  # type: ignore[arg-type]
                                                    threshold=threshold)]
    raise CliError(f"unknown --format {fmt!r} (ros, npy, png, bag, costmap)")


# -------------------------------------------------------------------------------- figures
@app.command("figures")
def figures(
    map_path: Path = typer.Argument(..., help="map file (.npz)"),
    output: Path = typer.Option(..., "-o", "--output", help="folder for the PNGs"),
    snapshot: list[Path] = typer.Option([], "--snapshot", help="maps of the same run at "
                                        "earlier points, for Fig. 4 (repeat)"),
    without_recency: Optional[Path] = typer.Option(None, "--without-recency",  # noqa: UP045
                                                   help="the same log built with "
                                                   "--no-recency, for Fig. 7"),
    dpi: int = typer.Option(150, "--dpi", help="resolution of the PNGs"),
) -> None:
    """Draw the paper's figures (Fig. 4-8) and the class map as PNGs.

    Example:

      imac figures wh.npz -o figs --snapshot wh_scan20000.npz --without-recency wh_norec.npz
    """
    with _known_errors():
        from .plotting import write_figures

        m = _load(map_path)
        snaps = [_load(p) for p in snapshot] + [m] if snapshot else None
        labels = ([f"after {s.n_scans:,} scans" for s in snaps] if snaps else None)
        norec = _load(without_recency) if without_recency else None
        out = write_figures(m, output, snapshots=snaps, snapshot_labels=labels,
                            without_recency=norec, dpi=dpi)
        for p in out.values():
            typer.echo(str(p))


# ------------------------------------------------------------------------------- simulate
@app.command("simulate")
def simulate(
    preset: str = typer.Argument(..., help="tiny, demo, warehouse, warehouse_b, "
                                 "warehouse_busy"),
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
        logp, truthp = simulate_to(preset, output, seed=seed, scans=scans,
                                   resolution=resolution, pose_noise=pose_noise)
        typer.echo(str(logp))
        typer.echo(str(truthp))


def simulate_to(preset: str, output: Path, *, seed: int = 0, scans: int | None = None,
                resolution: float = 0.05, pose_noise: float | None = None
                ) -> tuple[Path, Path]:
    """Simulate a preset and write its log and truth; return both paths."""
    from .sim import PRESETS, simulate, truth_for_window, write_carmen

    if preset not in PRESETS:
        raise CliError(f"unknown preset {preset!r} (known: {', '.join(PRESETS)})")
    overrides: dict[str, Any] = {}
    if scans is not None:
        overrides["n_scans"] = scans
    if pose_noise is not None:
        overrides["pose_noise_xy"] = pose_noise
    sim = simulate(preset, seed=seed, **overrides)
    output.mkdir(parents=True, exist_ok=True)
    logp = output / f"{preset}.log.gz"
    write_carmen(logp, sim)
    truth = truth_for_window(sim, resolution=resolution)
    truthp = output / f"{preset}_truth.npz"
    truth.save(truthp)
    return logp, truthp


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

        result = run(_load(map_path), truth_path)
        typer.echo(result.format_table())
        if json_out is not None:
            from .mapfile import atomic_write

            with atomic_write(json_out, "w") as fh:
                fh.write(result.to_json())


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

        report = run_demo(output, scans=scans, seed=seed,
                          echo=lambda s: typer.echo(s, err=True))
        typer.echo(str(report))


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``imac`` console script; returns the exit code.

    Usage errors exit 2 (click's convention); known errors inside a command exit 1 with one
    line; Ctrl-C exits 130.
    """
    try:
        app(args=list(argv) if argv is not None else None, prog_name="imac")
    except SystemExit as exc:
        code = exc.code
        return code if isinstance(code, int) else (0 if code is None else 1)
    except KeyboardInterrupt:
        typer.echo("imac: interrupted", err=True)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
