import numpy as np
import pytest
from omegaconf import OmegaConf

from softgrasp.stages.edge_filter import PivotEdges as EdgeFilterConfig
from softgrasp.objects import build_object
from softgrasp.stages.evaluate import exact_cone_hull
from softgrasp.stages.edge_filter import filter_edges, turning_angles

from ..conftest import circle_positions

CFG = EdgeFilterConfig()


def obj(**kw):
    base = dict(name="o", kind="polygon", vertices_mm=None, radius_mm=None, axes_mm=None, height_mm=138.0,
                pose=dict(x_mm=7.0, y_mm=-4.0, yaw_deg=23.0))
    base.update(kw)
    return build_object(OmegaConf.create(base))


CASES = {
    "square": (dict(vertices_mm=[[-20, -20], [20, -20], [20, 20], [-20, 20]]), 4),
    "rect": (dict(vertices_mm=[[-33.5, -16.5], [33.5, -16.5], [33.5, 16.5], [-33.5, 16.5]]), 4),
    "triangle": (dict(vertices_mm=[[0, 0], [67, 0], [0, 67]]), 3),
    "pentagon": (dict(vertices_mm=(30 * np.stack([np.cos(a := np.deg2rad(np.arange(5) * 72)), np.sin(a)], 1)).tolist()), 5),
    "circle": (dict(kind="circle", radius_mm=18.0), 0),
    "ellipse": (dict(kind="ellipse", axes_mm=[30.0, 20.0]), 0),
    "half_disk": (dict(kind="half_disk", radius_mm=18.0), 2),
}


@pytest.mark.slow
@pytest.mark.parametrize("name", list(CASES))
@pytest.mark.parametrize("n", [12, 36, 72])
def test_real_corners_from_exact_cones(name, n):
    kw, expect = CASES[name]
    o = obj(**kw)
    hull = exact_cone_hull(o, circle_positions(n))
    ef = filter_edges(hull.vertices, hull.lines, CFG)
    assert ef.n_real == expect
    if expect:  # each real point sits on a true corner
        d = np.linalg.norm(ef.real_points[:, None] - o.corner_points()[None], axis=2).min(axis=1)
        assert d.max() < 0.05


def test_a_fake_vertex_is_touched_by_two_lines():
    o = obj(kind="circle", radius_mm=18.0)
    hull = exact_cone_hull(o, circle_positions(8))
    ef = filter_edges(hull.vertices, hull.lines, CFG)
    assert not ef.is_real.any()
    assert min(e.n_lines for e in ef.evidence) == 2


def test_noisy_lines_still_pivot_on_the_corners():
    o = obj(**CASES["rect"][0])
    hull = exact_cone_hull(o, circle_positions(36))
    rng = np.random.default_rng(3)
    lines = hull.lines.copy()
    # 0.03° of bearing noise and 0.05 mm of pose noise per line (noise=paper)
    ang = np.arctan2(lines[:, 3], lines[:, 2]) + np.deg2rad(rng.normal(0, 0.03, len(lines)))
    lines[:, 2:] = np.stack([np.cos(ang), np.sin(ang)], 1)
    lines[:, :2] += rng.normal(0, 0.05, (len(lines), 2))
    from softgrasp.stages.cones import Cone
    from softgrasp.stages.hull import visual_hull

    cones = [Cone(i, lines[2 * i, :2], lines[2 * i, 2:], lines[2 * i + 1, 2:]) for i in range(36)]
    h2 = visual_hull(cones)
    ef = filter_edges(h2.vertices, h2.lines, CFG)
    assert ef.n_real == 4


def test_turning_angles_of_a_square_sum_to_360():
    sq = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    np.testing.assert_allclose(turning_angles(sq), [90, 90, 90, 90])


# ------------------------------------------------- issue 14.4: what the views can resolve
def regular(k: int, r: float = 30.0) -> list:
    a = np.deg2rad(np.arange(k) * 360.0 / k)
    return (r * np.stack([np.cos(a), np.sin(a)], 1)).tolist()


def triangle(largest_deg: float, second_deg: float, longest_mm: float = 60.0) -> list:
    """Interior angles (largest, second, the rest), the longest side along x (law of sines)."""
    a = np.deg2rad(180.0 - largest_deg - second_deg)  # at the origin
    c = longest_mm * np.sin(np.deg2rad(second_deg)) / np.sin(np.deg2rad(largest_deg))  # side from the origin
    return [[0.0, 0.0], [longest_mm, 0.0], [float(c * np.cos(a)), float(c * np.sin(a))]]


def noisy(o, n: int, seed: int, bearing_deg: float = 0.03, pose_mm: float = 0.05):
    """The hull of exact cones with noise=paper's bearing and pose scatter on every line."""
    from softgrasp.stages.cones import Cone
    from softgrasp.stages.evaluate import exact_cones
    from softgrasp.stages.hull import visual_hull

    rng = np.random.default_rng(seed)

    def turn(d):
        a = np.arctan2(d[1], d[0]) + np.deg2rad(rng.normal(0, bearing_deg))
        return np.array([np.cos(a), np.sin(a)])

    return visual_hull([Cone(c.view, c.apex + rng.normal(0, pose_mm, 2), turn(c.dir_s), turn(c.dir_e))
                        for c in exact_cones(o, circle_positions(n))])


def test_view_spacing_of_a_ring_seen_from_off_centre():
    from softgrasp.stages.edge_filter import view_spacing_deg

    lines = np.hstack([circle_positions(36), np.zeros((36, 2))])
    assert view_spacing_deg(lines, np.zeros(2)) == pytest.approx(10.0)
    assert view_spacing_deg(lines, np.array([50.0, 0.0])) > 10.0  # nearer cameras look farther apart


def test_the_arc_bound_of_exact_tangents_is_the_arc_radius():
    from softgrasp.stages.edge_filter import _common_point, arc_radius_bound

    t = np.deg2rad(np.linspace(-12, 9, 5))
    n = np.stack([np.cos(t), np.sin(t)], 1)
    lines = np.hstack([18.0 * n + [5.0, -3.0], np.stack([-n[:, 1], n[:, 0]], 1)])  # tangents of r 18 at (5, -3)
    assert arc_radius_bound(lines, _common_point(lines), np.array([5.0, -3.0])) == pytest.approx(18.0, rel=1e-9)
    through = lines.copy()
    through[:, :2] = [40.0, 7.0]  # the same directions through one point: a corner
    assert arc_radius_bound(through, _common_point(through), np.zeros(2)) < 1e-6


def test_a_12_gon_at_36_views_is_resolved_and_at_12_it_says_why_not():
    """Its corners turn 30°: at n = 36 (10° apart) 3 or more views' lines pass through each, exactly
    (exact cones): 12 real corners.  At n = 12 (30° apart, one spacing = the corner's turn) a corner
    gets 2 lines, or 3 where the cameras' parallax lets a third through: a corner left fake says these
    views cannot resolve it.  (With no corner of 4 lines to measure the scatter by, a line passes within
    tol_mm = 0.3 mm: a third line can cross two there by coincidence, the limit of n = 12.)"""
    o = obj(vertices_mm=regular(12))
    hull = exact_cone_hull(o, circle_positions(36))
    ef = filter_edges(hull.vertices, hull.lines, CFG)
    assert ef.n_real == 12
    d = np.linalg.norm(ef.real_points[:, None] - o.corner_points()[None], axis=2).min(axis=1)
    assert d.max() < 0.05
    hull = exact_cone_hull(o, circle_positions(12))
    ef = filter_edges(hull.vertices, hull.lines, CFG)
    assert ef.n_real < 12 and ef.line_scatter_mm is None
    found = np.linalg.norm(o.corner_points()[:, None] - ef.real_points[None], axis=2).min(axis=1) < 0.05
    at = np.linalg.norm(hull.vertices[:, None] - o.corner_points()[None], axis=2).argmin(axis=0)  # nearest vertex
    missed = [ef.evidence[i].reason for i in at[~found]]
    assert missed and all("cannot resolve" in r and "view spacing" in r for r in missed)


def test_the_column_is_smooth_and_the_reason_names_its_radius():
    """The paper's column (18 mm) at n = 72: no corner.  Its lines that pass within tol_mm of a point
    span about 2·acos(1 - 0.3/18) = 21°, where even a 9 mm arc would miss them by only 0.1 mm: these
    views cannot tell a corner there.  And those lines fit exactly the column's 18 mm arc."""
    o = obj(kind="circle", radius_mm=18.0)
    hull = exact_cone_hull(o, circle_positions(72))
    ef = filter_edges(hull.vertices, hull.lines, CFG)
    assert ef.n_real == 0 and ef.line_scatter_mm is None and ef.line_tol_mm == CFG.tol_mm
    wide = [e.reason for e in ef.evidence if e.n_lines >= 3]
    assert wide and all("cannot tell a corner from a smooth boundary" in r for r in wide)
    assert all(e.reason for e in ef.evidence)  # every fake vertex says why
    from softgrasp.stages.edge_filter import _common_point, arc_radius_bound, line_distances

    near = line_distances(hull.vertices[:1], hull.lines)[0] <= CFG.tol_mm
    lines = hull.lines[near]
    assert len(lines) >= 3  # and they fit exactly the column's own arc
    # (the column is rendered as a fine polygon: its tangents are a circle's to 2e-5 of the radius)
    assert arc_radius_bound(lines, _common_point(lines), o.centroid) == pytest.approx(18.0, rel=1e-4)


@pytest.mark.parametrize("seed", range(6))
def test_a_100_degree_corner_with_noise_is_one_corner(seed):
    """noise=paper at n = 36: the 100° corner's lines scatter; still one corner, three in all."""
    o = obj(vertices_mm=triangle(100.0, 50.0))
    ef = filter_edges(*(lambda h: (h.vertices, h.lines))(noisy(o, 36, seed)), CFG)
    assert ef.n_real == 3
    d = np.linalg.norm(ef.real_points[:, None] - o.corner_points()[None], axis=2).min(axis=1)
    assert d.max() < 1.0


@pytest.mark.parametrize("angles", [(120.0, 35.0), (150.0, 18.0)])
def test_an_obtuse_triangle_at_24_views_keeps_its_corners(angles):
    """A 150° corner turns 30° = 2 view spacings at n = 24: its lines are 3, exactly concurrent."""
    o = obj(vertices_mm=triangle(*angles))
    hull = exact_cone_hull(o, circle_positions(24))
    ef = filter_edges(hull.vertices, hull.lines, CFG)
    assert ef.n_real == 3
    d = np.linalg.norm(ef.real_points[:, None] - o.corner_points()[None], axis=2).min(axis=1)
    assert d.max() < 0.05


def test_real_vertices_give_no_reason_and_the_reason_is_in_result_json_form():
    o = obj(**CASES["rect"][0])
    hull = exact_cone_hull(o, circle_positions(36))
    ef = filter_edges(hull.vertices, hull.lines, CFG)
    assert all((e.reason == "") == e.real for e in ef.evidence)
    assert all(isinstance(e.to_dict()["reason"], str) for e in ef.evidence)
