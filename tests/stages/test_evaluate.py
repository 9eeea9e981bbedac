"""The metrics on the truth: what they cannot compute is left out with a note, never the run's failure."""

from __future__ import annotations

import numpy as np
import pytest
import shapely

from softgrasp.errors import ConfigError
from softgrasp.pipeline import run_pipeline
from softgrasp.stages.evaluate import TruthMetrics
from tests.conftest import compose_cfg

L_SHAPE = [[0, 0], [40, 0], [40, 10], [10, 10], [10, 40], [0, 40]]


def test_the_l_shapes_centroid_lies_outside_it():
    """The reference, by hand: a 40×10 bar (area 400, centroid (20, 5)) and a 10×30 one (area 300,
    centroid (5, 25)) give (9500/700, 9500/700) ≈ (13.57, 13.57), in the L's notch."""
    c = np.array([(400 * 20 + 300 * 5) / 700, (400 * 5 + 300 * 25) / 700])
    poly = shapely.Polygon(L_SHAPE)
    assert np.allclose([poly.centroid.x, poly.centroid.y], c)
    assert not poly.contains(shapely.Point(*c))


@pytest.mark.slow
def test_a_concave_truth_keeps_the_run_and_leaves_out_the_grasp_comparison(tmp_path):
    """Issue 14: an L-shape planned and held, then failed in the metrics ("the centroid is not inside
    the hull"). The hull and the grasp are the run's; only J-regret and the angle error need lines
    through the true centroid."""
    ov = ["object=polygon", f"object.vertices_mm={L_SHAPE}", "n=12", "execute=dryrun", "recording.enabled=false",
          "recording.plots=false"]
    res = run_pipeline(compose_cfg(ov), tmp_path, progress=False)
    assert res["status"] == "ok"
    m = res["metrics"]
    assert "J_regret" not in m and "grasp_theta_error_deg" not in m
    # a visual hull holds the convex hull (area 40² − 30²/2 = 1150 mm²) and the L is 700 mm² of it
    assert 0.5 < m["iou"] <= 700 / 1150 + 1e-9
    assert m["iou_vs_exact"] > 0.98
    assert any("centroid lies outside it" in n for n in res["notes"])


@pytest.mark.parametrize("bad", [-1.0, float("nan"), float("inf")])
def test_a_negative_or_non_finite_corner_tolerance_is_refused(bad):
    with pytest.raises(ConfigError, match="corner_tol_mm"):
        TruthMetrics(corner_tol_mm=bad)


def test_a_vertex_listed_along_a_straight_face_is_no_true_corner():
    from softgrasp.objects import MIN_CORNER_TURN_DEG, polygon_corners

    sq = np.array([[0, 0], [20, 0], [40, 0], [40, 40], [0, 40]], float)  # (20, 0) lies on the bottom face
    assert polygon_corners(sq).tolist() == [True, False, True, True, True]
    # a reflex corner (the L's inner one) is a corner; a bend is one from MIN_CORNER_TURN_DEG (10°) on
    # (issue 14.9: a 2° bend was one, and so was every vertex of a 1000-gon), rounding of a listed point is not
    assert polygon_corners(np.array(L_SHAPE, float)).all()
    for turn, corner in ((2.0, False), (MIN_CORNER_TURN_DEG - 0.5, False), (MIN_CORNER_TURN_DEG + 0.5, True),
                         (30.0, True)):
        bent = np.array([[0, 0], [20, -20 * np.tan(np.deg2rad(turn / 2))], [40, 0], [40, 40], [0, 40]])
        assert polygon_corners(bent)[1] is np.bool_(corner), turn
    assert not polygon_corners(np.array([[0, 0], [20, 1e-7], [40, 0], [40, 40], [0, 40]]))[1]


def _truth(vertices) -> object:
    from omegaconf import OmegaConf

    from softgrasp.objects import build_object

    return build_object(OmegaConf.create({"name": "p", "kind": "polygon", "vertices_mm": np.asarray(vertices).tolist(),
                                          "height_mm": 100.0, "pose": {"x_mm": 0.0, "y_mm": 0.0, "yaw_deg": 0.0}}))


def test_a_ratio_with_nothing_to_count_is_null_with_a_note_not_0_or_1():
    """Issue 14.9: a truth without corners (a 1000-gon, a circle) gave recall 1 by 0/0 (and recall 0
    while its 1000 vertices counted as corners); no real vertex found gave precision 1."""
    from softgrasp.stages.evaluate import edge_metrics, edge_metrics_note

    th = np.linspace(0, 2 * np.pi, 1000, endpoint=False)
    gon = _truth(np.round(30 * np.c_[np.cos(th), np.sin(th)], 3))
    square = _truth([[0, 0], [40, 0], [40, 40], [0, 40]])
    # the smooth truth, a hull with 3 false corners: recall undefined, precision 0
    m = edge_metrics(np.array([[30.0, 0.0], [0.0, 30.0], [-30.0, 0.0]]), gon, 1.0)
    assert m == {"edge_precision": 0.0, "edge_recall": None, "real_vertices_found": 3, "true_corners": 0}
    assert "edge_recall is null" in edge_metrics_note(m) and "no vertex as a corner" in edge_metrics_note(m)
    # ... and none found: both undefined, and said to be the right answer
    m = edge_metrics(np.zeros((0, 2)), gon, 1.0)
    assert m["edge_precision"] is None and m["edge_recall"] is None
    assert "edge_precision and edge_recall are null" in edge_metrics_note(m)
    # corners, none found: precision undefined, recall 0
    m = edge_metrics(np.zeros((0, 2)), square, 1.0)
    assert m["edge_precision"] is None and m["edge_recall"] == 0.0 and m["true_corners"] == 4
    assert "edge_precision is null" in edge_metrics_note(m)
    # both defined: no note
    m = edge_metrics(np.array([[0.2, 0.1], [40.0, 40.0]]), square, 1.0)
    assert (m["edge_precision"], m["edge_recall"]) == (1.0, 0.5) and edge_metrics_note(m) is None


def test_an_oracle_run_on_a_circle_says_its_corner_ratios_are_undefined(tmp_path):
    # the exact section (pipeline=oracle): no true corner, none called real
    res = run_pipeline(compose_cfg(["object=circle_column", "pipeline=oracle", "execute=dryrun",
                                    "recording.enabled=false", "recording.plots=false"]), tmp_path, progress=False)
    m = res["metrics"]
    assert (m["true_corners"], m["real_vertices_found"], m["edge_precision"], m["edge_recall"]) == (0, 0, None, None)
    assert sum("edge_precision and edge_recall are null" in n for n in res["notes"]) == 1


@pytest.mark.slow
def test_collinear_truth_vertices_do_not_lower_the_corner_recall(tmp_path):
    """Issue 14: a rectangle listed with a point on a face counted 5 true corners (recall 0.8 for a
    right answer)."""
    ov = ["object=polygon", "object.vertices_mm=[[0,0],[30,0],[60,0],[60,30],[0,30]]", "object.pose.x_mm=7",
          "object.pose.yaw_deg=20", "n=24", "execute=dryrun", "recording.enabled=false", "recording.plots=false"]
    res = run_pipeline(compose_cfg(ov), tmp_path, progress=False)
    m = res["metrics"]
    assert m["true_corners"] == 4
    assert m["real_vertices_found"] == 4 and m["edge_recall"] == 1.0 and m["edge_precision"] == 1.0


# ------------------------------------------------------------ the grasp against the truth's optimum
KITE = [[0.0, -50.0], [20.0, 0.0], [0.0, 20.0], [-20.0, 0.0]]  # every vertex a corner; mirror-symmetric in x


def _kite_J_brute(phi: np.ndarray, k1: float, k2: float, tol_mm: float) -> np.ndarray:
    """J of the lines through the kite's centroid at directions phi (rad), written out here by hand.

    The rule of the metrics: a contact within tol_mm of a corner touches that corner, and its α is
    0 when the chord lies between the inward normals of the corner's two edges, else the angle to
    the nearer one; on a face α is the angle between the chord and the face's inward normal. d is
    the distance between the two contacts, divided by the radius of the kite's smallest enclosing
    circle (its longest diagonal, 70 mm, is a diameter: 35 mm).
    """
    V = np.array(KITE)
    poly = shapely.Polygon(V)
    p = np.array(poly.centroid.coords[0])
    E = np.roll(V, -1, axis=0) - V
    N = np.c_[-E[:, 1], E[:, 0]] / np.linalg.norm(E, axis=1)[:, None]  # inward normals of a CCW polygon

    def ang(a, b):
        return np.degrees(np.arccos(np.clip(np.sum(a * b, axis=-1), -1, 1)))

    def contact(u):  # the boundary point along +u from p, its α against the chord −u
        w = V[None] - p  # (1, m, 2)
        den = u[:, None, 0] * E[None, :, 1] - u[:, None, 1] * E[None, :, 0]
        t = (w[..., 0] * E[None, :, 1] - w[..., 1] * E[None, :, 0]) / den
        s = (w[..., 0] * u[:, None, 1] - w[..., 1] * u[:, None, 0]) / den
        t = np.where((s >= 0) & (s <= 1) & (t > 0), t, np.inf)
        k = np.argmin(t, axis=1)
        r = np.arange(len(u))
        c = p + t[r, k][:, None] * u
        chord = -u
        alpha = np.minimum(ang(N[k], chord), 90.0)
        for j in range(len(V)):
            near = np.linalg.norm(c - V[j], axis=1) <= tol_mm
            na, nb = N[j - 1], N[j]
            beta = (np.arctan2(nb[1], nb[0]) - np.arctan2(na[1], na[0])) % (2 * np.pi)
            delta = (np.arctan2(chord[:, 1], chord[:, 0]) - np.arctan2(na[1], na[0])) % (2 * np.pi)
            inside = delta <= beta
            a_v = np.where(inside, 0.0, np.minimum(ang(na[None], chord), ang(nb[None], chord)))
            c[near], alpha[near] = V[j], a_v[near]
        return c, alpha

    u = np.c_[np.cos(phi), np.sin(phi)]
    (c1, a1), (c2, a2) = contact(u), contact(-u)
    return k1 * np.linalg.norm(c1 - c2, axis=1) / 35.0 + k2 * np.maximum(a1, a2)


def test_the_kites_optimum_theta_and_J_come_from_one_rule():
    """Issue 14.2: J_true_optimum came from the 1 mm corner rule and theta_true_optimum_deg from the
    exact one — on a kite at k2 = 0.01 the reported optimum 153.43° had J 1.1124 while the reported
    J_true_optimum 1.0739 lay elsewhere. Now all three come from one rule and one evaluated set;
    the reference is a brute-force search over 0.001° steps of the rule written out above."""
    from omegaconf import OmegaConf

    from softgrasp.objects import build_object
    from softgrasp.stages.evaluate import grasp_metrics
    from softgrasp.stages.grasp_score import PaperCriterion, score_grasp

    k1, k2, tol = 1.0, 0.01, 1.0
    kite = build_object(OmegaConf.create({"name": "kite", "kind": "polygon", "vertices_mm": KITE, "height_mm": 100.0,
                                          "pose": {"x_mm": 0.0, "y_mm": 0.0, "yaw_deg": 0.0}}))
    assert shapely.minimum_bounding_radius(kite.shape) == pytest.approx(35.0)
    crit = PaperCriterion(k1=k1, k2=k2)
    chosen = score_grasp(kite.polygon, kite.corners, k1, k2, crit)  # the planner on the perfect hull
    m = grasp_metrics(chosen, kite, k1, k2, crit, tol)

    phi = np.deg2rad(np.arange(0.0, 180.0, 0.001))
    J = _kite_J_brute(phi, k1, k2, tol)
    # the brute force's least J is the reported one: no lower (the set holds the exact ends of each
    # corner's 1 mm, where J jumps), and above it by at most J's change over one 0.001° step
    # (here under 0.025 per degree: k2 per degree of α, and d turning)
    assert 0.0 <= J.min() - m["J_true_optimum"] <= 0.025 * 0.001
    # the J of the reported optimum direction is the reported J
    J_at = _kite_J_brute(np.deg2rad([m["theta_true_optimum_deg"]]), k1, k2, tol)[0]
    assert 0.0 <= J_at - m["J_true_optimum"] <= 1e-6  # within grasp_metrics' tol_J: one of the optima
    # the chosen line under the same rule, and the regret against the same optimum
    J_chosen = _kite_J_brute(np.deg2rad([chosen.theta_deg]), k1, k2, tol)[0]
    assert m["J_true_chosen"] == pytest.approx(J_chosen, abs=1e-9)
    assert m["J_regret"] == pytest.approx(J_chosen - m["J_true_optimum"], abs=1e-12)
    # the angle error: to the nearest brute-force optimum (the kite's mirror image has one too)
    opt = np.rad2deg(phi[J <= J.min() + 1e-6])
    err = np.abs((opt - chosen.theta_deg + 90.0) % 180.0 - 90.0).min()
    assert m["grasp_theta_error_deg"] == pytest.approx(err, abs=0.001)  # the brute force's step
    th_err = abs((m["theta_true_optimum_deg"] - chosen.theta_deg + 90.0) % 180.0 - 90.0)
    assert m["grasp_theta_error_deg"] == pytest.approx(th_err, abs=1e-9)  # the error is to the reported optimum
    # what the numbers are: the planner's exact rule picks the line through a side corner (153.43°, or
    # its mirror 26.57°: the two tie exactly, and rounding picks one; J 1.1124 under the 1 mm rule); a
    # line turned 1.8° still holds that corner and meets the far face squarer (J 1.0938, at 24.80° and
    # its mirror 155.20°)
    assert min(abs(chosen.theta_deg - 153.4349), abs(chosen.theta_deg - 26.5651)) < 1e-3
    assert m["J_true_optimum"] == pytest.approx(1.0938, abs=1e-4)
    assert min(abs(m["theta_true_optimum_deg"] - 24.80), abs(m["theta_true_optimum_deg"] - 155.20)) < 0.01
    assert m["grasp_theta_error_deg"] == pytest.approx(1.76, abs=0.01)


def test_a_perfect_vertex_grasp_has_no_regret_under_the_corner_rule():
    """The triangle's vertex–face grasp (k2 = 0.01) planned on the truth itself: the 1 mm rule must not
    let the optimum slide a contact 1 mm down a face to shorten d (it reported a regret of 0.0054
    and an optimum 1.31° away): a contact that holds a corner is measured from the corner."""
    from omegaconf import OmegaConf

    from softgrasp.objects import build_object
    from softgrasp.stages.evaluate import grasp_metrics
    from softgrasp.stages.grasp_score import PaperCriterion, score_grasp

    tri = build_object(OmegaConf.load("conf/object/tri_prism.yaml"))
    for k2 in (0.007, 0.01):
        crit = PaperCriterion(k2=k2)
        g = score_grasp(tri.polygon, tri.corners, 1.0, k2, crit)
        m = grasp_metrics(g, tri, 1.0, k2, crit, 1.0)
        assert sorted(g.contact_kinds) == ["edge", "vertex"]
        assert m["J_regret"] == pytest.approx(0.0, abs=1e-12)
        assert m["grasp_theta_error_deg"] == pytest.approx(0.0, abs=1e-9)
        assert m["theta_true_optimum_deg"] == pytest.approx(45.0, abs=1e-9)
