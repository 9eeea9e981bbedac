"""The metrics that compare a run with the truth, and the exact-cone hull (the method's limit)."""

from __future__ import annotations

import numpy as np
import shapely
from shapely.geometry import Polygon

from softgrasp.objects import SceneObject
from softgrasp.stages.cones import Cone, cone_from_bearings
from softgrasp.stages.grasp_score import GraspResult, evaluate_lines, score_grasp
from softgrasp.stages.hull import Hull, visual_hull

__all__ = ["exact_cones", "exact_cone_hull", "shape_metrics",
           "grasp_metrics", "edge_metrics"]


# ----------------------------------------------------------------- exact cones
def exact_cones(truth: SceneObject, poses_xy: np.ndarray) -> list[Cone]:
    """The silhouette cones of infinitely fine images: tangent rays to the true cross-section.

    poses_xy: (n, 2) true camera centres, world mm.
    """
    cones = []
    for i, a in enumerate(np.asarray(poses_xy, float)):
        rel = truth.polygon - a
        ref = np.arctan2(*(truth.centroid - a)[::-1])
        ang = (np.arctan2(rel[:, 1], rel[:, 0]) - ref + np.pi) % (2 * np.pi) - np.pi
        # entering edge = most counter-clockwise; the walk is clockwise
        cones.append(cone_from_bearings(a, ref + ang.max(), ref + ang.min(), view=i))
    return cones


def exact_cone_hull(truth: SceneObject, poses_xy: np.ndarray) -> Hull:
    """The method's physical limit at these poses: the visual hull of the exact cones."""
    return visual_hull(exact_cones(truth, poses_xy))


# --------------------------------------------------------------------- metrics
def shape_metrics(hull: Polygon, ref: Polygon) -> dict:
    """IoU, Hausdorff (mm), area ratio, centroid error (mm) and worst vertex outside ``ref`` (mm)."""
    inter = hull.intersection(ref).area
    union = hull.union(ref).area
    hv = np.asarray(hull.exterior.coords)[:-1]
    outside = [ref.exterior.distance(shapely.Point(*p)) if not ref.contains(shapely.Point(*p)) else 0.0 for p in hv]
    return {
        "iou": inter / union if union > 0 else 0.0,
        "hausdorff_mm": float(hull.hausdorff_distance(ref)),
        "area_ratio": hull.area / ref.area if ref.area > 0 else float("nan"),
        "centroid_error_mm": float(hull.centroid.distance(ref.centroid)),
        "max_vertex_outside_mm": float(max(outside)) if outside else 0.0,
    }


def _optimal_set(V, real, p, k1, k2, scale, capture, grid=3600, tol=1e-4):
    phi = np.concatenate([np.arange(grid) * np.pi / grid, np.arctan2(V[:, 1] - p[1], V[:, 0] - p[0]) % np.pi])
    J = evaluate_lines(V, real, p, phi, k1, k2, scale, capture)["J"]
    return phi[J <= J.min() + tol], float(J.min())


def grasp_metrics(grasp: GraspResult, truth: SceneObject, k1: float, k2: float, grasp_cfg,
                  corner_tol_mm: float) -> dict:
    """Compare the chosen grasp with the criterion's optimum on the true cross-section.

    grasp_theta_error_deg: angle (mod 180°) to the nearest truly optimal direction of
    the exact criterion (directions whose true J is within 1e-4 of the minimum count
    as optimal, so symmetric optima are equal).  J_regret: the true J of the chosen closing line
    (the world line through the chosen contacts, met with the true boundary) minus
    the true optimum over lines through the true centroid; both with a contact within
    ``corner_tol_mm`` of a true corner counted as holding it — a soft fingertip
    (9 mm radius) envelops an edge it misses by a fraction of a millimetre.
    """
    V, real = truth.polygon, truth.corners
    p = truth.centroid
    scale = float(shapely.minimum_bounding_radius(truth.shape)) if grasp_cfg.normalize else 1.0
    opt, _ = _optimal_set(V, real, p, k1, k2, scale, 0.0)  # the criterion's own optima
    _, Jmin = _optimal_set(V, real, p, k1, k2, scale, corner_tol_mm)
    th = np.deg2rad(grasp.theta_deg)
    diff = np.abs((opt - th + np.pi / 2) % np.pi - np.pi / 2)
    # the fingers close along the chosen chord in the world: evaluate that very line on the truth
    mid = np.mean(grasp.contacts, axis=0)
    through = mid if truth.shape.contains(shapely.Point(*mid)) else p
    Jc = float(evaluate_lines(V, real, through, np.array([th]), k1, k2, scale, corner_tol_mm)["J"][0])
    best = score_grasp(V, real, k1, k2, grasp_cfg)
    return {
        "grasp_theta_error_deg": float(np.rad2deg(diff.min())),
        # a chosen chord off the true centroid can score below every line through it (assumption (1)
        # of the paper admits only those): no regret then
        "J_regret": max(0.0, Jc - Jmin),
        "J_true_chosen": Jc,
        "J_true_optimum": Jmin,
        "theta_true_optimum_deg": best.theta_deg,
    }


def edge_metrics(real_points: np.ndarray, truth: SceneObject, tol_mm: float) -> dict:
    """Precision/recall of the real-vertex decision against the true corners (within tol_mm)."""
    corners = truth.corner_points()
    matched = np.zeros(len(corners), bool)
    tp = 0
    for q in np.asarray(real_points).reshape(-1, 2):
        if len(corners) == 0:
            break
        d = np.linalg.norm(corners - q, axis=1)
        d[matched] = np.inf
        j = int(np.argmin(d))
        if d[j] <= tol_mm:
            matched[j] = True
            tp += 1
    n_pred = len(np.asarray(real_points).reshape(-1, 2))
    return {
        "edge_precision": tp / n_pred if n_pred else 1.0,
        "edge_recall": tp / len(corners) if len(corners) else 1.0,
        "real_vertices_found": n_pred,
        "true_corners": int(len(corners)),
    }
