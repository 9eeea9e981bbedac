"""Interfaces of the devices softgrasp drives: a capture rig (camera + arm), a hand.

A backend is chosen by a Hydra config group and built from its ``_target_``, so a
lab's own driver plugs in without editing softgrasp.  Every backend is a context
manager: leaving the ``with`` block, by any path, releases the device.
"""

from __future__ import annotations

import abc
from dataclasses import asdict, dataclass

import numpy as np

from ..camera_model import CameraModel
from ..objects import SceneObject

__all__ = ["Pose", "Frame", "CaptureRig"]


@dataclass(frozen=True)
class Pose:
    """A camera (hand) pose: centre in world mm, yaw in degrees CCW about +z."""

    x_mm: float
    y_mm: float
    z_mm: float
    yaw_deg: float

    def as_tuple(self) -> tuple[float, float, float, float]:
        return (self.x_mm, self.y_mm, self.z_mm, self.yaw_deg)

    def to_dict(self) -> dict:
        return {k: float(v) for k, v in asdict(self).items()}


@dataclass
class Frame:
    """One captured view: the BGR image and the pose the arm reports for it."""

    view: int
    image: np.ndarray  # (H, W, 3) uint8 BGR
    pose: Pose


class CaptureRig(abc.ABC):
    """A camera carried around the object by an arm (or an object on a turntable)."""

    #: the model perception must use (the calibrated one, not the truth)
    camera_model: CameraModel
    #: height of the camera centre above the table, mm
    grasp_plane_z_mm: float
    #: the object when the backend knows it (simulation, a dataset with truth), else None
    truth: SceneObject | None = None

    def __enter__(self) -> "CaptureRig":
        self.connect()
        return self

    def __exit__(self, *exc) -> None:
        self.disconnect()

    def connect(self) -> None:  # noqa: B027 - optional for backends with nothing to open
        """Open the devices."""

    def disconnect(self) -> None:  # noqa: B027
        """Release the devices; must be safe to call twice."""

    @abc.abstractmethod
    def planned_poses(self, n: int) -> list[Pose]:
        """The n poses the camera should take, in capture order."""

    @abc.abstractmethod
    def capture(self, view: int, pose: Pose) -> Frame:
        """Move to ``pose``, take an image; raise DeviceError on a timeout or bad frame."""
