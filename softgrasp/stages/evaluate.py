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
from softgrasp.objects import MIN_CORNER_TURN_DEG, SECTION_TOL_MM, SceneObject
from softgrasp.stages.base import RunContext, RunStage, register, upstream
from softgrasp.stages.cones import Cone, Silhouettes, cone_from_bearings
from softgrasp.stages.grasp_score import Grasp, GraspResult, evaluate_lines
from softgrasp.stages.hull import Hull, visual_hull

__all__ = ["Metrics", "TruthMetrics", "exact_cones", "exact_cone_hull", "shape_metrics",
           "grasp_metrics", "truth_lines", "edge_metrics", "edge_metrics_note", "bearing_errors"]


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


def truth_lines(V: np.ndarray, real: np.ndarray, p: np.ndarray, phi: np.ndarray, k1: float, k2: float,
                scale: float, corner_tol_mm: float) -> dict:
    """J on the true cross-section under the metrics' one rule, for lines through p at directions phi (rad).

    The rule: a contact within ``corner_tol_mm`` of a true corner holds that corner — its α is
    the corner's (0 when the chord lies inside the corner's normal interval), and it touches the
    corner itself, so d is measured from the corner. A soft fingertip (9 mm radius) that misses a
    corner by a fraction of a millimetre still envelops it; measuring d to the point on the face
    instead would let the tolerance shorten d, and move the optimum to the edge of the tolerance.

    V: (m, 2) CCW true polygon, world mm; real: (m,) its true corners; p: (2,) the true
    centroid, mm; scale: what d is divided by (the truth's smallest enclosing circle's radius, mm).
    Returns :func:`~softgrasp.stages.grasp_score.evaluate_lines`' arrays, with c1, c2, d_mm and J
    for the snapped contacts.
    """
    ev = evaluate_lines(V, real, p, phi, k1, k2, scale, corner_tol_mm)
    corners = V[np.asarray(real, bool)]
    for i, key in enumerate(("c1", "c2")):
        held = ev["vertex"][:, i]
        if held.any() and len(corners):
            c = ev[key][held]
            near = np.argmin(np.linalg.norm(c[:, None, :] - corners[None, :, :], axis=2), axis=1)
            ev[key] = ev[key].copy()
            ev[key][held] = corners[near]
    ev["d_mm"] = np.linalg.norm(ev["c1"] - ev["c2"], axis=1)
    ev["J"] = k1 * ev["d_mm"] / scale + k2 * ev["alpha"]
    return ev


def _truth_directions(V: np.ndarray, real: np.ndarray, p: np.ndarray, corner_tol_mm: float,
                      grid: int = 3600) -> np.ndarray:
    """Directions (rad, [0, π)) where J on the truth can have its minimum: a grid, every vertex
    direction, and both ends of each true corner's tolerance (J jumps there)."""
    m = len(V)
    dirs = [np.arange(grid) * np.pi / grid, np.arctan2(V[:, 1] - p[1], V[:, 0] - p[0])]
    if corner_tol_mm > 0:
        for j in np.flatnonzero(real):
            for q in (V[(j - 1) % m], V[(j + 1) % m]):
                e = q - V[j]
                t = min(corner_tol_mm, float(np.linalg.norm(e))) * (1 - 1e-9)  # just inside
                end = V[j] + t * e / np.linalg.norm(e)
                dirs.append(np.atleast_1d(np.arctan2(end[1] - p[1], end[0] - p[0])))
    return np.concatenate(dirs) % np.pi


def grasp_metrics(grasp: GraspResult, truth: SceneObject, k1: float, k2: float, grasp_cfg,
                  corner_tol_mm: float, tol_J: float = 1e-6) -> dict:
    """Compare the chosen grasp with the criterion's optimum on the true cross-section.

    One rule and one scale for every number here (:func:`truth_lines`): a contact within
    ``corner_tol_mm`` of a true corner holds it, and d is divided by the radius of the *truth's*
    smallest enclosing circle (when the criterion normalises). The optimum is taken over one
    evaluated set of directions — a 3600-direction grid, the vertex directions, both ends of
    every corner's tolerance (where J jumps), and the neighbourhood of every grid minimum near
    the least J refined twice to 1/200 of a step — and J_true_optimum, theta_true_optimum_deg and
    grasp_theta_error_deg all come from it. The optima are the separate minima whose J is within
    ``tol_J`` of the least (the refined optima of a symmetric object agree to ~1e-8), each at its
    own least J:

    * J_true_optimum: the least J.
    * theta_true_optimum_deg: the optimum nearest the chosen direction (deg, [0, 180)); its J is
      within ``tol_J`` of J_true_optimum.
    * grasp_theta_error_deg: the angle (mod 180°) between the chosen direction and that one.
    * J_true_chosen: the chosen closing line (the world line through the chosen contacts, met
      with the true boundary) under the same rule; J_regret = J_true_chosen − J_true_optimum,
      0 when the chosen chord, off the true centroid, scores below every line through it.
    """
    V, real = np.asarray(truth.polygon, float), np.asarray(truth.corners, bool)
    p = truth.centroid
    scale = float(shapely.minimum_bounding_radius(truth.shape)) if grasp_cfg.normalize else 1.0
    tol = float(corner_tol_mm)

    def J_of(phi):
        return truth_lines(V, real, p, phi, k1, k2, scale, tol)["J"]

    G = 3600
    phi = _truth_directions(V, real, p, tol, G)
    J = J_of(phi)
    # the continuous minimum between grid neighbours, at every grid minimum that could hold the
    # least J (within the grid's largest step in J of it: a symmetric object has several), refined
    # twice, to 1/200 of a step each time
    Jg = J[:G]
    slack = float(np.max(np.abs(Jg - np.roll(Jg, 1))))
    local = (Jg <= np.roll(Jg, 1)) & (Jg <= np.roll(Jg, -1)) & (Jg <= J.min() + slack)
    seeds = [float(phi[int(np.argmin(J))])] + list(phi[:G][local][np.argsort(Jg[local])][:16])
    for best in seeds:
        w = np.pi / G
        for _ in range(2):
            fine = np.linspace(best - w, best + w, 201) % np.pi
            Jf = J_of(fine)
            phi, J = np.concatenate([phi, fine]), np.concatenate([J, Jf])
            best, w = float(fine[np.argmin(Jf)]), w / 100
    Jmin = float(J.min())
    # the optima: each separate minimum (directions within tol_J of the least J, split where they
    # are more than a grid step apart, mod π) at its own least J
    near = np.flatnonzero(J <= Jmin + tol_J)
    near = near[np.argsort(phi[near])]
    gaps = np.diff(np.r_[phi[near], phi[near[0]] + np.pi]) > np.pi / G
    groups = np.split(near, np.flatnonzero(gaps[:-1]) + 1)
    if len(groups) > 1 and not gaps[-1]:  # the last group wraps round to the first
        groups = [np.r_[groups[-1], groups[0]]] + groups[1:-1]
    opt = np.array([phi[g[np.argmin(J[g])]] for g in groups])
    th = np.deg2rad(grasp.theta_deg)
    diff = np.abs((opt - th + np.pi / 2) % np.pi - np.pi / 2)
    nearest = int(np.argmin(diff))
    # the fingers close along the chosen chord in the world: evaluate that very line on the truth
    mid = np.mean(grasp.contacts, axis=0)
    through = mid if truth.shape.contains(shapely.Point(*mid)) else p
    Jc = float(truth_lines(V, real, through, np.array([th]), k1, k2, scale, tol)["J"][0])
    return {
        "grasp_theta_error_deg": float(np.rad2deg(diff[nearest])),
        "J_regret": max(0.0, Jc - Jmin),
        "J_true_chosen": Jc,
        "J_true_optimum": Jmin,
        "theta_true_optimum_deg": float(np.rad2deg(opt[nearest])) % 180.0,
    }


def edge_metrics(real_points: np.ndarray, truth: SceneObject, tol_mm: float) -> dict:
    """Precision/recall of the real-vertex decision against the true corners (within tol_mm).

    A ratio with nothing to count is undefined, not perfect and not failed: ``edge_recall`` is
    None when the truth has no corners (a circle, a 1000-gon: :func:`softgrasp.objects.polygon_corners`),
    ``edge_precision`` None when no vertex was called real; :func:`edge_metrics_note` says so.
    """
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
        "edge_precision": tp / n_pred if n_pred else None,
        "edge_recall": tp / len(corners) if len(corners) else None,
        "real_vertices_found": n_pred,
        "true_corners": int(len(corners)),
    }


def edge_metrics_note(m: dict) -> str | None:
    """The note for result.json when ``edge_metrics`` left a ratio undefined (None when both are defined)."""
    none_true, none_found = m["true_corners"] == 0, m["real_vertices_found"] == 0
    no_corners = (f"the truth marks no vertex as a corner (the rule: the section, simplified within "
                  f"{SECTION_TOL_MM:g} mm, turns there by >= {MIN_CORNER_TURN_DEG:g}°; a curve or a finely "
                  "faceted one has none)")
    if none_true and none_found:
        return (f"metrics: edge_precision and edge_recall are null: {no_corners} and no hull vertex was called "
                "real, so there is nothing to match (the right answer)")
    if none_true:
        return (f"metrics: edge_recall is null: {no_corners}; the {m['real_vertices_found']} vertices called real "
                "match none (edge_precision 0)")
    if none_found:
        return (f"metrics: edge_precision is null: no hull vertex was called real (edge_recall 0 of "
                f"{m['true_corners']} true corners)")
    return None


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
        if (note := edge_metrics_note(m)) is not None:
            ctx.note(note)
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
