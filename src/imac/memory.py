"""The memory a map may take on this machine: what is available, within the process's limits.

A map holds 24 bytes per cell, but using one takes more: growing the window copies it, a
cropped copy is saved, and the layers (``imac info``, exports, figures) are float64 arrays
of the same shape. Measured: ``imac info`` of a 15,000 x 15,000 map peaked at 86 bytes per
cell, and a build whose 840 m diagonal pose jump grew it to about 1.4e8 cells at 5 cm at
about 95. :data:`PEAK_BYTES_PER_CELL` is that
peak; :func:`cell_budget` is how many cells fit in the memory available now.
"""

from __future__ import annotations

import contextlib
import os
import resource

__all__ = ["PEAK_BYTES_PER_CELL", "available_bytes", "cell_budget"]

PEAK_BYTES_PER_CELL = 96
"""Peak memory of building or using a map, per cell (bytes; measured, see above)."""


def _meminfo(key: str) -> int | None:
    with contextlib.suppress(OSError, ValueError), open("/proc/meminfo") as fh:
        for line in fh:
            if line.startswith(key + ":"):
                return int(line.split()[1]) * 1024
    return None


def _self_status(key: str) -> int:
    with contextlib.suppress(OSError, ValueError), open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith(key + ":"):
                return int(line.split()[1]) * 1024
    return 0


def _cgroup_room() -> int | None:
    """Bytes the process's cgroup (v2, else v1) still allows, or None without a limit."""
    with contextlib.suppress(OSError, ValueError):
        with open("/proc/self/cgroup") as fh:
            rel = next((ln.split(":", 2)[2].strip() for ln in fh if ln.startswith("0::")), None)
        if rel is not None:
            base = os.path.join("/sys/fs/cgroup", rel.lstrip("/"))
            with open(os.path.join(base, "memory.max")) as fh:
                limit = fh.read().strip()
            if limit != "max":
                with open(os.path.join(base, "memory.current")) as fh:
                    used = int(fh.read())
                return max(int(limit) - used, 0)
            return None
    with contextlib.suppress(OSError, ValueError):
        with open("/sys/fs/cgroup/memory/memory.limit_in_bytes") as fh:
            limit1 = int(fh.read())
        if limit1 < 1 << 60:
            with open("/sys/fs/cgroup/memory/memory.usage_in_bytes") as fh:
                return max(limit1 - int(fh.read()), 0)
    return None


def available_bytes() -> int:
    """Bytes this process may still allocate: the least of the machine's available memory
    (``MemAvailable``), the cgroup's room and the address-space limit (``RLIMIT_AS``) less
    what the process maps already. Without /proc (not Linux): the physical memory."""
    room = []
    avail = _meminfo("MemAvailable")
    if avail is not None:
        room.append(avail)
    cg = _cgroup_room()
    if cg is not None:
        room.append(cg)
    with contextlib.suppress(OSError, ValueError):
        soft, _ = resource.getrlimit(resource.RLIMIT_AS)
        if soft != resource.RLIM_INFINITY:
            room.append(max(soft - _self_status("VmSize"), 0))
    if not room:
        try:
            room.append(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
        except (OSError, ValueError, AttributeError):
            room.append(1 << 40)
    return min(room)


def cell_budget(held_cells: int = 0) -> int:
    """Cells a map may have on this machine now, counting the ``held_cells`` it has already
    (their memory is in use, so it counts as available to them)."""
    return (available_bytes() + 24 * max(held_cells, 0)) // PEAK_BYTES_PER_CELL
