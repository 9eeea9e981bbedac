import numpy as np
import pytest
from shapely.geometry import Polygon

from softgrasp.camera.model import CameraModel
from softgrasp.errors import StageError
from softgrasp.stages.cones import cone_from_bearings, cone_from_pixels
from softgrasp.stages.hull import ccw_vertices, visual_hull


def tangent_cone(poly: np.ndarray, apex: np.ndarray, view: int = 0):
    """The exact silhouette cone of a convex polygon from apex (entering edge most CCW)."""
    rel = poly - apex
    ref = np.arctan2(*(poly.mean(0) - apex)[::-1])
    ang = (np.arctan2(rel[:, 1], rel[:, 0]) - ref + np.pi) % (2 * np.pi) - np.pi
    return cone_from_bearings(apex, ref + ang.max(), ref + ang.min(), view)


def test_cone_from_pixels_at_yaw_zero_is_a_compass_wedge():
    cam = CameraModel()
    # scan angles 350° and 10° = bearings 10° either side of north
    p = cam.scan_curve(np.deg2rad([350.0, 10.0]))
    cone = cone_from_pixels(cam, (0.0, -200.0, 69.0, 0.0), p[0], p[1], view=0)
    np.testing.assert_allclose(cone.dir_s, [np.sin(np.deg2rad(-10)), np.cos(np.deg2rad(-10))], atol=1e-12)
    np.testing.assert_allclose(cone.dir_e, [np.sin(np.deg2rad(10)), np.cos(np.deg2rad(10))], atol=1e-12)
    assert np.rad2deg(cone.width_rad) == pytest.approx(20.0)


def test_cone_turns_with_the_hand_yaw():
    cam = CameraModel()
    p = cam.scan_curve(np.deg2rad([350.0, 10.0]))
    cone = cone_from_pixels(cam, (200.0, 0.0, 69.0, 90.0), p[0], p[1], view=0)  # facing west
    mid = cone.dir_s + cone.dir_e
    np.testing.assert_allclose(mid / np.linalg.norm(mid), [-1.0, 0.0], atol=1e-12)


def test_square_seen_from_four_sides():
    """Four far cameras facing the sides give the square plus four caps of known size."""
    sq = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]]) * 10.0
    for D in (100.0, 1e6):
        apexes = np.array([[0, -D], [D, 0], [0, D], [-D, 0]])
        hull = visual_hull([tangent_cone(sq, a, i) for i, a in enumerate(apexes)])
        cap = 10.0 * D / (D - 10.0)  # the two side cameras' lines meet here on each axis
        expect = Polygon([(-10, -10), (0, -cap), (10, -10), (cap, 0), (10, 10), (0, cap), (-10, 10), (-cap, 0)])
        assert hull.polygon.symmetric_difference(expect).area < 1e-6
        assert len(hull.vertices) == 8
    # from far away the caps vanish: the square itself
    assert hull.polygon.intersection(Polygon(sq)).area / hull.polygon.union(Polygon(sq)).area > 0.99999


def test_hull_contains_the_truth_and_shrinks_with_more_views():
    circle = 18.0 * np.stack([np.cos(t := np.linspace(0, 2 * np.pi, 720, endpoint=False)), np.sin(t)], 1)
    areas = []
    for n in (6, 12, 36, 72):
        a = np.deg2rad(np.arange(n) * 360 / n)
        hull = visual_hull([tangent_cone(circle, 200 * np.array([np.cos(x), np.sin(x)]), i) for i, x in enumerate(a)])
        assert hull.polygon.buffer(1e-6).contains(Polygon(circle))
        areas.append(hull.area)
    assert all(x > y for x, y in zip(areas, areas[1:]))
    assert areas[-1] / Polygon(circle).area < 1.01


def test_two_cones_are_refused():
    sq = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])
    with pytest.raises(StageError, match="at least 3"):
        visual_hull([tangent_cone(sq, np.array([0.0, -50.0])), tangent_cone(sq, np.array([50.0, 0.0]))])


def test_views_from_one_side_do_not_bound_the_hull():
    sq = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])
    apexes = [np.array([x, -50.0]) for x in (-1.0, 0.0, 1.0)]
    with pytest.raises(StageError, match="not bounded"):
        visual_hull([tangent_cone(sq, a, i) for i, a in enumerate(apexes)])


def test_ccw_vertices_keeps_a_corner_between_near_duplicates():
    p = Polygon([(0, 0), (1e-9, 0), (1, 0), (1, 1), (0, 1), (0, 1e-9)])
    v = ccw_vertices(p)
    assert len(v) == 4 and Polygon(v).area == pytest.approx(1.0)


def _random_views(seed: int, n: int, noise_deg: float):
    """A random convex polygon (8-14 points' hull, within ±40 mm) seen from n cameras on a 200 mm
    circle, each edge bearing turned by up to ``noise_deg`` (a scan's error): (polygon, cones)."""
    from shapely import MultiPoint

    rng = np.random.default_rng(seed)
    pts = rng.uniform(-40, 40, (rng.integers(8, 15), 2))
    poly = np.asarray(MultiPoint(pts).convex_hull.exterior.coords)[:-1]
    cones = []
    for i, a in enumerate(np.deg2rad(np.arange(n) * 360.0 / n + rng.uniform(0, 360))):
        c = tangent_cone(poly, 200.0 * np.array([np.cos(a), np.sin(a)]), i)
        a_s, a_e = (np.arctan2(d[1], d[0]) + np.deg2rad(rng.uniform(-noise_deg, noise_deg)) for d in (c.dir_s, c.dir_e))
        cones.append(cone_from_bearings(c.apex, a_s, a_e, i))
    return poly, cones


@pytest.mark.parametrize("noise_deg", [0.0, 0.05, 0.5])
def test_the_half_plane_hull_is_the_wedges_intersection(noise_deg):
    """visual_hull intersects 2n half-planes through their polar duals' convex hull (issue 17); the
    reference is GEOS's intersection of the wedge polygons themselves (as it was computed before)."""
    from shapely import intersection_all

    from softgrasp.stages.cones import wedge_polygons

    for seed in range(40):
        _, cones = _random_views(seed, (6, 12, 36, 72)[seed % 4], noise_deg)
        hull = visual_hull(cones)
        ref = ccw_vertices(intersection_all(wedge_polygons(cones, 1e4)))
        assert hull.vertices.shape == ref.shape
        first = int(np.argmin(np.linalg.norm(ref - hull.vertices[0], axis=1)))
        np.testing.assert_allclose(np.roll(ref, -first, axis=0), hull.vertices, atol=1e-9, rtol=0)
        assert hull.area == pytest.approx(Polygon(ref).area, rel=1e-12)


def test_the_hulls_vertices_run_ccw_from_the_lowest():
    for seed in range(10):
        _, cones = _random_views(seed, 24, 0.05)
        v = visual_hull(cones).vertices
        assert Polygon(v).exterior.is_ccw
        low = min(range(len(v)), key=lambda i: (v[i, 1], v[i, 0]))
        assert low == 0


def test_the_hulls_lines_are_each_views_two_edges():
    _, cones = _random_views(3, 12, 0.05)
    hull = visual_hull(cones)
    np.testing.assert_array_equal(hull.lines, np.concatenate([c.lines() for c in cones]))
    np.testing.assert_array_equal(hull.line_views, np.repeat(np.arange(12), 2))


def test_cones_with_no_common_area_are_refused():
    """Three cameras each looking away from the others: no point lies inside every wedge, and GEOS's
    intersection of the wedges (the path then) finds them disjoint."""
    looks = [((0.0, -200.0), -90.0), ((0.0, 200.0), 90.0), ((200.0, 0.0), 0.0)]
    cones = [cone_from_bearings(np.array(a), np.deg2rad(d + 5.0), np.deg2rad(d - 5.0), i)
             for i, (a, d) in enumerate(looks)]
    with pytest.raises(StageError, match="no common area"):
        visual_hull(cones)


def test_many_lines_through_one_corner_give_one_vertex():
    """Noise-free views put many lines through each true corner: their intersections repeat it at
    micrometre distances, and the hull keeps one vertex there."""
    sq = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]]) * 20.0
    a = np.deg2rad(np.arange(72) * 5.0 + 0.3)
    hull = visual_hull([tangent_cone(sq, 200 * np.array([np.cos(x), np.sin(x)]), i) for i, x in enumerate(a)])
    d = np.linalg.norm(hull.vertices[:, None] - hull.vertices[None], axis=2)
    assert d[~np.eye(len(d), dtype=bool)].min() > 1e-6
    for corner in sq:  # each corner once, to rounding
        assert (np.linalg.norm(hull.vertices - corner, axis=1) < 1e-9).sum() == 1


def test_views_given_twice_give_the_same_hull():
    """Regression (a review of the half-plane hull): every view of a thin object twice (the same pose at
    several heights gives that to the exact-cone reference) made GEOS's convex hull of the duals a ring
    through every copy, turning both ways, which read as "not bounded"; such a hull now goes to GEOS's
    overlay of the wedges, and gives the hull of the views once."""
    flat = np.array([[-28.5, -0.2], [0.0, -0.22], [28.5, 0.0], [10.0, 0.22], [-20.0, 0.1]])
    a = np.deg2rad(np.arange(36) * 10.0 + 3.0)
    cones = [tangent_cone(flat, 200 * np.array([np.cos(x), np.sin(x)]), i) for i, x in enumerate(a)]
    once, twice = visual_hull(cones), visual_hull(cones + cones)
    assert twice.vertices.shape == once.vertices.shape
    np.testing.assert_allclose(twice.vertices, once.vertices, atol=1e-9, rtol=0)
