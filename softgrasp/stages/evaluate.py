"""Evaluate: the metrics that compare a run with the truth, and the exact-cone hull (the method's limit).

``metrics`` is the last stage of a run whose truth is known (a simulation, a dataset recorded
with it, the oracle); without a truth it adds nothing.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import shapely
from shapely.geometry import Polygon

from softgrasp.errors import ConfigError, StageError
from softgrasp.objects import SceneObject
from softgrasp.stages.base import RunContext, RunStage, register, upstream
from softgrasp.stages.cones import Cone, Silhouettes, cone_from_bearings
from softgrasp.stages.grasp_score import Grasp, GraspResult, evaluate_lines, score_grasp
from softgrasp.stages.hull import Hull, visual_hull

__all__ = ["Metrics", "TruthMetrics", "exact_cones", "exact_cone_hull", "shape_metrics",
           "grasp_metrics", "edge_metrics", "bearing_errors"]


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


def bearing_errors(cones: list[Cone], exact: list[Cone]) -> tuple[dict, dict]:
    """Per-view error (deg) of each silhouette edge's world bearing against the exact cone's.

    This is the scan + cones stages' accuracy (with pose noise included, as the cones are
    built from the reported poses): where the hull misses its target, these numbers say
    whether the silhouettes are to blame.  Positive = the cone is wider on that side.
    Returns (summary, per view {view: {bearing_error_s_deg, bearing_error_e_deg}}).
    """

    def ang(u, w):
        return float(np.rad2deg(np.arctan2(u[0] * w[1] - u[1] * w[0], u @ w)))

    errs, per_view = [], {}
    for c, x in zip(cones, exact):
        es, ee = ang(x.dir_s, c.dir_s), -ang(x.dir_e, c.dir_e)
        per_view[c.view] = {"bearing_error_s_deg": es, "bearing_error_e_deg": ee}
        errs += [es, ee]
    e = np.asarray(errs)
    if not len(e):
        return {}, per_view
    return ({"bearing_error_mean_deg": float(e.mean()), "bearing_error_std_deg": float(e.std()),
             "bearing_error_max_deg": float(np.abs(e).max())}, per_view)


@dataclass
class Metrics:
    """The run against the truth: ``values`` (result.json ``metrics``), per-view bearing errors,
    and the references the recording draws (the true section, the exact-cone hull)."""

    values: dict
    per_view: dict[int, dict] = field(default_factory=dict)
    truth_mm: np.ndarray | None = None
    exact_hull_mm: np.ndarray | None = None
    source: Any = field(default=None, repr=False)


@register("metrics", "truth")
@dataclass
class TruthMetrics(RunStage):
    """IoU, Hausdorff, corners, the grasp's angle error and J-regret against the truth; and with
    true poses, the same against the exact-cone hull and the silhouettes' bearing errors."""

    name = "metrics"
    corner_tol_mm: float = 1.0  # a hull vertex within this of a true corner is that corner

    def __post_init__(self) -> None:
        v = float(self.corner_tol_mm)
        if not (np.isfinite(v) and v >= 0):
            raise ConfigError("corner_tol_mm", f"is a distance in mm, finite and >= 0, got {self.corner_tol_mm}")

    def __call__(self, x: Any, ctx: RunContext) -> Metrics | None:
        obj = ctx.truth
        grasp = upstream(x, Grasp)
        if obj is None or grasp is None:
            return None
        edges = grasp.edges
        hull_poly, tol, crit = edges.hull.polygon, float(self.corner_tol_mm), grasp.criterion
        m = shape_metrics(hull_poly, obj.shape)
        left_out = "the grasp is not compared with the truth's optimum (J_regret, grasp_theta_error_deg left out)"
        if not obj.shape.contains(shapely.Point(*obj.centroid)):
            # the criterion's lines pass through the centroid: a concave truth (an L) can have it outside.
            # The run's own result stands; only this comparison is left out
            ctx.note(f"metrics: {left_out}: the true cross-section's centroid lies outside it (a concave object), "
                     "so the criterion's lines through the centroid are not defined on it")
        else:
            try:
                m.update(grasp_metrics(grasp.choice, obj, float(crit.k1), float(crit.k2), crit, tol))
            except StageError as e:
                ctx.note(f"metrics: {left_out}: the criterion failed on the true cross-section ({e})")
        m.update(edge_metrics(edges.real_points, obj, tol))
        sil = upstream(x, Silhouettes)
        exact, per_view = None, {}
        if ctx.true_poses is not None and sil is not None:
            used = np.array([ctx.true_poses[c.view].as_tuple()[:2] for c in sil.cones]).reshape(-1, 2)
            exact = exact_cone_hull(obj, used)
            for k, v in shape_metrics(hull_poly, exact.polygon).items():
                m[f"{k}_vs_exact"] = v
            m["exact_iou"] = shape_metrics(exact.polygon, obj.shape)["iou"]
            summary, per_view = bearing_errors(sil.cones, exact_cones(obj, used))
            m.update(summary)
        return Metrics(values=m, per_view=per_view, truth_mm=np.asarray(obj.polygon, float),
                       exact_hull_mm=None if exact is None else exact.vertices, source=x)
