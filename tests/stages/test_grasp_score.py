import numpy as np
import pytest

from softgrasp.stages.grasp_score import PaperCriterion as GraspConfig
from softgrasp.stages.grasp_score import evaluate_lines, paper_angle_deg, polar_radius, score_grasp

CFG = GraspConfig()
TRI = np.array([[0.0, 0.0], [67.0, 0.0], [0.0, 67.0]])  # the paper's right isosceles triangle


def rot(p, deg, c=(0.0, 0.0)):
    a = np.deg2rad(deg)
    R = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    return (p - c) @ R.T + c


def grasp_kind(k2, poly=TRI):
    g = score_grasp(poly, np.ones(len(poly), bool), 1.0, k2, CFG)
    return "vertex" if "vertex" in g.contact_kinds else "face", g


def test_triangle_switches_from_face_face_to_vertex_face_near_0006():
    """Paper, Sec. IV / Fig. 10: circumradius 1, k1 = 1, switch at k2 ≈ 0.006."""
    assert grasp_kind(0.005)[0] == "face"
    assert grasp_kind(0.007)[0] == "vertex"
    lo, hi = 0.005, 0.007
    for _ in range(30):  # bisection on k2
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if grasp_kind(mid)[0] == "face" else (lo, mid)
    # P1: the face-face chord at 22.5° (α = 22.5°), d/R = 0.8710; P2: d/R = 1, α = 0
    _, p1 = grasp_kind(0.005)
    assert p1.alpha_deg == pytest.approx(22.5, abs=1e-6)
    assert hi == pytest.approx((1.0 - p1.d) / 22.5, abs=1e-7)
    assert 0.0055 < hi < 0.0060


def test_vertex_face_grasp_is_the_right_angle_to_the_hypotenuse():
    _, g = grasp_kind(0.01)
    assert g.theta_deg == pytest.approx(45.0, abs=1e-9)
    assert g.alpha_deg == 0.0 and g.d == pytest.approx(1.0)
    np.testing.assert_allclose(sorted(map(tuple, g.contacts)), [(0.0, 0.0), (33.5, 33.5)], atol=1e-9)


def test_vertex_direction_off_the_grid_is_still_found_exactly():
    poly = rot(TRI, 17.123456789, (10.0, 3.0))  # no grid direction passes through the vertex
    _, g = grasp_kind(0.01, poly)
    assert g.alpha_deg == 0.0 and g.d == pytest.approx(1.0, abs=1e-12)
    assert g.theta_deg == pytest.approx((45.0 + 17.123456789) % 180, abs=1e-9)


def test_square_grasp_is_across_a_face():
    sq = np.array([[0, 0], [10, 0], [10, 10], [0, 10]], float)
    g = score_grasp(sq, np.ones(4, bool), 1.0, 0.01, CFG)
    assert g.d_mm == pytest.approx(10.0) and g.alpha_deg == pytest.approx(0.0, abs=1e-9)
    assert g.theta_deg % 90 == pytest.approx(0.0, abs=1e-6) or g.theta_deg % 90 == pytest.approx(90.0, abs=1e-6)


def test_soft_finger_interval_rule():
    """At a real vertex α is the smallest |angle| in the normal interval: 0 when the chord is inside."""
    sq = np.array([[0, 0], [10, 0], [10, 10], [0, 10]], float)
    p = np.array([5.0, 5.0])
    diag = np.array([np.pi / 4])  # through two corners: the chord lies in both normal intervals
    real = evaluate_lines(sq, np.ones(4, bool), p, diag, 1.0, 1.0, 1.0)
    assert real["alpha"][0] == 0.0 and real["vertex"].all()
    smooth = evaluate_lines(sq, np.zeros(4, bool), p, diag, 1.0, 1.0, 1.0)  # fake corners: smooth
    assert smooth["alpha"][0] == pytest.approx(0.0, abs=1e-9)
    # a chord just beside the corner lands on an edge: α is the edge normal's angle
    off = evaluate_lines(sq, np.ones(4, bool), p, diag + 1e-6, 1.0, 1.0, 1.0)
    assert off["alpha"][0] == pytest.approx(45.0, abs=1e-3)


def test_fake_vertices_are_smooth_a_polygonised_circle_has_alpha_near_zero():
    t = np.linspace(0, 2 * np.pi, 72, endpoint=False)
    circ = 18 * np.stack([np.cos(t), np.sin(t)], 1)
    fake = score_grasp(circ, np.zeros(72, bool), 1.0, 0.01, CFG)
    phi = np.deg2rad(np.linspace(0, 179, 50))
    a_smooth = evaluate_lines(circ, np.zeros(72, bool), np.zeros(2), phi, 1, 1, 1)["alpha"]
    a_poly = evaluate_lines(circ, np.ones(72, bool), np.zeros(2), phi + 0.01, 1, 1, 1)["alpha"]
    assert a_smooth.max() < 0.05 < a_poly.max()
    assert fake.alpha_deg < 0.05


@pytest.mark.parametrize("k2", [0.0, 0.003, 0.01, 0.1])
def test_chosen_J_is_the_minimum_of_the_curve_and_alpha_in_range(k2):
    rng = np.random.default_rng(int(k2 * 1000))
    pts = rng.normal(size=(9, 2)) * 20
    from shapely import MultiPoint

    V = np.asarray(MultiPoint(pts).convex_hull.exterior.coords)[:-1][::-1]
    from shapely.geometry import Polygon
    from shapely.geometry.polygon import orient

    V = np.asarray(orient(Polygon(V)).exterior.coords)[:-1]
    real = rng.random(len(V)) < 0.5
    g = score_grasp(V, real, 1.0, k2, CFG)
    assert g.J <= g.curve_J.min() + 1e-12
    assert 0.0 <= g.curve_alpha.min() and g.curve_alpha.max() <= 90.0


def test_grasp_turns_and_moves_with_the_object():
    _, g0 = grasp_kind(0.003)
    _, g1 = grasp_kind(0.003, rot(TRI, 30.0) + [5.0, -7.0])
    assert g1.J == pytest.approx(g0.J, abs=1e-9)
    assert (g1.theta_deg - g0.theta_deg - 30.0) % 180 == pytest.approx(0.0, abs=1e-6) or \
        (g1.theta_deg - g0.theta_deg - 30.0) % 180 == pytest.approx(180.0, abs=1e-6)


def test_polar_radius_of_a_square():
    sq = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], float)
    h = polar_radius(sq, np.zeros(2), np.deg2rad([0.0, 45.0, 90.0]))
    np.testing.assert_allclose(h, [1.0, np.sqrt(2), 1.0])


def test_paper_angle_convention():
    assert paper_angle_deg(90.0) == 0.0  # a line along north is the image's upward vertical
    assert paper_angle_deg(120.0) == 150.0  # the paper's rectangular-prism grasp


def test_the_polar_lookup_wraps_angles_as_numpys_remainder_does():
    """_wrap_2pi stands in for x % 2π on the convex path's angles, which lie in (−2π, 2π]: 2π itself
    (a direction at π seen from a vertex at −π) must wrap to 0, or the contact is taken on the
    neighbouring edge."""
    from softgrasp.stages.grasp_score import _wrap_2pi

    x = np.concatenate([[2 * np.pi, np.nextafter(2 * np.pi, 0), np.pi, 1e-300, 0.0, -1e-300, -1e-17, -np.pi,
                         np.nextafter(-2 * np.pi, 0)], np.random.default_rng(3).uniform(-2 * np.pi, 2 * np.pi, 1000)])
    assert np.array_equal(_wrap_2pi(x), np.remainder(x, 2 * np.pi))


def test_a_line_at_180_deg_through_a_vertex_at_minus_180_deg_meets_the_boundary_as_the_loop_does():
    """A direction at exactly π seen from p, with a hull vertex at exactly −π from p (on p's horizontal,
    y written as −0.0): the vectorised lookup gives the contacts, d, α and J of the per-angle loop
    (softgrasp.baselines.grasp_loop: every edge intersected in Python)."""
    from shapely.geometry import Polygon

    from softgrasp.baselines.grasp_loop import LoopScorer

    a = np.deg2rad(np.arange(52) * 360.0 / 52)
    gon = np.stack([25 * np.cos(a), 25 * np.sin(a)], 1)
    gon[26, 1] = -0.0  # the vertex at 180°
    diamond = np.array([[1.0, -0.0], [0.0, 1.0], [-1.0, -0.0], [0.0, -1.0]])
    for V, real, cap in ((gon, np.ones(52, bool), 0.0), (gon, np.zeros(52, bool), 0.0),
                         (diamond, np.zeros(4, bool), 0.0), (diamond, np.ones(4, bool), 0.5)):
        p = np.array(Polygon(V).centroid.coords[0])
        p[1] = 0.0  # the vertex at 180° lies exactly on p's horizontal
        phi = np.array([0.0, np.pi / 2, np.pi, np.nextafter(np.pi, 0), 2 * np.pi])
        ev = evaluate_lines(V, real, p, phi, 1.0, 0.01, 1.0, cap)
        loop = LoopScorer(V, real, p, 1.0, 0.01, 1.0, cap)
        for i, f in enumerate(phi):
            J, d, alpha = loop.J(float(f))
            assert ev["d_mm"][i] == pytest.approx(d, abs=1e-12), (len(V), f)
            assert ev["alpha"][i] == pytest.approx(alpha, abs=1e-9) and ev["J"][i] == pytest.approx(J, abs=1e-12)
