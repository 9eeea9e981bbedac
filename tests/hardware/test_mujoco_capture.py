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


def _ball_world(balls_m: list[np.ndarray], settings: omni.OmniSettings) -> mujoco.MjModel:
    spec = mujoco.MjSpec()
    spec.visual.headlight.ambient = [0, 0, 0]
    spec.visual.headlight.diffuse = [0, 0, 0]
    spec.visual.headlight.specular = [0, 0, 0]
    spec.visual.global_.offwidth = 2048
    spec.visual.global_.offheight = 2048
    spec.visual.quality.offsamples = settings.offsamples
    spec.visual.map.znear = 0.001
    mat = spec.add_material(name="glow", emission=1.0, rgba=[1, 1, 1, 1])
    for ball in balls_m:
        spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.0015, 0, 0], pos=ball.tolist(),
                                material=mat.name, contype=0, conaffinity=0)
    hand = spec.worldbody.add_body(name="hand", mocap=True)
    omni.add_cube_cameras(hand, settings)
    return spec.compile()


# (azimuth, elevation) of each ball and how close its image must be.  On the horizon the band's render
# (0.05° a texel) is read: 0.03 px of the scan circle is 0.025° of bearing, 0.09 mm at 200 mm.  Off the
# band a cube face (0.23° a texel, 4.6x coarser, on purpose: nothing there is measured) allows 0.1 px.
BALLS = [(7.0, 0.0, 0.03), (45.0, 0.5, 0.03), (-20.0, 30.0, 0.1), (135.0, -30.0, 0.1), (75.0, 38.0, 0.1),
         (-135.0, 0.0, 0.03)]


def test_balls_image_where_the_camera_model_projects_them():
    cam = _paper_camera()
    s = omni.OmniSettings()
    yaw = 23.0  # the hand's yaw: the cube turns with it
    centre = np.array([0.05, -0.2, 0.069])
    dirs = []
    for azimuth_deg, elevation_deg, _ in BALLS:
        a, e = math.radians(azimuth_deg + yaw), math.radians(elevation_deg)  # azimuth CCW from the hand's x
        dirs.append(np.array([math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e)]))
    r = omni.CubeRenderer(_ball_world([centre + 0.2 * d for d in dirs], s), omni.CubeMaps(cam, s))
    try:
        img = r.render(centre, math.radians(yaw)).mean(axis=2)  # 1.5 mm balls at 200 mm: 0.43° wide
    finally:
        r.close()
    R = camera_to_world(math.radians(yaw), cam.tilt)
    jj, ii = np.meshgrid(np.arange(img.shape[1]), np.arange(img.shape[0]))
    win = np.arange(-4, 5)
    sub = (np.arange(24) + 0.5) / 24 - 0.5
    for (azimuth_deg, elevation_deg, tol_px), direction in zip(BALLS, dirs):
        # the reference, independent of the cube: the ball's coverage of each pixel near the unified model's
        # projection of its centre, by 24 x 24 rays a pixel (lift) tested against the ball
        u0, v0 = cam.project((R.T @ direction)[None])[0]
        px = np.stack(np.meshgrid(np.round(u0) + win, np.round(v0) + win), axis=-1).reshape(-1, 1, 1, 2)
        rays = cam.lift(px + np.stack(np.meshgrid(sub, sub), axis=-1)[None]) @ R.T
        cover = (rays @ direction > math.cos(math.asin(0.0015 / 0.2))).mean(axis=(1, 2))
        ref = (cover[:, None] * px[:, 0, 0]).sum(axis=0) / cover.sum()
        assert cover.sum() > 0.2
        w = img * ((np.abs(jj - u0) <= 6) & (np.abs(ii - v0) <= 6))
        assert w.sum() > 0, f"the ball at {azimuth_deg}°, {elevation_deg}° is not in the image"
        got = np.array([(w * jj).sum(), (w * ii).sum()]) / w.sum()
        assert np.hypot(*(got - ref)) < tol_px, (azimuth_deg, elevation_deg, got, ref)


def test_face_pixels_follows_opengls_pixel_centres():
    # a direction along the axis lands between the two middle pixels; one at 45° on the face's edge
    d = np.array([[0.0, 0.0, -1.0], [1.0, 0.0, -1.0], [0.0, -1.0, -1.0]])
    uv = omni.face_pixels(d, focal_px=50.0, width=100, height=100)
    np.testing.assert_allclose(uv, [[49.5, 49.5], [99.5, 49.5], [49.5, 99.5]])


# ---------------------------------------------------------------------------- end to end
# A MuJoCo-rendered scene: the room, a striped wall, lights with shadows, the hand in view,
# noise=paper (pixel noise, blur, salt and pepper, pose and calibration error); n = 12, and
# n = 36 where issue 12's targets are stated (a scene of 36 views and their background pass
# records in ~25 s here).
SCENE = ["capture=mujoco", "capture.world.wall=stripes", "object=rect_prism", "object.pose.x_mm=10",
         "object.pose.y_mm=-6", "object.pose.yaw_deg=17", "noise=paper", "n=12", "execute=dryrun"]
SCENE36 = [o if not o.startswith("n=") else "n=36" for o in SCENE]
BLUE = ["object.color_bgr=[200,80,40]"]
RED = ["object.color_bgr=[40,40,200]"]
WOOD = ["object.color_bgr=[90,137,181]", "object.texture=wood"]  # 11° of hue from the wall
WHITE = ["object.color_bgr=[235,235,235]"]  # 4-5° of hue from the wall


def _record(out, overrides):
    from softgrasp.tools.record import main
    assert main([*overrides, f"out={out}"]) == 0
    return out


@pytest.fixture(scope="module")
def blue_dataset(tmp_path_factory):
    """The blue prism before the striped wall, recorded once with its background pass."""
    return _record(tmp_path_factory.mktemp("mj") / "blue", SCENE + BLUE)


@pytest.fixture(scope="module")
def blue36(tmp_path_factory):
    """The blue prism before the striped wall at n = 36, with its background pass."""
    return _record(tmp_path_factory.mktemp("mj36") / "blue", SCENE36 + BLUE)


@pytest.fixture(scope="module")
def red36(tmp_path_factory):
    """The red prism before the striped wall at n = 36 (the paper's object, for segment=redness)."""
    return _record(tmp_path_factory.mktemp("mj36red") / "red", SCENE36 + RED)


def _jpeg_copy(src, dst, sampling: int):
    """``src`` with every image and background JPEG-compressed once at quality 80 (stored as PNG)."""
    shutil.copytree(src, dst)
    for png in dst.rglob("*.png"):
        ok, buf = cv2.imencode(".jpg", cv2.imread(str(png)), [cv2.IMWRITE_JPEG_QUALITY, 80,
                                                             cv2.IMWRITE_JPEG_SAMPLING_FACTOR, sampling])
        cv2.imwrite(str(png), cv2.imdecode(buf, cv2.IMREAD_COLOR))
    return dst


def _replay(dataset, run_dir, *overrides):
    from softgrasp.errors import SoftgraspError
    from softgrasp.pipeline import run_pipeline
    cfg = compose_cfg(["capture=replay", f"capture.dataset={dataset}", "execute=dryrun", "recording.enabled=false",
                       *overrides])
    try:
        run_pipeline(cfg, run_dir, progress=False)
    except SoftgraspError:
        pass  # result.json says why
    return json.loads((run_dir / "result.json").read_text())


def test_background_segmentation_of_a_blue_prism_before_stripes(blue_dataset, tmp_path):
    r = _replay(blue_dataset, tmp_path, "segment=background")
    assert r["status"] == "ok", r.get("error")
    m = r["metrics"]
    assert m["iou_vs_exact"] >= 0.985
    assert (m["real_vertices_found"], m["true_corners"]) == (4, 4)
    assert m["edge_recall"] == m["edge_precision"] == 1.0
    assert r["consistency"]["views_used"] == 12
    assert r["consistency"]["edges_low_contrast"] == 0  # blue before grey-blue stripes: every end placed at contrast


def _run36(look, tmp_path, segment):
    ds = _record(tmp_path / "ds", SCENE36 + look)
    return _replay(ds, tmp_path / "run", f"segment={segment}")


def _every_corner_at(r, iou):
    """ok, IoU against the exact-cone hull at least ``iou``, and exactly the four true corners called
    real (the count alone would pass a wrong vertex called real in place of a missed one)."""
    assert r["status"] == "ok", r.get("error")
    m = r["metrics"]
    assert m["iou_vs_exact"] >= iou
    assert (m["real_vertices_found"], m["true_corners"]) == (4, 4)
    assert m["edge_recall"] == m["edge_precision"] == 1.0


def test_background_segmentation_of_a_blue_prism_before_stripes_at_n36(blue36, tmp_path):
    _every_corner_at(_replay(blue36, tmp_path, "segment=background"), 0.985)  # measured 0.987


def test_background_segmentation_of_a_wood_prism_before_stripes(tmp_path):
    """A wood-textured prism (grain: its brightness varies, its hue does not) before the striped wall,
    11° of hue apart: each row's coverage is noisy there, and the scan's 16 rows across each edge
    average it down (0.977 on six rows; 0.988 on sixteen)."""
    _every_corner_at(_run36(WOOD, tmp_path, "background"), 0.985)


@pytest.mark.xfail(strict=True, reason="issue 12 target not met for a white prism before the off-white wall with one "
                   "frame a view: 0.9848 with every corner here since the corners are anchored and the row window is on "
                   "for rows this close in hue (0.941 with 3 of 4 before; seeds 1, 2: 0.982, and 0.979 once the one view "
                   "whose end missed a face lit like the wall is left out, checks.drop_views). Not the "
                   "method: the same scene at noise=none gives 0.995 (4/4), and without the pixel noise (the pose and "
                   "calibration noise kept) 0.990-0.992 (seeds 1, 2). The coverage is read from hue, 4-5° apart here, so σ = 2 levels "
                   "becomes ~0.45 px of scatter per row even summed near the edge; and 18 of 72 ends lie where the shaded "
                   "face is within 10 levels of the wall. Frames averaged at each view and of the background, with the "
                   "row window, reach it (the test below; seeds 0-2, README)")
def test_background_segmentation_of_a_white_prism_before_stripes(tmp_path):
    _every_corner_at(_run36(WHITE, tmp_path, "background"), 0.985)


def test_a_white_prism_with_four_frames_a_view_and_of_its_background(tmp_path):
    """The white prism before stripes, the view and its background pass each the median of 4 frames
    (capture.view_frames=4 capture.background_frames=4: a still camera's 130 ms at each pose), each
    row's crossing summed near the edge (scan.background_row_window_px=1.0), the rows predicted noisy left out:
    issue 12's 0.985 with every corner (measured 0.988; seeds 1, 2: 0.986, 0.991, every corner; the
    plain wall 0.991 / 0.990 / 0.989; README)."""
    ds = _record(tmp_path / "ds", SCENE36 + WHITE + ["capture.background_frames=4", "capture.view_frames=4"])
    r = _replay(ds, tmp_path / "run", "segment=background", "scan.background_row_window_px=1.0")
    _every_corner_at(r, 0.985)


def test_a_white_prisms_rows_read_near_the_edge_over_a_median_background(tmp_path):
    """A white prism before the off-white wall, its background pass the median of 4 frames
    (capture.background_frames=4), replayed with the row window (scan.background_row_window_px=1.0, the
    default on rows this close in hue) and without (null: whole rows): each row's crossing summed over the
    pixels within 1 px of it leaves out the hue noise of the row's other pixels.  Measured, the corners
    as measured (edges.anchor_corners=false): 0.942 -> 0.982 here; over seeds 0-2, 0.917-0.946 ->
    0.975-0.986, no run failed (with one background frame, seed 2 fails: the views disagree)."""
    ds = _record(tmp_path / "ds", SCENE36 + WHITE + ["capture.background_frames=4"])
    whole = _replay(ds, tmp_path / "whole", "segment=background", "scan.background_row_window_px=null",
                    "edges.anchor_corners=false")
    near = _replay(ds, tmp_path / "near", "segment=background", "edges.anchor_corners=false")
    assert whole["status"] == near["status"] == "ok"
    assert near["metrics"]["iou_vs_exact"] >= 0.975
    assert near["metrics"]["iou_vs_exact"] >= whole["metrics"]["iou_vs_exact"] + 0.02


def test_redness_segmentation_of_a_red_prism_before_stripes(red36, tmp_path):
    """segment=redness before stripes, with no background pass: each row's crossing summed again over
    the pixels within 1 px of its first estimate (scan.row_window_px=1.0, the default since 2026-12-24),
    which drops most of the clipped coverage's bias (mean bearing error +0.098° -> +0.015°): 0.987
    with every corner (over whole rows, scan.row_window_px=null: 0.980 with 3 of 4, the test below); with the
    colours read nearer the edge (scan.median_level_px, the default since the second session of 2026-12-24)
    0.990 (seeds 1, 2: 0.9915, 0.9925)."""
    _every_corner_at(_replay(red36, tmp_path, "segment=redness"), 0.985)


def test_redness_before_stripes_over_whole_rows_misses_a_corner(red36, tmp_path):
    """What the default window changes: the same views summed over whole rows (scan.row_window_px=null,
    the default before 2026-12-24) read 0.980 and call one of the four corners fake, with the lines as
    measured (edges.anchor_corners=false: anchoring's second look at the lines' own scatter finds that
    corner, so the window's part is seen without it)."""
    r = _replay(red36, tmp_path, "segment=redness", "scan.row_window_px=null", "edges.anchor_corners=false",
                "scan.median_level_px=null")
    assert r["status"] == "ok"
    assert 0.975 <= r["metrics"]["iou_vs_exact"] < 0.985
    assert r["metrics"]["real_vertices_found"] == 3


def test_color_segmentation_of_a_blue_prism_before_stripes_at_n36(blue36, tmp_path):
    """segment=color before stripes, no background pass: issue 12's 0.98, every corner (measured 0.986; seeds
    1, 2: 0.991, 0.990).  Each row's colours are read nearer the edge (scan.median_level_px=[1.0, 2.0], the
    default since the second session of 2026-12-24): a stripe boundary 2-4 px beside an edge had put
    another grey into the row's median background than the one under the edge, for all the edge's rows at
    once, and the anchoring turned two such groups of lines onto a point 0.9 mm off (0.978 at scan.level_px,
    the test below)."""
    _every_corner_at(_replay(blue36, tmp_path, "segment=color"), 0.98)


def test_color_before_stripes_reading_the_colours_at_level_px(blue36, tmp_path):
    """What the nearer reading changes: the same views with the colours read at scan.level_px
    (scan.median_level_px=null, the default before) measure 0.978 with every corner, under issue 12's 0.98."""
    r = _replay(blue36, tmp_path, "segment=color", "scan.median_level_px=null")
    assert r["status"] == "ok", r.get("error")
    assert 0.97 <= r["metrics"]["iou_vs_exact"] < 0.98 and r["metrics"]["real_vertices_found"] == 4


def test_color_segmentation_of_a_blue_prism_before_stripes_at_n36_with_the_lines_as_measured(blue36, tmp_path):
    """What a user of segment=color before a striped wall can do today: edges.anchor_corners=false (0.986)."""
    r = _replay(blue36, tmp_path, "segment=color", "edges.anchor_corners=false")
    assert r["status"] == "ok", r.get("error")
    assert r["metrics"]["iou_vs_exact"] >= 0.98


def test_a_webcams_jpeg80_copy_reaches_098(blue36, tmp_path):
    """JPEG at quality 80 with 4:2:2 chroma, what a USB webcam's MJPG stream gives (0.988)."""
    jpg = _jpeg_copy(blue36, tmp_path / "jpeg80", cv2.IMWRITE_JPEG_SAMPLING_FACTOR_422)
    r = _replay(jpg, tmp_path / "run", "segment=background")
    assert r["status"] == "ok", r.get("error")
    assert r["metrics"]["iou_vs_exact"] >= 0.98


@pytest.mark.xfail(strict=True, reason="issue 12 target not met at n=12: segment=color before stripes measures "
                   "0.978 here with 3 of 4 corners (0.967 over whole rows; 0.986 at n=36, README): with no background "
                   "to unmix against, the wall's colour is read beside the edge, where a stripe's edge can be")
def test_color_segmentation_of_a_blue_prism_before_stripes(blue_dataset, tmp_path):
    r = _replay(blue_dataset, tmp_path, "segment=color")
    assert r["status"] == "ok", r.get("error")
    assert r["metrics"]["iou_vs_exact"] >= 0.98


def test_redness_on_a_blue_prism_fails_in_one_line(blue_dataset, tmp_path):
    r = _replay(blue_dataset, tmp_path)  # the default segmentation, the paper's: redness
    assert r["status"] == "failed"
    msg = r["error"]["message"]
    assert "\n" not in msg and msg.startswith("hull: ")
    assert "no object on the scan circle" in msg and "12 of 12 views" in msg
    assert "segment=background" in msg and "segment=color" in msg


@pytest.mark.xfail(strict=True, reason="issue 12 target not met at n=12: the run is ok (σ on the lit pixels, the "
                   "mask on a 3x3 average, an end restarted inside a ringing fringe) but JPEG's chroma subsampling "
                   "blurs and quantises the hue the coverage is read from: 0.971 here (4:2:0); at n=36 with 16 rows "
                   "across each edge 0.981 (4:2:0) and 0.988 (4:2:2, what a webcam's MJPG gives), README")
def test_a_jpeg80_copy_still_reaches_098(blue_dataset, tmp_path):
    jpg = tmp_path / "jpeg80"
    shutil.copytree(blue_dataset, jpg)
    for png in jpg.rglob("*.png"):  # lossy once (an MJPG webcam's quality), stored losslessly
        ok, buf = cv2.imencode(".jpg", cv2.imread(str(png)), [cv2.IMWRITE_JPEG_QUALITY, 80])
        cv2.imwrite(str(png), cv2.imdecode(buf, cv2.IMREAD_COLOR))
    r = _replay(jpg, tmp_path / "run", "segment=background")
    assert r["status"] == "ok", r.get("error")
    assert r["metrics"]["iou_vs_exact"] >= 0.98


def test_capture_mujoco_grasps_in_its_world_and_its_recording_replays_the_same(blue_dataset, tmp_path):
    """capture=mujoco end to end with execute=mujoco; the recording of the same scene replays to the
    same hull, edges, grasp and metrics."""
    from softgrasp.pipeline import run_pipeline
    scene = [o for o in SCENE if not o.startswith("execute=")] + BLUE + ["segment=background", "execute=mujoco"]
    direct = run_pipeline(compose_cfg(scene), tmp_path / "direct", progress=False)
    assert direct["status"] == "ok", direct.get("error")
    assert direct["metrics"]["iou_vs_exact"] >= 0.985
    assert direct["execute"]["success"] is True
    replay = run_pipeline(compose_cfg(["capture=replay", f"capture.dataset={blue_dataset}", "segment=background",
                                       "execute=mujoco"]), tmp_path / "replay", progress=False)
    direct, replay = (json.loads((tmp_path / k / "result.json").read_text()) for k in ("direct", "replay"))
    for key in ("hull", "edges", "grasp", "metrics", "execute"):
        d, r = dict(direct[key]), dict(replay[key])
        d.pop("wall_time_ms", None), r.pop("wall_time_ms", None)
        assert json.dumps(r, sort_keys=True) == json.dumps(d, sort_keys=True), key
    # the rendered views are in the recording
    assert (tmp_path / "direct" / "run.rrd").stat().st_size > 100_000


def test_nbv_chooses_among_mujocos_views_as_it_does_among_their_recording(blue_dataset, tmp_path):
    """capture.policy=nbv on capture=mujoco renders only the views it chooses; each is the image the
    uniform recording holds at that pose, so choosing among the recorded views takes the same views
    in the same order to the same hull and grasp."""
    from softgrasp.pipeline import run_pipeline
    nbv = ["capture.policy=nbv", "segment=background", "recording.enabled=false"]
    direct = run_pipeline(compose_cfg([*SCENE, *BLUE, *nbv]), tmp_path / "direct", progress=False)
    replay = run_pipeline(compose_cfg(["capture=replay", f"capture.dataset={blue_dataset}", "execute=dryrun", *nbv]),
                          tmp_path / "replay", progress=False)
    assert direct["status"] == replay["status"] == "ok"
    assert direct["nbv"]["order"] == replay["nbv"]["order"] and direct["nbv"]["views_taken"] < 12
    assert direct["nbv"]["order"][:4] == [0, 3, 6, 9]
    assert direct["hull"]["vertices_mm"] == pytest.approx(replay["hull"]["vertices_mm"], abs=1e-9)
    assert direct["grasp"]["theta_deg"] == pytest.approx(replay["grasp"]["theta_deg"], abs=1e-9)
    assert direct["metrics"]["iou_vs_exact"] >= 0.985  # against the exact cones of the views it took
