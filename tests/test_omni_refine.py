"""The joint refinement of the unified model (softgrasp.camera.refine), on exact synthetic corners.

Known answers: corners projected by a known camera from known poses are fitted back
to that camera exactly (zero residual), from a perturbed start; poses are found from
rays for boards in front of, beside and behind the camera's axis; ξ stays inside its
bounds and lands on the bound the data push it to; the profile of ξ brackets the
true ξ and is narrow when the distortion is held.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from softgrasp.camera.model import CameraModel
from softgrasp.hardware.sim.chessboard import board_points, board_pose_facing
from softgrasp.camera.refine import (
    INTRINSICS, MIRRORS, fit_all_views, pose_from_rays, refine, refine_pose, view_rms, xi_support,
)

BOARD, SQUARE = (8, 6), 42.0
OBJ = board_points(BOARD, SQUARE)
# (azimuth, elevation, distance, tilt, roll): boards all around, above and below the
# horizon (elevation > 0: rays with z_cam < 0, behind the image plane of a pinhole)
POSES = [(0, -10, 450, (0, 0), 0), (40, 20, 500, (20, 0), 10), (80, -30, 400, (0, 25), -10),
         (120, 5, 600, (-20, 10), 5), (160, -50, 450, (15, -15), 0), (200, 15, 380, (10, 0), 20),
         (240, -20, 550, (0, -20), -15), (280, 30, 420, (-25, 0), 0), (320, -60, 350, (20, 20), 0)]
TRUTH = CameraModel(width=1280, height=1024, fx=300.0, fy=300.5, cx=641.0, cy=519.0, xi=0.9,
                    dist=(-0.05, 0.004, 0.0005, -0.0002))


def _project(cam: CameraModel, rv: np.ndarray, tv: np.ndarray) -> np.ndarray:
    img, _ = cv2.omnidir.projectPoints(OBJ.reshape(1, -1, 3), rv.reshape(3, 1), tv.reshape(3, 1), cam.K, cam.xi,
                                       cam.D.reshape(1, 4))
    return img.reshape(-1, 2)


@pytest.fixture(scope="module")
def views():
    poses = [board_pose_facing(*p[:3], BOARD, SQUARE, p[3], p[4]) for p in POSES]
    return poses, [_project(TRUTH, rv, tv) for rv, tv in poses]


def test_jacobian_columns_are_the_intrinsics_in_order():
    """INTRINSICS names cv2.omnidir.projectPoints' Jacobian columns 6..15: checked by differences."""
    rv, tv = board_pose_facing(30, -10, 450, BOARD, SQUARE, (10, -10), 5)
    _, jac = cv2.omnidir.projectPoints(OBJ.reshape(1, -1, 3), rv.reshape(3, 1), tv.reshape(3, 1), TRUTH.K,
                                       TRUTH.xi, TRUTH.D.reshape(1, 4))
    base = _project(TRUTH, rv, tv).ravel()
    h = 1e-6
    for j, name in enumerate(INTRINSICS):
        if name in ("k1", "k2", "p1", "p2"):
            d = list(TRUTH.dist)
            d[("k1", "k2", "p1", "p2").index(name)] += h
            cam = TRUTH.with_changes(dist=tuple(d))
        else:
            cam = TRUTH.with_changes(**{name: getattr(TRUTH, name) + h})
        num = (_project(cam, rv, tv).ravel() - base) / h
        assert np.allclose(num, jac[:, 6 + j], atol=1e-3 * max(1.0, np.abs(num).max())), name


@pytest.mark.slow
@pytest.mark.parametrize("k", range(len(POSES)))
def test_pose_from_rays_recovers_each_pose(views, k):
    (rv, tv), corners = views[0][k], views[1][k]
    rv2, tv2 = pose_from_rays(TRUTH, OBJ, corners)
    assert np.allclose(cv2.Rodrigues(rv2)[0], cv2.Rodrigues(rv)[0], atol=1e-6)
    assert np.allclose(tv2, tv, atol=1e-4)


@pytest.mark.slow
def test_refine_pose_from_a_rough_start(views):
    (rv, tv), corners = views[0][1], views[1][1]
    rv2, tv2, res = refine_pose(TRUTH, OBJ, corners, rv + 0.05, tv + np.array([10.0, -8.0, 20.0]))
    assert view_rms(res) < 1e-6
    assert np.allclose(rv2, rv, atol=1e-7) and np.allclose(tv2, tv, atol=1e-5)


@pytest.mark.slow
def test_refine_recovers_the_camera_exactly_from_a_perturbed_start(views):
    poses, corners = views
    start = TRUTH.with_changes(fx=290.0, fy=291.0, cx=645.0, cy=515.0, xi=0.95, dist=(0.0, 0.0, 0.0, 0.0))
    rvecs = [rv + 0.01 for rv, _ in poses]
    tvecs = [tv * 1.02 for _, tv in poses]
    fit = refine(start, OBJ, corners, rvecs, tvecs, fixed=("skew",), xi_bounds=MIRRORS["catadioptric"])
    assert fit.rms_px < 1e-6
    c = fit.camera
    assert c.xi == pytest.approx(0.9, abs=1e-6)
    assert (c.fx, c.fy, c.cx, c.cy) == pytest.approx((300.0, 300.5, 641.0, 519.0), abs=1e-4)
    assert c.dist == pytest.approx(TRUTH.dist, abs=1e-7)
    assert c.skew == 0.0 and not fit.xi_at_bound
    assert fit.n_params == 9 + 6 * len(POSES)


@pytest.mark.slow
def test_xi_stops_at_its_bound_when_the_data_want_more(views):
    """Corners of a ξ = 1.2 camera, distortion held at zero (so ξ is determined): the
    catadioptric bound holds ξ at 1, free reaches 1.2, parabolic holds 1."""
    truth = TRUTH.with_changes(xi=1.2, dist=(0.0, 0.0, 0.0, 0.0))
    poses = views[0]
    corners = [_project(truth, rv, tv) for rv, tv in poses]
    fix = ("skew", "k1", "k2", "p1", "p2")
    rv, tv = [p[0] for p in poses], [p[1] for p in poses]
    cat = refine(truth.with_changes(xi=0.9), OBJ, corners, rv, tv, fix, MIRRORS["catadioptric"])
    free = refine(truth.with_changes(xi=0.9), OBJ, corners, rv, tv, fix, MIRRORS["free"])
    par = refine(truth.with_changes(xi=0.9), OBJ, corners, rv, tv, fix, MIRRORS["parabolic"])
    assert cat.camera.xi == 1.0 and cat.xi_at_bound and cat.rms_px > 0.05
    assert free.camera.xi == pytest.approx(1.2, abs=1e-6) and free.rms_px < 1e-6 and not free.xi_at_bound
    assert par.camera.xi == 1.0 and par.xi_at_bound


@pytest.mark.slow
def test_xi_support_brackets_the_truth(views):
    """With noise of 0.3 px on every corner: the 95 % range holds the true ξ; holding
    the distortion narrows it (ξ is then fixed by the image of the horizon)."""
    poses, exact = views
    rng = np.random.default_rng(3)
    corners = [c + rng.normal(0, 0.3, c.shape) for c in exact]
    rv, tv = [p[0] for p in poses], [p[1] for p in poses]
    full = refine(TRUTH, OBJ, corners, rv, tv, ("skew",), MIRRORS["free"])
    sup = xi_support(full, OBJ, corners, ("skew",))
    assert sup.lo < 0.9 < sup.hi and not sup.lo_open and not sup.hi_open
    assert sup.lo <= full.camera.xi <= sup.hi
    # the profile is lowest near the fit and rises at both ends
    rms = dict(sup.profile)
    assert min(rms.values()) >= full.rms_px - 1e-6
    assert rms[min(rms)] > full.rms_px and rms[max(rms)] > full.rms_px
    nodist = TRUTH.with_changes(dist=(0.0, 0.0, 0.0, 0.0))
    corners0 = [_project(nodist, a, b) + rng.normal(0, 0.3, (len(OBJ), 2)) for a, b in poses]
    fix = ("skew", "k1", "k2", "p1", "p2")
    held = refine(nodist, OBJ, corners0, rv, tv, fix, MIRRORS["free"])
    sup0 = xi_support(held, OBJ, corners0, fix, step=0.005)
    assert sup0.lo < 0.9 < sup0.hi
    assert sup0.hi - sup0.lo < 0.5 * (sup.hi - sup.lo)


@pytest.mark.slow
def test_fit_all_views_leaves_a_shallow_local_minimum(views):
    """Started at a ξ far along the valley, the profile finds the better fit and the
    refit moves there (the fix for cv2.omnidir's ξ = 1.23 on the real images)."""
    poses, exact = views
    rng = np.random.default_rng(5)
    corners = [c + rng.normal(0, 0.3, c.shape) for c in exact]
    rv, tv = [p[0] for p in poses], [p[1] for p in poses]
    fit, sup = fit_all_views(TRUTH.with_changes(xi=1.3), OBJ, corners, rv, tv, ("skew",), MIRRORS["free"])
    local = refine(TRUTH.with_changes(xi=1.3), OBJ, corners, rv, tv, ("skew",), (1.3, 1.3))
    assert fit.sse <= local.sse
    assert sup.lo <= fit.camera.xi <= sup.hi
    assert abs(fit.camera.xi - 0.9) < abs(1.3 - 0.9)


@pytest.mark.slow
def test_refine_refuses_bad_arguments(views):
    poses, corners = views
    rv, tv = [p[0] for p in poses], [p[1] for p in poses]
    with pytest.raises(ValueError, match="unknown parameter"):
        refine(TRUTH, OBJ, corners, rv, tv, fixed=("zeta",))
    with pytest.raises(ValueError, match="bounds"):
        refine(TRUTH, OBJ, corners, rv, tv, xi_bounds=(1.0, 0.5))
    with pytest.raises(ValueError, match="no views"):
        refine(TRUTH, OBJ, [], [], [])
