"""A lab's own driver, written outside softgrasp as a lab would: it only subclasses the
interfaces of softgrasp.hardware.base and is named by ``_target_`` in the lab's own
config file (lab_conf/capture/lab_rig.yaml beside this file)."""

from __future__ import annotations

from pathlib import Path

import cv2

from softgrasp.hardware.base import Arm, BadFrameError, Camera, DeviceRig, Frame, Pose
from softgrasp.hardware.sim.rig import circle_poses


class LabArm(Arm):
    """An arm whose controller reports poses at its encoders' resolution."""

    instances: list["LabArm"] = []

    def __init__(self, host: str = "10.0.0.2", resolution_mm: float = 0.01, resolution_deg: float = 0.001):
        self.host, self.res_mm, self.res_deg = host, float(resolution_mm), float(resolution_deg)
        self.moves: list[Pose] = []
        self._pose = Pose(0.0, -400.0, 300.0, 0.0)
        self.retreated = False
        LabArm.instances.append(self)

    def _q(self, v: float, r: float) -> float:
        return round(float(v) / r) * r

    def move_to(self, pose: Pose, frame: str = "camera") -> Pose:
        self._require_connected()
        self._pose = Pose(self._q(pose.x_mm, self.res_mm), self._q(pose.y_mm, self.res_mm),
                          self._q(pose.z_mm, self.res_mm), self._q(pose.yaw_deg, self.res_deg))
        self.moves.append(self._pose)
        return self._pose

    def current_pose(self, frame: str = "camera") -> Pose:
        self._require_connected()
        return self._pose

    def retreat(self) -> None:
        self._pose = Pose(self._pose.x_mm, self._pose.y_mm, 300.0, self._pose.yaw_deg)
        self.retreated = True


class LabFolderCamera(Camera):
    """A frame grabber that drops numbered PNGs into a folder; read() takes the next one."""

    def __init__(self, folder: str, width: int = 640, height: int = 480):
        self.folder, self.width, self.height = Path(folder), int(width), int(height)
        self._files: list[Path] = []
        self._next = 0

    def connect(self) -> None:
        self._files = sorted(self.folder.glob("*.png"))
        self._next = 0
        super().connect()

    def read(self, timeout_ms=None):
        self._require_connected()
        if self._next >= len(self._files):
            raise BadFrameError(f"lab camera: no more frames in {self.folder}")
        img = cv2.imread(str(self._files[self._next]), cv2.IMREAD_COLOR)
        self._next += 1
        return img


class LabRig(DeviceRig):
    """The lab's whole rig: its arm carries its camera around ``capture.path``."""

    instances: list["LabRig"] = []

    def __init__(self, capture_cfg, camera, obj=None, noise=None, seed=0):
        self.cfg, self.camera_model = capture_cfg, camera
        self.grasp_plane_z_mm = float(capture_cfg.grasp_plane_z_mm)
        self.arm = LabArm(**dict(capture_cfg.extra.get("arm_args") or {}))
        self.camera = LabFolderCamera(capture_cfg.extra.frames, camera.width, camera.height)
        LabRig.instances.append(self)

    def planned_poses(self, n):
        return circle_poses(self.cfg.path, n, self.grasp_plane_z_mm)

    def capture(self, view, pose):
        reached = self.move_arm(view, pose)
        return Frame(view, self.camera.read(), reached)
