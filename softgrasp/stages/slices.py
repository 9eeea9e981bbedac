"""Slices: views at several heights, one hull, edge decision and grasp score per height.

The scan circle at height z sees the object's slice at z (docs/method.md, "Slices"), so the run
stages after the per-view ones (hull, checks, edges, grasp, metrics) run once per height on that
height's views, each in a context whose ``z_mm`` is the slice's and whose ``truth`` is the true
slice (:meth:`softgrasp.objects.SceneObject.slice`); the per-view stages are unchanged.  The grasp
is then chosen among the slices the hand can reach (:func:`reachable`), the one of least J, and
only it is executed.  A slice whose stages fail is reported with its reason; the run goes on with
the others and fails only when no slice the hand can reach gives a grasp.

The slices' hulls also say where the object's faces lean: the lean term (``grasp.lean``, see
:func:`lean_deg`) is given to each slice's grasp score before the choice.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from softgrasp.errors import SoftgraspError, StageError
from softgrasp.stages.base import RunContext
from softgrasp.stages.cones import Silhouettes

__all__ = ["Slice", "Slices", "view_height", "slice_heights", "needs_slices", "reachable", "support_mm",
           "lean_deg", "loft", "score_slices", "true_stack", "true_mesh", "TABLE_CLEARANCE_MM"]

#: a fingertip must pass this far above the table (beyond its radius): a soft tip compresses ~1 mm
#: under the grip (docs/physics.md) and the table is not perfectly flat
TABLE_CLEARANCE_MM = 5.0
_Z_DECIMALS = 3  # views whose heights agree to 0.001 mm are one slice


def view_height(v) -> float:
    """The height a view was planned at (the camera centre's z, mm): its slice."""
    pose = v.planned if v.planned is not None else v.pose
    return round(float(pose.z_mm), _Z_DECIMALS)


def slice_heights(sil: Silhouettes) -> list[float]:
    """The distinct heights of the views, ascending, mm."""
    return sorted({view_height(v) for v in sil.views})


def needs_slices(sil: Silhouettes, ctx: RunContext) -> bool:
    """Views at more than one height, or an object that is not a prism (its slice depends on z)."""
    return len(slice_heights(sil)) > 1 or (ctx.truth is not None and not getattr(ctx.truth, "is_prism", True))


def support_mm(vertices: np.ndarray, directions: np.ndarray) -> np.ndarray:
    """The support function of a polygon: max over its vertices of v·u for each unit u (K, 2), mm."""
    return (np.asarray(directions, float) @ np.asarray(vertices, float).T).max(axis=1)


def lean_deg(z: float, hulls: dict[float, np.ndarray], directions: np.ndarray) -> np.ndarray:
    """How far the boundary leans from the vertical at height z, facing each unit direction (K, 2),
    degrees >= 0, from the hulls of the neighbouring slices ({z: (m, 2) vertices}).

    The support function h(u) of the slices is how far the object reaches in direction u; its slope
    across height, dh/dz, is the tangent of the lean of the face (or edge) facing u: a face that
    narrows upward by 15° has dh/dz = −tan 15°.  Central differences between the slices below and
    above, one-sided at the ends; 0 with one slice.  It is exact for a frustum's faces between
    any two slices, and an average over the spacing elsewhere (a bottle's shoulder).
    """
    zs = sorted(hulls)
    if len(zs) < 2:
        return np.zeros(len(directions))
    i = zs.index(z)
    lo, hi = zs[max(i - 1, 0)], zs[min(i + 1, len(zs) - 1)]
    if lo == hi:
        return np.zeros(len(directions))
    slope = (support_mm(hulls[hi], directions) - support_mm(hulls[lo], directions)) / (hi - lo)
    return np.rad2deg(np.arctan(np.abs(slope)))


def reachable(z: float, top_mm: float, hand) -> tuple[bool, str]:
    """Can the hand grasp at height z: the tips above the table by their radius and
    TABLE_CLEARANCE_MM, below the top by their radius (the whole tip on the object), and the
    fingers' length below the top (the palm clears it; a hand that states ``finger_length_mm``)."""
    r = float(getattr(hand, "tip_radius_mm", 0.0) or 0.0)
    low = r + TABLE_CLEARANCE_MM
    if z < low:
        return False, f"the tips would touch the table (below {low:g} mm: tip radius + {TABLE_CLEARANCE_MM:g} mm)"
    if z > top_mm - r:
        return False, f"the tips would reach past the top at {top_mm:g} mm"
    length = getattr(hand, "finger_length_mm", None)
    if length is not None and z < top_mm - float(length):
        return False, (f"the palm would hit the top at {top_mm:g} mm (fingers {float(length):g} mm long: "
                       f"grasps from {top_mm - float(length):g} mm up)")
    return True, ""


@dataclass
class Slice:
    """One height's share of the run: its views, its context, each run stage's result, or why it failed."""

    z_mm: float
    silhouettes: Silhouettes
    ctx: RunContext
    results: list = field(default_factory=list)
    error: SoftgraspError | None = None
    unreachable: str = ""  # why the hand cannot grasp here ("" when it can)

    def last(self, kind: type) -> Any:
        for r in reversed(self.results):
            if isinstance(r, kind):
                return r
        return None


@dataclass
class Slices:
    """Every slice and the one the grasp uses (``chosen``, its index); ``source``: the chosen slice's
    last result, so the stages after the choice (execute, metrics) see one run as before."""

    slices: list[Slice]
    chosen: int
    source: Any = field(default=None, repr=False)


def slice_context(ctx: RunContext, z: float) -> RunContext:
    """The run's context for one slice: its height, the true slice, notes of its own."""
    truth = ctx.truth.slice(z) if ctx.truth is not None else None
    return dataclasses.replace(ctx, z_mm=float(z), truth=truth, notes=[])


def split(sil: Silhouettes, z: float) -> Silhouettes:
    views = [v for v in sil.views if view_height(v) == z]
    return Silhouettes(views=views, cones=[v.cone for v in views if v.status == "used"], n_captured=len(views),
                       dataset=sil.dataset, source=sil.source)


def top_of(ctx: RunContext, zs: list[float]) -> float:
    """The object's top: the truth's height where known, else the highest slice (a lower bound)."""
    return float(ctx.truth.height_mm) if ctx.truth is not None else max(zs)


def mass_centre_z(areas: dict[float, float], top_mm: float) -> float:
    """The height of the object's centre of volume (mm) from its slices' areas ({z: mm²}): the area
    linear between slices, constant from the lowest slice down to the table and from the highest up
    to ``top_mm`` (a uniform density; the slices say nothing finer)."""
    zs = sorted(areas)
    z = np.array([0.0, *zs, max(top_mm, zs[-1])])
    a = np.array([areas[zs[0]], *(areas[k] for k in zs), areas[zs[-1]]])
    dz = np.diff(z)
    vol = 0.5 * (a[:-1] + a[1:]) * dz
    # the centre of each trapezoid in z: z0 + dz (a0 + 2 a1) / (3 (a0 + a1))
    zc = z[:-1] + dz * (a[:-1] + 2 * a[1:]) / np.maximum(3 * (a[:-1] + a[1:]), 1e-12)
    return float((vol * zc).sum() / vol.sum()) if vol.sum() > 0 else float(np.mean(zs))


def height_term(g, z: float, z_c: float) -> float:
    """What grasping at z away from the centre of mass's height z_c adds to J: k1·|z − z_c|/scale, the
    weight's (and the arm's accelerations') moment arm about the grasp, weighed like the paper's d (the
    same k1, divided by the same scale).  A soft finger carries that torque by its torsional friction."""
    c = g.choice
    return float(g.criterion.k1) * abs(z - z_c) / float(c.scale_mm)


def choose(slices: list[Slice], kind: type, z_c: float) -> int | None:
    """The slice of least J + height_term among those with a grasp the hand can reach (None: no such slice)."""
    best, best_J = None, np.inf
    for i, s in enumerate(slices):
        g = s.last(kind)
        if g is None or s.unreachable:
            continue
        total = g.choice.J + height_term(g, s.z_mm, z_c)
        if total < best_J - 1e-12:
            best, best_J = i, total
    return best


def describe_failure(slices: list[Slice]) -> str:
    """One line: why no slice gave a grasp the hand can reach."""
    parts = []
    for s in slices:
        why = s.unreachable or (str(s.error) if s.error is not None else "no grasp")
        parts.append(f"z {s.z_mm:g} mm: {why}")
    return "no slice gives a grasp the hand can reach (" + "; ".join(parts) + ")"


def run_slice(s: Slice, stages: list, timed) -> None:
    """The run stages on one slice, in order, from its last result; a StageError ends the slice (kept in
    ``s.error``)."""
    y: Any = s.results[-1] if s.results else s.silhouettes
    try:
        for st in stages:
            with timed(st.name):
                out = st(y, s.ctx)
            y = y if out is None else out
            s.results.append(y)
    except StageError as e:
        s.error = e
        partial = getattr(e, "partial_result", None)
        if partial is not None:
            s.results.append(partial)


def slice_row(s: Slice, kinds: dict) -> dict:
    """A slice's entry of result.json ``slices[]``."""
    row: dict = {"z_mm": s.z_mm, "status": "failed" if s.error is not None else "ok",
                 "views_used": len(s.silhouettes.cones), "views": len(s.silhouettes.views)}
    if s.error is not None:
        row["error"] = str(s.error)
    edges = s.last(kinds["edges"])
    if edges is not None:
        h = edges.hull
        row["hull"] = {"vertices_mm": np.asarray(h.vertices).tolist(), "centroid_mm": np.asarray(h.centroid).tolist(),
                       "area_mm2": float(h.polygon.area), "n_vertices": len(h.vertices)}
        row["edges"] = {"real_vertices_mm": np.asarray(edges.real_points).reshape(-1, 2).tolist(),
                        "n_real": len(np.asarray(edges.real_points).reshape(-1, 2))}
    g = s.last(kinds["grasp"])
    if g is not None:
        c = g.choice
        row["grasp"] = {"theta_deg": float(c.theta_deg), "J": float(c.J), "d_mm": float(c.d_mm),
                        "alpha_deg": float(c.alpha_deg), "lean_deg": [float(v) for v in getattr(c, "leans_deg", ())]}
    row["reachable"] = not s.unreachable
    if s.unreachable:
        row["unreachable"] = s.unreachable
    m = s.last(kinds["metrics"])
    if m is not None:
        row["metrics"] = {k: v for k, v in m.values.items()}
    return row


def loft(polygons: list[tuple[float, np.ndarray]], k: int = 96) -> tuple[np.ndarray, np.ndarray]:
    """A mesh through convex polygons at their heights ([(z, (m, 2) CCW vertices)], ascending z): each
    resampled at k directions about its own centroid (its polar radius there) and consecutive rings
    joined by straight segments, so between two slices each point moves linearly in z.

    This is how the recording draws the stack (``world/slices/stack``): a picture, not a claim.  The
    slices are outer bounds (visual hulls) at their heights only; between them the object is unknown.
    Returns vertices (len·k, 3) mm and triangles (2·k·(len − 1), 3) indices.
    """
    from softgrasp.stages.grasp_score import polar_radius

    th = np.linspace(0.0, 2 * np.pi, k, endpoint=False)
    u = np.stack([np.cos(th), np.sin(th)], axis=1)
    rings = []
    for z, v in polygons:
        v = np.asarray(v, float)
        c = v.mean(axis=0)  # inside a convex polygon, which is all polar_radius needs
        r = polar_radius(v, c, th)
        rings.append(np.column_stack([c + r[:, None] * u, np.full(k, float(z))]))
    verts = np.vstack(rings) if rings else np.zeros((0, 3))
    tris = []
    for j in range(len(rings) - 1):
        a, b = j * k + np.arange(k), (j + 1) * k + np.arange(k)
        a1, b1 = np.roll(a, -1), np.roll(b, -1)
        tris += [np.stack([a, a1, b1], 1), np.stack([a, b1, b], 1)]
    return verts, (np.vstack(tris) if tris else np.zeros((0, 3), int))


@dataclass
class Scored:
    """Every slice scored: the hulls by height, the centre of volume's height z_c (mm), the chosen
    slice's index (None: no slice the hand can reach gives a grasp)."""

    slices: list[Slice]
    hulls: dict[float, np.ndarray]
    z_c: float
    chosen: int | None

    def rows(self) -> list[dict]:
        """result.json ``slices[]``."""
        from softgrasp.stages.edge_filter import Edges
        from softgrasp.stages.evaluate import Metrics
        from softgrasp.stages.grasp_score import Grasp

        kinds = {"edges": Edges, "grasp": Grasp, "metrics": Metrics}
        return [slice_row(s, kinds) for s in self.slices]

    def per_slice(self) -> list[dict]:
        """result.json ``grasp.per_slice[]``: each slice's J, its height term, θ, and whether the hand reaches it."""
        from softgrasp.stages.grasp_score import Grasp

        out = []
        for s in self.slices:
            g = s.last(Grasp)
            out.append({"z_mm": s.z_mm, "J": None if g is None else g.choice.J,
                        "J_height": None if g is None else height_term(g, s.z_mm, self.z_c),
                        "theta_deg": None if g is None else g.choice.theta_deg, "reachable": not s.unreachable})
        return out


def score_slices(stages: list, sil: Silhouettes, ctx: RunContext, timed) -> Scored:
    """Run ``stages`` (the run stages before the execute stage) on each height's views and choose.

    Up to the grasp score (the stage named ``grasp_score``) on every slice first, since the lean
    term needs every slice's hull; then the grasp score and what follows it on each; the hand's
    reach and the least J + :func:`height_term` choose the slice.
    """
    from softgrasp.stages.edge_filter import Edges
    from softgrasp.stages.grasp_score import Grasp

    zs = slice_heights(sil)
    score_at = next((k for k, st in enumerate(stages) if getattr(st, "name", "") == "grasp_score"), len(stages))
    slices = [Slice(z, split(sil, z), slice_context(ctx, z)) for z in zs]
    for s in slices:
        run_slice(s, stages[:score_at], timed)
    hulls = {s.z_mm: np.asarray(s.last(Edges).hull.vertices) for s in slices
             if s.error is None and s.last(Edges) is not None}
    top = top_of(ctx, zs)
    for s in slices:
        if s.error is not None:
            continue
        s.ctx.lean = (lambda u, z=s.z_mm: lean_deg(z, hulls, u)) if s.z_mm in hulls else None
        run_slice(s, stages[score_at:], timed)
        if ctx.hand is not None:
            ok, why = reachable(s.z_mm, top, ctx.hand)
            s.unreachable = "" if ok else why
    for s in slices:  # what each slice's stages said, with its height
        ctx.notes.extend(f"slice z {s.z_mm:g} mm: {n}" for n in s.ctx.notes)
    z_c = mass_centre_z({z: abs(polygon_area(h)) for z, h in hulls.items()}, top) if hulls else top / 2
    return Scored(slices, hulls, z_c, choose(slices, Grasp, z_c))


def polygon_area(v: np.ndarray) -> float:
    """A polygon's signed area (shoelace; positive counter-clockwise), mm²."""
    x, y = v[:, 0], v[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def true_stack(truth, step_mm: float = 5.0) -> list[tuple[float, np.ndarray]]:
    """The true object (a slice's ``whole``) sliced every ``step_mm`` (the convex hull of each section,
    CCW), for the recording's true stack; [] without one."""
    from shapely.geometry import MultiPoint
    from shapely.geometry.polygon import orient

    whole = getattr(truth, "whole", None)
    if whole is None:
        return []
    out = []
    for z in np.linspace(0.0, whole.height_mm, int(whole.height_mm // step_mm) + 1):
        try:
            poly = whole.slice(float(z)).polygon
        except SoftgraspError:  # no section there (a cone's apex)
            continue
        out.append((float(z), np.asarray(orient(MultiPoint(poly).convex_hull, 1.0).exterior.coords)[:-1]))
    return out


def true_mesh(truth) -> tuple[np.ndarray, np.ndarray] | None:
    """The true object's convex pieces (a slice's ``whole``: a simulated solid, or a dataset's
    truth.mesh) as one triangle mesh, (V, 3) world mm and (T, 3), for the recording; None without."""
    from softgrasp.solids import piece_meshes

    whole = getattr(truth, "whole", None)
    pieces = [] if whole is None else piece_meshes(whole.solid)
    if not pieces:
        return None
    verts, tris, base = [], [], 0
    for V, T in pieces:
        verts.append(V)
        tris.append(T + base)
        base += len(V)
    return np.concatenate(verts), np.concatenate(tris)
