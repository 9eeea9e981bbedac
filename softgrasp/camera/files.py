"""Camera files: the YAML a calibration writes and a run's ``camera.file`` reads.

A camera file holds a ``camera:`` block exactly like a dataset.yaml's
(:meth:`CameraModel.to_dict <softgrasp.camera.model.CameraModel.to_dict>`, the format
of docs/formats.md) and a ``calibration:`` block that says where the numbers came from
(:meth:`CalibrationResult.calibration_block
<softgrasp.camera.calibration.CalibrationResult.calibration_block>`).  Reading takes
only the ``camera:`` block, so a dataset.yaml reads as a camera file too.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import yaml

from softgrasp.camera.model import CameraModel
from softgrasp.errors import InputError
from softgrasp.io.dataset import atomic_write_text, yaml_key_line

if TYPE_CHECKING:  # only for the annotation: reading a camera file needs no cv2.omnidir
    from softgrasp.camera.calibration import CalibrationResult

__all__ = ["write_camera_file", "read_camera_file"]

_HEADER = "# softgrasp camera file: unified (Mei) model, cv2.omnidir conventions\n"


def write_camera_file(path: str | Path, result: CalibrationResult) -> Path:
    """Write the camera file (atomically): ``camera:`` as in dataset.yaml, plus ``calibration:``."""
    doc = {"camera": result.camera.to_dict(), "calibration": result.calibration_block()}
    text = _HEADER + yaml.safe_dump(doc, sort_keys=False, default_flow_style=None, width=100)
    path = Path(path)
    atomic_write_text(path, text)
    return path


def read_camera_file(path: str | Path) -> CameraModel:
    """Read the ``camera:`` block of a camera file (or of a dataset.yaml).

    Raises:
        InputError: missing file, bad YAML, no ``camera:`` block, or a bad camera
            block (message names the file and, where it can, the line of the key).
    """
    path = Path(path)
    text = _read_text(path)
    doc = _load_yaml(path, text)
    if not isinstance(doc, dict) or not isinstance(doc.get("camera"), dict):
        raise InputError(path, "no 'camera:' block (a mapping with model, image_size, K, D, xi)")
    try:
        return CameraModel.from_dict(doc["camera"], where="camera")
    except ValueError as e:
        raise InputError(path, str(e), yaml_key_line(text, str(e))) from None


def _read_text(path: Path) -> str:
    """The file's text; InputError naming the file when it is missing or unreadable."""
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(path, "no such camera file") from None
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(path, f"cannot read: {e}") from None


def _load_yaml(path: Path, text: str):
    """The parsed YAML (safe loader); InputError with the line of a syntax error."""
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as e:
        line = getattr(getattr(e, "problem_mark", None), "line", None)
        raise InputError(path, f"not valid YAML: {getattr(e, 'problem', e)}",
                         None if line is None else line + 1) from None
