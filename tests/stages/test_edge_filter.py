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
