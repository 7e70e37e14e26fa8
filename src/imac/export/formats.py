"""One entry point for every export format (what ``imac export`` and the demo call)."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from ..errors import ConfigError, OutputError
from ..layers import layer_spec
from ..paths import same_path

if TYPE_CHECKING:
    from ..map import IMacMap

__all__ = ["MAX_PNG_PIXELS", "export_layers", "planned_outputs"]

MAX_PNG_PIXELS = 400_000_000
"""Largest quick-look PNG (pixels) ``--scale`` may ask for (1.2 GB of RGB)."""


def planned_outputs(fmt: str, output: Path, mode: str | None = None) -> list[Path]:
    """The files (for ``bag``: the folder) an export to ``output`` writes."""
    def side(suffix: str) -> Path:
        return output.with_name(output.name + suffix)

    if fmt == "ros":
        return [side(".png" if mode == "scale" else ".pgm"), side(".yaml")]
    if fmt == "npy":
        return [side(".npy"), side(".yaml")]
    if fmt == "png":
        return [output if output.suffix == ".png" else output.with_suffix(".png")]
    if fmt == "costmap":
        return [side(".pgm"), side(".yaml"), side("_filter_info.yaml")]
    return [output]


def export_layers(m: IMacMap, names: Sequence[str], fmt: str, output: Path, *,
                  mode: str | None = None, kind: str = "speed", threshold: int = 50,
                  scale: int = 1, inputs: Sequence[Path] = ()) -> list[Path]:
    """Write layers in one of the export formats; return the files written.

    Every output is checked before the first is written (none may be one of ``inputs``,
    each must be writable: :func:`imac.paths.check_outputs`); when a later file of a
    multi-file format fails, the ones written before it that did not exist are removed.
    """
    from ..paths import check_outputs

    if fmt not in ("ros", "npy", "png", "bag", "costmap"):
        raise ConfigError(f"unknown --format {fmt!r} (ros, npy, png, bag, costmap)")
    rows, cols = m.shape
    if fmt == "png" and not (scale >= 1 and rows * cols * scale * scale <= MAX_PNG_PIXELS):
        raise ConfigError(f"--scale {scale} makes a {cols * scale} x {rows * scale} pixel "
                          f"image; at most {MAX_PNG_PIXELS:,} pixels and scale >= 1")
    if not (0 <= threshold <= 100):
        raise ConfigError(f"--threshold must be 0..100, got {threshold}")
    output = Path(output)
    planned = planned_outputs(fmt, output, mode)
    if fmt == "bag":  # a folder: only the collision and the parent are checked here
        check_outputs([("output", Path(os.path.abspath(output)))], inputs=inputs,
                      folders=("output",))
        for q in inputs:
            if same_path(q, output) or _inside(q, output):
                raise OutputError(f"{output}: the output is the input {q}")
    else:
        check_outputs([("output", p) for p in planned], inputs=inputs)
    fresh = [p for p in planned if not p.exists()]
    output.parent.mkdir(parents=True, exist_ok=True)
    try:
        return _export(m, names, fmt, output, mode=mode, kind=kind, threshold=threshold,
                       scale=scale)
    except BaseException:
        if fmt != "bag":
            for p in fresh:
                p.unlink(missing_ok=True)
        raise


def _inside(child: Path, folder: Path) -> bool:
    c, f = os.path.realpath(child), os.path.realpath(folder)
    return c.startswith(f.rstrip(os.sep) + os.sep)


def _export(m: IMacMap, names: Sequence[str], fmt: str, output: Path, *,
            mode: str | None, kind: str, threshold: int, scale: int) -> list[Path]:
    if fmt == "ros":
        from . import write_ros_map_layer

        if mode not in (None, "trinary", "raw", "scale"):
            raise ConfigError(f"--mode must be trinary, raw or scale, got {mode!r}")
        y = write_ros_map_layer(m, names[0], str(output), mode=mode)  # type: ignore[arg-type]
        images = [Path(y).with_suffix(s) for s in (".pgm", ".png")]
        return [Path(y), *(p for p in images if p.exists())]
    if fmt == "npy":
        from . import time_metadata, write_npy_layer

        spec = layer_spec(names[0])
        return [Path(p) for p in write_npy_layer(
            m.layer(names[0]), str(output), resolution=m.resolution, origin=m.origin,
            layer_name=names[0], units=spec.unit, description=spec.description,
            time=time_metadata(m))]
    if fmt == "png":
        from . import write_png_map_layer
        from .legend import write_png_legend

        path = output if output.suffix == ".png" else output.with_suffix(".png")
        png = Path(write_png_map_layer(m, names[0], str(path), scale=scale))
        return [png, write_png_legend(m, names[0], png)]
    if fmt == "bag":
        from . import write_map_bag

        return [Path(write_map_bag(m, str(output), layer_names=tuple(names), overwrite=True))]
    if fmt == "costmap":
        from . import write_costmap_mask

        if kind not in ("speed", "keepout"):
            raise ConfigError(f"--kind must be speed or keepout, got {kind!r}")
        mask_yaml, info_yaml = write_costmap_mask(m, str(output),
                                                  kind=kind,  # type: ignore[arg-type]
                                                  threshold=threshold)
        return [Path(mask_yaml).with_suffix(".pgm"), Path(mask_yaml), Path(info_yaml)]
    raise ConfigError(f"unknown --format {fmt!r} (ros, npy, png, bag, costmap)")
