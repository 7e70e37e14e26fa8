"""The project's error types: known failures that the CLI turns into one-line messages."""

from __future__ import annotations

__all__ = [
    "ConfigError",
    "ImacError",
    "InputError",
    "MapFileError",
    "MapSizeError",
    "OutputError",
    "ScanError",
    "UnknownLayerError",
]


class ImacError(Exception):
    """Base class of every error the CLI reports as one line (exit code 1)."""


class ConfigError(ImacError, ValueError):
    """A configuration value is out of range or of the wrong type."""


class InputError(ImacError):
    """A log, bag or scan cannot be read; the message names the file (and line)."""


class MapFileError(ImacError):
    """A map file is missing, not a map, of an unknown version or inconsistent."""


class MapSizeError(ImacError):
    """A scan asked the map to grow beyond the configured cell budget."""


class OutputError(ImacError):
    """An output path cannot be used: it is an input or another output of the same command,
    an existing file or folder the tool did not write, or a location that is not writable."""


class ScanError(ImacError, ValueError):
    """A scan or packed batch given to the Python API is malformed (types, shapes, values)."""


class UnknownLayerError(ImacError, KeyError):
    """A layer name that :meth:`imac.IMacMap.layer` does not know."""

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else "unknown layer"
