import numpy as np
import pytest

from softgrasp.camera.model import CameraModel
from softgrasp.stages.scan import BinaryScan, CoverageScan, CrossingScan
from softgrasp.stages.segment import RednessSegment as SegmentConfig
from softgrasp.errors import StageError
from softgrasp.hardware.sim.render import SUBSAMPLE_OFFSETS
from softgrasp.stages.scan.circle import _curve_points, _fit_edge_line, _median, _unmix, find_arcs, scan_view
from softgrasp.stages.segment.redness import segment

CAM = CameraModel()
OBJ, BG = np.array([30.0, 30.0, 190.0]), np.array([150.0, 155.0, 140.0])


def sector_image(arcs_deg, colour=OBJ, r_in=40.0, r_out=110.0):
    """Red annular sectors (scan angles, clockwise from image-up), area-integrated with 16 rays/pixel."""
    h, w = CAM.height, CAM.width
    jj, ii = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
    cover = np.zeros((h, w))
    for dx, dy in SUBSAMPLE_OFFSETS:
        u, v = jj + dx - CAM.cx, ii + dy - CAM.cy
        th = np.rad2deg(np.arctan2(u, -v)) % 360
        r = np.hypot(u, v)
        inside = np.zeros_like(r, bool)
        for a, b in arcs_deg:
            inside |= ((th - a) % 360 <= (b - a) % 360) & (r > r_in) & (r < r_out)
        cover += inside
    cover /= len(SUBSAMPLE_OFFSETS)
    img = cover[..., None] * colour + (1 - cover[..., None]) * BG
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def run_scan(img, **kw):
    seg = segment(img, SegmentConfig())
    method = {"coverage": CoverageScan, "crossing": CrossingScan, "binary": BinaryScan}[kw.pop("method", "coverage")]
    return scan_view(seg.mask, seg.score, CAM, method(**kw), view=7, image_bgr=img)


@pytest.mark.slow
@pytest.mark.parametrize("a,b", [(30.0, 47.3), (200.25, 215.0), (351.7, 8.4), (359.95, 12.0)])
def test_sector_edges_to_hundredths_of_a_degree(a, b):
    s = run_scan(sector_image([(a, b)]))
    assert np.rad2deg(s.theta_s) == pytest.approx(a % 360, abs=0.03)
    assert np.rad2deg(s.theta_e) == pytest.approx(b, abs=0.03)
    assert s.method == "coverage" and len(s.arcs_deg) == 1


def test_wrap_at_zero_keeps_the_arc_whole():
    s = run_scan(sector_image([(350.0, 10.0)]))
    assert s.width_deg == pytest.approx(20.0, abs=0.05)


def test_binary_method_is_the_papers_whole_pixel_scan():
    s = run_scan(sector_image([(30.0, 47.3)]), method="binary")
    err = abs(np.rad2deg(s.theta_s) - 30.0)
    assert 0.0 < err < 1.5  # within a pixel or two (0.82°/px), and not sub-pixel


def test_largest_arc_is_the_object_and_all_arcs_are_reported():
    s = run_scan(sector_image([(100.0, 120.0), (300.0, 305.0)]))
    assert len(s.arcs_deg) == 2
    assert np.rad2deg(s.theta_s) == pytest.approx(100.0, abs=0.05)


def test_pepper_gap_inside_the_object_is_merged():
    img = sector_image([(100.0, 109.6), (110.2, 120.0)])  # a 0.6° gap < merge_gap_deg
    s = run_scan(img)
    assert s.width_deg == pytest.approx(20.0, abs=0.1)


def test_empty_mask_is_a_clear_error():
    with pytest.raises(StageError, match=r"scan_circle, view 7: no object on the scan circle"):
        run_scan(sector_image([]))


def test_an_empty_mask_says_what_the_segmentation_found_instead():
    from softgrasp.stages.base import View
    from softgrasp.stages.segment import BackgroundSegment, Segmentation

    img = sector_image([])
    bg = BackgroundSegment().segment(img, img.copy())  # the view is its own background: nothing differs
    v = View(index=2, image=img, pose=None, camera=CAM, segmentation=bg)
    with pytest.raises(StageError) as e:
        CoverageScan()(v)
    assert str(e.value) == ("scan_circle, view 2: no object on the scan circle (nothing differs from the background "
                            "at the grasp plane's height in this view)")
    v.segmentation = segment(img, SegmentConfig())  # redness: as before
    with pytest.raises(StageError, match=r"\(nothing red at the grasp plane's height in this view\)$"):
        CoverageScan()(v)
    v.segmentation = Segmentation(mask=bg.mask, score=bg.score)  # a lab's segmentation that says nothing
    with pytest.raises(StageError, match=r"\(nothing in the segmentation's mask at the grasp plane's height"):
        CoverageScan()(v)


def test_object_covering_the_whole_circle_is_a_clear_error():
    img = sector_image([(0.0, 359.999)])
    with pytest.raises(StageError, match="covers the whole scan circle"):
        run_scan(img)


def test_find_arcs_wraps():
    assert find_arcs(np.array([1, 0, 0, 1, 1], bool)) == [(3, 0)]
    assert find_arcs(np.array([0, 1, 1, 0, 1], bool)) == [(1, 2), (4, 4)]
    assert find_arcs(np.ones(3, bool)) == [(0, 2)]


def test_batched_median_is_numpys_median():
    rng = np.random.default_rng(0)
    for k in (1, 2, 5, 14, 15):
        a = rng.normal(100, 40, (6, k, 4))
        np.testing.assert_array_equal(_median(a), np.median(a, axis=1))
        a32 = a.astype(np.float32)  # the score's dtype: the same float32 values
        np.testing.assert_array_equal(_median(a32), np.median(a32, axis=1))
        valid = rng.random((6, k)) < 0.6
        valid[:, 0] = True
        got = _median(a, valid)
        for r in range(6):
            np.testing.assert_array_equal(got[r], np.median(a[r][valid[r]], axis=0))
    assert np.isinf(_median(np.ones((1, 3, 3)), np.zeros((1, 3), bool))).all()


def _unmix_reference(colors, obj_col, bg_col):
    """The per-sample least squares the closed form replaces."""
    o = obj_col / max(float(np.linalg.norm(obj_col)), 1e-9)
    M = np.stack([o, -bg_col], axis=1)
    rhs = (colors - bg_col).T
    sol, *_ = np.linalg.lstsq(M, rhs, rcond=None)
    return np.clip(sol[1], 0.0, 1.0), np.linalg.norm(M @ sol - rhs, axis=0)


def test_closed_form_unmixing_is_the_least_squares_solution():
    rng = np.random.default_rng(1)
    obj, bg = rng.uniform(0, 255, (50, 3)), rng.uniform(0, 255, (50, 3))
    colors = rng.uniform(0, 255, (50, 31, 3))
    c, resid = _unmix(colors, obj, bg)
    for i in range(50):
        c_ref, r_ref = _unmix_reference(colors[i], obj[i], bg[i])
        np.testing.assert_allclose(c[i], c_ref, rtol=0, atol=1e-9)
        np.testing.assert_allclose(resid[i], r_ref, rtol=1e-9, atol=1e-9)
    # known answers: P = c·s·O + (1 - c)·B is recovered whatever the shading s, with no residual
    cov, shade = rng.uniform(0, 1, (50, 31)), rng.uniform(0.3, 1.2, (50, 31))
    mix = (cov * shade)[..., None] * obj[:, None] + (1 - cov)[..., None] * bg[:, None]
    c, resid = _unmix(mix, obj, bg)
    np.testing.assert_allclose(c, cov, atol=1e-9)
    assert resid.max() < 1e-9


def test_parallel_colours_fall_back_to_the_minimum_norm_solution():
    bg = np.array([100.0, 100.0, 100.0])
    colors = np.random.default_rng(2).uniform(0, 255, (7, 3))
    for obj in (0.5 * bg, np.zeros(3)):  # no colour to unmix by, or a black object
        c, resid = _unmix(colors, obj, bg)
        c_ref, r_ref = _unmix_reference(colors, obj, bg)
        np.testing.assert_allclose(c, c_ref, atol=1e-12)
        np.testing.assert_allclose(resid, r_ref, atol=1e-9)


def test_edge_line_fit_is_least_squares_and_drops_one_outlier():
    y = [200.0, 201.0, 202.0, 203.0, 204.0, 205.0]
    x = [10.0 + 0.3 * v + 0.01 * (-1) ** i for i, v in enumerate(y)]
    a, b = _fit_edge_line(list(x), list(y))
    b_ref, a_ref = np.polyfit(y, x, 1)
    assert (a, b) == pytest.approx((a_ref, b_ref), abs=1e-9)
    x_bad = list(x)
    x_bad[2] += 3.0  # a salt pixel's row
    b5, a5 = np.polyfit(np.delete(y, 2), np.delete(x, 2), 1)  # the fit without that row
    assert _fit_edge_line(x_bad, list(y)) == pytest.approx((a5, b5), abs=1e-9)
    x_corner = [10.0, 10.0, 10.0, 11.0, 12.0, 13.0]  # two straight pieces: a corner
    assert _fit_edge_line(x_corner, list(y)) is None


def _arcs_reference(inside):
    """Runs of True walked from the first False sample, one sample at a time."""
    n = len(inside)
    start = int(np.flatnonzero(~inside)[0])
    arcs, first = [], None
    for k in range(start, start + n + 1):
        v = bool(inside[k % n]) if k < start + n else False
        if v and first is None:
            first = k
        elif not v and first is not None:
            arcs.append((first % n, (k - 1) % n))
            first = None
    return arcs


def test_find_arcs_matches_a_sample_by_sample_walk():
    rng = np.random.default_rng(3)
    for _ in range(300):
        inside = rng.random(int(rng.integers(2, 60))) < rng.uniform(0.1, 0.9)
        if inside.all() or not inside.any():
            continue
        assert find_arcs(inside) == _arcs_reference(inside)


def test_curve_points_are_the_models_scan_curve():
    th = np.random.default_rng(4).uniform(0, 2 * np.pi, (5, 3))
    for cam in (CAM, CameraModel(tilt_rpy_deg=(1.0, -2.0, 3.0), dist=(0.01, -0.002, 0.001, 0.0005), skew=0.3)):
        np.testing.assert_allclose(_curve_points(cam, th), cam.scan_curve(th), rtol=0, atol=1e-12)


def test_a_faint_fringe_beside_an_edge_does_not_demote_the_view_to_the_whole_pixel_scan():
    """A band a few pixels wide, 8 levels off the wall, beside the object's entering edge (what
    JPEG ringing leaves there) passes segment=background's threshold, so the mask's edge lies at
    the band's far side, where the coverage scan reads no object colour.  The end starts again
    where the score reaches half the arc's, inside the band, and is placed at the object's edge:
    not at the band's (4° out), and the view keeps its sub-pixel ends."""
    from softgrasp.stages.segment.background import BackgroundSegment
    wall = sector_image([])
    obj = sector_image([(30.0, 47.3)])
    img = obj.astype(int)
    for k, a in enumerate((26.0, 28.0)):  # 26-30°, ~5 px on the scan curve: ±8 levels, as ringing
        img += sector_image([(a, a + 2.0)], colour=BG + (8.0 if k % 2 else -8.0)).astype(int) - wall
    img = np.clip(img, 0, 255).astype(np.uint8)
    seg = BackgroundSegment().segment(img, wall)
    s = scan_view(seg.mask, seg.score, CAM, CoverageScan(), view=7, image_bgr=img, background_bgr=seg.background)
    assert s.arcs_deg[0][0] == pytest.approx(26.0, abs=1.0)  # the mask takes the band in
    assert s.method == "coverage"
    assert np.rad2deg(s.theta_s) == pytest.approx(30.0, abs=0.15)
    assert np.rad2deg(s.theta_e) == pytest.approx(47.3, abs=0.03)
