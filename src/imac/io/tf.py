"""TF for the bag reader: 3-D transform algebra (quaternions, composition, slerp) and a
time-indexed transform tree (static and dynamic edges, interpolated lookups).

Plain Python over tuples; no ROS install. :class:`TfTree` answers "the pose of frame B in
frame A at time t" the way ``tf2`` does (static edges at any time, dynamic edges
interpolated between their stamps, within a tolerance at the ends).
"""

from __future__ import annotations

import bisect
import math

__all__ = ["IDENTITY", "Quat", "TfTree", "Transform", "Vec", "compose", "from_2d", "inverse",
           "to_2d"]

Quat = tuple[float, float, float, float]  # (x, y, z, w)
Vec = tuple[float, float, float]
Transform = tuple[Vec, Quat]
_IDENTITY: Transform = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))


# ------------------------------------------------------------------ 3-D transform algebra
def _qmul(a: Quat, b: Quat) -> Quat:
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz)


def _qrot(q: Quat, v: Vec) -> Vec:
    x, y, z, w = q
    vx, vy, vz = v
    # v + 2 w (q_v x v) + 2 q_v x (q_v x v)
    cx, cy, cz = y * vz - z * vy, z * vx - x * vz, x * vy - y * vx
    ccx, ccy, ccz = y * cz - z * cy, z * cx - x * cz, x * cy - y * cx
    return (vx + 2 * (w * cx + ccx), vy + 2 * (w * cy + ccy), vz + 2 * (w * cz + ccz))


def _compose(a: Transform, b: Transform) -> Transform:
    """``a * b``: the pose ``b`` (given in frame ``a``) expressed in ``a``'s parent."""
    (at, aq), (bt, bq) = a, b
    r = _qrot(aq, bt)
    return ((at[0] + r[0], at[1] + r[1], at[2] + r[2]), _qmul(aq, bq))


def _inverse(a: Transform) -> Transform:
    t, (x, y, z, w) = a
    qi = (-x, -y, -z, w)
    r = _qrot(qi, t)
    return ((-r[0], -r[1], -r[2]), qi)


def _normalized(q: Quat) -> Quat:
    n = math.sqrt(sum(c * c for c in q))
    if not (n > 0 and math.isfinite(n)):
        raise ValueError("quaternion of zero or non-finite norm")
    return (q[0] / n, q[1] / n, q[2] / n, q[3] / n)


def _slerp(a: Quat, b: Quat, s: float) -> Quat:
    dot = sum(x * y for x, y in zip(a, b, strict=True))
    if dot < 0:
        b = (-b[0], -b[1], -b[2], -b[3])
        dot = -dot
    if dot > 0.9999995:
        q = tuple(x + s * (y - x) for x, y in zip(a, b, strict=True))
        return _normalized(q)  # type: ignore[arg-type]
    theta = math.acos(min(dot, 1.0))
    sin = math.sin(theta)
    wa, wb = math.sin((1 - s) * theta) / sin, math.sin(s * theta) / sin
    return (wa * a[0] + wb * b[0], wa * a[1] + wb * b[1], wa * a[2] + wb * b[2],
            wa * a[3] + wb * b[3])


def _yaw(q: Quat) -> float:
    x, y, z, w = q
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def _from_2d(x: float, y: float, theta: float) -> Transform:
    return ((x, y, 0.0), (0.0, 0.0, math.sin(theta / 2), math.cos(theta / 2)))


def _to_2d(t: Transform) -> tuple[float, float, float]:
    return (t[0][0], t[0][1], _yaw(t[1]))


class _Series:
    """A time series of transforms of one edge, interpolated at query times (ns)."""

    def __init__(self) -> None:
        self.times: list[int] = []
        self.values: list[Transform] = []
        self._sorted = True

    def add(self, t_ns: int, value: Transform) -> None:
        if self.times and t_ns < self.times[-1]:
            self._sorted = False
        self.times.append(t_ns)
        self.values.append(value)

    def finish(self) -> None:
        if not self._sorted:
            order = sorted(range(len(self.times)), key=self.times.__getitem__)
            self.times = [self.times[i] for i in order]
            self.values = [self.values[i] for i in order]
            self._sorted = True

    def at(self, t_ns: int, tolerance_ns: int) -> Transform | None:
        times = self.times
        if not times:
            return None
        k = bisect.bisect_right(times, t_ns)
        if k == 0:
            return self.values[0] if times[0] - t_ns <= tolerance_ns else None
        if k == len(times):
            return self.values[-1] if t_ns - times[-1] <= tolerance_ns else None
        t0, t1 = times[k - 1], times[k]
        v0, v1 = self.values[k - 1], self.values[k]
        if t0 == t_ns:
            return v0
        s = (t_ns - t0) / (t1 - t0)
        (a, qa), (b, qb) = v0, v1
        return ((a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1]), a[2] + s * (b[2] - a[2])),
                _slerp(qa, qb, s))


class TfTree:
    """Transforms gathered from ``/tf_static`` and ``/tf`` of a bag, queried by time.

    Edges are stored child -> parent (ROS: ``header.frame_id`` is the parent,
    ``child_frame_id`` the child; the transform is the child's pose in the parent). Frame
    names are stored without a leading ``/``.
    """

    def __init__(self) -> None:
        self.static: dict[str, tuple[str, Transform]] = {}
        self.dynamic: dict[str, tuple[str, _Series]] = {}
        self.conflicts = 0

    def add(self, parent: str, child: str, value: Transform, t_ns: int, static: bool) -> None:
        """Add one transform ``parent -> child`` (a second parent of a child is ignored)."""
        parent, child = parent.lstrip("/"), child.lstrip("/")
        if static:
            if child in self.dynamic or self.static.get(child, (parent,))[0] != parent:
                self.conflicts += 1
                return
            self.static[child] = (parent, value)
            return
        entry = self.dynamic.get(child)
        if entry is None:
            if child in self.static:
                self.conflicts += 1
                return
            entry = self.dynamic[child] = (parent, _Series())
        elif entry[0] != parent:
            self.conflicts += 1
            return
        entry[1].add(t_ns, value)

    def finish(self) -> None:
        """Sort every dynamic series by time (call once after gathering)."""
        for _, series in self.dynamic.values():
            series.finish()

    @property
    def frames(self) -> set[str]:
        """Every frame named in the tree."""
        out = set(self.static) | set(self.dynamic)
        out |= {p for p, _ in self.static.values()} | {p for p, _ in self.dynamic.values()}
        return out

    def parent(self, frame: str) -> str | None:
        """The parent of ``frame`` (None at a root)."""
        if frame in self.static:
            return self.static[frame][0]
        if frame in self.dynamic:
            return self.dynamic[frame][0]
        return None

    def path_to_root(self, frame: str) -> list[str]:
        """``[frame, parent, grandparent, ..., root]`` (stops on a cycle)."""
        out = [frame]
        seen = {frame}
        while (p := self.parent(out[-1])) is not None and p not in seen:
            out.append(p)
            seen.add(p)
        return out

    def connected(self, a: str, b: str) -> bool:
        """True when frames ``a`` and ``b`` share a root."""
        return self.path_to_root(a)[-1] == self.path_to_root(b)[-1]

    def _to_root(self, frame: str, t_ns: int, tol: int, static_only: bool
                 ) -> tuple[str, Transform] | None:
        chain = self.path_to_root(frame)
        acc = _IDENTITY
        for child in chain[:-1]:
            if child in self.static:
                value = self.static[child][1]
            elif static_only:
                return None
            else:
                value = self.dynamic[child][1].at(t_ns, tol)
                if value is None:
                    return None
            acc = _compose(value, acc)
        return chain[-1], acc

    def lookup(self, target: str, source: str, t_ns: int, tolerance_ns: int = 0,
               static_only: bool = False) -> Transform | None:
        """The pose of frame ``source`` in frame ``target`` at ``t_ns`` (None if unknown)."""
        target, source = target.lstrip("/"), source.lstrip("/")
        a = self._to_root(source, t_ns, tolerance_ns, static_only)
        b = self._to_root(target, t_ns, tolerance_ns, static_only)
        if a is None or b is None or a[0] != b[0]:
            return None
        return _compose(_inverse(b[1]), a[1])




IDENTITY = _IDENTITY
compose = _compose
inverse = _inverse
from_2d = _from_2d
to_2d = _to_2d
