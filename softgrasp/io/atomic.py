"""Atomic file writes: a temporary file beside the target, fsync, rename.

A crash or Ctrl-C leaves either the old file or the new one, never half a file
(the temporary file is in the same folder, so the rename stays on one file system).
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from pathlib import Path

import numpy as np

__all__ = ["write_bytes", "write_text", "write_json", "jsonable", "writable_reason"]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically, with the usual permissions (0666 less the umask)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600 files
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def writable_reason(path: str | Path, folder: bool = False) -> str | None:
    """Why ``path`` cannot be written (a file, or with ``folder`` a folder), or None if it can.

    Checked by doing what the write will do, in the nearest folder that exists: create
    (and remove) a temporary entry there.  Meant for before long work (a capture, a
    calibration), so that a bad output path is refused before, not after.
    """
    path = Path(path).expanduser()
    if path.exists():
        if folder and not path.is_dir():
            return "exists and is not a folder"
        if not folder and path.is_dir():
            return "is a folder; give a file name"
    parent = path if folder and path.is_dir() else path.parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        return f"{parent} is not a folder"
    try:
        probe = tempfile.mkdtemp(prefix=".softgrasp-probe.", dir=parent)
        os.rmdir(probe)
    except OSError as e:
        return f"cannot write in {parent}: {e.strerror or e}"
    return None


def write_text(path: str | Path, text: str) -> None:
    """:func:`write_bytes` of UTF-8 text (newlines written as given)."""
    write_bytes(path, text.encode("utf-8"))


def jsonable(x):
    """Plain-JSON copy of nested numpy / tuple data; non-finite floats become None."""
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, (np.bool_, bool)):
        return bool(x)
    if isinstance(x, (np.integer, int)):
        return int(x)
    if isinstance(x, (np.floating, float)):
        return float(x) if math.isfinite(float(x)) else None
    return x


def write_json(path: str | Path, obj) -> None:
    """Atomically write ``obj`` as indented JSON (numpy values converted)."""
    write_text(path, json.dumps(jsonable(obj), indent=2) + "\n")
