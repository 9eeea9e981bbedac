"""Typed errors: each names what was wrong and where (file, line, view, config key).

The CLI turns any ``SoftgraspError`` into one line on stderr and a non-zero exit;
anything else is a bug and keeps its traceback.
"""

from __future__ import annotations

__all__ = ["SoftgraspError", "ConfigError", "InputError", "StageError", "DeviceError"]


class SoftgraspError(Exception):
    """Base class of the errors a user can cause and fix."""


class ConfigError(SoftgraspError, ValueError):
    """A config value is unusable; ``key`` is its dotted path (e.g. ``k2``)."""

    def __init__(self, key: str, message: str):
        self.key = key
        super().__init__(f"config key '{key}': {message}")


class InputError(SoftgraspError, ValueError):
    """A file handed in by the user is unusable; names the file and, if known, the line."""

    def __init__(self, path: str, message: str, line: int | None = None):
        self.path, self.line = str(path), line
        where = f"{path}:{line}" if line is not None else f"{path}"
        super().__init__(f"{where}: {message}")


class StageError(SoftgraspError, RuntimeError):
    """A stage cannot produce its result; names the stage and, if known, the view."""

    def __init__(self, stage: str, message: str, view: int | None = None):
        self.stage, self.view = stage, view
        where = f"{stage}" + (f", view {view}" if view is not None else "")
        super().__init__(f"{where}: {message}")


class DeviceError(SoftgraspError, RuntimeError):
    """A hardware backend failed (timeout, bad frame, driver error)."""
