"""Fault-injecting backends for the fault tests (test code: softgrasp never imports it).

Each is picked up by ``_target_`` exactly as a lab's driver would be, and keeps its
instances in ``instances`` so a test can inspect the device after the run.
"""

from __future__ import annotations

import threading
import time
from collections import Counter

import cv2

from softgrasp.hardware.base import DeviceTimeoutError, HandState
from softgrasp.hardware.opencv_camera import OpenCVRig
from softgrasp.hardware.replay import ReplayRig
from softgrasp.hardware.sim.arm import SimArm
from softgrasp.hardware.sim.hand import SimHand


def _faulty(views, attempts: int, view: int, attempt: int) -> bool:
    return view in views and (attempts < 0 or attempt <= attempts)


class FlakyReplayRig(ReplayRig):
    """A replayed camera that times out or returns bad frames.

    ``capture.extra``: ``timeout_views`` / ``bad_views`` (lists of view numbers) and
    ``timeout_attempts`` / ``bad_attempts`` (how many first attempts fail; -1: all).
    A bad frame is one row short (the capture stage's frame check refuses it).
    """

    instances: list["FlakyReplayRig"] = []

    def __init__(self, capture_cfg, camera=None, obj=None, noise=None, seed=0):
        super().__init__(capture_cfg, camera, obj, noise, seed)
        extra = capture_cfg.get("extra") or {}
        self.timeout_views = {int(v) for v in extra.get("timeout_views", [])}
        self.timeout_attempts = int(extra.get("timeout_attempts", -1))
        self.bad_views = {int(v) for v in extra.get("bad_views", [])}
        self.bad_attempts = int(extra.get("bad_attempts", -1))
        self.attempts: Counter = Counter()
        FlakyReplayRig.instances.append(self)

    def capture(self, view, pose):
        self.attempts[view] += 1
        k = self.attempts[view]
        if _faulty(self.timeout_views, self.timeout_attempts, view, k):
            raise DeviceTimeoutError(f"fake camera: no frame within 50 ms (attempt {k})")
        frame = super().capture(view, pose)
        if _faulty(self.bad_views, self.bad_attempts, view, k):
            frame.image = frame.image[:-1]
        return frame


class _HangingCapture:
    """cv2.VideoCapture over a video file whose read of chosen frames hangs for a while."""

    def __init__(self, source, api, hang_frames, hang_s):
        self._cap = cv2.VideoCapture(source, api)
        self._hang_frames, self._hang_s = set(hang_frames), float(hang_s)
        self._pos = 0
        self.release_event = threading.Event()

    def isOpened(self):
        return self._cap.isOpened()

    def get(self, prop):
        return self._cap.get(prop)

    def set(self, prop, value):
        if prop == cv2.CAP_PROP_POS_FRAMES:
            self._pos = int(value)
        return self._cap.set(prop, value)

    def grab(self):
        self._pos += 1
        return self._cap.grab()

    def read(self):
        if self._pos in self._hang_frames:
            time.sleep(self._hang_s)
        self._pos += 1
        return self._cap.read()

    def release(self):
        self._cap.release()


class HangingOpenCVRig(OpenCVRig):
    """capture=opencv whose video reads of ``capture.extra.hang_frames`` hang ``hang_s`` seconds."""

    instances: list["HangingOpenCVRig"] = []

    def __init__(self, capture_cfg, camera, obj=None, noise=None, seed=0):
        extra = capture_cfg.extra
        frames, hang_s = list(extra.get("hang_frames", [])), float(extra.get("hang_s", 0.3))
        super().__init__(capture_cfg, camera, obj, noise, seed,
                         capture_factory=lambda src, api: _HangingCapture(src, api, frames, hang_s))
        HangingOpenCVRig.instances.append(self)


class FailingArm(SimArm):
    """The simulated arm whose ``fail_at_move``-th move raises the driver's own error."""

    instances: list["FailingArm"] = []

    def __init__(self, fail_at_move: int = 3, message: str = "joint 4 following error", **kw):
        super().__init__(**kw)
        self.fail_at_move, self.message, self.moves = int(fail_at_move), str(message), 0
        FailingArm.instances.append(self)

    def move_to(self, pose, frame="camera"):
        self.moves += 1
        if self.moves == self.fail_at_move:
            raise RuntimeError(self.message)  # a lab driver's own exception type
        return super().move_to(pose, frame)


class FailingHand(SimHand):
    """The simulated hand; its ``fail_at_state``-th state query raises (mode ``raise``) or
    reports the fingers closed (mode ``closed``); -1 never fails."""

    instances: list["FailingHand"] = []

    def __init__(self, fail_at_state: int = -1, mode: str = "raise", **kw):
        super().__init__(**kw)
        self.fail_at_state, self.mode, self.calls = int(fail_at_state), str(mode), 0
        FailingHand.instances.append(self)

    def state(self):
        self.calls += 1
        if self.calls == self.fail_at_state:
            if self.mode == "raise":
                raise OSError("gripper serial port: no response")
            return HandState(0.0, 4.0, is_open=False)
        return super().state()
