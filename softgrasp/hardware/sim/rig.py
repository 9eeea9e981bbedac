"""The simulated rig: an arm with pose error carrying the rendered omnidirectional camera.

The rig is made of devices (softgrasp/hardware/base.py): a :class:`SimArm` and a
:class:`SimHand` by default, or a lab's own arm / hand driver named by
``capture.extra.arm._target_`` / ``capture.extra.hand._target_`` (hardware in the
loop with a simulated camera).  The hand is opened on connect and checked open
before every view; on any error the arm retreats and the hand opens.
"""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np

from softgrasp.camera.model import CameraModel
from softgrasp.errors import ConfigError
from softgrasp.objects import SceneObject
from softgrasp.hardware.base import Arm, DeviceRig, Frame, Hand, Pose, device_from_config
from softgrasp.hardware.sim.arm import SimArm
from softgrasp.hardware.sim.hand import SimHand
from softgrasp.hardware.sim.render import Scene, render_view

__all__ = ["SimRig", "circle_poses", "apply_image_noise"]


def circle_poses(path, n: int, z_mm: float) -> list[Pose]:
    """n poses on the path circle; yaw faces the centre (as an arm circling it would) or is fixed."""
    cx, cy = (float(v) for v in path.center_mm)
    arc = float(path.arc_deg)
    if abs(arc - 360.0) < 1e-9:
        ang = float(path.start_deg) + np.arange(n) * 360.0 / n
    else:
        ang = np.linspace(float(path.start_deg), float(path.start_deg) + arc, n)
    out = []
    for a in ang:
        x = cx + float(path.radius_mm) * np.cos(np.deg2rad(a))
        y = cy + float(path.radius_mm) * np.sin(np.deg2rad(a))
        # forward (image-up) is +y at yaw 0; facing the centre means forward = a + 180°.
        yaw = (a + 90.0) if path.yaw_mode == "face_center" else float(path.fixed_yaw_deg)
        out.append(Pose(x, y, z_mm, float((yaw + 180.0) % 360.0 - 180.0)))
    return out


def apply_image_noise(img: np.ndarray, noise, rng: np.random.Generator) -> np.ndarray:
    """Blur, Gaussian pixel noise and salt-and-pepper on a float BGR image -> uint8."""
    out = img
    if noise.blur_sigma_px > 0:
        out = cv2.GaussianBlur(out, (0, 0), float(noise.blur_sigma_px))
    if noise.pixel_sigma > 0:
        out = out + rng.normal(0.0, float(noise.pixel_sigma), out.shape).astype(np.float32)
    out = np.clip(np.rint(out), 0, 255).astype(np.uint8)
    if noise.salt_pepper > 0:
        m = rng.random(out.shape[:2]) < float(noise.salt_pepper)
        out[m] = np.where(rng.random(int(m.sum())) < 0.5, 0, 255)[:, None].astype(np.uint8)
    return out


class SimRig(DeviceRig):
    """Renders the object through the true camera from the true pose; reports noisy ones.

    Pose noise is the arm's error: the image is taken from where the arm really is,
    the reported pose is the commanded one plus nothing (the arm believes it is
    there).  Calibration noise perturbs the model handed to perception.
    """

    needs_scene_object = True
    walls: tuple[str, ...] = ("plain", "stripes")  # what capture.world.wall may be for this renderer

    def __init__(self, capture_cfg, camera: CameraModel, obj: SceneObject | None, noise, seed: int):
        if obj is None:
            raise ConfigError("capture", "the simulated rig needs an object (object=...)")
        self.cfg, self.true_camera, self.truth, self.noise, self.seed = capture_cfg, camera, obj, noise, int(seed)
        self.grasp_plane_z_mm = float(capture_cfg.grasp_plane_z_mm)
        wall = str((capture_cfg.get("world") or {}).get("wall", "plain"))
        if wall not in self.walls:
            raise ConfigError("capture.world.wall", f"this renderer paints {' or '.join(self.walls)}, got {wall!r}"
                                                    + ("" if "checker" in self.walls else " (checker: capture=mujoco)"))
        self.scene = Scene(obj, wall_stripes=wall == "stripes")
        rng = np.random.default_rng([self.seed, 1])
        dc = rng.normal(0.0, float(noise.calib_center_px), 2)
        dxi = rng.normal(0.0, float(noise.calib_xi))
        self.camera_model = camera.with_changes(cx=camera.cx + dc[0], cy=camera.cy + dc[1], xi=camera.xi + dxi)
        self._check_scene()
        extra = capture_cfg.get("extra") or {}
        self.arm = device_from_config(extra, "arm", Arm, SimArm)
        self.hand = device_from_config(extra, "hand", Hand, SimHand)

    def _check_scene(self) -> None:
        path = self.cfg.path
        c = np.asarray(path.center_mm, float)
        dist = np.hypot(*(self.truth.polygon - c).T).max()
        clearance = float(path.radius_mm) - dist
        if clearance < 20.0:
            raise ConfigError(
                "object.pose",
                f"the object reaches {dist:.1f} mm from the camera path's centre but the camera "
                f"circles at capture.path.radius_mm={float(path.radius_mm):g}: it must stay at least "
                f"20 mm inside the camera circle",
            )
        if not (0.0 < self.grasp_plane_z_mm < self.truth.height_mm):
            raise ConfigError("capture.grasp_plane_z_mm",
                              f"{self.grasp_plane_z_mm:g} mm must lie between the table and the object's "
                              f"top ({self.truth.height_mm:g} mm)")

    def planned_poses(self, n: int) -> list[Pose]:
        return circle_poses(self.cfg.path, n, self.grasp_plane_z_mm)

    def true_pose(self, view: int, pose: Pose) -> Pose:
        """Where the arm really is when commanded to ``pose`` (seeded per view)."""
        rng = np.random.default_rng([self.seed, 2, view])
        e = rng.normal(0.0, 1.0, 4) * [self.noise.pose_xy_mm, self.noise.pose_xy_mm,
                                        self.noise.pose_z_mm, self.noise.pose_yaw_deg]
        return Pose(pose.x_mm + e[0], pose.y_mm + e[1], pose.z_mm + e[2], pose.yaw_deg + e[3])

    def capture(self, view: int, pose: Pose) -> Frame:
        self.check_hand_clear(view)
        reached = self.move_arm(view, pose)
        true = self.true_pose(view, reached).as_tuple()
        img = self.render(true)
        rng = np.random.default_rng([self.seed, 3, view])
        frame = Frame(view, apply_image_noise(img, self.noise, rng), reached)
        if bool(self.cfg.get("backgrounds", False)):
            frame.background = self.background(view, true)
        return frame

    def background(self, view: int, true_pose: tuple) -> np.ndarray:
        """The empty scene (no object) from the same true pose, with its own image noise (seeded per
        view, independent of the view's): the pass a lab records before placing the object.

        The render is cached per pose (a retried view does not render it twice); the noise is not.
        """
        key = (tuple(float(t) for t in true_pose), bool(self.cfg.supersample))
        cache = self.__dict__.setdefault("_bg_cache", {})
        if key not in cache:
            cache.clear()  # one pose at a time: the views of a run are all different
            cache[key] = self.render(true_pose, empty=True)
        rng = np.random.default_rng([self.seed, 4, view])
        return apply_image_noise(cache[key], self.noise, rng)

    def render(self, true_pose: tuple, empty: bool = False) -> np.ndarray:
        """The noise-free view (H, W, 3) float32 BGR 0..255 from ``true_pose`` (x, y, z mm, yaw deg);
        ``empty``: without the object.  A rig with another renderer overrides this."""
        scene = self.empty_scene if empty else self.scene
        return render_view(self.true_camera, scene, true_pose, supersample=bool(self.cfg.supersample))

    @property
    def empty_scene(self) -> Scene:
        """The scene with the object taken away (a prism with no pieces: every ray misses it)."""
        if "_empty_scene" not in self.__dict__:
            self._empty_scene = dataclasses.replace(self.scene, obj=dataclasses.replace(self.truth, pieces=()))
        return self._empty_scene
