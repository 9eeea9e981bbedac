"""Issue 14.5: a silhouette only 2-3 px wide on the scan curve is kept, or the view says why it is not.

The opening (segment.open_px, the paper's salt removal) erased every arc under ~3 px: a 60 x 6 mm
sliver seen end-on and an 8 mm cube at 200 mm lost views as "nothing red".  Now a crossing of the
curve that the opening erased is put back when its blob is no speck (clean_mask on the scan band),
and an arc the scan will not measure (under scan.min_arc_deg) is named as such.

References independent of the images: a synthetic red sector's own angles, and the exact-cone hull
of the true polygon from the run's poses (result.json metrics.iou_vs_exact), and the true polygon.
"""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from softgrasp.errors import StageError
from softgrasp.pipeline import run_pipeline
from softgrasp.stages.scan import CoverageScan
from softgrasp.stages.scan.circle import scan_view
from softgrasp.stages.segment import RednessSegment
from softgrasp.stages.segment.redness import clean_mask, scan_band, segment

from .conftest import compose_cfg
from .stages.test_scan_circle import CAM, sector_image


def _seg(img, band=True):
    return segment(img, RednessSegment(), scan_band(CAM, img.shape) if band else None)


@pytest.mark.parametrize("a, w", [(30.0, 1.6), (101.3, 1.3), (0.0, 1.6), (180.2, 1.3), (250.7, 1.3)])
def test_a_thin_sector_keeps_its_arc_and_its_angles(a, w):
    # a red sector 1.3-1.6° wide: 1.6-2 px where the scan circle (r = fx/ξ = 70 px) crosses it, which
    # the opening erased.  Measured: the ends within 0.17° of the sector's (0.2 px; no pixel of so thin
    # an arc shows the object's full colour, so the coverage levels are read a little low)
    img = sector_image([(a, a + w)])
    with pytest.raises(StageError, match="no object on the scan circle"):  # the paper's cleaning erases it
        seg = _seg(img, band=False)
        scan_view(seg.mask, seg.score, CAM, CoverageScan(), view=0, image_bgr=img)
    seg = _seg(img)
    res = scan_view(seg.mask, seg.score, CAM, CoverageScan(), view=0, image_bgr=img)
    assert len(res.arcs_deg) == 1
    err = [(np.rad2deg(t) - ref + 180) % 360 - 180 for t, ref in ((res.theta_s, a), (res.theta_e, a + w))]
    assert max(map(abs, err)) < 0.2, err  # a quarter of a pixel (1 px = 0.82°)


def test_the_mask_is_the_papers_wherever_no_crossing_was_erased():
    # a wide sector with ragged, noisy edges and red specks, some on the scan curve: the opening
    # trims the edges and removes the specks, and the band changes none of that
    rng = np.random.default_rng(5)
    img = sector_image([(40.0, 75.0), (200.0, 201.0)], r_in=20, r_out=160).astype(float)
    img += rng.normal(0, 12, img.shape)
    band = scan_band(CAM, img.shape)
    ys, xs = np.nonzero(band)
    for k in rng.choice(len(ys), 40, replace=False):  # 2x2 red specks on the curve (4 px < min_area_px)
        img[ys[k]:ys[k] + 2, xs[k]:xs[k] + 2] = (30, 30, 200)
    img = np.clip(np.rint(img), 0, 255).astype(np.uint8)
    plain, kept = _seg(img, band=False), _seg(img)
    # the 1° sector (1.2 px) is the one crossing the opening erases whole: put back; elsewhere equal
    diff = kept.mask != plain.mask
    th = np.rad2deg(np.arctan2(np.nonzero(diff)[1] - CAM.cx, -(np.nonzero(diff)[0] - CAM.cy))) % 360
    assert diff.any() and np.all((th > 199.0) & (th < 202.0)), th


def test_salt_on_the_curve_stays_removed():
    img = sector_image([(90.0, 140.0)])
    band = scan_band(CAM, img.shape)
    ys, xs = np.nonzero(band)
    far = np.flatnonzero(np.hypot(xs - (CAM.cx + 70), ys - CAM.cy) > 40)[::97][:6]
    for k in far:  # lone red pixels and a 1x5 dash on the curve, away from the sector
        img[ys[k], xs[k]] = (0, 0, 255)
    img[ys[far[0]] + 3, xs[far[0]]:xs[far[0]] + 5] = (0, 0, 255)
    np.testing.assert_array_equal(_seg(img).mask, _seg(img, band=False).mask)


def test_clean_mask_without_the_band_is_the_papers():
    m = np.zeros((40, 40), np.uint8)
    m[5:35, 10:12] = 1  # a 2-px line: the opening removes it
    band = np.zeros_like(m)
    band[20, :] = 1
    assert clean_mask(m.copy(), 1, 1, 30).sum() == 0
    kept = clean_mask(m.copy(), 1, 1, 30, band=band)
    np.testing.assert_array_equal(kept, m)  # put back whole: 60 px >= min_area_px
    assert clean_mask(m.copy(), 1, 1, 61, band=band).sum() == 0  # a blob under min_area_px is not


def test_an_arc_under_min_arc_deg_is_named():
    img = sector_image([(60.0, 61.6)])
    seg = _seg(img)
    # the scan's reference: the samples whose nearest pixel is in the mask
    n = 4096
    pts = np.rint(CAM.scan_curve(np.arange(n) * 2 * np.pi / n)).astype(int)
    width = seg.mask[pts[:, 1], pts[:, 0]].sum() * 360.0 / n
    with pytest.raises(StageError) as e:
        scan_view(seg.mask, seg.score, CAM, CoverageScan(min_arc_deg=3.0), view=4, image_bgr=img)
    msg = str(e.value)
    assert f"the object spans {width:.3g}° on the scan circle in this view, below scan.min_arc_deg=3" in msg, msg
    assert "nothing red" not in msg


def _run(tmp_path, vertices, extra=()):
    cfg = compose_cfg(["object=polygon", f"object.vertices_mm={vertices}", "n=36", "execute=dryrun",
                       "recording.enabled=false", "recording.plots=false", *extra])
    try:
        run_pipeline(cfg, tmp_path, progress=False)
    except StageError:
        pass
    return json.loads((tmp_path / "result.json").read_text())


SLIVER = "[[-30,-3],[30,-3],[30,3],[-30,3]]"
CUBE8 = "[[-4,-4],[4,-4],[4,4],[-4,4]]"


@pytest.mark.slow
@pytest.mark.parametrize("vertices, iou_exact, iou_truth", [
    # measured: sliver 0.9895 / 0.920 (before: 34 views, 0.586 vs the truth: the two end-on views,
    # the only ones bounding its 6 mm, were lost); cube 0.963 / 0.944 (before: 29 views, 0.854)
    (SLIVER, 0.985, 0.90), (CUBE8, 0.955, 0.93)])
def test_thin_objects_keep_every_view(tmp_path, vertices, iou_exact, iou_truth):
    r = _run(tmp_path, vertices)
    assert r["status"] == "ok", r["error"]
    assert [v["view"] for v in r["views"] if v["status"] != "used"] == [], \
        [(v["view"], v["error"]) for v in r["views"] if v["status"] != "used"]
    assert r["metrics"]["iou_vs_exact"] >= iou_exact
    assert r["metrics"]["iou"] >= iou_truth
    # the end-on / face-on views measure the silhouette: bearings against the exact cones
    worst = max(max(abs(v["bearing_error_s_deg"]), abs(v["bearing_error_e_deg"])) for v in r["views"])
    assert worst < 0.15, worst


@pytest.mark.slow
def test_a_sliver_below_min_arc_deg_says_so(tmp_path):
    r = _run(tmp_path, SLIVER, ["scan.min_arc_deg=2.5", "n=12"])
    dropped = {v["view"]: v["error"] for v in r["views"] if v["status"] != "used"}
    assert sorted(dropped) == [3, 9]  # end-on
    exact = 2 * np.rad2deg(np.arctan(3.0 / (200.0 - 30.0)))  # its 6 mm end at 170 mm from the camera: 2.02°
    for view, err in dropped.items():
        m = re.fullmatch(rf"scan_circle, view {view}: the object spans ([0-9.]+)° on the scan circle in this view, "
                         r"below scan.min_arc_deg=2.5 \(narrower arcs are taken for noise\)", err)
        assert m, err
        assert abs(float(m.group(1)) - exact) < 0.82  # within a pixel of the curve


@pytest.mark.slow
def test_the_sliver_under_paper_noise_keeps_its_end_on_views(tmp_path):
    # measured: 36 views, IoU 0.847 vs the truth (before: 34, 0.572), 0.923 vs the exact-cone hull of
    # all 36 poses.  The end-on views' ends read 0.07-0.1° wide: after the 0.5 px blur no pixel of a
    # 2 px arc shows the object's full colour, so its coverage reads high (the hull stays an outer bound)
    r = _run(tmp_path, SLIVER, ["noise=paper"])
    assert r["status"] == "ok", r["error"]
    assert [v["view"] for v in r["views"] if v["status"] != "used"] == []
    assert r["metrics"]["iou"] >= 0.80 and r["metrics"]["iou_vs_exact"] >= 0.90
