"""What the method could give at given poses: the exact-cone hull and the grasp planned on it."""

from __future__ import annotations

import numpy as np

from softgrasp.stages.edge_filter import PivotEdges
from softgrasp.stages.grasp_score import PaperCriterion
from softgrasp.stages.evaluate import exact_cone_hull, grasp_metrics
from softgrasp.stages.edge_filter import filter_edges
from softgrasp.stages.grasp_score import score_grasp


def exact_limit(obj, poses_xy: np.ndarray, k1: float, k2: float) -> dict:
    """IoU of the exact-cone hull with the truth and the grasp angle planned on it."""
    hull = exact_cone_hull(obj, poses_xy)
    ef = filter_edges(hull.vertices, hull.lines, PivotEdges())
    g = score_grasp(hull.vertices, ef.is_real, k1, k2, PaperCriterion(), centroid=hull.centroid,
                    face_normals=ef.face_normals)
    inter = hull.polygon.intersection(obj.shape).area
    gm = grasp_metrics(g, obj, k1, k2, PaperCriterion(), 1.0)
    return {"hull": hull, "iou": inter / hull.polygon.union(obj.shape).area, "theta_deg": g.theta_deg,
            "d_mm": g.d_mm, "n_real": ef.n_real, "theta_error_deg": gm["grasp_theta_error_deg"],
            "J_regret": gm["J_regret"]}


def angle_diff_deg(a: float, b: float) -> float:
    """Distance between two line directions (mod 180°)."""
    return abs((a - b + 90.0) % 180.0 - 90.0)
