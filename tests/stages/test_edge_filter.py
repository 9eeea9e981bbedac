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


def test_the_arc_fit_of_exact_tangents_is_the_arc_radius():
    from softgrasp.stages.edge_filter import _common_point, arc_radius_fit

    t = np.deg2rad(np.linspace(-12, 9, 5))
    n = np.stack([np.cos(t), np.sin(t)], 1)
    lines = np.hstack([18.0 * n + [5.0, -3.0], np.stack([-n[:, 1], n[:, 0]], 1)])  # tangents of r 18 at (5, -3)
    assert arc_radius_fit(lines, _common_point(lines), np.array([5.0, -3.0]))[0] == pytest.approx(18.0, rel=1e-9)
    through = lines.copy()
    through[:, :2] = [40.0, 7.0]  # the same directions through one point: a corner
    assert abs(arc_radius_fit(through, _common_point(through), np.zeros(2))[0]) < 1e-6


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
    span about 2·acos(1 - 0.3/18) = 21°: they fit an arc of the column's own radius, rounder than the
    9 mm fingertip, and the reason says so with the radius; where too few lines say it surely, the
    reason says these views cannot tell (and the span is below the paper's 35°)."""
    import re

    o = obj(kind="circle", radius_mm=18.0)
    hull = exact_cone_hull(o, circle_positions(72))
    ef = filter_edges(hull.vertices, hull.lines, CFG)
    assert ef.n_real == 0
    wide = [e.reason for e in ef.evidence if e.n_lines >= 3]
    assert wide and all("rounder than the 9 mm fingertip" in r or "cannot tell a corner" in r for r in wide)
    radii = [float(m.group(1)) for r in wide if (m := re.search(r"tangents of a ([0-9.]+) ±", r))]
    # (47 of its 144 wide vertices have lines enough to say it surely: each reads the column's 18 mm)
    assert len(radii) >= 20 and all(abs(r - 18.0) < 0.5 for r in radii)
    assert all(e.reason for e in ef.evidence)  # every fake vertex says why
    from softgrasp.stages.edge_filter import _common_point, arc_radius_fit, line_distances

    near = line_distances(hull.vertices[:1], hull.lines)[0] <= CFG.tol_mm
    lines = hull.lines[near]
    assert len(lines) >= 3  # and they fit exactly the column's own arc
    # (the column is rendered as a fine polygon: its tangents are a circle's to 2e-5 of the radius)
    assert arc_radius_fit(lines, _common_point(lines), o.centroid)[0] == pytest.approx(18.0, rel=1e-4)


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


def test_the_line_scatter_counts_the_degrees_of_freedom_the_corner_point_takes():
    """20 corners of 6 lines each, every line offset from its corner by N(0, σ = 0.05 mm): the pooled
    estimate sqrt(Σd² / Σ(k − 2)) reads σ (80 degrees of freedom: ±8 %); the plain RMS of the misses
    would read σ·sqrt(4/6), 18 % low.  Under 8 degrees of freedom in all it gives no number."""
    from softgrasp.stages.edge_filter import _common_point, _line_scatter, _LineSet

    rng = np.random.default_rng(5)
    sigma, lines, fits = 0.05, [], []
    for c in range(20):
        corner = rng.uniform(-30, 30, 2)
        a = np.deg2rad(np.linspace(0, 90, 6) + rng.uniform(0, 360))
        d = np.stack([np.cos(a), np.sin(a)], 1)
        x0 = corner + np.stack([-d[:, 1], d[:, 0]], 1) * rng.normal(0, sigma, (6, 1)) - 200 * d  # camera 200 mm back
        lines += [np.hstack([x0, d])]
    lines = np.vstack(lines)
    for c in range(20):
        sel = np.arange(6) + 6 * c
        fits.append((sel, _common_point(lines[sel])))
    est = _line_scatter(fits, _LineSet(lines, np.zeros(2)), 4, 9.0, 0.3)
    assert est == pytest.approx(sigma, rel=0.15)
    assert _line_scatter(fits[:1], _LineSet(lines, np.zeros(2)), 4, 9.0, 0.3) is None  # 4 degrees of freedom


@pytest.mark.parametrize("name,n", [("rect", 8), ("triangle", 8), ("rect", 36), ("pentagon", 12)])
def test_noisy_views_keep_every_paper_corner_and_invent_none(name, n):
    """noise=paper's line scatter, 12 seeds: every true corner found within 1 mm, no fake one.  At
    n = 8 the clearest corners give the lines too few degrees of freedom to measure their scatter, so
    tol_mm stands (a corner's 3-4 lines pass up to 0.19 mm from it); where the views cannot tell a
    right angle from a fingertip-round arc (n = 8: its lines come in two direction groups), the paper's
    35° span decides.  Measured: rect 48/48 at n = 8 and 36, triangle 36/36, pentagon 60/60."""
    o = obj(**CASES[name][0])
    corners = o.corner_points()
    for seed in range(12):
        h = noisy(o, n, seed)
        ef = filter_edges(h.vertices, h.lines, CFG)
        d = np.linalg.norm(ef.real_points[:, None] - corners[None], axis=2)
        assert ef.n_real == len(corners) and d.min(axis=0).max() < 1.0, (seed, ef.real_points)
        if n >= 24:  # the vertex reported is the one nearest all the corner's lines, which place a
            # right angle to tol / sin(45°) = 0.42 mm (a rect corner split by noise reported 1.24 mm off)
            assert d.min(axis=1).max() < 0.6


@pytest.mark.parametrize("n,found", [(24, 85), (36, 92)])
def test_an_octagon_with_noise_keeps_its_135_degree_corners(n, found):
    """Its corners turn 45° (4.5 view spacings at n = 36): the old fixed span of 35° found 15 of 96 at
    n = 24 and 93 at 36 over 12 seeds; lines that pin a sharper-than-fingertip arc find 87 and 93."""
    o = obj(vertices_mm=regular(8))
    corners = o.corner_points()
    hits = fakes = 0
    for seed in range(12):
        h = noisy(o, n, seed)
        ef = filter_edges(h.vertices, h.lines, CFG)
        d = np.linalg.norm(ef.real_points[:, None] - corners[None], axis=2)
        hits += int((d.min(axis=0) < 1.0).sum())
        fakes += int((d.min(axis=1) >= 1.0).sum())
    assert hits >= found and fakes == 0


@pytest.mark.parametrize("name,n", [("circle", 24), ("circle", 36), ("half_disk", 36)])
def test_noisy_curves_give_no_corner_of_their_arcs(name, n):
    o = obj(**CASES[name][0])
    corners = o.corner_points()
    for seed in range(12):
        h = noisy(o, n, seed)
        ef = filter_edges(h.vertices, h.lines, CFG)
        assert ef.n_real == len(corners), seed


def test_a_negative_fitted_radius_is_called_the_lines_scatter():
    """Near-concurrent lines over a narrow span fit a radius whose error spans 0: a negative value is
    the lines' scatter, not a concave arc, and the reason says so rather than "an arc of -8 mm"."""
    o = obj(**CASES["circle"][0])
    reasons = [e.reason for seed in range(4) for e in filter_edges(*(lambda h: (h.vertices, h.lines))(
        noisy(o, 36, seed)), CFG).evidence]
    negative = [r for r in reasons if "a radius of -" in r]
    assert negative and all("below 0: the lines' scatter" in r for r in negative)
    assert not any("an arc of -" in r or "a -" in r for r in reasons)


def test_the_directions_of_a_whole_fit_list_are_those_of_each_fit_alone():
    """_LineSet.prime computes every fit's direction count and span in one pass; each must equal what
    directions() computes for that fit alone (lines 0.5° apart count once, a span across 180° wraps,
    one line has span 0), to the bit."""
    from softgrasp.stages.edge_filter import _LineSet

    rng = np.random.default_rng(11)
    a = np.deg2rad(np.concatenate([rng.uniform(0, 360, 40), [10.0, 10.5, 190.2, 179.8, 0.1]]))
    lines = np.hstack([rng.normal(0, 50, (len(a), 2)), np.stack([np.cos(a), np.sin(a)], 1)])
    sels = [np.sort(rng.choice(len(a), k, replace=False)) for k in (1, 2, 3, 7, 20, 45)]
    sels += [np.array([40, 41]), np.array([42, 43, 44]), np.array([40, 42])]
    alone, primed = _LineSet(lines, np.zeros(2)), _LineSet(lines, np.zeros(2))
    want = [alone.directions(s) for s in sels]
    primed.prime([(s, None) for s in sels])
    assert [primed._dirs[s.tobytes()] for s in sels] == want
    assert want[0] == (1, 0.0) and want[-3][0] == 1 and want[-2][0] == 2  # 10° and 10.5°: one; 190.2/179.8/0.1°
