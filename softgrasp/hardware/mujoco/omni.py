"""An omnidirectional camera rendered by MuJoCo: a cube map resampled through the unified model.

MuJoCo renders perspective cameras only.  Six 90° cameras at the camera centre (a cube map)
see every direction; each output pixel of the unified-model camera is then the average of
``rays_per_px`` rays through it (``CameraModel.lift`` at the n-rooks sub-pixel offsets of the
project's own renderer), each read from the cube face its direction falls on by bilinear
interpolation — as a sensor integrates the light over a pixel.

Resolution where it matters: the scan reads the band of horizontal rays (the grasp plane).
Four extra cameras, 90° wide and ``band_deg`` high, render that band at ``band_px_per_deg``;
rays within it read the band, every other ray the coarser cube (``face_px`` a face).  One
pixel of the paper's camera on the scan circle is 0.82° of bearing, so the default
20 px/deg puts ~16 texels under each pixel of the band, and MuJoCo's multisampling
(``offsamples``) anti-aliases each texel.

The cameras are children of the hand body (a mocap body at the camera centre, turned by the
pose's yaw), so the ray → texel maps depend on the camera model alone and are computed once
per camera (:class:`CubeMaps`); a view is then 10 renders and one ``cv2.remap``.

Frames: the hand frame is the world frame turned by the pose's yaw (x image-right, y forward,
z up at yaw 0: docs/frames.md); a MuJoCo camera looks along its −z with +y up.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import mujoco
import numpy as np

from softgrasp.camera.model import CameraModel, camera_to_world
from softgrasp.hardware.sim.render import SUBSAMPLE_OFFSETS

__all__ = ["OmniSettings", "CubeMaps", "CubeRenderer", "FACES", "add_cube_cameras", "face_pixels"]

# Cube faces by the hand-frame axis they look along, each with its up vector.
FACES = (("px", (1, 0, 0), (0, 0, 1)), ("nx", (-1, 0, 0), (0, 0, 1)), ("py", (0, 1, 0), (0, 0, 1)),
         ("ny", (0, -1, 0), (0, 0, 1)), ("pz", (0, 0, 1), (0, 1, 0)), ("nz", (0, 0, -1), (0, 1, 0)))
_BAND_FACES = FACES[:4]
_PAD = 2  # texels rendered beyond each face's 90° on every side, so bilinear reads never leave it


@dataclass(frozen=True)
class OmniSettings:
    """Resolution of the cube map (config ``capture.render``)."""

    face_px: int = 384  # side of each cube face's 90°
    band_deg: float = 12.0  # full height of the scan band's cameras, centred on the horizon
    band_px_per_deg: float = 20.0  # texels per degree in the band
    rays_per_px: int = 16  # rays integrated per output pixel (n-rooks offsets)
    offsamples: int = 8  # MuJoCo's multisampling of each render

    @property
    def band_width_px(self) -> int:
        return int(math.ceil(90.0 * self.band_px_per_deg))

    @property
    def band_height_px(self) -> int:
        return int(math.ceil(self.band_deg * self.band_px_per_deg))


def _face_rotation(fwd, up) -> np.ndarray:
    """Columns: the MuJoCo camera's x (right), y (up) and z (back) in the hand frame."""
    f, u = np.asarray(fwd, float), np.asarray(up, float)
    back = -f
    right = np.cross(u, back)
    return np.stack([right, u, back], axis=1)


def face_pixels(d_face: np.ndarray, focal_px: float, width: int, height: int) -> np.ndarray:
    """Pixel (u, v) of camera-local directions (..., 3) in a MuJoCo render of width × height.

    OpenGL's frustum is symmetric: the axis passes between the two middle pixels, and pixel j
    covers [j, j + 1] with its centre at j + 0.5, i.e. at coordinate j in the OpenCV
    convention that ``cv2.remap`` uses.
    """
    z = -d_face[..., 2]
    u = (width / 2 - 0.5) + focal_px * d_face[..., 0] / z
    v = (height / 2 - 0.5) - focal_px * d_face[..., 1] / z
    return np.stack([u, v], axis=-1)


def add_cube_cameras(body: mujoco.MjsBody, s: OmniSettings) -> None:
    """The six cube cameras and four band cameras on ``body`` (the hand, at the camera centre)."""
    n = s.face_px + 2 * _PAD
    fovy_face = 2 * math.degrees(math.atan(n / s.face_px))  # the central face_px span exactly 90°
    for name, fwd, up in FACES:
        q = np.zeros(4)
        mujoco.mju_mat2Quat(q, _face_rotation(fwd, up).ravel())
        body.add_camera(name=f"cube_{name}", quat=q.tolist(), fovy=fovy_face)
    w, h = s.band_width_px + 2 * _PAD, s.band_height_px + 2 * _PAD
    f = s.band_width_px / 2.0  # 90° across band_width_px
    fovy_band = 2 * math.degrees(math.atan((h / 2) / f))
    for name, fwd, up in _BAND_FACES:
        q = np.zeros(4)
        mujoco.mju_mat2Quat(q, _face_rotation(fwd, up).ravel())
        body.add_camera(name=f"band_{name}", quat=q.tolist(), fovy=fovy_band)


class CubeMaps:
    """Per camera model: where each output sub-ray reads in the atlas of the ten renders.

    The atlas stacks the six faces ((face_px + 2·pad)² each) in a row, and the four band
    renders below them.  ``mapx``, ``mapy`` are float32 (rays_per_px · H, W) for cv2.remap;
    ``valid`` (H, W) the pixels that see the mirror (others stay black, as in the project's
    own renderer).
    """

    def __init__(self, cam: CameraModel, s: OmniSettings):
        self.settings = s
        self.shape = (cam.height, cam.width)
        n = s.face_px + 2 * _PAD
        bw, bh = s.band_width_px + 2 * _PAD, s.band_height_px + 2 * _PAD
        self.face_size, self.band_size = (n, n), (bh, bw)  # (height, width) of the renders
        self.atlas_shape = (n + bh, max(6 * n, 4 * bw), 3)
        H, W = self.shape
        K = int(s.rays_per_px)
        offs = _offsets(K)
        jj, ii = np.meshgrid(np.arange(W, dtype=float), np.arange(H, dtype=float))
        R0 = camera_to_world(0.0, cam.tilt)  # camera frame -> hand frame (world at yaw 0)
        centre = cam.lift(np.stack([jj, ii], axis=-1)) @ R0.T
        elev = np.rad2deg(np.arcsin(np.clip(centre[..., 2], -1, 1)))
        self.valid = (elev <= cam.max_elevation_deg) & (-elev <= cam.min_depression_deg)
        mapx = np.zeros((K, H, W), np.float32)
        mapy = np.zeros((K, H, W), np.float32)
        band_half = math.radians(s.band_deg / 2) * 0.98  # stay inside the band's render
        for k in range(K):
            d = cam.lift(np.stack([jj + offs[k, 0], ii + offs[k, 1]], axis=-1)) @ R0.T  # (H, W, 3) hand frame
            u, v = np.zeros((H, W)), np.zeros((H, W))
            a = np.abs(d)
            axis = np.argmax(a, axis=-1)
            face = 2 * axis + (np.take_along_axis(d, axis[..., None], -1)[..., 0] < 0)
            for f, (name, fwd, up) in enumerate(FACES):
                m = face == f
                if not m.any():
                    continue
                local = d[m] @ _face_rotation(fwd, up)
                uv = face_pixels(local, s.face_px / 2.0, n, n)
                u[m], v[m] = uv[:, 0] + f * n, uv[:, 1]
            horiz = np.hypot(d[..., 0], d[..., 1])
            in_band = np.abs(np.arctan2(d[..., 2], horiz)) < band_half
            for f, (name, fwd, up) in enumerate(_BAND_FACES):
                m = in_band & (face == f)  # the side faces: the same azimuth quadrants
                if not m.any():
                    continue
                local = d[m] @ _face_rotation(fwd, up)
                uv = face_pixels(local, s.band_width_px / 2.0, bw, bh)
                u[m], v[m] = uv[:, 0] + f * bw, uv[:, 1] + n
            mapx[k], mapy[k] = u, v
        self.mapx = mapx.reshape(K * H, W)
        self.mapy = mapy.reshape(K * H, W)

    def resample(self, atlas: np.ndarray) -> np.ndarray:
        """The omnidirectional image (H, W, 3) float32 0..255 from a filled atlas (uint8 RGB)."""
        H, W = self.shape
        K = int(self.settings.rays_per_px)
        rays = cv2.remap(atlas, self.mapx, self.mapy, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        img = rays.reshape(K, H, W, 3).astype(np.float32).mean(axis=0)[..., ::-1]  # RGB -> BGR
        img = np.ascontiguousarray(img)
        img[~self.valid] = 0.0
        return img


class CubeRenderer:
    """The ten renders of one view into the atlas, resampled into the omnidirectional image.

    ``model`` holds the cameras of :func:`add_cube_cameras` on the mocap body ``body`` (the
    camera centre).  Needs an offscreen GL context (``MUJOCO_GL=egl``); :meth:`close` frees it.
    """

    def __init__(self, model: mujoco.MjModel, maps: CubeMaps, body: str = "hand"):
        self.model, self.maps = model, maps
        self.data = mujoco.MjData(model)
        self.mocap = int(model.body_mocapid[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body)])
        self.face = mujoco.Renderer(model, *maps.face_size)
        self.band = mujoco.Renderer(model, *maps.band_size)
        cam = lambda n: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, n)  # noqa: E731
        self.cams = [cam(f"cube_{f[0]}") for f in FACES], [cam(f"band_{f[0]}") for f in _BAND_FACES]
        self.atlas = np.zeros(maps.atlas_shape, np.uint8)  # every render overwrites its own tile

    def render(self, centre_m: np.ndarray, yaw_rad: float, hidden_groups: tuple[int, ...] = ()) -> np.ndarray:
        """The view (H, W, 3) float32 BGR 0..255 from ``centre_m`` (world, metres) at ``yaw_rad``,
        with the geom groups ``hidden_groups`` left out (the object's, for the background pass)."""
        self.data.mocap_pos[self.mocap] = centre_m
        self.data.mocap_quat[self.mocap] = [math.cos(yaw_rad / 2), 0.0, 0.0, math.sin(yaw_rad / 2)]
        mujoco.mj_forward(self.model, self.data)
        opt = mujoco.MjvOption()
        for g in hidden_groups:
            opt.geomgroup[g] = 0
        m, atlas = self.maps, self.atlas
        n = m.face_size[0]
        bh, bw = m.band_size
        for f, cid in enumerate(self.cams[0]):
            self.face.update_scene(self.data, camera=cid, scene_option=opt)
            atlas[:n, f * n:(f + 1) * n] = self.face.render()
        for f, cid in enumerate(self.cams[1]):
            self.band.update_scene(self.data, camera=cid, scene_option=opt)
            atlas[n:n + bh, f * bw:(f + 1) * bw] = self.band.render()
        return m.resample(atlas)

    def close(self) -> None:
        self.face.close()
        self.band.close()


def _offsets(k: int) -> np.ndarray:
    """(k, 2) sub-pixel offsets: the renderer's 16 n-rooks points, or an n-rooks set of k."""
    if k == len(SUBSAMPLE_OFFSETS):
        return SUBSAMPLE_OFFSETS
    if k == 1:
        return np.zeros((1, 2))
    i = np.arange(k)
    step = next(s for s in range(int(math.sqrt(k)), k) if math.gcd(s, k) == 1) if k > 2 else 1
    return np.stack([(i + 0.5) / k - 0.5, ((step * i) % k + 0.5) / k - 0.5], axis=1)
