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
    from softgrasp.objects import polygon_corners

    sq = np.array([[0, 0], [20, 0], [40, 0], [40, 40], [0, 40]], float)  # (20, 0) lies on the bottom face
    assert polygon_corners(sq).tolist() == [True, False, True, True, True]
    # a reflex corner (the L's inner one) and a 179° bend are corners; rounding of a listed point is not
    assert polygon_corners(np.array(L_SHAPE, float)).all()
    bent = np.array([[0, 0], [20, -20 * np.tan(np.deg2rad(1.0))], [40, 0], [40, 40], [0, 40]])
    assert polygon_corners(bent)[1]
    assert not polygon_corners(np.array([[0, 0], [20, 1e-7], [40, 0], [40, 40], [0, 40]]))[1]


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
