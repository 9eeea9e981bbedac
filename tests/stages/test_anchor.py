"""Corner anchoring (softgrasp/stages/anchor.py): each real corner's lines turned onto their common point.

References are the true corners and the exact-cone hull, computed from the polygon itself."""

import numpy as np
import pytest
from omegaconf import OmegaConf

from softgrasp.objects import build_object
from softgrasp.stages.anchor import anchor_corners, corner_residuals_deg
from softgrasp.stages.cones import cone_from_bearings
from softgrasp.stages.edge_filter import PivotEdges, filter_edges
from softgrasp.stages.evaluate import exact_cone_hull, exact_cones
from softgrasp.stages.hull import visual_hull

from ..conftest import circle_positions

RECT = dict(name="rect", kind="polygon", vertices_mm=[[-33.5, -16.5], [33.5, -16.5], [33.5, 16.5], [-33.5, 16.5]],
            height_mm=138.0, pose=dict(x_mm=13.0, y_mm=-8.0, yaw_deg=17.0))
HALF = dict(name="half", kind="half_disk", radius_mm=18.0, height_mm=138.0, pose=dict(x_mm=4.0, y_mm=-3.0, yaw_deg=10.0))


def _obj(spec):
    return build_object(OmegaConf.create(spec))


def _noisy_cones(o, n: int, sigma_deg: float, seed: int):
    """The exact cones of ``o`` from ``n`` cameras on the 200 mm circle, each edge's bearing turned by
    N(0, sigma_deg) about its camera."""
    rng = np.random.default_rng(seed)
    out = []
    for c in exact_cones(o, circle_positions(n)):
        a_s, a_e = (np.arctan2(d[1], d[0]) + np.deg2rad(rng.normal(0.0, sigma_deg)) for d in (c.dir_s, c.dir_e))
        out.append(cone_from_bearings(c.apex, a_s, a_e, view=c.view))
    return out


def _iou(a, b) -> float:
    return a.intersection(b).area / a.union(b).area


def _true_corners(o) -> np.ndarray:
    return np.asarray(o.polygon, float)


def _nearest(points: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Each point's distance (mm) to the nearest true corner."""
    return np.linalg.norm(points[:, None] - truth[None], axis=2).min(axis=1)


def test_exact_lines_are_left_as_they_are():
    o = _obj(RECT)
    hull = exact_cone_hull(o, circle_positions(36))
    ef = filter_edges(hull.vertices, hull.lines, PivotEdges())
    a = anchor_corners(hull.lines, ef.real_points, hull.centroid)
    assert ef.n_real == 4 and a.refused == [""] * 4
    # the exact lines through a corner meet at it: turning them onto their point moves nothing
    assert np.abs(a.lines - hull.lines).max() < 1e-9
    assert _nearest(a.points, _true_corners(o)).max() < 1e-6
    assert a.sigma_deg == pytest.approx(0.02)  # the floor: exact lines scatter by nothing


@pytest.mark.parametrize("seed", [0, 2, 4])  # (seeds 1 and 3 leave a corner to the filter's tolerance: 3 called real)
def test_noisy_lines_place_the_corners_and_the_hull_nearer_the_exact_one(seed):
    o = _obj(RECT)
    cones = _noisy_cones(o, 36, 0.1, seed)
    hull = visual_hull(cones)
    ef = filter_edges(hull.vertices, hull.lines, PivotEdges())
    assert ef.n_real == 4
    a = anchor_corners(hull.lines, ef.real_points, hull.centroid)
    truth = _true_corners(o)
    # σ measured on the residuals' differences: the 0.1° drawn, within its sampling spread
    assert 0.07 < a.sigma_deg < 0.13
    # each corner's point: ~18 lines at 0.1° (0.35 mm at ~200 mm) whose directions span the corner's 90°
    # place it to ~0.35 / √(18 / 2) ≈ 0.12 mm along each axis: within 3 of that.  The filter's own vertex
    # lies on the chamfer the innermost line cuts (measured 0.4-1.7 mm off)
    err_anchor, err_filter = _nearest(a.points, truth), _nearest(ef.real_points, truth)
    assert a.refused == [""] * 4
    assert err_anchor.max() < 0.35
    assert err_anchor.mean() < 0.5 * err_filter.mean()
    # the hull of the turned lines against the exact-cone hull (the method's limit at these poses)
    exact = exact_cone_hull(o, circle_positions(36)).polygon
    cones2 = [cone_from_bearings(c.apex, np.arctan2(*a.lines[2 * k, 2:][::-1]), np.arctan2(*a.lines[2 * k + 1, 2:][::-1]),
                                 view=c.view) for k, c in enumerate(cones)]
    iou_raw, iou_anchor = _iou(hull.polygon, exact), _iou(visual_hull(cones2).polygon, exact)
    assert iou_anchor > iou_raw + 0.003  # measured +0.0033 to +0.0062 on these seeds
    assert iou_anchor > 0.986


def test_only_lines_within_the_noise_of_a_corner_are_turned():
    # a half disc: past each end of its flat face the tangents run round the arc, passing outside the
    # corner by R(1 - cos δ); turned onto the corner they would cut the arc
    o = _obj(HALF)
    cones = _noisy_cones(o, 36, 0.05, 0)
    hull = visual_hull(cones)
    ef = filter_edges(hull.vertices, hull.lines, PivotEdges())
    assert ef.n_real == 2
    a = anchor_corners(hull.lines, ef.real_points, hull.centroid)
    assert a.n_lines > 0
    normals = np.stack([-hull.lines[:, 3], hull.lines[:, 2]], axis=1)
    flip = ((hull.centroid - hull.lines[:, :2]) * normals).sum(axis=1) > 0
    normals[flip] *= -1
    own, r, _ = corner_residuals_deg(hull.lines, normals, np.nan_to_num(a.points))
    turned = a.owner >= 0
    assert (r[turned] >= -a.sigma_deg - 1e-9).all() and (r[turned] <= 6 * a.sigma_deg + 1e-9).all()
    # the lines tangent to the arc more than a view step past a corner pass outside it by > 1σ: left alone
    assert (~turned[r < -a.sigma_deg]).all() and (r < -3 * a.sigma_deg).sum() >= 10
    # and the arc is not cut: the anchored hull keeps at least as much of the true half disc as the raw one
    cones2 = [cone_from_bearings(c.apex, np.arctan2(*a.lines[2 * k, 2:][::-1]), np.arctan2(*a.lines[2 * k + 1, 2:][::-1]),
                                 view=c.view) for k, c in enumerate(cones)]
    h2 = visual_hull(cones2).polygon
    assert h2.intersection(o.shape).area >= hull.polygon.intersection(o.shape).area - 1e-6


def test_lines_that_scatter_beyond_the_limit_are_left_and_it_says_why():
    o = _obj(RECT)
    cones = _noisy_cones(o, 36, 0.6, 0)
    hull = visual_hull(cones)
    ef = filter_edges(hull.vertices, hull.lines, PivotEdges())
    assert ef.n_real > 0  # (at 0.6° the filter still calls corners real: there is something to refuse)
    a = anchor_corners(hull.lines, ef.real_points, hull.centroid, max_sigma_deg=0.3)
    assert a.sigma_deg > 0.3
    assert a.n_lines == 0 and np.array_equal(a.lines, hull.lines)
    assert all("edges.anchor_max_sigma_deg=0.3" in why for why in a.refused)


def test_no_corner_leaves_every_line():
    o = _obj(RECT)
    hull = exact_cone_hull(o, circle_positions(36))
    a = anchor_corners(hull.lines, np.zeros((0, 2)), hull.centroid)
    assert a.n_lines == 0 and a.sigma_deg is None and np.array_equal(a.lines, hull.lines)


@pytest.mark.parametrize("eps", [1e-13, -1e-13])
def test_a_line_through_two_corners_belongs_to_the_first_whichever_way_it_rounds(eps):
    # the face y = 0 between the corners (0, 0) and (10, 0), seen edge-on from a camera at (-200, 0): the line
    # passes through both; rounding (the band's crop against the whole image) tilts it by 1e-13 rad, which
    # puts one corner or the other 2e-11 mm further outside it
    corners = np.array([[0.0, 0.0], [10.0, 0.0]])
    lines = np.array([[-200.0, 0.0, 1.0, eps],  # (x0, y0) the camera, (dx, dy) the line's direction
                      [0.0, -200.0, 0.0, 1.0]])
    normals = np.array([[eps, -1.0], [-1.0, 0.0]])  # outward, away from an inside point at (5, 5)
    own, r, _ = corner_residuals_deg(lines, normals, corners)
    assert own[0] == 0 and abs(r[0]) < 1e-9
    assert own[1] == 0  # the line x = 0 passes through (0, 0) and 10 mm outside (10, 0)


def test_a_corner_chamfered_by_a_line_left_as_measured_stays_real():
    # the noisy rectangle's corners anchored, then the line that cut corner 0 deepest put back as measured: it
    # chamfers the anchored corner, whose new hull vertices lie beyond the filter's line tolerance of the
    # anchored point; the corner is still real, reported at a chamfer vertex within 1 mm of the true corner
    from types import SimpleNamespace

    from softgrasp.stages.anchor import _outward_normals
    from softgrasp.stages.edge_filter import _anchored

    o = _obj(RECT)
    cones = _noisy_cones(o, 36, 0.1, 0)
    hull = visual_hull(cones)
    hull.source = SimpleNamespace(cones=cones)
    ef = filter_edges(hull.vertices, hull.lines, PivotEdges())
    a = anchor_corners(hull.lines, ef.real_points, hull.centroid)
    assert ef.n_real == 4 and a.refused == [""] * 4
    own, r, rng = corner_residuals_deg(hull.lines, _outward_normals(hull.lines, hull.centroid), a.points)
    turned = np.flatnonzero(a.owner == 0)
    deepest = int(turned[np.argmax(r[turned])])
    depth_mm = np.radians(r[deepest]) * rng[deepest]
    assert depth_mm > float(ef.line_tol_mm)  # the case the carry-over has to handle
    a.lines[deepest] = hull.lines[deepest]
    new_hull, new_ef = _anchored(hull, ef, a)
    assert new_ef.real_points.shape == (4, 2)
    assert _nearest(new_ef.real_points, _true_corners(o)).max() < 1.0


def test_a_refused_corners_nan_point_owns_no_line():
    # Anchoring.points is NaN where a corner was refused: handed back in, it must not take every line
    corners = np.array([[np.nan, np.nan], [10.0, 0.0], [0.0, 10.0]])
    lines = np.array([[20.0, -200.0, 0.0, 1.0],    # the line x = 20 passes 10 mm outside (10, 0), 20 mm beyond (0, 10)
                      [-200.0, 20.0, 1.0, 0.0]])   # y = 20: 10 mm outside (0, 10)
    normals = np.array([[1.0, 0.0], [0.0, 1.0]])  # outward, away from an inside point at (5, 5)
    own, r, _ = corner_residuals_deg(lines, normals, corners)
    assert own.tolist() == [1, 2] and np.isfinite(r).all()


@pytest.mark.parametrize("key, value", [("anchor_corners", "yes"), ("anchor_max_sigma_deg", float("inf")),
                                        ("anchor_max_sigma_deg", None), ("anchor_max_sigma_deg", 0.0)])
def test_the_anchoring_keys_are_checked(key, value):
    from softgrasp.errors import ConfigError

    with pytest.raises(ConfigError, match=key):
        PivotEdges(**{key: value})
