"""Capture: move the camera to each planned pose and take the view, with retries.

A camera that times out or returns a bad frame is retried ``retries`` times; then
the view is skipped and recorded as such, and the run goes on with the rest.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from tqdm import tqdm

from softgrasp.errors import DeviceError
from softgrasp.hardware.base import CaptureRig, Frame, Pose

__all__ = ["ViewCapture", "check_frame", "capture_views"]

log = logging.getLogger(__name__)


@dataclass
class ViewCapture:
    view: int
    planned: Pose
    frame: Frame | None  # None when skipped
    status: str  # "captured" | "skipped"
    error: str | None = None
    attempts: int = 1


def check_frame(image, width: int, height: int) -> str | None:
    """Why a frame is unusable, or None when it is a (height, width, 3) uint8 image."""
    if image is None:
        return "no frame"
    if not isinstance(image, np.ndarray) or image.size == 0:
        return "empty frame"
    if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
        return f"frame is not 8-bit colour (dtype {image.dtype}, shape {image.shape})"
    if image.shape[:2] != (height, width):
        return f"frame is {image.shape[1]}x{image.shape[0]}, the camera model says {width}x{height}"
    return None


def capture_views(rig: CaptureRig, n: int, retries: int, progress: bool = True) -> list[ViewCapture]:
    """Capture n views from ``rig`` (already connected); bad frames retried, then skipped.

    Any other error stops the capture and carries the views taken so far as its
    ``partial_captures`` attribute.
    """
    cam = rig.camera_model
    out: list[ViewCapture] = []
    poses = rig.planned_poses(n)
    try:
        for i, pose in enumerate(tqdm(poses, desc="capture", unit="view", disable=not progress, leave=False)):
            err = None
            for attempt in range(1, retries + 2):
                try:
                    frame = rig.capture(i, pose)
                    err = check_frame(frame.image, cam.width, cam.height)
                except DeviceError as e:
                    frame, err = None, str(e)
                if err is None:
                    out.append(ViewCapture(i, pose, frame, "captured", attempts=attempt))
                    break
                log.warning("view %d attempt %d: %s", i, attempt, err)
            else:
                out.append(ViewCapture(i, pose, None, "skipped", error=err, attempts=retries + 1))
    except BaseException as e:
        # An arm or hand fault (or Ctrl-C) ends the capture: the views taken so far go with
        # the exception, so that the run's record still lists them.
        e.partial_captures = out
        raise
    return out
