"""segment=background and segment=color: known answers computed here, independently of the stages.

Synthetic views: a straight edge area-integrated across pixels (each pixel's coverage is the
exact area of the half-plane inside it, computed by 64x64 sub-sampling) over a striped,
textured background, so the true coverage of every pixel is known.
"""

from __future__ import annotations

import numpy as np
import pytest

from softgrasp.errors import ConfigError, StageError
from softgrasp.pipeline import run_pipeline
from softgrasp.stages.base import View
from softgrasp.stages.segment import BackgroundSegment, ColorSegment

from ..conftest import compose_cfg

H, W = 60, 80
OBJ = np.array([200.0, 60.0, 30.0])  # a blue object (BGR)


def _background(seed: int = 0) -> np.ndarray:
    """Vertical stripes of three colours plus a fixed texture: nothing uniform."""
    rng = np.random.default_rng(seed)
    cols = np.array([[150, 160, 120], [120, 150, 110], [170, 170, 160]], float)
    bg = cols[(np.arange(W) // 7) % 3][None, :, :].repeat(H, axis=0)
    return bg + rng.uniform(-8, 8, (H, W, 3))


def _coverage(x0: float, slope: float) -> np.ndarray:
    """Exact-enough area of {x < x0 + slope·(y - H/2)} in each pixel (64x64 sub-samples)."""
    s = (np.arange(64) + 0.5) / 64
    ys = np.arange(H)[:, None, None, None] + s[None, None, :, None]
    xs = np.arange(W)[None, :, None, None] + s[None, None, None, :]
    return (xs < x0 + slope * (ys - H / 2)).mean(axis=(2, 3))


def _scene(cov: np.ndarray, bg: np.ndarray, obj=OBJ) -> np.ndarray:
    return (1 - cov)[..., None] * bg + cov[..., None] * obj


def _u8(x):
    return np.clip(np.rint(x), 0, 255).astype(np.uint8)


def _view(img, bg) -> View:
    return View(index=0, image=img, pose=None, camera=None, background=bg)


def test_score_is_linear_in_coverage_on_a_striped_background():
    bg = _background()
    cov = _coverage(31.3, 0.21)
    img = _scene(cov, bg)
    seg = BackgroundSegment()(_view(_u8(img), _u8(bg)))
    # the answer: |I - B| = c·|O - B| per pixel, from the float scene (8-bit rounding: ±0.87 levels)
    want = cov * np.linalg.norm(OBJ - _u8(bg).astype(float), axis=2)
    mixed = (cov > 0.02) & (cov < 0.98)
    assert mixed.sum() > 50
    np.testing.assert_allclose(seg.score[mixed], want[mixed], atol=1.5)
    # the ratio score/|O - B| is the coverage: within 0.01 on every mixed pixel
    ratio = seg.score / np.linalg.norm(OBJ - _u8(bg).astype(float), axis=2)
    assert np.abs(ratio - cov)[mixed].max() < 0.012
    # the mask is the object side of the edge (morphology may shift a mixed pixel)
    assert (seg.mask[cov > 0.9] == 1).mean() > 0.99 and (seg.mask[cov < 0.1] == 0).mean() > 0.99


def test_exposure_drift_is_removed():
    bg = _background(1)
    cov = _coverage(25.0, -0.3)
    gain, off = np.array([1.03, 0.98, 1.02]), np.array([-3.0, 4.0, 2.0])  # a few levels of drift
    img = _scene(cov, bg * gain + off)
    seg = BackgroundSegment()(_view(_u8(img), _u8(bg)))
    far = cov == 0
    # without the match the background pixels would score |B(g-1) + o| ≈ 5-7 levels
    assert np.median(np.linalg.norm(bg * (gain - 1) + off, axis=2)[far]) > 4.0
    assert np.percentile(seg.score[far], 99) < 2.0
    assert seg.mask[far].sum() == 0
    ref = np.linalg.norm(OBJ - (bg * gain + off), axis=2)
    mixed = (cov > 0.02) & (cov < 0.98)
    assert np.abs(seg.score / ref - cov)[mixed].max() < 0.02


def test_a_cast_shadow_is_not_object():
    bg = _background(2)
    cov = _coverage(20.0, 0.0)
    shade = np.ones((H, W))
    shade[15:45, 30:55] = 0.55  # the object's shadow on the wall: the light scaled by 0.55
    img = _scene(cov, bg * shade[..., None])
    seg = BackgroundSegment(shadow=True)(_view(_u8(img), _u8(bg)))
    assert seg.mask[15:45, 30:55].sum() == 0
    assert seg.mask[cov > 0.9].all()
    # switched off, the shadow is object
    off = BackgroundSegment(shadow=False)(_view(_u8(img), _u8(bg)))
    assert off.mask[15:45, 30:55].all()


def test_no_background_is_refused_naming_the_view():
    img = _u8(_background())
    with pytest.raises(StageError, match=r"view 3.*record a background pass.*segment=color"):
        BackgroundSegment()(View(index=3, image=img, pose=None, camera=None, background=None))


def _changed(bg_u8: np.ndarray, cols: slice, levels: int = 60) -> np.ndarray:
    """The view: ``bg_u8`` with the pixels of columns ``cols`` changed by ±(levels, -levels, levels), the
    sign alternating in 4x4 blocks: a change of colour (no shadow), and no exposure change (the
    median difference stays 0).  Blocks, not single pixels: a pattern alternating pixel by pixel
    averages to nothing over the segmentation's 3x3 box (which is how it tells JPEG ringing from
    object), and no scene changes that way."""
    img = bg_u8.astype(int)
    sign = np.where((np.add.outer(np.arange(H) // 4, np.arange(W) // 4) % 2) == 0, 1, -1)
    img[:, cols] += levels * sign[:, cols, None] * np.array([1, -1, 1])
    return img.astype(np.uint8)


def test_a_background_that_differs_over_most_of_the_image_is_refused_in_one_line():
    bg = _u8(_background(4))
    img = _changed(bg, slice(0, 48))  # 48 of 80 columns: 60 % of the image differs, by 60·√3 = 104 levels
    with pytest.raises(StageError) as e:
        BackgroundSegment()(View(index=5, image=img, pose=None, camera=None, background=bg))
    assert str(e.value) == ("segment, view 5: the background differs from the view over 60 % of the lit image (by "
                            "104 levels in the median there; the sensor noise σ is 1.0 levels): is it from another "
                            "pose? re-record the background pass at this pose (segment.max_changed_fraction=0.5)")
    # 40 % is an object (a large one): segmented, not refused, unless the limit is lower
    img = _changed(bg, slice(0, 32))
    seg = BackgroundSegment()(_view(img, bg))
    assert seg.mask[:, :31].all() and not seg.mask[:, 33:].any()
    with pytest.raises(StageError, match=r"over 40 % of the lit image .*max_changed_fraction=0.3\)$"):
        BackgroundSegment(max_changed_fraction=0.3)(_view(img, bg))


@pytest.mark.parametrize("value", [0.0, -0.1, 1.5])
def test_max_changed_fraction_is_a_fraction(value):
    with pytest.raises(ConfigError, match=r"'max_changed_fraction': is a fraction of the image, in \(0, 1\]"):
        BackgroundSegment(max_changed_fraction=value)


def test_the_black_outside_the_mirror_does_not_count():
    bg = _u8(_background(5))
    bg[:, 60:] = 0  # 20 columns black in the view and the background alike (no light there)
    img = _changed(bg, slice(0, 36))  # 45 % of the image, 60 % of its lit part
    img[:, 60:] = 0
    with pytest.raises(StageError, match=r"over 60 % of the lit image"):
        BackgroundSegment()(_view(img, bg))


def test_the_empty_scene_is_nothing_and_says_so():
    bg = _background(6)
    rng = np.random.default_rng(7)
    view, again = (_u8(bg + rng.normal(0, 2.0, bg.shape)) for _ in range(2))  # two noisy takes of one scene
    seg = BackgroundSegment()(_view(view, again))
    assert seg.mask.sum() == 0
    assert seg.no_object == "nothing differs from the background"
    assert seg.no_object_hint.startswith("is the object in front of the cameras")


def test_color_score_is_linear_in_coverage():
    bg = np.full((H, W, 3), (140.0, 155.0, 130.0))
    cov = _coverage(40.5, 0.17)
    img = _u8(_scene(cov, bg))
    seg = ColorSegment(color_bgr=[200, 60, 30])(_view(img, None))
    want = cov * np.linalg.norm(OBJ - bg[0, 0])
    mixed = (cov > 0.02) & (cov < 0.98)
    np.testing.assert_allclose(seg.score[mixed], want[mixed], atol=1.5)
    assert (seg.mask[cov > 0.9] == 1).all() and seg.mask[cov < 0.1].sum() == 0
    learned = ColorSegment()(_view(img, None))  # color_bgr null: learned from the blob
    np.testing.assert_allclose(learned.score[mixed], want[mixed], atol=1.5)


# --------------------------------------------------------------------- whole runs
BASE = ["object=tri_prism", "n=12", "execute=dryrun", "recording.enabled=false"]


def _run(tmp_path, name, extra):
    res = run_pipeline(compose_cfg(BASE + extra), tmp_path / name, progress=False)
    assert res["status"] == "ok", res["error"]
    assert all(v["status"] == "used" for v in res["views"])
    return res


@pytest.mark.slow
def test_blue_prism_before_its_wall_by_background_difference(tmp_path):
    # measured: 0.99723 (noise none), 0.99323 (noise=paper); redness on the red prism: 0.99669 / 0.99485.
    # 0.99 is the bar test_e2e sets for the sub-pixel scan (within 0.01 of the method's limit)
    for noise, bar in (("none", 0.995), ("paper", 0.99)):
        res = _run(tmp_path, noise, ["object.color_bgr=[200,60,30]", "capture.backgrounds=true",
                                     "segment=background", f"noise={noise}"])
        assert res["metrics"]["iou_vs_exact"] >= bar, (noise, res["metrics"]["iou_vs_exact"])


@pytest.mark.slow
def test_color_on_the_red_prism_matches_redness(tmp_path):
    red = _run(tmp_path, "redness", ["noise=paper"])
    for extra in ([], ["segment.color_bgr=[40,40,200]"]):
        col = _run(tmp_path, "color" + str(len(extra)), ["noise=paper", "segment=color"] + extra)
        # measured: the same hull to 1e-9 (the scan places the edges by colour unmixing; both masks
        # give it the same arcs); allowed: 0.002 of IoU and 0.2 mm of the vertices
        assert abs(col["metrics"]["iou_vs_exact"] - red["metrics"]["iou_vs_exact"]) <= 2e-3
        a, b = np.array(col["hull"]["vertices_mm"]), np.array(red["hull"]["vertices_mm"])
        assert a.shape == b.shape and np.abs(a - b).max() <= 0.2


def test_sigma_is_the_lit_images_noise_not_pooled_with_the_black_outside_the_mirror():
    """Half the image is the black outside an omnidirectional camera's mirror, where the sensor's
    noise is clipped at 0: pooled with it, σ came out below the lit half's (and k·σ let JPEG
    ringing through as object).  σ is measured on the lit pixels only."""
    from softgrasp.stages.segment.background import match_background
    rng = np.random.default_rng(1)
    clean = np.zeros((240, 320, 3), float)
    clean[:, 160:] = (150, 140, 120)
    bg, img = (np.clip(np.rint(clean + rng.normal(0, s, clean.shape)), 0, 255).astype(np.uint8) for s in (3.0, 3.0))
    _, _, sigma, _, pooled = match_background(img, bg)
    # the residual I - B' of two independent draws has σ·√2 per channel
    assert sigma == pytest.approx(3.0 * np.sqrt(2), rel=0.1)
    assert pooled < 0.8 * sigma  # what it was: the pose check keeps that one (see match_background)
