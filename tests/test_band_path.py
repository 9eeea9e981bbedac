"""Issue 17's band path: what the view stages read is rendered and read alone, with the whole image's bits.

References are computed independently of the code under test: the whole image rendered by the same
renderer without a box (and, for the renderer's own change, with 16 rays in every band pixel), the
whole-image run of the same config, the whole image's noise cut to the crop.
"""

from __future__ import annotations

import json
import cv2
import numpy as np
import pytest
from omegaconf import OmegaConf

from softgrasp.config import validate
from softgrasp.errors import ConfigError
from softgrasp.hardware.sim import render as R
from softgrasp.hardware.sim.rig import apply_image_noise, blur_reach_px, circle_poses
from softgrasp.objects import build_object
from softgrasp.pipeline import build_camera, run_pipeline
from softgrasp.stages.band import band_crop, whole_image_reason

from .conftest import compose_cfg

OBJECTS = ["rect_prism", "tri_prism", "half_cylinder", "frustum", "bottle"]


def _scene(name: str, stripes: bool = False):
    cfg = compose_cfg([f"object={name}"])
    return cfg, R.Scene(build_object(cfg.object), wall_stripes=stripes)


@pytest.mark.parametrize("name,stripes", [(o, w) if (o, w) == ("rect_prism", True) else
                                          pytest.param(o, w, marks=pytest.mark.slow)
                                          for o in OBJECTS for w in (False, True)])
def test_a_box_is_bit_identical_to_the_whole_image(name, stripes):
    """Every pixel of the band's crop, rendered alone, has the bits of the whole image's pixel: rendered at
    once, with the room made then, with the room cached, and with the room another object's view cached;
    both band_rays modes."""
    cfg, scene = _scene(name, stripes)
    cam = build_camera(cfg)
    box = band_crop(cam, cfg.scan, cfg.segment).box
    R._ROOMS.clear()
    R._SEEN.clear()
    other = R.Scene(build_object(compose_cfg(["object=tri_prism" if name != "tri_prism" else "object=rect_prism"])
                                 .object), wall_stripes=stripes)
    x0, y0, x1, y1 = box
    for rays in ("edges", "all"):
        for k, p in enumerate(circle_poses(cfg.capture.path, 8, 69.0)):
            pose = p.as_tuple()
            whole = R.render_view(cam, scene, pose, band_rays=rays)
            if k % 2:  # the room made and cached by another object's view from the same pose
                R.render_view(cam, other, pose, band_rays=rays, box=box)
                parts = [R.render_view(cam, scene, pose, band_rays=rays, box=box)]
            else:  # at once, then the room made, then cached
                parts = [R.render_view(cam, scene, pose, band_rays=rays, box=box, room_cache=c)
                         for c in (False, True, True)]
            for j, part in enumerate(parts):
                assert part.shape == (y1 - y0, x1 - x0, 3)
                assert np.array_equal(part.view(np.uint32), whole[y0:y1, x0:x1].view(np.uint32)), (name, rays, k, j)


def test_a_room_is_cached_for_a_pose_that_comes_back():
    """With room_cache="again" (the rig's, under pose noise), a pose asked for once leaves no room in the
    cache; asked for again, its room is made and kept.  Without pose noise (True) it is made at once."""
    cfg, scene = _scene("rect_prism")
    cam = build_camera(cfg)
    box = band_crop(cam, cfg.scan, cfg.segment).box
    R._ROOMS.clear()
    R._SEEN.clear()
    a, b = (p.as_tuple() for p in circle_poses(cfg.capture.path, 8, 69.0)[:2])
    R.render_view(cam, scene, a, box=box, room_cache="again")
    R.render_view(cam, scene, b, box=box, room_cache="again")
    assert len(R._ROOMS) == 0
    R.render_view(cam, scene, a, box=box, room_cache="again")
    assert len(R._ROOMS) == 1
    R.render_view(cam, scene, a, box=box, room_cache="again")
    assert len(R._ROOMS) == 1 and a in [k[6] for k in R._ROOMS]
    R.render_view(cam, scene, b, box=box)  # room_cache=True: made at the first request
    assert len(R._ROOMS) == 2


def test_any_box_is_bit_identical_including_the_image_border():
    cfg, scene = _scene("rect_prism")
    cam = build_camera(cfg)
    pose = circle_poses(cfg.capture.path, 12, 69.0)[5].as_tuple()
    whole = R.render_view(cam, scene, pose)
    for box in [(0, 0, 640, 480), (0, 0, 17, 480), (300, 200, 301, 201), (250, 150, 640, 480), (1, 2, 639, 479)]:
        x0, y0, x1, y1 = box
        assert np.array_equal(R.render_view(cam, scene, pose, box=box), whole[y0:y1, x0:x1]), box
    with pytest.raises(ValueError, match="not inside"):
        R.render_view(cam, scene, pose, box=(0, 0, 641, 10))


def test_the_band_rays_change_moves_no_pixel_more_than_a_hundredth_of_a_level():
    """band_rays=edges against 16 rays in every band pixel (the renderer before issue 17): the plain
    wall's centre ray is its mean over the pixel to 0.01 levels; stripes and checkers are exact."""
    for stripes, bound in ((False, 0.01), (True, 0.0)):
        cfg, scene = _scene("rect_prism", stripes)
        cam = build_camera(cfg)
        for p in circle_poses(cfg.capture.path, 6, 69.0):
            a = R.render_view(cam, scene, p.as_tuple(), band_rays="all")
            b = R.render_view(cam, scene, p.as_tuple(), band_rays="edges")
            assert np.abs(a - b).max() <= bound
    with pytest.raises(ValueError, match="band_rays"):
        R.render_view(cam, scene, p.as_tuple(), band_rays="some")


@pytest.mark.parametrize("draw", ["rows", "image"])
@pytest.mark.parametrize("width", [64, 63])  # an odd width: rows start at either value of a Box–Muller pair
@pytest.mark.parametrize("noise", [dict(blur_sigma_px=0.7), dict(pixel_sigma=2.0),
                                   dict(blur_sigma_px=1.3, pixel_sigma=1.0, salt_pepper=0.01)])
def test_the_noise_of_a_box_is_the_whole_images_cut(noise, width, draw):
    rng_img = np.random.default_rng(5)
    img = rng_img.uniform(0, 255, (48, width, 3)).astype(np.float32)
    n = OmegaConf.create({"blur_sigma_px": 0.0, "pixel_sigma": 0.0, "salt_pepper": 0.0, "draw": draw, **noise})
    whole = apply_image_noise(img, n, np.random.default_rng(9))
    r = blur_reach_px(n)
    for box in [(10, 7, 30, 40), (0, 0, width, 48), (0, 20, 5, 48), (50, 0, width, 9), (11, 3, 12, 4)]:
        x0, y0, x1, y1 = box
        gx0, gy0, gx1, gy1 = max(x0 - r, 0), max(y0 - r, 0), min(x1 + r, width), min(y1 + r, 48)
        got = apply_image_noise(img[gy0:gy1, gx0:gx1], n, np.random.default_rng(9), box, (48, width))
        assert np.array_equal(got, whole[y0:y1, x0:x1]), box


def test_the_noise_drawn_by_pixel_is_the_noise_asked_for():
    """noise.draw=rows on a flat grey 480×640 image: the pixel noise has mean 0 and σ as set (921 600
    values: the sample σ is within 0.5 % of it, ~7 standard errors), no correlation between neighbouring
    values (the two of a Box–Muller pair: |r| < 0.01, ~7 standard errors), Gaussian tails (beyond 3.125σ:
    0.18 %); salt and pepper each on half the asked fraction of pixels, every channel alike."""
    sigma, p = 4.0, 0.01
    img = np.full((480, 640, 3), 128.0, np.float32)
    n = OmegaConf.create({"blur_sigma_px": 0.0, "pixel_sigma": sigma, "salt_pepper": 0.0, "draw": "rows"})
    z = apply_image_noise(img, n, np.random.default_rng(1)).astype(float).ravel() - 128.0
    assert abs(z.mean()) < 0.03 and z.std() == pytest.approx(sigma, rel=0.005)
    assert abs(np.corrcoef(z[0::2], z[1::2])[0, 1]) < 0.01
    from scipy.stats import norm

    # rounded to levels: |z| >= 13 where the noise reached 12.5 (3.125 σ): 0.18 % of values, ±2.5 % (1 s.e.)
    assert np.mean(np.abs(z) >= 13) == pytest.approx(2 * norm.sf(12.5 / sigma), rel=0.1)
    sp = apply_image_noise(img, OmegaConf.create({**n, "pixel_sigma": 0.0, "salt_pepper": p}), np.random.default_rng(1))
    assert (sp == sp[..., :1]).all()
    assert np.mean(sp[..., 0] == 0) == pytest.approx(p / 2, rel=0.05)
    assert np.mean(sp[..., 0] == 255) == pytest.approx(p / 2, rel=0.05)
    assert np.isin(sp, (0, 128, 255)).all()  # nothing else touched


def test_an_unknown_noise_draw_is_one_config_error():
    with pytest.raises(ConfigError, match="noise.draw"):
        validate(compose_cfg(["noise.draw=whole"]))


@pytest.mark.parametrize("open_px,close_px,min_area_px", [(2, 1, 0), (1, 1, 30), (3, 0, 5), (0, 2, 40), (5, 1, 0)])
def test_the_crop_cleans_the_mask_as_the_whole_image_does(open_px, close_px, min_area_px):
    """The paper's cleaning (opening, the thin-silhouette restore, closing, small blobs) of a mask cut to
    the band's crop, against the whole mask's, on every pixel the scan reads it at: a 1-px sliver reaching
    the curve from beyond the crop (the restore counts its blob: the crop's margin must hold
    (2·open_px + 1)² pixels of it even with min_area_px 0), and random blobs."""
    from softgrasp.stages.segment.redness import clean_mask, scan_band

    cfg = compose_cfg([f"segment.open_px={open_px}", f"segment.close_px={close_px}",
                       f"segment.min_area_px={min_area_px}"])
    cam = build_camera(cfg)
    crop = band_crop(cam, cfg.scan, cfg.segment)
    H, W = cam.height, cam.width
    rng = np.random.default_rng(open_px * 100 + min_area_px)
    masks = []
    m = np.zeros((H, W), np.uint8)
    m[40:173, 319] = 1  # radial, crossing the curve at its top (y 169.5), from far beyond the crop
    masks.append(m)
    for _ in range(6):
        m = (cv2.GaussianBlur(rng.random((H, W)).astype(np.float32), (0, 0), 2.5) > 0.52).astype(np.uint8)
        masks.append(m)
    band = scan_band(cam, (H, W)).astype(bool)
    for m in masks:
        whole = clean_mask(m.copy(), open_px, close_px, min_area_px, band=scan_band(cam, (H, W)))
        part = m[crop.y0:crop.y1, crop.x0:crop.x1].copy()
        part = clean_mask(part, open_px, close_px, min_area_px, band=scan_band(crop.camera, part.shape))
        on = band[crop.y0:crop.y1, crop.x0:crop.x1]
        assert np.array_equal(part[on], whole[crop.y0:crop.y1, crop.x0:crop.x1][on])


def _strip(d: dict) -> dict:
    d = dict(d)
    for k in ("timings_ms", "run_id", "band"):
        d.pop(k, None)
    return d


def _flat(d, p=""):
    if isinstance(d, dict):
        return {k2: v for k, v in d.items() for k2, v in _flat(v, f"{p}.{k}").items()}
    if isinstance(d, list):
        return {k2: v for i, v in enumerate(d) for k2, v in _flat(v, f"{p}[{i}]").items()}
    return {p: d}


CASES = [["object=rect_prism", "object.pose.x_mm=12", "object.pose.yaw_deg=23"],
         ["object=tri_prism", "noise=paper", "seed=4"],
         ["object=pentagon", "n=12", "noise=paper", "seed=1"],
         ["object=frustum", "capture.heights_mm=[30,60,90]", "n=12"],
         ["object=half_cylinder", "capture.world.wall=stripes", "scan=binary", "n=24"]]


@pytest.mark.parametrize("case", [CASES[0]] + [pytest.param(c, marks=pytest.mark.slow) for c in CASES[1:]],
                         ids=lambda c: c[0].split("=")[1])
def test_a_run_on_the_band_is_the_whole_image_run(case, tmp_path):
    """recording=off (the band path: the crop rendered and read) against the same run reading the whole
    image (pipeline.band=whole): result.json the same, every number to 1e-9 (they differ by ~1e-13: the
    scan's float32 sampling maps hold absolute pixel positions, which round differently in the crop)."""
    base = case + ["execute=dryrun", "recording=off"]
    run_pipeline(compose_cfg(base), tmp_path / "band", progress=False)
    run_pipeline(compose_cfg(base + ["pipeline.band=whole"]), tmp_path / "whole", progress=False)
    band, whole = (json.loads((tmp_path / k / "result.json").read_text()) for k in ("band", "whole"))
    assert band["status"] == whole["status"] == "ok"
    assert band["band"]["crop_px"] is not None
    assert whole["band"] == {"crop_px": None, "fraction": 1.0, "whole_image": "pipeline.band=whole"}
    x0, y0, x1, y1 = band["band"]["crop_px"]
    assert 0 < band["band"]["fraction"] < 0.25 and x1 - x0 > 0 and y1 - y0 > 0
    a, b = _flat(_strip(band)), _flat(_strip(whole))
    assert a.keys() == b.keys()
    bad = [k for k in a if a[k] != b[k] and not (isinstance(a[k], float) and abs(a[k] - b[k]) <= 1e-9)]
    assert bad == []


def test_what_reads_the_whole_image_keeps_it(tmp_path):
    def reason(ov):
        from softgrasp.stages.base import RunContext
        from softgrasp.stages.build import build_pipeline
        from softgrasp.stages.capture import Capture

        cfg = compose_cfg(ov)
        ctx = RunContext(camera=build_camera(cfg), z_mm=69.0, seed=0, capture=cfg.capture, progress=False)
        st = build_pipeline(cfg, ctx)
        cap = next(s for s in st if isinstance(s, Capture))
        return whole_image_reason(cfg, st[st.index(cap) + 1], cap)

    assert reason(["recording=off"]) is None
    assert reason(["recording.enabled=false"]) is None  # no recording at all: nothing logs the images
    assert "recording.images" in reason([])
    assert "recording.images" in reason(["recording=off", "recording.enabled=true", "recording.images=true"])
    assert reason(["recording=off", "recording.enabled=true", "recording.images=false"]) is None
    assert "pipeline.band=whole" in reason(["recording=off", "pipeline.band=whole"])
    assert "BackgroundSegment" in reason(["recording=off", "segment=background"])
    assert "ColorSegment" in reason(["recording=off", "segment=color", "segment.color_bgr=[40,40,200]"])
    assert "capture.policy=nbv" in reason(["recording=off", "capture.policy=nbv"])
    # a recorded run reads the whole image: no band key in result.json
    r = run_pipeline(compose_cfg(["execute=dryrun", "n=8", "recording.plots=false"]), tmp_path / "r", progress=False)
    assert "band" not in r
    # a sweep-mode run that cannot use the band says why
    r = run_pipeline(compose_cfg(["execute=dryrun", "n=8", "recording=off", "pipeline.band=whole"]), tmp_path / "w",
                     progress=False)
    assert r["band"] == {"crop_px": None, "fraction": 1.0, "whole_image": "pipeline.band=whole"}


def test_bad_band_keys_are_refused_naming_them():
    from softgrasp.config import validate

    with pytest.raises(ConfigError, match="pipeline.band"):
        validate(compose_cfg(["pipeline.band=crop"]))
    with pytest.raises(ConfigError, match="capture.band_rays"):
        validate(compose_cfg(["capture.band_rays=most"]))


def test_a_rig_that_cannot_render_a_box_has_its_frames_cut():
    """capture_one with a crop: a rig that renders boxes is asked for the crop; another one's whole frame
    (and background) is cut to it.  capture=mujoco renders with MuJoCo: it is the second kind."""
    from softgrasp.hardware.base import Frame, Pose
    from softgrasp.hardware.mujoco.rig import MujocoRig
    from softgrasp.hardware.sim.rig import SimRig
    from softgrasp.stages.capture import capture_one

    cfg = compose_cfg([])
    cam = build_camera(cfg)
    crop = band_crop(cam, cfg.scan, cfg.segment)
    rng = np.random.default_rng(2)
    img, bg = (rng.integers(0, 256, (cam.height, cam.width, 3), dtype=np.uint8) for _ in range(2))
    sl = (slice(crop.y0, crop.y1), slice(crop.x0, crop.x1))

    class WholeRig:
        camera_model = cam

        def capture(self, i, pose):
            return Frame(i, img.copy(), pose, bg.copy())

    class BoxRig(WholeRig):
        renders_box = True

        def capture(self, i, pose, box=None):
            assert box == crop.box
            return Frame(i, img[sl].copy(), pose)

    for rig in (WholeRig(), BoxRig()):
        c = capture_one(rig, 0, Pose(200.0, 0.0, 69.0, 0.0), 0, crop)
        assert c.status == "captured" and np.array_equal(c.frame.image, img[sl])
    assert np.array_equal(capture_one(WholeRig(), 0, Pose(200.0, 0.0, 69.0, 0.0), 0, crop).frame.background, bg[sl])
    assert not MujocoRig.__new__(MujocoRig).renders_box and SimRig.__new__(SimRig).renders_box


def test_a_subclass_that_reads_the_view_its_own_way_gets_the_whole_image():
    from softgrasp.stages.segment.redness import RednessSegment

    class Tuned(RednessSegment):  # parameters only: the parent's reading, the crop
        pass

    class Global(RednessSegment):  # its own reading: the whole image unless it says otherwise
        def __call__(self, view):
            return super().__call__(view)

    class Declared(Global):
        band_ok = True

        def __call__(self, view):
            return super().__call__(view)

    assert (Tuned.band_ok, Global.band_ok, Declared.band_ok) == (True, False, True)


def test_a_failed_sweep_mode_run_still_says_what_it_read(tmp_path):
    from softgrasp.errors import SoftgraspError

    with pytest.raises(SoftgraspError):
        run_pipeline(compose_cfg(["execute=dryrun", "n=8", "recording=off", "segment.red_threshold=300"]),
                     tmp_path / "f", progress=False)
    r = json.loads((tmp_path / "f" / "result.json").read_text())
    assert r["status"] == "failed" and r["band"]["crop_px"] is not None


# ------------------------------------------------------------------ rendering ahead (capture.render_threads)
@pytest.mark.parametrize("recording", ["recording.plots=false", "recording=off"])
def test_views_rendered_ahead_on_threads_give_the_run_of_one_thread(tmp_path, recording):
    """A run with the views rendered ahead on 3 threads against the same run on one: result.json identical
    (every number, bit for bit: each render is a function of its pose alone), recorded (whole images) and
    in the sweep mode (the band's crop, the room cache shared by the threads), at noise=paper, whose pose
    noise gives every view its own true pose."""
    base = ["object=tri_prism", "n=8", "noise=paper", "seed=2", "execute=dryrun", recording]
    for k in ("1", "3"):
        run_pipeline(compose_cfg(base + [f"capture.render_threads={k}"]), tmp_path / k, progress=False)
    one, three = (_strip(json.loads((tmp_path / k / "result.json").read_text())) for k in ("1", "3"))
    assert one["status"] == three["status"] == "ok" and one == three


def test_a_view_off_the_plan_is_rendered_then_and_at_most_threads_plus_one_are_in_flight():
    """The rig renders the plan ahead; a capture whose true pose is not one rendered ahead (an arm that
    reports another pose, a view off the plan) is rendered when it is taken: the same image either way."""
    from softgrasp.hardware.base import Pose
    from softgrasp.hardware.sim.rig import SimRig

    cfg = compose_cfg(["object=rect_prism", "capture.render_threads=2"])
    obj = build_object(cfg.object)
    cam = build_camera(cfg)
    plain = SimRig(compose_cfg(["object=rect_prism", "capture.render_threads=1"]).capture, cam, obj, cfg.noise, 0)
    with SimRig(cfg.capture, cam, obj, cfg.noise, 0) as rig, plain:
        poses = rig.planned_poses(6)
        rig.prefetch(list(enumerate(poses)))
        assert len(rig._ahead["futures"]) == 3  # threads + 1
        off = Pose(poses[4].x_mm + 1.0, poses[4].y_mm, poses[4].z_mm, poses[4].yaw_deg)
        for view, pose in [(0, poses[0]), (1, poses[1]), (4, off), (3, poses[3]), (2, poses[2])]:
            got = rig.capture(view, pose).image
            assert np.array_equal(got, plain.capture(view, pose).image), view
            assert len(rig._ahead["futures"]) <= 3
        assert all(i > 3 for i, _ in rig._ahead["futures"].values())  # view 2, passed over, was let go
    assert rig._ahead is None  # disconnect drops what was rendered ahead


def test_the_band_crop_and_other_renderers_are_not_rendered_ahead_by_default():
    from softgrasp.hardware.sim.rig import SimRig

    cfg = compose_cfg(["object=rect_prism"])
    rig = SimRig(cfg.capture, build_camera(cfg), build_object(cfg.object), cfg.noise, 0)
    with rig:
        rig.prefetch(list(enumerate(rig.planned_poses(4))), box=(0, 0, 8, 8))
        assert getattr(rig, "_ahead", None) is None  # the crop: one thread (sweeps spread runs over the cores)
    with pytest.raises(ConfigError, match="capture.render_threads"):
        validate(compose_cfg(["capture.render_threads=-1"]))
