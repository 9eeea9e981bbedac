"""Interfaces of the devices softgrasp drives: a capture rig, a camera, an arm, a hand.

A backend is chosen by a Hydra config group and built from its ``_target_``, so a
lab's own driver plugs in without editing softgrasp (docs/hardware.md shows one).
Every device is a context manager: leaving the ``with`` block, by any path, releases
the device; a :class:`Hand` is left open and an :class:`Arm` leaving on an exception
retreats first.  ``__del__`` is only a safety net, never the plan.

Errors (all :class:`~softgrasp.errors.SoftgraspError`, so the CLI prints one line):

- :class:`~softgrasp.errors.DeviceError` and its subclasses here are *camera* faults
  (a timeout, a bad frame, a device that is not open): the capture stage retries the
  view ``capture.retries`` times, then skips it and records it as skipped.
- :class:`ArmError` and :class:`HandError` are deliberately *not* DeviceErrors: a
  motion fault is never retried, it stops the run (hand opened, arm retreated) and
  the run's result.json says ``status: failed`` with the reason.  A rig wraps whatever
  a driver raises in one of these (:func:`arm_call`, :func:`hand_call`).

Frames and units (docs/frames.md): world mm, x east, y north, z up, table top z = 0;
yaw in degrees counter-clockwise about +z, 0 = image-up is north.
"""

from __future__ import annotations

import abc
import contextlib
import logging
import math
from dataclasses import asdict, dataclass
from typing import Iterator

import numpy as np

from softgrasp.camera.model import CameraModel
from softgrasp.errors import ConfigError, DeviceError, SoftgraspError
from softgrasp.objects import SceneObject

__all__ = [
    "Pose", "Frame", "HandState", "CaptureRig", "Camera", "Arm", "Hand",
    "DeviceNotConnectedError", "DeviceTimeoutError", "BadFrameError", "ArmError", "HandError",
    "arm_call", "hand_call", "device_from_config", "view_heights",
]

log = logging.getLogger(__name__)


def view_heights(capture_cfg) -> tuple[list[float], str]:
    """The heights the views are taken at (camera centre, world mm, in the order given) and the
    config key that set them: ``capture.heights_mm``, else ``capture.grasp_plane_z_mm`` alone."""
    hs = capture_cfg.get("heights_mm")
    if hs:
        return [float(z) for z in hs], "capture.heights_mm"
    return [float(capture_cfg.grasp_plane_z_mm)], "capture.grasp_plane_z_mm"


# ----------------------------------------------------------------------- errors
class DeviceNotConnectedError(DeviceError):
    """A device was used before ``connect()`` or after ``disconnect()``."""


class DeviceTimeoutError(DeviceError):
    """A camera gave no frame within its read timeout."""


class BadFrameError(DeviceError):
    """A camera returned no image, an empty one, or one of the wrong size or type."""


class ArmError(SoftgraspError, RuntimeError):
    """The arm failed (driver error, unreachable pose, collision stop): stops the run."""


class HandError(SoftgraspError, RuntimeError):
    """The hand failed (driver error, aperture out of range, force fault): stops the run."""


@contextlib.contextmanager
def _driver_call(device: str, error: type[SoftgraspError], what: str) -> Iterator[None]:
    """Turn any exception a lab's driver raises into ``error`` naming the device and ``what``."""
    try:
        yield
    except error:
        raise
    except Exception as e:  # noqa: BLE001 - a driver may raise anything; it must stop the run
        detail = str(e) if isinstance(e, SoftgraspError) else f"{type(e).__name__}: {e}"
        raise error(f"{device}: {what}: {detail}") from e


def arm_call(what: str) -> contextlib.AbstractContextManager[None]:
    """Turn any exception a lab's arm driver raises into :class:`ArmError` naming ``what``."""
    return _driver_call("arm", ArmError, what)


def hand_call(what: str) -> contextlib.AbstractContextManager[None]:
    """Turn any exception a lab's hand driver raises into :class:`HandError` naming ``what``."""
    return _driver_call("hand", HandError, what)


# ------------------------------------------------------------------ data types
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

    def is_finite(self) -> bool:
        return all(math.isfinite(float(v)) for v in self.as_tuple())


@dataclass
class Frame:
    """One captured view: the BGR image and the pose the arm reports for it."""

    view: int
    image: np.ndarray  # (H, W, 3) uint8 BGR
    pose: Pose
    background: np.ndarray | None = None  # the empty scene at this pose, when the rig has it


@dataclass(frozen=True)
class HandState:
    """What a hand reports.

    Attributes:
        aperture_mm: distance between the fingertips (tip surfaces), mm.
        force_n: grip force now applied, N (0 when open).
        is_open: the fingers are open (not gripping, not moving).
        holding: closing stopped at the force limit on something (an object).
    """

    aperture_mm: float
    force_n: float
    is_open: bool
    holding: bool = False


# ----------------------------------------------------------------- the devices
class _Device(abc.ABC):
    """Connect / disconnect / context manager / the not-connected guard."""

    _connected: bool = False

    @property
    def is_connected(self) -> bool:
        return self._connected

    def connect(self) -> None:
        """Open the device; subclasses call ``super().connect()`` last."""
        self._connected = True

    def disconnect(self) -> None:
        """Release the device; safe to call twice; subclasses call ``super().disconnect()``."""
        self._connected = False

    def _require_connected(self) -> None:
        if not self._connected:
            raise DeviceNotConnectedError(f"{type(self).__name__} is not connected (use it in a 'with' block)")

    def __enter__(self):
        self.connect()
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.disconnect()

    def __del__(self):  # a safety net only: the with block is the plan
        try:
            if self._connected:
                self.disconnect()
        except Exception:  # noqa: BLE001 - never raise from a finaliser
            pass


class Camera(_Device):
    """A camera: connect, read a frame with a timeout, close.

    ``width`` and ``height`` are what the frames must be (the camera model's size);
    ``read`` returns an (H, W, 3) uint8 BGR image or raises
    :class:`DeviceTimeoutError` / :class:`BadFrameError` / :class:`DeviceNotConnectedError`.
    """

    width: int
    height: int

    @abc.abstractmethod
    def read(self, timeout_ms: float | None = None) -> np.ndarray:
        """The next frame, (H, W, 3) uint8 BGR."""


class Arm(_Device):
    """An arm carrying the hand and, on it, the camera.

    ``camera_offset`` is the camera centre relative to the hand pose, in the hand's
    frame (x, y as the world's axes when the hand's yaw is 0, z up, mm; plus a yaw
    offset in degrees): the paper's camera sits on the hand's axis, so it defaults to
    zero.  ``move_to`` returns the pose the arm *reports* reaching (its encoders),
    which is what a view is recorded with.
    """

    camera_offset: Pose = Pose(0.0, 0.0, 0.0, 0.0)

    @abc.abstractmethod
    def move_to(self, pose: Pose, frame: str = "camera") -> Pose:
        """Move the camera (``frame="camera"``) or the hand (``"hand"``) to ``pose``;
        return the reached pose of the same frame.  Raise on any failure."""

    @abc.abstractmethod
    def current_pose(self, frame: str = "camera") -> Pose:
        """Where the camera (or hand) is now, as the arm reports it."""

    def retreat(self) -> None:
        """Move to a safe pose clear of the object (e.g. straight up, then home).

        Called by ``__exit__`` when the block ends with an exception; the default
        does nothing (a lab's driver should override it)."""

    # the camera <-> hand transform (rigid, in the horizontal plane plus height)
    def hand_to_camera(self, hand: Pose) -> Pose:
        o, a = self.camera_offset, math.radians(hand.yaw_deg)
        return Pose(hand.x_mm + math.cos(a) * o.x_mm - math.sin(a) * o.y_mm,
                    hand.y_mm + math.sin(a) * o.x_mm + math.cos(a) * o.y_mm,
                    hand.z_mm + o.z_mm, hand.yaw_deg + o.yaw_deg)

    def camera_to_hand(self, cam: Pose) -> Pose:
        o = self.camera_offset
        yaw = cam.yaw_deg - o.yaw_deg
        a = math.radians(yaw)
        return Pose(cam.x_mm - (math.cos(a) * o.x_mm - math.sin(a) * o.y_mm),
                    cam.y_mm - (math.sin(a) * o.x_mm + math.cos(a) * o.y_mm),
                    cam.z_mm - o.z_mm, yaw)

    def __exit__(self, exc_type, exc, tb) -> None:
        try:
            if exc_type is not None and self._connected:
                try:
                    self.retreat()
                except Exception as e:  # noqa: BLE001 - never mask the error that got us here
                    log.error("arm: retreat after %s failed: %s", exc_type.__name__, e)
        finally:
            self.disconnect()


class Hand(_Device):
    """A two-finger hand: open to an aperture, close with a force limit, report its state.

    Leaving the ``with`` block by any path opens the hand (to ``safe_aperture_mm``)
    before releasing it, so an error never leaves an object squeezed.
    """

    max_aperture_mm: float = 150.0
    safe_aperture_mm: float | None = None  # None: max_aperture_mm

    @abc.abstractmethod
    def open(self, aperture_mm: float) -> HandState:
        """Open the fingers to ``aperture_mm`` (0 < aperture <= max_aperture_mm)."""

    @abc.abstractmethod
    def close(self, force_limit_n: float) -> HandState:
        """Close until the fingers touch something at ``force_limit_n`` or shut."""

    @abc.abstractmethod
    def state(self) -> HandState:
        """The hand's state now."""

    def __exit__(self, exc_type, exc, tb) -> None:
        try:
            if self._connected:
                try:
                    self.open(self.safe_aperture_mm or self.max_aperture_mm)
                except Exception as e:  # noqa: BLE001
                    log.error("hand: opening on exit failed: %s", e)
        finally:
            self.disconnect()


# ------------------------------------------------------------------- the rig
class CaptureRig(abc.ABC):
    """A camera carried around the object by an arm (or an object on a turntable)."""

    #: the model perception must use (the calibrated one, not the truth)
    camera_model: CameraModel
    #: height of the camera centre above the table, mm
    grasp_plane_z_mm: float
    #: the object when the backend knows it (simulation, a dataset with truth), else None
    truth: SceneObject | None = None
    #: the dataset a recorded rig replays (its name or folder), else None
    dataset_name: str | None = None
    #: the rig renders the object that ``object=`` describes (a simulation): it is built for it
    needs_scene_object: bool = False
    #: ``capture(view, pose)`` takes any of ``planned_poses(n)`` in any order, each once
    #: (``capture.policy=nbv`` chooses the order and stops early); a simulation and a replay do
    chooses_poses: bool = False
    #: ``capture.view_frames`` k > 1 is honoured: each view is the per-pixel median of k frames
    #: (the simulators; capture=opencv on a live camera).  A lab rig that does so sets it True.
    takes_view_frames: bool = False

    def __enter__(self) -> "CaptureRig":
        self.connect()
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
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
        """Move to ``pose``, take an image; raise DeviceError on a timeout or bad frame
        (retried, then skipped), ArmError / HandError on a motion fault (stops the run)."""

    def true_pose(self, view: int, pose: Pose) -> Pose | None:
        """Where the camera really was for ``view`` (planned at ``pose``), when the rig knows it
        (a simulation, a dataset with true poses); None for a real rig."""
        return None

    def dataset_view_id(self, view: int) -> int:
        """The recorded view id of the run's view ``view`` (a replayed subset); else ``view``."""
        return view


class DeviceRig(CaptureRig):
    """A rig made of devices (any of camera, arm, hand), entered and left together.

    ``connect`` enters the hand (and opens it: the fingers must be clear of the
    camera's view), then the arm, then the camera; leaving releases them in reverse,
    passing the exception on, so on an error the camera is released, the arm retreats
    and the hand opens.  A device that fails to connect releases those already entered.
    """

    camera: Camera | None = None
    arm: Arm | None = None
    hand: Hand | None = None
    _stack: contextlib.ExitStack | None = None

    def connect(self) -> None:
        stack = contextlib.ExitStack()
        try:
            if self.hand is not None:
                with hand_call("connect"):
                    stack.enter_context(self.hand)
                with hand_call("open before capture"):
                    self.hand.open(self.hand.safe_aperture_mm or self.hand.max_aperture_mm)
            if self.arm is not None:
                with arm_call("connect"):
                    stack.enter_context(self.arm)
            if self.camera is not None:
                stack.enter_context(self.camera)
        except BaseException as e:
            stack.__exit__(type(e), e, e.__traceback__)
            raise
        self._stack = stack

    def __exit__(self, exc_type, exc, tb) -> None:
        stack, self._stack = self._stack, None
        if stack is not None:
            stack.__exit__(exc_type, exc, tb)
        self.disconnect()

    def disconnect(self) -> None:
        stack, self._stack = self._stack, None
        if stack is not None:
            stack.close()

    def check_hand_clear(self, view: int, what: str | None = None) -> None:
        """Before a view (``what`` names it otherwise): the hand must be open (its fingers out of the
        camera's view)."""
        if self.hand is None:
            return
        what = what or f"view {view}"
        with hand_call(f"state before {what}"):
            st = self.hand.state()
        if not st.is_open:
            raise HandError(f"hand: not open before {what} (aperture {st.aperture_mm:g} mm, "
                            f"force {st.force_n:g} N): the fingers would block the camera")

    def move_arm(self, view: int, pose: Pose, what: str | None = None) -> Pose:
        """Move the camera to ``pose`` with the arm (for view ``view``, or what ``what`` names); the
        reached (reported) pose."""
        if self.arm is None:
            return pose
        what = what or f"view {view}"
        with arm_call(f"move to {what} (x {pose.x_mm:.1f}, y {pose.y_mm:.1f}, z {pose.z_mm:.1f} mm, "
                      f"yaw {pose.yaw_deg:.1f}°)"):
            reached = self.arm.move_to(pose, "camera")
            if not isinstance(reached, Pose) or not reached.is_finite():
                raise ArmError(f"arm: move to {what}: the driver reported {reached!r}, not a finite Pose")
        return reached


def device_from_config(extra, key: str, kind: type, default=None, where: str = "capture.extra"):
    """Build the device ``extra[key]`` names by ``_target_`` (a lab's driver), or ``default()``.

    ``extra`` is a rig's ``capture.extra`` mapping; ``extra[key]`` is a mapping with a
    ``_target_`` (an importable class) and the driver's own keyword arguments.  The
    class must be a ``kind`` (Camera, Arm or Hand): its context manager is what makes
    every exit path safe.

    Raises:
        ConfigError: naming ``capture.extra.<key>`` when the spec has no ``_target_``,
            the class cannot be imported or built, or is not a ``kind``.
    """
    from hydra.errors import HydraException
    from hydra.utils import instantiate
    from omegaconf import DictConfig, OmegaConf

    spec = None if extra is None else extra.get(key)
    k = f"{where}.{key}"
    if isinstance(spec, DictConfig):
        spec = OmegaConf.to_container(spec, resolve=True)
    if spec is None or (isinstance(spec, dict) and spec.get("_target_") is None
                        and all(v is None for v in spec.values())):
        return default() if default is not None else None  # absent, or the config's empty slot
    if not isinstance(spec, dict) or not spec.get("_target_"):
        raise ConfigError(k, f"needs a mapping with a _target_ (the driver class), got {spec!r}")
    try:
        dev = instantiate(spec, _convert_="all")
    except (HydraException, ImportError, TypeError, ValueError) as e:
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise ConfigError(k, f"cannot build {spec['_target_']}: {first}") from e
    if not isinstance(dev, kind):
        raise ConfigError(k, f"{spec['_target_']} is a {type(dev).__name__}, not a "
                             f"softgrasp.hardware.base.{kind.__name__} (subclass it)")
    return dev
