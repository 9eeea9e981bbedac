"""``capture=mujoco``: the simulated rig with MuJoCo's renderer instead of softgrasp's ray caster.

The world is the one ``execute=mujoco`` grasps in (softgrasp/hardware/mujoco/world.py: the
table and the true object), plus a room with textured walls, lights with shadows, optional
clutter, and the hand carrying the camera: palm, two open fingers hanging past the camera
(they cross the horizon at image-left and image-right), wrist and the arm's last link behind.
Everything else is :class:`~softgrasp.hardware.sim.rig.SimRig`'s: the circle of poses, the
arm's pose error, the image noise presets, the calibration error, the background pass (the
same render with the object's geom group hidden: shadows and highlights go with it).

Rendering is offscreen (``MUJOCO_GL=egl`` on a headless Linux machine, set by softgrasp's
``__init__`` unless the user set it; software GL works)
through a cube map (softgrasp/hardware/mujoco/omni.py).  The GL context is made on the first
view and released when the rig is left.
"""

from __future__ import annotations

import math

import numpy as np

from softgrasp.camera.model import CameraModel
from softgrasp.config import WorldConfig
from softgrasp.errors import ConfigError, DeviceError
from softgrasp.hardware.sim.rig import SimRig
from softgrasp.objects import SceneObject, convex_pieces

__all__ = ["MujocoRig", "build_capture_world"]


def _look(w) -> "world.WorldLook":  # noqa: F821 - imported lazily with mujoco
    from softgrasp.hardware.mujoco import world
    if w.wall not in ("plain", "stripes", "checker"):
        raise ConfigError("capture.world.wall", f"need plain, stripes or checker, got {w.wall!r}")
    return world.WorldLook(wall=w.wall, wall_bgr=tuple(int(c) for c in w.wall_bgr), shadows=bool(w.shadows),
                           clutter=int(w.clutter))


def build_capture_world(obj: SceneObject, w, keep_out_mm: float, object_look: dict, look=None, settings=None):
    """(MjSpec) the world of ``capture=mujoco`` with the camera hand as a mocap body ``hand``;
    ``look`` and ``settings`` are those of ``w`` (``capture.world``), passed when already made."""
    import mujoco

    from softgrasp.hardware.mujoco import omni, world

    look = look or _look(w)
    spec = world.new_spec("softgrasp_capture")
    world.add_table(spec, friction=0.5, look=look)
    if obj.solid is None:
        world.add_object(spec, convex_pieces(np.asarray(obj.polygon, float)), obj.height_mm, obj.centroid,
                         density=500.0, friction=0.5, free=False, look=True, **object_look)
    else:  # a frustum, a bottle, a mesh: its convex pieces as they are, in its colour or texture
        world.add_solid_object(spec, [world.convex_vertices(p.A, p.b) for p in obj.solid.solids],
                               obj.solid.axis_mm, density=500.0, friction=0.5, free=False,
                               color_bgr=object_look["color_bgr"], specular=object_look["specular"],
                               texture=object_look.get("texture"))
    world.add_room(spec, look, keep_out_mm)
    settings = settings or _settings(w)
    hand = spec.worldbody.add_body(name="hand", mocap=True)
    omni.add_cube_cameras(hand, settings)
    if bool(w.hand_in_view):
        _add_visual_hand(spec, hand)
    n = settings.face_px + 4
    spec.visual.global_.offwidth = max(n, settings.band_width_px + 4)
    spec.visual.global_.offheight = max(n, settings.band_height_px + 4)
    spec.visual.quality.offsamples = int(settings.offsamples)
    spec.visual.map.znear = 0.002  # of the model's extent: a few mm, the fingers are close
    return spec


def _settings(w):
    from softgrasp.hardware.mujoco import omni
    s = omni.OmniSettings(face_px=int(w.face_px), band_deg=float(w.band_deg),
                          band_px_per_deg=float(w.band_px_per_deg), rays_per_px=int(w.rays_per_px),
                          offsamples=int(w.offsamples))
    for key, ok in (("face_px", 32 <= s.face_px <= 2048), ("band_deg", 2.0 <= s.band_deg <= 40.0),
                    ("band_px_per_deg", 1.0 <= s.band_px_per_deg <= 64.0), ("rays_per_px", 1 <= s.rays_per_px <= 64),
                    ("offsamples", 0 <= s.offsamples <= 16)):
        if not ok:
            raise ConfigError(f"capture.world.{key}", f"{getattr(s, key)} is out of range")
    if s.band_width_px + 4 > 4096:
        raise ConfigError("capture.world.band_px_per_deg", "the band's render would exceed 4096 px")
    return s


def _add_visual_hand(spec, hand) -> None:
    """Palm above the camera, two open fingers past it, the wrist and the arm link behind (mm in
    the hand frame: x image-right, y forward, z up); visual only, geom group 1."""
    import mujoco

    from softgrasp.hardware.mujoco.world import HAND_GROUP, MM
    vis = dict(contype=0, conaffinity=0, group=HAND_GROUP)
    metal, dark = [0.55, 0.56, 0.6, 1], [0.25, 0.25, 0.28, 1]
    hand.add_geom(name="palm", type=mujoco.mjtGeom.mjGEOM_BOX, pos=[0, 0, 45 * MM], size=[75 * MM, 20 * MM, 10 * MM],
                  rgba=dark, **vis)
    for k, x in ((1, 60.0), (2, -60.0)):
        hand.add_geom(name=f"finger{k}", type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                      fromto=[x * MM, 0, 35 * MM, x * MM, 0, -40 * MM], size=[4.5 * MM, 0, 0], rgba=metal, **vis)
        hand.add_geom(name=f"tip{k}", type=mujoco.mjtGeom.mjGEOM_SPHERE, pos=[x * MM, 0, -40 * MM],
                      size=[9 * MM, 0, 0], rgba=[0.2, 0.5, 0.9, 1], **vis)
    hand.add_geom(name="wrist", type=mujoco.mjtGeom.mjGEOM_CYLINDER, pos=[0, 0, 90 * MM], size=[30 * MM, 35 * MM, 0],
                  rgba=metal, **vis)
    hand.add_geom(name="arm_link", type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                  fromto=[0, 0, 125 * MM, 0, -420 * MM, 260 * MM], size=[40 * MM, 0, 0], rgba=[0.9, 0.9, 0.92, 1],
                  **vis)


class MujocoRig(SimRig):
    """The simulated rig (poses, arm error, noise, backgrounds) rendered by MuJoCo.

    ``capture.world`` sets the room and the render's resolution; the object's colour, texture
    and specularity come from the object config (``object.color_bgr``, ``object.texture``,
    ``object.specular``).
    """

    walls = ("plain", "stripes", "checker")

    def __init__(self, capture_cfg, camera: CameraModel, obj: SceneObject | None, noise, seed: int):
        super().__init__(capture_cfg, camera, obj, noise, seed)
        self.world_cfg = capture_cfg.get("world") or WorldConfig()
        self.look, self.settings = _look(self.world_cfg), _settings(self.world_cfg)  # checked before any view
        meta = dict(obj.meta or {})
        self.object_look = {"color_bgr": tuple(int(c) for c in obj.color_bgr), "texture": meta.get("texture"),
                            "specular": float(meta.get("specular", 0.3))}
        self._gl = None

    def _open(self):
        from softgrasp.hardware.mujoco import omni
        keep_out = float(self.cfg.path.radius_mm) + 60.0
        try:
            model = build_capture_world(self.truth, self.world_cfg, keep_out, self.object_look, self.look,
                                        self.settings).compile()
        except ValueError as e:
            raise ConfigError("object", f"MuJoCo could not build the scene: {e}") from e
        maps = _cube_maps(self.true_camera, self.settings)
        try:
            self._gl = omni.CubeRenderer(model, maps)
        except Exception as e:  # noqa: BLE001 - no GL: say what to try
            raise DeviceError(f"capture: MuJoCo cannot render offscreen ({type(e).__name__}: {e}); "
                              "set MUJOCO_GL=egl (or osmesa) and check that libEGL / libOSMesa is installed") from e
        return self._gl

    def disconnect(self) -> None:
        gl, self._gl = self._gl, None
        if gl is not None:
            gl.close()
        super().disconnect()

    def render(self, true_pose: tuple, empty: bool = False) -> np.ndarray:
        from softgrasp.hardware.mujoco.world import MM, OBJECT_GROUP
        x, y, z, yaw = true_pose
        gl = self._gl or self._open()
        return gl.render(np.array([x, y, z]) * MM, math.radians(yaw), (OBJECT_GROUP,) if empty else ())


_MAPS: dict = {}


def _cube_maps(cam: CameraModel, s):
    """The ray → texel maps of a camera model (cached: computing them is ~1 s, a view ~0.05 s)."""
    from softgrasp.hardware.mujoco import omni
    key = (cam.key(), s)
    if key not in _MAPS:
        _MAPS.clear()
        _MAPS[key] = omni.CubeMaps(cam, s)
    return _MAPS[key]
