"""capture=mujoco: MuJoCo's renderer through a cube map, against the camera model and the exact cones.

The geometry test needs no scene: a small white emissive ball at a known direction in a black
world must image where ``CameraModel.project`` puts that direction — on the horizon (the
band's render), high (a cube face) and on the seam between two faces.  The end-to-end tests
record a MuJoCo-rendered scene once and replay it with each segmentation (replay is cheap; the
render is the cost: ~1-3 s a view on 2 cores).
"""

from __future__ import annotations

import json
import math
import shutil

import cv2
import numpy as np
import pytest

import softgrasp  # noqa: F401  - before mujoco: it chooses MuJoCo's GL backend (EGL when headless)

mujoco = pytest.importorskip("mujoco")

from softgrasp.camera.model import CameraModel, camera_to_world  # noqa: E402
from softgrasp.hardware.mujoco import omni  # noqa: E402

from ..conftest import compose_cfg  # noqa: E402

pytestmark = pytest.mark.slow


def _paper_camera() -> CameraModel:
    from softgrasp.camera.model import build_camera
    return build_camera(compose_cfg([]))


def _ball_world(ball_m: np.ndarray, settings: omni.OmniSettings) -> mujoco.MjModel:
    spec = mujoco.MjSpec()
    spec.visual.headlight.ambient = [0, 0, 0]
    spec.visual.headlight.diffuse = [0, 0, 0]
    spec.visual.headlight.specular = [0, 0, 0]
    spec.visual.global_.offwidth = 2048
    spec.visual.global_.offheight = 2048
    spec.visual.quality.offsamples = settings.offsamples
    spec.visual.map.znear = 0.001
    mat = spec.add_material(name="glow", emission=1.0, rgba=[1, 1, 1, 1])
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.0015, 0, 0], pos=ball_m.tolist(),
                            material=mat.name, contype=0, conaffinity=0)
    hand = spec.worldbody.add_body(name="hand", mocap=True)
    omni.add_cube_cameras(hand, settings)
    return spec.compile()


# (azimuth, elevation) of the ball and how close its image must be.  On the horizon the band's render
# (0.05° a texel) is read: 0.03 px of the scan circle is 0.025° of bearing, 0.09 mm at 200 mm.  Off the
# band a cube face (0.23° a texel, 4.6x coarser, on purpose: nothing there is measured) allows 0.1 px.
@pytest.mark.parametrize("azimuth_deg, elevation_deg, tol_px", [(7.0, 0.0, 0.03), (45.0, 0.5, 0.03),
                                                                (-20.0, 30.0, 0.1), (135.0, -30.0, 0.1),
                                                                (45.0, 38.0, 0.1)])
def test_a_ball_images_where_the_camera_model_projects_it(azimuth_deg, elevation_deg, tol_px):
    cam = _paper_camera()
    s = omni.OmniSettings()
    yaw = 23.0  # the hand's yaw: the cube turns with it
    centre = np.array([0.05, -0.2, 0.069])
    a, e = math.radians(azimuth_deg + yaw), math.radians(elevation_deg)  # azimuth CCW from the hand's x
    direction = np.array([math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e)])
    ball = centre + 0.2 * direction  # 1.5 mm radius at 200 mm: 0.43° wide
    r = omni.CubeRenderer(_ball_world(ball, s), omni.CubeMaps(cam, s))
    try:
        img = r.render(centre, math.radians(yaw)).mean(axis=2)
    finally:
        r.close()
    # the reference, independent of the cube: the ball's coverage of each pixel near the unified model's
    # projection of its centre, by 24 x 24 rays a pixel (lift) tested against the ball
    R = camera_to_world(math.radians(yaw), cam.tilt)
    u0, v0 = cam.project((R.T @ direction)[None])[0]
    win = np.arange(-4, 5)
    sub = (np.arange(24) + 0.5) / 24 - 0.5
    px = np.stack(np.meshgrid(np.round(u0) + win, np.round(v0) + win), axis=-1).reshape(-1, 1, 1, 2)
    pts = px + np.stack(np.meshgrid(sub, sub), axis=-1)[None]
    rays = cam.lift(pts) @ R.T
    cover = (rays @ direction > math.cos(math.asin(0.0015 / 0.2))).mean(axis=(1, 2))
    ref = (cover[:, None] * px[:, 0, 0]).sum(axis=0) / cover.sum()
    assert cover.sum() > 0.2
    jj, ii = np.meshgrid(np.arange(img.shape[1]), np.arange(img.shape[0]))
    near = (np.abs(jj - u0) <= 6) & (np.abs(ii - v0) <= 6)
    w = img * near
    assert w.sum() > 0, "the ball is not in the image"
    got = np.array([(w * jj).sum(), (w * ii).sum()]) / w.sum()
    assert np.hypot(*(got - ref)) < tol_px, (got, ref)


def test_face_pixels_follows_opengls_pixel_centres():
    # a direction along the axis lands between the two middle pixels; one at 45° on the face's edge
    d = np.array([[0.0, 0.0, -1.0], [1.0, 0.0, -1.0], [0.0, -1.0, -1.0]])
    uv = omni.face_pixels(d, focal_px=50.0, width=100, height=100)
    np.testing.assert_allclose(uv, [[49.5, 49.5], [99.5, 49.5], [49.5, 99.5]])
