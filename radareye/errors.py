"""Error types that carry where a problem is (file, line, field), so the CLI prints one clear line."""

from __future__ import annotations


class RadarEyeError(Exception):
    """Base class of every error the CLI reports as one line without a traceback."""


class ConfigError(RadarEyeError):
    """A bad mmWave .cfg: names the file, the line number and the field.

    Attributes: ``path`` (file name or ``<string>``), ``line_no`` (1-based, 0 when the problem is about
    the whole file, e.g. a missing command), ``field`` (command and argument name) and ``reason``.
    """

    def __init__(self, path: str, line_no: int, field: str, reason: str) -> None:
        self.path = path
        self.line_no = line_no
        self.field = field
        self.reason = reason
        where = f"{path}:{line_no}" if line_no > 0 else path
        super().__init__(f"{where}: {field}: {reason}" if field else f"{where}: {reason}")


class UnsupportedConfigError(RadarEyeError):
    """A valid configuration that uses a feature a command does not support (e.g. advanced frames)."""


class CaptureError(RadarEyeError):
    """A raw capture that cannot be read (empty, unreadable, wrong layout): names the file."""


class SourceError(RadarEyeError):
    """A frame source that cannot be opened or fails while streaming."""
