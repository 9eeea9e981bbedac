"""``capture=opencv``: a real camera read through ``cv2.VideoCapture``, paired with poses.

Two pieces, after LeRobot's camera backends (one small class per device kind):

- :class:`OpenCVCamera` — a :class:`~softgrasp.hardware.base.Camera` over
  ``cv2.VideoCapture``: a device index (``0``), a video file (``views.avi``), an image
  sequence (``frames/%03d.png``) or a stream URL (``rtsp://...``).  Every read runs in
  a daemon worker thread and waits at most ``timeout_ms`` (a hung USB camera or a
  dead stream raises :class:`DeviceTimeoutError`, not a frozen run); a missing, empty,
  wrongly sized or non-colour frame raises :class:`BadFrameError`; use outside a
  ``with`` block raises :class:`DeviceNotConnectedError`.  The capture stage retries
  such a view ``capture.retries`` times, then skips it.
- :class:`OpenCVRig` — the rig: the camera plus where each frame was taken from,
  ``capture.extra.poses``:

  ``arm``: an arm backend (``capture.extra.arm._target_``, a lab's driver, a
  :class:`~softgrasp.hardware.base.Arm`) moves the camera along ``capture.path``
  (the simulator's circle); each view is read after the arm reports the pose reached,
  and recorded with that pose.  An optional hand (``capture.extra.hand._target_``) is
  opened on connect and checked open before each view.

  ``turntable``: the camera is fixed and the object turns on a turntable.  The run's
  world frame is the turntable's own frame (fixed to the object; it coincides with
  the room at turntable angle 0).  A frame taken at turntable angle φ (degrees,
  counter-clockwise seen from above; ``direction: cw`` negates) sees the object as a
  camera moved by -φ about the axis would see the unturned object, so its equivalent
  pose is: position ``c + R(-φ)(C - c)``, yaw ``ψ - φ``, where c is the axis
  (``turntable.center_mm``, default ``capture.path.center_mm``) and (C, ψ) the fixed
  camera (``turntable.camera``; default: on ``capture.path`` at ``start_deg``, facing
  the axis).  Equal steps of a full turn give the simulator's circle walked the other
  way round.  The angle of each frame: ``turntable.angles_file`` (a CSV
  ``frame,angle_deg``, one row per view), or ``turntable.angles_deg`` (a list, with
  ``turntable.frames`` the frame of each; default frame k for angle k), or
  ``start_deg + k * step_deg`` (``step_deg`` default 360/n) at frames
  ``frame_start + k * frame_step``.  A list longer than n gives an evenly spaced
  subset (as a replay does).

For video files the frame of each view is read by index (seeking when needed); for a
live device or stream each view takes a fresh frame (``flush_frames`` buffered frames
are dropped first, so the frame is not older than the move).

The background pass (``segment=background`` reads it), ``capture.extra.background``:

- ``null`` (default): none.
- an image file (``empty.png``): the empty scene of a fixed camera, every view's background
  (``poses=turntable``: the room does not turn with the object).
- a video file or an image sequence (``empty.avi``, ``empty/%03d.png``): the empty scene taken
  along the same poses before the object was placed, the frame of each view read at that view's
  frame index (``frame_start + k * frame_step``, or the turntable's frames).
- ``pass`` (``poses=arm``, a live camera): before the first view the rig asks for an empty table
  (:meth:`OpenCVRig.clear_table`), the arm walks every planned pose and takes
  ``capture.background_frames`` frames at each (their per-pixel median), then the rig waits for
  the object (:meth:`OpenCVRig.place_object`).  Both wait for Enter on the terminal; a lab's
  subclass may have a robot do them.
"""

from __future__ import annotations

import csv
import logging
import math
import sys
import threading
from pathlib import Path
from typing import Any, Callable

import cv2
import numpy as np

from softgrasp.camera.model import CameraModel
from softgrasp.errors import ConfigError, DeviceError, InputError, StageError
from softgrasp.hardware.base import (Arm, BadFrameError, Camera, DeviceRig, DeviceTimeoutError, Frame, Hand, Pose,
                   device_from_config, view_heights)
from softgrasp.hardware.replay import subset_indices
from softgrasp.hardware.sim.rig import circle_poses, median_frame

__all__ = ["OpenCVCamera", "OpenCVRig", "turntable_pose", "parse_source"]

log = logging.getLogger(__name__)

_APIS = {"any": "CAP_ANY", "ffmpeg": "CAP_FFMPEG", "gstreamer": "CAP_GSTREAMER", "v4l2": "CAP_V4L2",
         "dshow": "CAP_DSHOW", "msmf": "CAP_MSMF", "avfoundation": "CAP_AVFOUNDATION", "images": "CAP_IMAGES"}


def parse_source(source: Any, key: str = "capture.extra.source") -> int | str:
    """A device index (int or digits), a stream URL, an image-sequence pattern, or an existing file.

    Raises:
        ConfigError: no source, or a file path that does not exist.
    """
    if source is None or (isinstance(source, str) and not source.strip()):
        raise ConfigError(key, "capture=opencv needs a source: a device index (0), a video file or a stream URL")
    if isinstance(source, bool):
        raise ConfigError(key, f"not a source: {source!r}")
    if isinstance(source, int):
        return source
    s = str(source).strip()
    if s.isdigit():
        return int(s)
    if "://" in s or "%" in s:
        return s
    p = Path(s).expanduser()
    if not p.is_file():
        raise ConfigError(key, f"no such video file {s!r} (and not a device index or a URL)")
    return str(p)


class _PendingRead:
    """One read running in a daemon thread (a hung driver must not hang the run's exit)."""

    def __init__(self, fn: Callable[[], np.ndarray | None], frame_index: int | None):
        self.frame_index = frame_index
        self.done = threading.Event()
        self.result: Any = None
        self.error: BaseException | None = None
        self.thread = threading.Thread(target=self._run, args=(fn,), daemon=True, name="softgrasp-camera-read")
        self.thread.start()

    def _run(self, fn) -> None:
        try:
            self.result = fn()
        except BaseException as e:  # noqa: BLE001 - handed to the reader, never lost in the thread
            self.error = e
        finally:
            self.done.set()


class OpenCVCamera(Camera):
    """A camera (or video) read through ``cv2.VideoCapture``.

    Args:
        source: device index, video file, image-sequence pattern or stream URL.
        width, height: the size frames must have (the camera model's); a device is
            asked for it, a file or stream is checked against it.
        timeout_ms: default read timeout.
        api: cv2 backend preference (any, ffmpeg, gstreamer, v4l2, dshow, msmf, avfoundation, images).
        flush_frames: for a live source, frames dropped before each read.
        capture_factory: builds the capture object from (source, api id); default
            ``cv2.VideoCapture`` (tests pass a stand-in).
    """

    def __init__(self, source: int | str, width: int, height: int, timeout_ms: float = 1000.0, api: str = "any",
                 flush_frames: int = 0, capture_factory: Callable[[Any, int], Any] | None = None):
        self.source = source
        self.width, self.height = int(width), int(height)
        self.timeout_ms = float(timeout_ms)
        if api not in _APIS:
            raise ConfigError("capture.extra.api", f"unknown {api!r} ({', '.join(_APIS)})")
        self.api = int(getattr(cv2, _APIS[api], cv2.CAP_ANY))
        self.flush_frames = int(flush_frames)
        self._factory = capture_factory or (lambda src, api_id: cv2.VideoCapture(src, api_id))
        self._cap = None
        self._pending: _PendingRead | None = None
        self._next_index = 0
        self.frame_count: int | None = None
        self.is_file = isinstance(source, str) and "://" not in source

    @property
    def name(self) -> str:
        return f"camera {self.source!r}"

    def connect(self) -> None:
        if self._connected:
            return
        try:
            cap = self._factory(self.source, self.api)
        except Exception as e:  # noqa: BLE001 - a driver's own error, as a device error
            raise BadFrameError(f"{self.name}: cannot open: {type(e).__name__}: {e}") from e
        if cap is None or not cap.isOpened():
            raise BadFrameError(f"{self.name}: cannot open (no such device, unreadable file or unsupported codec)")
        if not self.is_file:
            cap.set(cv2.CAP_PROP_FRAME_WIDTH, self.width)
            cap.set(cv2.CAP_PROP_FRAME_HEIGHT, self.height)
        else:
            n = cap.get(cv2.CAP_PROP_FRAME_COUNT)
            self.frame_count = int(n) if n and n > 0 else None
        self._cap, self._next_index = cap, 0
        super().connect()

    def disconnect(self) -> None:
        cap, self._cap = self._cap, None
        p, self._pending = self._pending, None
        if p is not None and not p.done.wait(self.timeout_ms / 1000.0):
            log.error("%s: a read is still hung at disconnect; leaving the device to the process exit", self.name)
            cap = None
        if cap is not None:
            try:
                cap.release()
            except Exception as e:  # noqa: BLE001 - releasing must not raise on an exit path
                log.error("%s: release failed: %s", self.name, e)
        super().disconnect()

    # ---- the worker's side
    def _grab(self, frame_index: int | None, flush: bool = True) -> np.ndarray | None:
        cap = self._cap
        if self.is_file and frame_index is not None:
            if self.frame_count is not None and frame_index >= self.frame_count:
                raise BadFrameError(f"{self.name}: no frame {frame_index}, the video has {self.frame_count}")
            if frame_index < self._next_index or frame_index > self._next_index + 50:
                cap.set(cv2.CAP_PROP_POS_FRAMES, frame_index)
            else:
                for _ in range(frame_index - self._next_index):
                    if not cap.grab():
                        raise BadFrameError(f"{self.name}: the video ended before frame {frame_index}")
            self._next_index = frame_index
        elif not self.is_file and flush:
            for _ in range(self.flush_frames):
                cap.grab()
        ok, img = cap.read()
        self._next_index += 1
        return img if ok else None

    def _check(self, img, frame_index: int | None) -> np.ndarray:
        at = "" if frame_index is None else f" (frame {frame_index})"
        if img is None:
            end = " (end of the video?)" if self.is_file else ""
            raise BadFrameError(f"{self.name}: no frame{at}{end}")
        if not isinstance(img, np.ndarray) or img.size == 0:
            raise BadFrameError(f"{self.name}: empty frame{at}")
        if img.dtype != np.uint8:
            raise BadFrameError(f"{self.name}: frame{at} is {img.dtype}, need 8-bit")
        if img.ndim == 2 or (img.ndim == 3 and img.shape[2] == 1):
            img = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
        elif img.ndim == 3 and img.shape[2] == 4:
            img = cv2.cvtColor(img, cv2.COLOR_BGRA2BGR)
        if img.ndim != 3 or img.shape[2] != 3:
            raise BadFrameError(f"{self.name}: frame{at} has shape {img.shape}, need (H, W, 3) colour")
        if img.shape[:2] != (self.height, self.width):
            raise BadFrameError(f"{self.name}: frame{at} is {img.shape[1]}x{img.shape[0]}, the camera model "
                                f"says {self.width}x{self.height}")
        return np.ascontiguousarray(img)

    def read(self, timeout_ms: float | None = None, frame_index: int | None = None, flush: bool = True) -> np.ndarray:
        """The next frame (or, for a video file, frame ``frame_index``): (H, W, 3) uint8 BGR.
        ``flush=False``: a live source's buffered frames are not dropped first (the next frames of a
        still camera, after one read that did).

        Raises:
            DeviceNotConnectedError: outside a ``with`` block.
            DeviceTimeoutError: no frame within ``timeout_ms`` (default: the camera's).
                A read that timed out keeps running; the next read waits for it and,
                for a live source, throws its (stale) frame away.
            BadFrameError: no frame, or one of the wrong size or type.
        """
        self._require_connected()
        t = self.timeout_ms if timeout_ms is None else float(timeout_ms)
        p = self._pending
        if p is not None:
            if not p.done.wait(t / 1000.0):
                raise DeviceTimeoutError(f"{self.name}: no frame within {t:g} ms (an earlier read is still hung)")
            self._pending = None
            if not (self.is_file and p.frame_index == frame_index and p.error is None and frame_index is not None):
                p = None  # stale: taken before the arm's latest move, or another frame
        if p is None:
            p = _PendingRead(lambda: self._grab(frame_index, flush), frame_index)
            if not p.done.wait(t / 1000.0):
                self._pending = p
                raise DeviceTimeoutError(f"{self.name}: no frame within {t:g} ms")
        if p.error is not None:
            if isinstance(p.error, BadFrameError):
                raise p.error
            raise BadFrameError(f"{self.name}: read failed: {type(p.error).__name__}: {p.error}") from p.error
        return self._check(p.result, frame_index)


def turntable_pose(camera: Pose, center_xy: tuple[float, float], angle_deg: float) -> Pose:
    """The equivalent camera pose, in the turntable's (object's) frame, of a fixed camera
    ``camera`` when the turntable has turned by ``angle_deg`` (CCW seen from above).

    >>> p = turntable_pose(Pose(0.0, -200.0, 69.0, 0.0), (0.0, 0.0), 90.0)
    >>> [round(v, 6) + 0.0 for v in p.as_tuple()]
    [-200.0, 0.0, 69.0, -90.0]
    """
    a = math.radians(-float(angle_deg))
    cx, cy = (float(v) for v in center_xy)
    dx, dy = camera.x_mm - cx, camera.y_mm - cy
    yaw = (camera.yaw_deg - float(angle_deg) + 180.0) % 360.0 - 180.0
    return Pose(cx + math.cos(a) * dx - math.sin(a) * dy, cy + math.sin(a) * dx + math.cos(a) * dy,
                camera.z_mm, yaw)


class OpenCVRig(DeviceRig):
    """``capture=opencv``: an :class:`OpenCVCamera` with poses from an arm or a turntable.

    Args (as pipeline.build_rig passes them):
        capture_cfg: ``capture`` — ``extra.source`` (required), ``extra.poses``
            (``arm`` | ``turntable``), ``extra.arm`` / ``extra.hand`` (drivers by
            ``_target_``), ``extra.turntable`` (see the module docstring), ``extra.api``,
            ``extra.flush_frames``, ``extra.frame_start``, ``extra.frame_step``;
            ``timeout_ms``, ``grasp_plane_z_mm``, ``path``; ``view_frames`` (a live camera: that many
            frames at each view, their per-pixel median) and ``background_frames`` (the pass's, likewise).
        camera: the calibrated camera model (``camera=`` / ``camera.file=``).
        obj: the object when the run knows it (used as the truth for metrics), else None.
        noise, seed: unused (a real camera brings its own).
    """

    takes_view_frames = True  # a live camera's k frames at each view (refused on a recorded source)

    def __init__(self, capture_cfg, camera: CameraModel, obj=None, noise=None, seed: int = 0,
                 capture_factory: Callable[[Any, int], Any] | None = None):
        extra = capture_cfg.get("extra") or {}
        self.cfg = capture_cfg
        self.camera_model = camera
        self.grasp_plane_z_mm = float(capture_cfg.grasp_plane_z_mm)
        self.truth = obj
        self.camera = OpenCVCamera(parse_source(extra.get("source")), camera.width, camera.height,
                                   timeout_ms=float(capture_cfg.get("timeout_ms", 1000)),
                                   api=str(extra.get("api", "any")), flush_frames=int(extra.get("flush_frames", 0)),
                                   capture_factory=capture_factory)
        self.mode = str(extra.get("poses", "arm"))
        self._frame_start = int(extra.get("frame_start", 0))
        self._frame_step = int(extra.get("frame_step", 1))
        if self._frame_start < 0 or self._frame_step < 1:
            raise ConfigError("capture.extra.frame_step", "frame_start must be >= 0 and frame_step >= 1")
        self._frames: list[int | None] = []
        if self.mode == "arm":
            self.arm = device_from_config(extra, "arm", Arm)
            if self.arm is None:
                raise ConfigError("capture.extra.arm", "poses=arm needs the arm's driver: "
                                                       "capture.extra.arm._target_=<your Arm class> (or poses=turntable)")
            self.hand = device_from_config(extra, "hand", Hand)
        elif self.mode == "turntable":
            self._tt = self._turntable_cfg(extra.get("turntable") or {})
        else:
            raise ConfigError("capture.extra.poses", f"unknown {self.mode!r} (arm, turntable)")
        self._background_source(extra.get("background"), capture_factory)
        self._view_frames = int(capture_cfg.get("view_frames", 1))
        if self._view_frames != 1 and self.camera.is_file:
            raise ConfigError("capture.view_frames", f"is {self._view_frames}, but capture.extra.source "
                                                     f"{self.camera.source!r} is a recording with one frame per "
                                                     "view: it applies to a live camera")

    # ----------------------------------------------------------- background
    def _background_source(self, bg, capture_factory) -> None:
        """Read ``capture.extra.background`` (the module docstring) into the rig's background mode."""
        key = "capture.extra.background"
        self.background_mode: str | None = None
        self._bg_camera: OpenCVCamera | None = None
        self._bg_image: np.ndarray | None = None
        self._bg_pass: dict[int, np.ndarray] = {}
        self._planned: list[Pose] = []
        self._bg_done = False
        frames = int(self.cfg.get("background_frames", 1))
        if bg is None or (isinstance(bg, str) and not bg.strip()):
            return
        if isinstance(bg, str) and bg.strip() == "pass":
            if self.mode != "arm":
                raise ConfigError(key, "pass walks the arm's poses with the empty scene; a turntable's camera stays "
                                       "where it is: give one image of the empty scene (background=empty.png)")
            if self.camera.is_file:
                raise ConfigError(key, f"pass takes frames from a live camera, but capture.extra.source is the file "
                                       f"{self.camera.source!r}: give the background pass's own video or images")
            self.background_mode = "pass"
            return
        if frames != 1:
            raise ConfigError("capture.background_frames", f"is {frames}, but a recorded background ({key}) has one "
                                                           "frame per view: it applies to background=pass")
        path = Path(str(bg)).expanduser()
        if path.is_dir():
            raise ConfigError(key, f"{str(bg)!r} is a folder: give an image sequence pattern (e.g. "
                                   f"{str(path / '%03d.png')!r}), a video or one image")
        is_image = path.is_file() and cv2.haveImageReader(str(path))  # what OpenCV reads as an image, '%' or not
        if not path.exists() and "%" not in str(bg) and "://" not in str(bg) and not str(bg).strip().isdigit():
            raise ConfigError(key, f"no such file {str(bg)!r} (an image, a video or an image sequence pattern)")
        if is_image:
            if self.mode != "turntable":
                raise ConfigError(key, f"one image ({str(bg)!r}) is the empty scene of a fixed camera "
                                       "(poses=turntable); an arm moves the camera: give a video or an image sequence "
                                       "of the empty scene along the same poses, or background=pass")
            img = cv2.imread(str(path), cv2.IMREAD_COLOR)
            if img is None:
                raise InputError(path, "not an image OpenCV can read (the background of every view)")
            if img.shape[:2] != (self.camera.height, self.camera.width):
                raise InputError(path, f"is {img.shape[1]}x{img.shape[0]}, the camera model says "
                                       f"{self.camera.width}x{self.camera.height}")
            img.flags.writeable = False  # every view's Frame shares it
            self.background_mode, self._bg_image = "image", img
            return
        src = parse_source(bg, key)
        if isinstance(src, int) or "://" in str(src):
            raise ConfigError(key, f"{bg!r} is a live source; the background is a recording (an image, a video, an "
                                   "image sequence) or background=pass")
        self.background_mode = "video"
        self._bg_camera = OpenCVCamera(src, self.camera.width, self.camera.height, timeout_ms=self.camera.timeout_ms,
                                       api=str((self.cfg.get("extra") or {}).get("api", "any")),
                                       capture_factory=capture_factory)

    def connect(self) -> None:
        prompts = (type(self).place_object is OpenCVRig.place_object or type(self).clear_table is OpenCVRig.clear_table)
        if self.background_mode == "pass" and prompts and not (sys.stdin and sys.stdin.isatty()):
            # said before the arm connects, not after it has walked the whole pass
            raise ConfigError("capture.extra.background", "pass asks on the terminal to clear the table and to "
                                                          "place the object, but stdin is not a terminal: record "
                                                          "the empty scene first (python -m softgrasp record ... "
                                                          "out=empty, without the object) and give "
                                                          "background=empty/images/%03d.png")
        bg = self._bg_camera
        if bg is not None:  # the recorded pass is opened and checked before the arm or the hand moves
            bg.connect()
            try:
                self._check_background_video()
            except BaseException:
                bg.disconnect()
                raise
        try:
            super().connect()
        except BaseException:
            if bg is not None:
                bg.disconnect()
            raise
        if bg is not None:
            self._stack.callback(bg.disconnect)

    def _check_background_video(self) -> None:
        """The recorded pass's first frame has the camera model's size (else one ConfigError, not a
        skipped view each)."""
        try:
            self._bg_camera.read(frame_index=0)
        except DeviceError as e:
            raise ConfigError("capture.extra.background", str(e)) from None

    def _check_background_frames(self) -> None:
        """The recorded pass has a frame for every planned view (when the video says how many it has)."""
        bg = self._bg_camera
        if bg is None or not bg.is_connected or bg.frame_count is None or not self._frames:
            return
        last = max(f for f in self._frames if f is not None)
        if last >= bg.frame_count:
            raise ConfigError("capture.extra.background", f"{bg.source!r} has {bg.frame_count} frames, but the views "
                                                          f"read frames up to {last} (frame_start + k·frame_step, or "
                                                          "the turntable's frames, index the background too)")

    def clear_table(self) -> None:
        """Called before the background pass: the table must be empty.  Waits for Enter on the
        terminal; a lab whose robot clears the table overrides this."""
        self._ask(f"softgrasp: background pass at {len(self._planned)} poses: the object must NOT be on the table; "
                  "press Enter to start ")

    def place_object(self) -> None:
        """Called once the background pass is taken: the object goes on the table now.  Waits for
        Enter on the terminal; a lab whose robot places the object overrides this."""
        self._ask(f"softgrasp: background pass taken at {len(self._bg_pass)} poses: place the object, then press "
                  "Enter ")

    @staticmethod
    def _ask(prompt: str) -> None:
        try:
            input(prompt)
        except EOFError:
            raise StageError("capture", "the terminal closed (end of input) at the background pass's prompt; "
                                        "nothing with the object was captured") from None

    def _take_background_pass(self) -> None:
        """Every planned pose with the empty scene, ``capture.background_frames`` frames each (their
        median); a view retried after a camera fault resumes the pass where it stopped."""
        k = int(self.cfg.get("background_frames", 1))
        if not self._bg_pass:
            self.clear_table()
        for v, pose in enumerate(self._planned):
            if v in self._bg_pass:
                continue
            self.check_hand_clear(v, what=f"the background pass's pose {v}")
            self.move_arm(v, pose, what=f"the background pass's pose {v}")
            try:
                frames = [self.camera.read(flush=i == 0) for i in range(k)]
            except DeviceError as e:  # retried with the view that asked for the pass, which resumes here
                raise type(e)(f"background pass, pose {v}: {e}") from e
            self._bg_pass[v] = median_frame(frames)
        self.place_object()
        self._bg_done = True

    def _background(self, view: int, frame_index: int | None) -> np.ndarray | None:
        if self.background_mode == "image":
            return self._bg_image
        if self.background_mode == "video":
            if frame_index is None:  # a live camera's view: its pose's frame of the recorded pass
                frame_index = self._frames[view] if view < len(self._frames) else view
            return self._bg_camera.read(frame_index=frame_index)
        if self.background_mode == "pass":
            return self._bg_pass.get(view)
        return None

    # ------------------------------------------------------------ turntable
    def _turntable_cfg(self, tt) -> dict:
        path = self.cfg.path
        center = tt.get("center_mm")
        center = tuple(float(v) for v in (path.center_mm if center is None else center))
        cam = tt.get("camera")
        if cam is None:
            fixed = circle_poses(path, 1, self.grasp_plane_z_mm)[0]
        else:
            fixed = Pose(float(cam["x_mm"]), float(cam["y_mm"]), float(cam.get("z_mm", self.grasp_plane_z_mm)),
                         float(cam.get("yaw_deg", 0.0)))
        direction = str(tt.get("direction", "ccw"))
        if direction not in ("ccw", "cw"):
            raise ConfigError("capture.extra.turntable.direction", f"unknown {direction!r} (ccw, cw)")
        angles = frames = None
        if tt.get("angles_file"):
            frames, angles = _read_angles(Path(str(tt["angles_file"])).expanduser())
        elif tt.get("angles_deg") is not None:
            angles = [float(a) for a in tt["angles_deg"]]
            frames = [int(f) for f in tt["frames"]] if tt.get("frames") is not None else None
            if frames is not None and len(frames) != len(angles):
                raise ConfigError("capture.extra.turntable.frames", f"{len(frames)} frames for {len(angles)} angles")
        if angles is not None and not all(math.isfinite(a) for a in angles):
            raise ConfigError("capture.extra.turntable.angles_deg", "angles must be finite")
        step = tt.get("step_deg")
        return {"center": center, "camera": fixed, "sign": 1.0 if direction == "ccw" else -1.0, "angles": angles,
                "frames": frames, "start": float(tt.get("start_deg", 0.0)),
                "step": None if step is None else float(step)}

    def turntable_angles(self, n: int) -> tuple[list[float], list[int | None]]:
        """The turntable angle (CCW, degrees) and the video frame of each of n views."""
        tt = self._tt
        if tt["angles"] is not None:
            N = len(tt["angles"])
            if n > N:
                raise ConfigError("n", f"n={n}, but the turntable gives angles for only {N} frames")
            idx = subset_indices(N, n)
            frames = tt["frames"] if tt["frames"] is not None else list(range(N))
            ang = [tt["angles"][i] for i in idx]
            fr = [frames[i] for i in idx]
        else:
            step = 360.0 / n if tt["step"] is None else tt["step"]
            ang = [tt["start"] + k * step for k in range(n)]
            fr = [self._frame_start + k * self._frame_step for k in range(n)]
        return [tt["sign"] * a for a in ang], fr

    # ------------------------------------------------------------------ rig
    @property
    def chooses_poses(self) -> bool:
        """An arm goes to any planned pose in any order (a video's frame is read by the pose's index,
        so a recorded circle replays in any order too); a turntable turns one way through its angles."""
        return self.mode == "arm"

    def planned_poses(self, n: int) -> list[Pose]:
        if self.mode == "arm":
            heights, _ = view_heights(self.cfg)
            self._frames = [self._frame_start + k * self._frame_step for k in range(n * len(heights))]
            self._planned = [p for z in heights for p in circle_poses(self.cfg.path, n, z)]
            self._check_background_frames()
            return list(self._planned)
        angles, self._frames = self.turntable_angles(n)
        self._check_background_frames()
        self.angles_deg = angles
        return [turntable_pose(self._tt["camera"], self._tt["center"], a) for a in angles]

    def capture(self, view: int, pose: Pose) -> Frame:
        if self.background_mode == "pass" and not self._bg_done:
            self._take_background_pass()
        frame_index = self._frames[view] if self.camera.is_file and view < len(self._frames) else None
        if self.mode == "arm":
            self.check_hand_clear(view)
            pose = self.move_arm(view, pose)
        if self._view_frames == 1:
            img = self.camera.read(frame_index=frame_index)
        else:  # a live camera (checked at construction): k frames at the pose, their per-pixel median; the
            # buffer is flushed before the first only (the camera stands still between them)
            img = median_frame([self.camera.read(flush=i == 0) for i in range(self._view_frames)])
        return Frame(view, img, pose, background=self._background(view, frame_index))


def _read_angles(path: Path) -> tuple[list[int], list[float]]:
    """A turntable log: CSV with columns frame,angle_deg (header line 1)."""
    from softgrasp.errors import InputError

    if not path.is_file():
        raise InputError(path, "no such turntable angles file")
    frames, angles = [], []
    with path.open(newline="", encoding="utf-8-sig") as f:
        r = csv.DictReader(f)
        if r.fieldnames is None or not {"frame", "angle_deg"} <= {h.strip() for h in r.fieldnames}:
            raise InputError(path, "need the columns frame,angle_deg", 1)
        for row in r:
            row = {k.strip(): (v or "").strip() for k, v in row.items() if k}
            try:
                fr, a = int(row["frame"]), float(row["angle_deg"])
            except ValueError:
                raise InputError(path, f"frame {row['frame']!r}, angle_deg {row['angle_deg']!r}: not numbers",
                                 r.line_num) from None
            if fr < 0 or not math.isfinite(a):
                raise InputError(path, "frame must be >= 0 and angle_deg finite", r.line_num)
            frames.append(fr)
            angles.append(a)
    if not frames:
        raise InputError(path, "no rows", 1)
    return frames, angles
