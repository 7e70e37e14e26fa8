"""Live layers while building: stream the map to a Rerun viewer (``imac build --rerun``).

Every ``K`` scans a :class:`RerunStream` logs, on the ``scan`` timeline (the scan count):

- ``map/static_map`` (RGB image: white free, black occupied, grey unknown),
  ``map/classes`` (a segmentation image with the Table I class names and colours as its
  annotation context, so hovering a pixel names its class), ``map/activity_<N>`` (RGB on
  the Fig. 8 scale, grey below the evidence gate);
- ``map/robot`` (the sensor's pose: a point and a heading arrow), ``map/path`` (the whole
  path so far, thinned to at most :data:`PATH_POINTS` points) and ``map/scan`` (the hits
  of the latest scan), in the images' pixel coordinates (the map window grows, so each
  log says where its image lies: ``map/extent`` as text, ``stats/*`` as scalars).

The images are north up, one pixel per cell, of the observed part of the window (cropped).
``rerun-sdk`` is an optional dependency (``pip install 'imac[live]'``).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .classes import CLASS_COLORS, CLASS_NAMES
from .errors import ImacError, OutputError

if TYPE_CHECKING:
    from .map import IMacMap

__all__ = ["DEFAULT_EVERY", "PATH_POINTS", "RerunStream", "rerun_available"]

DEFAULT_EVERY = 1000
"""Scans between two logs of the layers (``--rerun-every``)."""

APP_ID = "imac"


def rerun_available() -> bool:
    """True when ``rerun-sdk`` can be imported."""
    try:
        import rerun  # noqa: F401
    except ImportError:
        return False
    return True


def _import_rerun() -> Any:
    try:
        import rerun as rr
    except ImportError:
        raise ImacError("--rerun needs the rerun-sdk package: pip install 'imac[live]' "
                        "(or pip install rerun-sdk)") from None
    return rr


#: at most this many points of ``map/path`` per log (longer paths are thinned)
PATH_POINTS = 20_000


class RerunStream:
    """A Rerun recording of a build: call it with ``(map, poses, batch)`` every K scans.

    Args:
        save: write the recording to this ``.rrd`` file.
        spawn: start a Rerun viewer (the ``rerun`` executable that rerun-sdk installs) and
            stream to it; with ``save`` as well, both receive the stream.
        connect: stream to a running viewer at this gRPC URL instead of spawning one.
        activity_horizon: the ``activity_<N>`` layer logged.
    """

    def __init__(self, *, save: str | os.PathLike[str] | None = None, spawn: bool = True,
                 connect: str | None = None, activity_horizon: int = 16,
                 recording_name: str = "imac build") -> None:
        rr = _import_rerun()
        self._rr = rr
        self.activity = f"activity_{int(activity_horizon)}"
        self.rec = rr.RecordingStream(APP_ID, recording_id=None)
        sinks = []
        if connect is not None or spawn:
            if connect is None:
                if sys.platform.startswith("linux") and not (
                        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
                    raise ImacError("--rerun: no display to open the Rerun viewer on (DISPLAY "
                                    "is not set); use --rerun-save FILE.rrd and open it "
                                    "with `rerun FILE.rrd` where there is one")
                try:
                    rr.spawn(connect=False, recording=self.rec, executable_path=_viewer())
                except Exception as exc:  # no viewer executable, no display
                    why = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc)
                    raise ImacError(f"--rerun: cannot start the Rerun viewer ({why}); use "
                                    "--rerun-save FILE.rrd and open it with `rerun FILE.rrd`"
                                    ) from None
            sinks.append(rr.GrpcSink(connect) if connect else rr.GrpcSink())
        if save is not None:
            self.path: Path | None = Path(save)
            if not self.path.parent.is_dir():  # like every other output: no folders made
                raise OutputError(f"{self.path}: cannot write the recording: "
                                  f"{self.path.parent} is not a folder")
            sinks.append(rr.FileSink(str(self.path)))
        else:
            self.path = None
        if not sinks:
            raise ImacError("--rerun: nothing to stream to (spawn a viewer or give a file)")
        rr.set_sinks(*sinks, recording=self.rec)
        rr.send_recording_name(recording_name, recording=self.rec)
        self._log_static()
        self.logs = 0
        self._path: list[np.ndarray] = []  # world x, y of the path so far (decimated)
        self._path_len = 0

    def _log_static(self) -> None:
        rr = self._rr
        infos = [rr.AnnotationInfo(id=code, label=CLASS_NAMES[code],
                                   color=_hex(CLASS_COLORS[code]))
                 for code in sorted(CLASS_NAMES)]
        rr.log("map/classes", rr.AnnotationContext(infos), static=True, recording=self.rec)

    def __call__(self, m: IMacMap, poses: np.ndarray, batch: Any) -> None:
        """Log the layers of ``m``, the ``poses`` since the last call and ``batch``'s last scan."""
        from .export.layers import render_layer

        rr, rec = self._rr, self.rec
        rr.set_time("scan", sequence=int(m.n_scans), recording=rec)
        view = m.cropped(margin=1)
        h, w = view.shape
        if h == 0 or w == 0:
            return
        ox, oy = view.origin
        res = view.resolution

        def pixels(xy: np.ndarray) -> np.ndarray:
            u = (xy[:, 0] - ox) / res
            v = h - (xy[:, 1] - oy) / res
            return np.stack([u, v], axis=1)

        rr.log("map/static_map", rr.Image(render_layer(view.layer("static_map"),
                                                         kind="trinary")), recording=rec)
        rr.log("map/classes",
               rr.SegmentationImage(np.ascontiguousarray(view.layer("classes")[::-1])),
               recording=rec)
        rr.log(f"map/{self.activity}",
               rr.Image(render_layer(view.layer(self.activity), kind="probability",
                                     cmap="RdBu_r", unknown_colour=(150, 150, 150))),
               recording=rec)
        poses = np.asarray(poses, np.float64).reshape(-1, 3)
        if poses.size:
            p = pixels(poses[:, :2])
            x, y, th = poses[-1]
            head = np.array([[np.cos(th), -np.sin(th)]]) * 0.5 / res  # 0.5 m, image y down
            rr.log("map/robot", rr.Points2D(p[-1:], radii=3.0, colors=[(255, 0, 200)]),
                   recording=rec)
            rr.log("map/robot/heading", rr.Arrows2D(origins=p[-1:], vectors=head,
                                                    colors=[(255, 0, 200)]), recording=rec)
            self._extend_path(poses[:, :2])
            rr.log("map/path", rr.LineStrips2D([pixels(np.concatenate(self._path))],
                                               colors=[(255, 140, 0)]), recording=rec)
            k = batch.n_scans - 1
            a, b = int(batch.offsets[k]), int(batch.offsets[k + 1])
            ang = batch.angles[a:b] + th
            rng = batch.ranges[a:b]
            hit = np.isfinite(rng) & (rng >= batch.range_min[k]) & (
                rng < min(batch.range_max[k], m.config.max_range))
            pts = np.stack([x + rng[hit] * np.cos(ang[hit]), y + rng[hit] * np.sin(ang[hit])],
                           axis=1)
            rr.log("map/scan", rr.Points2D(pixels(pts), radii=1.0, colors=[(0, 200, 255)]),
                   recording=rec)
        obs = view.state.observations
        rr.log("stats/observed_cells", rr.Scalars(float((obs > 0).sum())), recording=rec)
        rr.log("stats/gated_cells",
               rr.Scalars(float((obs >= max(m.config.min_observations, 1)).sum())),
               recording=rec)
        rr.log("map/extent", rr.TextLog(
            f"{w} x {h} cells at {res} m, origin ({ox:.3f}, {oy:.3f}) m, "
            f"{m.n_scans} scans"), recording=rec)
        self.logs += 1

    def _extend_path(self, xy: np.ndarray) -> None:
        """Add poses to the path so far; beyond :data:`PATH_POINTS` points, every other one
        is dropped (the first and the latest kept), so a long build logs a bounded line."""
        self._path.append(np.array(xy, np.float64))
        self._path_len += len(xy)
        if self._path_len > PATH_POINTS:
            allp = np.concatenate(self._path)
            keep = np.zeros(len(allp), bool)
            keep[::2] = True
            keep[-1] = True
            self._path = [allp[keep]]
            self._path_len = int(keep.sum())

    def close(self) -> None:
        """Flush and close the recording (the file is complete after this)."""
        self._rr.disconnect(recording=self.rec)


def _viewer() -> str | None:
    """The ``rerun`` executable rerun-sdk installed beside this Python (a venv's bin/), if
    the PATH does not have one."""
    import shutil

    if shutil.which("rerun"):
        return None
    beside = Path(sys.executable).parent / "rerun"
    return str(beside) if beside.exists() else None


def _hex(c: str) -> tuple[int, int, int]:
    c = c.lstrip("#")
    return int(c[0:2], 16), int(c[2:4], 16), int(c[4:6], 16)
