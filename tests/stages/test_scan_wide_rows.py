"""With each pixel's background known, edges are read over WIDE_ROWS rows (softgrasp/stages/scan/circle.py).

The coverage scan reads each pixel's object coverage from hue (shading-independent unmixing), whose
noise grows as 1/sin of the angle between the object's and the background's colours.  A white object
before an off-white wall (4-5° apart) leaves six rows too noisy to fit a straight edge within 0.25 px;
sixteen rows, fitted within three times their own scatter, average that noise down.  The references
are the sectors' true angles (the image is drawn from them by area integration, independently of
the scan).
"""

from __future__ import annotations

import numpy as np
import pytest

import softgrasp.stages.scan.circle as circle
from softgrasp.stages.scan import CoverageScan
from softgrasp.stages.scan.circle import _fit_edge_line, scan_view
from softgrasp.stages.segment.background import BackgroundSegment

from .test_scan_circle import BG, CAM, OBJ, sector_image

WALL = np.array([150.0, 165.0, 175.0])  # capture=mujoco's plain wall (BGR): a warm off-white
WHITE = 0.8 * np.array([235.0, 235.0, 235.0])  # a white face in light shade: 4.6° of hue from the wall
A, B = 30.0, 47.3  # the sector's edges (scan angles, degrees)


def _painted(background, *args, **kw) -> np.ndarray:
    """sector_image(*args, **kw) painted on ``background`` (it paints on the test module's BG)."""
    saved = BG.copy()
    BG[:] = background
    try:
        return sector_image(*args, **kw)
    finally:
        BG[:] = saved


def _noisy_scan(colour, wall, seed: int, monkeypatch, rows: int = 16, known_background: bool = True,
                background_row_window_px: float | None = None):
    """One view of the sector before ``wall`` with σ = 2 levels of noise in the view and in its
    background pass, segmented against the background and scanned with ``rows`` rows across each
    edge (and each pixel's background colour unless not ``known_background``); (θ_s error, θ_e
    error) in degrees, method."""
    monkeypatch.setattr(circle, "WIDE_ROWS", rows)
    clean, empty = _painted(wall, [(A, B)], colour=colour).astype(float), _painted(wall, []).astype(float)
    rng = np.random.default_rng(seed)
    img = np.clip(np.rint(clean + rng.normal(0, 2, clean.shape)), 0, 255).astype(np.uint8)
    bg = np.clip(np.rint(empty + rng.normal(0, 2, clean.shape)), 0, 255).astype(np.uint8)
    seg = BackgroundSegment().segment(img, bg)
    s = scan_view(seg.mask, seg.score, CAM, CoverageScan(background_row_window_contrast=None, background_row_window_px=background_row_window_px), view=7, image_bgr=img,
                  background_bgr=seg.background if known_background else None)
    return np.rad2deg(s.theta_s) - A, np.rad2deg(s.theta_e) - B, s.method


@pytest.mark.slow
def test_a_white_object_before_an_off_white_wall_is_read_over_wide_rows(monkeypatch):
    six = [_noisy_scan(WHITE, WALL, k, monkeypatch, rows=6) for k in range(12)]
    wide = [_noisy_scan(WHITE, WALL, k, monkeypatch) for k in range(12)]
    # sixteen rows: every view places both ends in the rows, and closer to the truth
    assert all(m == "coverage" for *_, m in wide)
    e_six, e_wide = (np.array([e[:2] for e in r]).ravel() for r in (six, wide))
    rms_six, rms_wide = np.sqrt((e_six ** 2).mean()), np.sqrt((e_wide ** 2).mean())
    assert rms_wide < 0.8 * rms_six
    assert rms_wide < 0.11 and abs(e_wide.mean()) < 0.04


@pytest.mark.slow
def test_the_row_window_leaves_out_the_noise_of_the_pixels_beyond_a_white_edge(monkeypatch):
    """scan.background_row_window_px with each pixel's background: the coverage is unclipped (unbiased), but
    every pixel of a row adds its hue noise to the row's sum; the edge straddles only the pixels
    within 1 px of its crossing, so summing those (the rest counted whole) keeps the crossing and
    drops most of the noise."""
    whole = [_noisy_scan(WHITE, WALL, k, monkeypatch) for k in range(12)]
    win = [_noisy_scan(WHITE, WALL, k, monkeypatch, background_row_window_px=1.0) for k in range(12)]
    assert all(m == "coverage" for *_, m in win)
    e_whole, e_win = (np.array([e[:2] for e in r]).ravel() for r in (whole, win))
    rms_whole, rms_win = np.sqrt((e_whole ** 2).mean()), np.sqrt((e_win ** 2).mean())
    # about sqrt(3/13) of the whole row's noise: the window sums the straddling pixel and its two
    # neighbours of a row's 13 (measured 0.093° -> 0.033°)
    assert rms_win < 0.5 * rms_whole
    assert rms_win < 0.05 and abs(e_win.mean()) < 0.02


def test_without_each_pixels_background_six_rows_are_read_as_before(monkeypatch):
    """segment=redness or color: a row's background colour is its median beside the edge, which
    a change of background along the edge would break; the wide rows are never read, whatever
    WIDE_ROWS says."""
    got = [_noisy_scan(OBJ, BG, k, monkeypatch, rows=40, known_background=False) for k in range(3)]
    ref = [_noisy_scan(OBJ, BG, k, monkeypatch, rows=16, known_background=False) for k in range(3)]
    assert got == ref
    assert all(m == "coverage" for *_, m in got)
    assert np.abs(np.array([g[:2] for g in got])).max() < 0.05


def test_wide_line_fit_drops_outlying_rows_within_its_tolerance():
    y = np.arange(100.0, 116.0)
    rng = np.random.default_rng(5)
    x = 40.0 + 0.2 * y + rng.normal(0, 0.2, len(y))  # a wide fit's row noise
    bad = [3, 9, 12]
    x_bad = x.copy()
    x_bad[bad] += [2.5, -3.0, 2.0]  # three salt rows
    keep = np.setdiff1d(np.arange(len(y)), bad)
    b_ref, a_ref = np.polyfit(y[keep], x[keep], 1)
    wide = dict(drops=7, bend_px=0.1, noise_sigmas=3.0)  # what _refine_2d asks of sixteen rows
    assert _fit_edge_line(list(x_bad), list(y), **wide) == pytest.approx((a_ref, b_ref), abs=1e-9)
    # six rows' tolerance: this noise is not a straight edge within 0.25 px
    assert _fit_edge_line(list(x), list(y)) is None
    # a bend of 3 px over the rows is not a straight edge: dropping its ends would let it through
    # a wide tolerance, the bend test does not
    bent = 40.0 + 0.2 * y + 3.0 * ((y - y.mean()) / 8.0) ** 2
    assert _fit_edge_line(list(bent), list(y), tol_px=1.0, drops=4) is not None
    assert _fit_edge_line(list(bent), list(y), **wide) is None


def _coverage(arcs, r_in=40.0, r_out=110.0):
    """(H, W, 1) area coverage of annular sectors, drawn as sector_image draws them."""
    c = _painted(0.0, arcs, colour=np.array([255.0, 255.0, 255.0]), r_in=r_in, r_out=r_out)
    return c[..., :1].astype(float) / 255.0


def test_an_end_without_contrast_does_not_take_the_other_end_to_the_whole_pixel_scan():
    """Behind the entering edge the wall is painted 4 levels from the object (no contrast on the scan
    curve, and too close in the rows: that end keeps the mask's whole-pixel edge); behind
    the leaving edge it contrasts by 39 levels.  With each pixel's background known, the leaving end keeps
    its sub-pixel place (it used to fall back to the whole pixel with the other: 0.51° off)."""
    near, far, obj = np.array([156.0, 161.0, 165.0]), np.array([120.0, 140.0, 160.0]), np.array([154.0, 159.0, 162.0])
    img, empty = _painted_behind(near, far, obj)
    seg = BackgroundSegment().segment(img, empty)
    s = scan_view(seg.mask, seg.score, CAM, CoverageScan(), view=7, image_bgr=img, background_bgr=seg.background)
    assert s.contrast[0] < 10.0 <= s.contrast[1]
    assert s.method == "coverage-binary"
    assert abs(np.rad2deg(s.theta_e) - B) < 0.01
    assert abs(np.rad2deg(s.theta_s) - A) < 0.1  # the mask's whole pixel (0.09° a sample)
    # without each pixel's background, as before: both ends at the mask's whole pixel
    s2 = scan_view(seg.mask, seg.score, CAM, CoverageScan(), view=7, image_bgr=img)
    assert s2.method == "binary"


def _painted_behind(near: np.ndarray, far: np.ndarray, obj: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The sector (A, B) in colour ``obj`` before a wall painted ``near`` behind the entering edge (0-38°)
    and ``far`` elsewhere: the view and the empty scene, uint8."""
    stripe = _coverage([(0.0, 38.0)], r_in=0.0, r_out=400.0)
    wall = stripe * near + (1 - stripe) * far
    cover = _coverage([(A, B)])
    return tuple(np.clip(np.rint(x), 0, 255).astype(np.uint8) for x in (cover * obj + (1 - cover) * wall, wall))


def test_an_end_8_levels_from_its_background_is_measured_by_its_rows():
    """The entering edge 8 levels from the paint behind it: no contrast on the scan curve, but with
    the row window each pixel unmixed against its own background colour measures it
    (circle.APART_KNOWN = 5 levels); whole rows keep the 20 (each row then sums every pixel's noise)
    and leave it at the mask's whole pixel, 0.09° a sample."""
    near, far, obj = np.array([157.0, 163.0, 168.0]), np.array([120.0, 140.0, 160.0]), np.array([154.0, 159.0, 162.0])
    img, empty = _painted_behind(near, far, obj)
    seg = BackgroundSegment().segment(img, empty)
    s = scan_view(seg.mask, seg.score, CAM, CoverageScan(background_row_window_contrast=None, background_row_window_px=1.0), view=7, image_bgr=img,
                  background_bgr=seg.background)
    assert s.contrast[0] < 10.0 <= s.contrast[1]
    assert s.method == "coverage"
    assert abs(np.rad2deg(s.theta_s) - A) < 0.01  # measured 0.006°
    assert abs(np.rad2deg(s.theta_e) - B) < 0.01
    whole = scan_view(seg.mask, seg.score, CAM, CoverageScan(background_row_window_px=None), view=7, image_bgr=img,
                      background_bgr=seg.background)
    assert whole.method == "coverage-binary" and abs(np.rad2deg(whole.theta_s) - A) < 0.1


def test_rows_started_px_off_the_edge_are_read_again_where_they_put_it(monkeypatch):
    """With each pixel's background known and the row window, rows centred 2-3 px off a blue edge (a mask's whole-pixel end
    at low contrast can lie that far out) put it beyond scan.window_px of their start: they are read
    again centred there and the edge kept where they put it again.  Without the background (the
    other segmentations) such a start is refused as before."""
    from softgrasp.stages.scan.circle import _Params, _refine_2d, scan_curve_samples

    wall, blue = np.array([120.0, 140.0, 160.0]), np.array([200.0, 80.0, 40.0])
    img, empty = _painted_behind(wall, wall, blue)
    _, _, step_px = scan_curve_samples(CAM, 4096)
    p = _Params.of(CoverageScan(background_row_window_contrast=None, background_row_window_px=1.0))  # (whole rows centred 2 px off read the background's colour
    # beside the edge partly on the object, and their 20-level test refuses them: circle.APART_KNOWN)

    def entering(off_px: float, background) -> float | None:
        th0 = np.deg2rad(A) + off_px / step_px * 2 * np.pi / 4096
        r = _refine_2d(img, CAM, np.array([th0, np.deg2rad(B)]), np.array([1, -1]), p, 30.0, background)
        return None if r[0] is None else float(np.rad2deg(r[0][0]) - A)

    for off in (-2.0, 2.0, 3.0):
        assert abs(entering(off, empty)) < 0.005  # measured 0.0013°
        assert entering(off, None) is None
    assert abs(entering(1.0, empty)) < 0.005  # within window_px: read once, as before
    assert entering(6.0, empty) is None  # beyond RECENTRE_PX x window_px: not chased
    monkeypatch.setattr(circle, "RECENTRE_PX", 0.0)
    assert entering(2.0, empty) is None


def test_a_refused_wide_fit_falls_back_to_the_rows_tangent_at_the_scan_point():
    """Sixteen rows on a bend (a shoulder, a disc) are refused by the bend test; the parabola through
    them gives the silhouette's tangent at the scan point's row instead (a straight line through the
    middle rows would cut inside the bend by c·mean((y - y0)²)), a stray row dropped."""
    from softgrasp.stages.scan.circle import _fit_tangent

    y = np.arange(100.0, 116.0)
    x = 40.0 + 0.2 * y + 0.02 * (y - 107.5) ** 2  # 1.1 px of bend over the rows
    wide = dict(drops=7, bend_px=0.1, noise_sigmas=3.0)
    assert _fit_edge_line(list(x), list(y), **wide) is None
    # the tangent at y0 = 107.5: x(y0) = 61.5, slope 0.2, so x = 40 + 0.2·y
    assert _fit_tangent(list(x), list(y), 107.5) == pytest.approx((40.0, 0.2), abs=1e-9)
    # at y0 = 105: x = 61.125, slope 0.2 + 0.04·(105 - 107.5) = 0.1
    assert _fit_tangent(list(x), list(y), 105.0) == pytest.approx((61.125 - 0.1 * 105.0, 0.1), abs=1e-9)
    stray = x.copy()
    stray[3] += 3.0  # a salt row
    keep = np.arange(len(y)) != 3
    c2, c1, c0 = np.polyfit(y[keep] - 107.5, x[keep], 2)
    assert _fit_tangent(list(stray), list(y), 107.5) == pytest.approx((c0 - c1 * 107.5, c1), abs=1e-9)
    assert _fit_tangent(list(x[:5]), list(y[:5]), 102.0) is None  # fewer than six rows: no tangent


def _white_before_a_table(seed: int, background_row_window_px: float | None):
    """The white sector before the wall, and beyond 3 px outside the scan circle (the rows on one side
    of the horizon) before a "table" of the object's own hue (5 % darker): there a row's crossing is
    mostly noise.  σ = 2 levels in the view and its background; (θ_s, θ_e) errors in degrees."""
    h, w = CAM.height, CAM.width
    jj, ii = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
    table = (np.hypot(jj - CAM.cx, ii - CAM.cy) > 73.0)[..., None]  # the scan circle: r = 70 px
    wall = np.where(table, 0.95 * WHITE + np.array([0.0, 0.0, 2.0]), WALL)
    cover = _coverage([(A, B)])
    rng = np.random.default_rng(seed)
    img, bg = (np.clip(np.rint(x + rng.normal(0, 2, x.shape)), 0, 255).astype(np.uint8)
               for x in (cover * WHITE + (1 - cover) * wall, wall + 0 * cover))
    seg = BackgroundSegment().segment(img, bg)
    s = scan_view(seg.mask, seg.score, CAM, CoverageScan(background_row_window_contrast=None, background_row_window_px=background_row_window_px), view=7, image_bgr=img,
                  background_bgr=seg.background)
    return np.rad2deg(s.theta_s) - A, np.rad2deg(s.theta_e) - B


def test_rows_predicted_noisy_are_left_out_of_the_fit(monkeypatch):
    """With the row window, a row whose crossing is predicted more than circle.NOISY_ROW times as
    noisy as its edge's median row (its background almost of the object's colour) is left out: rms
    bearing error over 16 noise draws 0.216° -> 0.110° here.  Without the window the rows are fitted
    as before, whatever NOISY_ROW says."""
    quiet = np.array([_white_before_a_table(k, 1.0) for k in range(16)]).ravel()
    whole = [_white_before_a_table(k, None) for k in range(4)]
    monkeypatch.setattr(circle, "NOISY_ROW", 1e9)
    every = np.array([_white_before_a_table(k, 1.0) for k in range(16)]).ravel()
    assert whole == [_white_before_a_table(k, None) for k in range(4)]
    rms_quiet, rms_every = np.sqrt((quiet ** 2).mean()), np.sqrt((every ** 2).mean())
    assert rms_quiet < 0.6 * rms_every
    assert rms_quiet < 0.13 and abs(quiet.mean()) < 0.04


def test_quiet_rows_judges_each_edge_by_its_own_median_row():
    from softgrasp.stages.scan.circle import _quiet_rows

    K = 5
    noise = np.ones((9, K))
    noise[4] *= 5.0  # edge 0 (rows 0-5): a row 5x the median row's variance (2.2x its σ): out
    noise[5] *= 3.0  # edge 0: 3x (1.7x its σ): kept
    noise[6:] *= 10.0  # edge 1 (rows 6-8): ten times edge 0's, and one of them 5x its own median
    noise[8] *= 5.0
    keep, right = np.ones((9, K), bool), np.ones(9, bool)
    e = np.full(9, 2.0)  # every crossing at the row's middle pixel: the window sums pixels 1-3
    edge = np.array([0] * 6 + [1] * 3)
    known, clean = np.ones(9, bool), [True] * 9
    assert _quiet_rows(noise, keep, right, e, 1.0, edge, known, clean) == [True] * 4 + [False, True, True, True, False]
    # a row without a known background is left as it was
    known[4] = False
    assert _quiet_rows(noise, keep, right, e, 1.0, edge, known, clean)[4] is True
    # rows already refused do not count in their edge's median: with rows 0-3 refused, edge 0's median
    # row is row 5's (3x), and row 4 (5x) is within twice its σ
    assert _quiet_rows(noise, keep, right, e, 1.0, edge, np.ones(9, bool), [False] * 4 + [True] * 5)[4] is True
    # rows with no kept pixel in the window (no prediction) neither count nor are dropped
    far = np.array([-5.0] * 4 + [2.0] * 5)
    assert _quiet_rows(noise, keep, right, far, 1.0, edge, np.ones(9, bool), clean)[:6] == [True] * 6


def _disc_errors(radius_px: float, seeds: int, background_row_window_px: float | None) -> np.ndarray:
    """A blue disc of ``radius_px`` on the scan circle (its silhouette bends over the rows), area-
    integrated (8 x 8 rays a pixel), σ = 2 levels in the view and its background: the two ends'
    bearing errors (degrees) over ``seeds`` noise draws, against the exact crossings of the disc's
    edge with the scan curve."""
    from softgrasp.stages.scan.circle import _curve_points

    h, w = CAM.height, CAM.width
    cx, cy = CAM.cx + 70.0, CAM.cy + 5.0
    x0, y0 = int(cx - radius_px) - 2, int(cy - radius_px) - 2
    n = int(2 * radius_px) + 5
    ss = 8
    jj, ii = np.meshgrid(x0 + (np.arange(n * ss) + 0.5) / ss - 0.5, y0 + (np.arange(n * ss) + 0.5) / ss - 0.5)
    cov = np.zeros((h, w, 1))
    cov[y0:y0 + n, x0:x0 + n, 0] = (np.hypot(jj - cx, ii - cy) < radius_px).reshape(n, ss, n, ss).mean(axis=(1, 3))
    th = np.deg2rad(np.linspace(40.0, 140.0, 400001))
    q = np.asarray(_curve_points(CAM, th[:, None]))[:, 0, :]
    d = np.hypot(q[:, 0] - cx, q[:, 1] - cy) - radius_px
    truth = np.rad2deg(th[np.flatnonzero(np.diff(np.sign(d)) != 0)])
    wall, blue = np.array([120.0, 140.0, 160.0]), np.array([200.0, 80.0, 40.0])
    errs = []
    for seed in range(seeds):
        rng = np.random.default_rng(seed)
        img, bg = (np.clip(np.rint(x + rng.normal(0, 2.0, (h, w, 3))), 0, 255).astype(np.uint8)
                   for x in (cov * blue + (1 - cov) * wall, wall + 0 * cov))
        seg = BackgroundSegment().segment(img, bg)
        s = scan_view(seg.mask, seg.score, CAM, CoverageScan(background_row_window_contrast=None, background_row_window_px=background_row_window_px), view=7, image_bgr=img,
                      background_bgr=seg.background)
        errs += [np.rad2deg(s.theta_s) - truth[0], np.rad2deg(s.theta_e) - truth[1]]
    return np.array(errs)


def test_a_disc_whose_rows_bend_keeps_its_place_at_the_scan_point(monkeypatch):
    """A 25 px disc: its 16 rows bend, the wide fit refuses them, and the parabola's tangent at the
    scan point places the ends (rms 0.025° whole rows, 0.009° with the window); the curve's own
    estimate, what a refused fit kept before, reads 0.028° with a bias of -0.019° (the arc narrower)."""
    for rw, limit in ((None, 0.03), (1.0, 0.015)):
        e = _disc_errors(25.0, 5, rw)
        assert np.sqrt((e ** 2).mean()) < limit and abs(e.mean()) < 0.006
    monkeypatch.setattr(circle, "_fit_tangent", lambda *a, **k: None)
    e_curve = _disc_errors(25.0, 5, 1.0)
    assert abs(e_curve.mean()) > 0.012  # the curve's estimate, biased
