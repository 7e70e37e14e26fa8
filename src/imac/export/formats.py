"""One entry point for every export format (what ``imac export`` and the demo call)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from ..errors import ImacError
from ..layers import layer_spec

if TYPE_CHECKING:
    from ..map import IMacMap

__all__ = ["export_layers"]


def export_layers(m: IMacMap, names: Sequence[str], fmt: str, output: Path, *,
                  mode: str | None = None, kind: str = "speed", threshold: int = 50,
                  scale: int = 1) -> list[Path]:
    """Write layers in one of the export formats; return the files written."""
    output.parent.mkdir(parents=True, exist_ok=True)
    if fmt == "ros":
        from . import write_ros_map_layer

        if mode not in (None, "trinary", "raw", "scale"):
            raise ImacError(f"--mode must be trinary, raw or scale, got {mode!r}")
        y = write_ros_map_layer(m, names[0], str(output), mode=mode)  # type: ignore[arg-type]
        images = [Path(y).with_suffix(s) for s in (".pgm", ".png")]
        return [Path(y), *(p for p in images if p.exists())]
    if fmt == "npy":
        from . import write_npy_layer

        spec = layer_spec(names[0])
        return [Path(p) for p in write_npy_layer(
            m.layer(names[0]), str(output), resolution=m.resolution, origin=m.origin,
            layer_name=names[0], units=spec.unit, description=spec.description)]
    if fmt == "png":
        from . import write_png_map_layer

        path = output if output.suffix == ".png" else output.with_suffix(".png")
        return [Path(write_png_map_layer(m, names[0], str(path), scale=scale))]
    if fmt == "bag":
        from . import write_map_bag

        return [Path(write_map_bag(m, str(output), layer_names=tuple(names), overwrite=True))]
    if fmt == "costmap":
        from . import write_costmap_mask

        if kind not in ("speed", "keepout"):
            raise ImacError(f"--kind must be speed or keepout, got {kind!r}")
        return [Path(p) for p in write_costmap_mask(m, str(output),
                                                    kind=kind,  # type: ignore[arg-type]
                                                    threshold=threshold)]
    raise ImacError(f"unknown --format {fmt!r} (ros, npy, png, bag, costmap)")
