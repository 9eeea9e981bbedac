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
