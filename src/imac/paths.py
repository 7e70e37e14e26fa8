"""Output paths checked before any work: no collision with an input or another output, and
every location writable, so that a command fails in its first second instead of after an hour.

:func:`check_outputs` is what ``build`` and ``export`` call before reading the first scan.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path

from .errors import OutputError

__all__ = ["TEMP_NAME_EXTRA", "check_outputs", "resolved_target", "same_path"]

#: characters a temporary name adds to a target's name (``.NAME.`` + 16 hex + ``.`` +
#: mkstemp's 8 + ``.tmp``, rounded up): a name longer than the limit minus this is refused
TEMP_NAME_EXTRA = 32


def _real(p: Path) -> str:
    return os.path.realpath(os.path.abspath(p))


def resolved_target(p: str | os.PathLike[str]) -> Path:
    """The file a write to ``p`` replaces: ``p`` itself, or what a symlink at ``p`` points to
    (followed through every link; it need not exist). Temporary files are staged beside it,
    on its filesystem, so that the final rename never crosses devices.

    Raises:
        OutputError: ``p`` is a symlink loop.
    """
    try:
        return Path(os.path.realpath(os.path.abspath(p), strict=True))
    except FileNotFoundError:
        return Path(os.path.realpath(os.path.abspath(p)))
    except OSError as exc:
        raise OutputError(f"{p}: cannot write through this symlink: "
                          f"{exc.strerror or exc}") from None
    except RuntimeError:  # Python < 3.13 may raise it for a loop
        raise OutputError(f"{p}: cannot write through this symlink: a symlink loop"
                          ) from None


def same_path(a: str | os.PathLike[str], b: str | os.PathLike[str]) -> bool:
    """True when ``a`` and ``b`` name the same file (after symlinks; hard links too)."""
    pa, pb = Path(a), Path(b)
    if _real(pa) == _real(pb):
        return True
    try:
        return os.path.samefile(pa, pb)
    except OSError:
        return False


def _inside(child: Path, folder: Path) -> bool:
    c, f = _real(child), _real(folder)
    return c.startswith(f.rstrip(os.sep) + os.sep)


def check_outputs(outputs: Iterable[tuple[str, str | os.PathLike[str]]],
                  inputs: Iterable[str | os.PathLike[str]] = (), *,
                  may_equal: Iterable[tuple[str, str]] = (),
                  folders: Iterable[str] = ()) -> None:
    """Refuse outputs that collide or cannot be written, before anything is read or written.

    Args:
        outputs: ``(role, path)`` pairs, e.g. ``("output", "map.npz")``,
            ``("checkpoint", "ck.npz")``; every path is a file to be written.
        inputs: files or folders the command reads; no output may be one of them (or lie
            inside an input folder).
        may_equal: pairs of roles allowed to name the same file (``--checkpoint`` and
            ``--resume``).
        folders: roles whose output is a folder (a bag): an existing folder there is for
            the writer to judge; only its parent is checked.

    Raises:
        OutputError: an output is an input or another output; its folder cannot be created
            or written; it is an existing folder; its name is too long for a temporary name
            beside it.
    """
    outs = [(role, Path(p)) for role, p in outputs]
    ins = [Path(p) for p in inputs]
    allowed = {frozenset(pair) for pair in may_equal}
    for role, p in outs:
        for q in ins:
            if same_path(p, q) or (q.is_dir() and _inside(p, q)):
                raise OutputError(f"{p}: the {role} path is the input {q}; refusing to "
                                  "overwrite an input")
    for i, (ra, a) in enumerate(outs):
        for rb, b in outs[i + 1:]:
            if same_path(a, b) and frozenset((ra, rb)) not in allowed:
                raise OutputError(f"{a}: the {ra} and the {rb} are the same file; give "
                                  "them different paths")
    folder_roles = set(folders)
    for role, p in outs:
        _check_writable(role, p, folder=role in folder_roles)


def _check_writable(role: str, p: Path, *, folder: bool = False) -> None:
    real = resolved_target(p)  # a symlink is written through: check where it leads
    if not folder and (p.is_dir() or real.is_dir()):
        raise OutputError(f"{p}: the {role} path is a folder")
    probe = real.parent
    while not probe.exists():  # the nearest existing ancestor must let us create the rest
        if probe.parent == probe:
            break
        probe = probe.parent
    if not probe.is_dir():
        raise OutputError(f"{p}: cannot write the {role}: {probe} is not a folder")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise OutputError(f"{p}: cannot write the {role}: {probe} is not writable")
    try:
        limit = os.pathconf(probe, "PC_NAME_MAX")
    except (OSError, ValueError):
        limit = 255
    name = real.name
    if len(name.encode()) + TEMP_NAME_EXTRA > limit:
        raise OutputError(f"{p}: the {role} name is too long ({len(name.encode())} bytes; at "
                          f"most {limit - TEMP_NAME_EXTRA} here, a temporary name beside it "
                          f"adds {TEMP_NAME_EXTRA})")
