"""Next-best-view capture: what the silhouettes still allow, what that leaves of the grasp, where to look next.

Pure functions; the loop that uses them is ``softgrasp.pipeline._nbv`` (``capture.policy=nbv``).

**The two bounds.**  The object K is convex and every silhouette line touches it.  Outer bound: the
visual hull H.  Inner bound: each line ℓ touches K somewhere on its *touch arc* — the part of H's
boundary within ``tol`` of ℓ (H lies on one side of every line; the arc is contiguous).  For any
choice of one touch point per arc, K contains their convex hull, so K contains the intersection of
all such hulls.  A point x of H is outside one of them exactly when some open boundary arc (a, b)
that contains no touch arc whole lies beyond the chord ab from x; so the sure region is

    I = H ∩ ⋂_i { left of the chord from a_i to b_i },  a_i the start of touch arc i,
        b_i = a_i + min over arcs k starting after a_i of (their start - a_i + their length)

(arclength along H's boundary, counter-clockwise).  I is empty for a triangle hull (K may be a sliver
along an edge); where many lines pivot about a corner their touch arcs are short and I reaches it.
Where the edge filter called a corner real (the lines of 3 or more views pivot about one point,
within the line tolerance) that point is on K: I is then the convex hull of the chord region and the
real corners.  I's vertices within ``corner_mm`` of a real hull vertex are real, the others fake (smooth).

**The decision bound.**  Take each bound shape S as if it were the truth and evaluate the chosen grasp
on it with the metrics' own rule (:func:`softgrasp.stages.evaluate.grasp_metrics`, its optima the
minima within j_tol of the least): its J-regret r_S and its angle e_S to the nearest of S's optima.
The shapes: H (with the run's real/fake decisions); H with every undecided corner (an edge-filter
cluster called fake that turns by at least ``min_turn_deg``: the ones the score aims at) called real
(the filter may have missed a corner); I; the shape halfway between them; and, for each undecided
corner, H with its vertices cut off (the convex hull of I and H's other vertices: the corner may not
be there).  ``J_bound = max_S r_S``, ``theta_bound_deg =
max_S e_S``; ``J_spread = |J_H - J_I|`` of the chosen line is reported.  This is a stated
estimate, not a proof: the truth lies between the bounds but J is not monotone between shapes, and
a corner that may or may not be there is what moves the grasp most (with H, I and the halfway shape
alone, a hexagon seen by the four first views stopped with a bound of 0.008 and a true regret of
0.50).  Where the method itself cannot see the truth (a blunt corner no view count calls real), the
bound does not know it either: ``scripts/nbv_study.py`` counts the runs that stopped above their own bound, and
compares them with uniform n=36.  J is *flat* when, on every shape, half the directions or more are
within j_tol of the best (a circle): then the angle is no decision.

**The stop rule.**  Stop when ``J_bound <= capture.stop.j_tol`` and (``theta_bound_deg <=
capture.stop.theta_tol_deg`` or J is flat); or, not settled, when the best candidate scores below
``capture.stop.min_score_mm`` (no view left can cut near the contacts or an undecided corner: the
bound is where these views can take it); or at ``capture.max_views``.  Without a grasp yet (none
feasible on the views so far) every candidate scores 0 and the one farthest in bearing from the views
taken is next, up to ``capture.max_views``: more views may make one feasible.
Without an inner bound (I empty or of no area) nothing is settled.

**The candidate score.**  From a candidate camera centre a, the new view's two silhouette lines lie
between the tangents from a to H (no change) and the tangents from a to I (the deepest cut K allows).
A candidate scores how far those deepest cuts reach past what the grasp depends on:

    score(a) = Σ_targets w_t · max(0, depth of t beyond a tangent from a to I)  +  0.1 · (deepest hull vertex beyond one)

targets: the chosen contacts c1, c2 (w = 1) and the undecided hull vertices (fake, turning by at
least ``min_turn_deg``: a corner the views have not resolved; w = 0.5).  Without an inner bound the
hull's centroid stands for I.  The best-scoring candidate is taken (ties: the one farthest in bearing
from the views taken).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["touch_arcs", "inner_bound", "clip_halfplane", "BoundShape", "decision_bound", "score_candidates",
           "stop_test", "spread_indices", "undecided_corners", "undecided_vertices", "corner_points",
           "polygon_area"]

#: weights of the score's targets: a chosen contact, an undecided vertex, the hull's deepest cut
W_CONTACT, W_UNDECIDED, W_HULL = 1.0, 0.5, 0.1
#: J is flat (the angle is no decision) where, on every bound shape, at least this fraction of all
#: directions is within j_tol of the optimum (a circle: all of them)
FLAT_FRACTION = 0.5
#: an inner bound with less area than this fraction of the hull's is none
MIN_INNER_FRACTION = 1e-3
#: mm: neighbouring fake hull vertices this close whose turns add up to min_turn_deg are one undecided
#: corner (:func:`undecided_corners`).  Measured (scripts/nbv_study.py, noise=paper, seeds 0-2): the runs
#: that settle above their own bound by > 0.005, 2 / 1 / 1 -> 1 / 1 / 1 (random polygon 2 at seed 0 then
#: stalls at 9 views, its bound 0.019, and says so); nbv beats uniform at equal views in 62 / 69 / 62 %
#: -> 69 / 69 / 62 %; noise=none unchanged.  3 mm left random polygon 2 as it was, 8 mm measured as 5.
SPLIT_CORNER_MM = 5.0


def spread_indices(n_total: int, k: int) -> list[int]:
    """k positions spread evenly over n_total candidates: floor(j * n_total / k)."""
    return [j * n_total // k for j in range(k)]


def polygon_area(P: np.ndarray) -> float:
    """Signed area (CCW positive) of a polygon (K, 2)."""
    if len(P) < 3:
        return 0.0
    x, y = P[:, 0], P[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def touch_arcs(V: np.ndarray, lines: np.ndarray, tol: float) -> np.ndarray:
    """(k, 2): start and length (arclength, mm, from V[0] counter-clockwise) of each line's touch arc on
    the CCW convex polygon V: its boundary within ``tol`` of the line.  Lines farther than tol from V, or
    within tol of all of it, give none."""
    V = np.asarray(V, float)
    m = len(V)
    e = np.roll(V, -1, axis=0) - V
    L = np.hypot(e[:, 0], e[:, 1])
    s0 = np.concatenate([[0.0], np.cumsum(L)[:-1]])
    P = float(L.sum())
    if m < 3 or P <= 0 or not len(lines):
        return np.zeros((0, 2))
    d = lines[:, 2:] / np.hypot(lines[:, 2], lines[:, 3])[:, None]
    w = V[None, :, :] - lines[:, None, :2]
    dist = np.abs(d[:, None, 0] * w[..., 1] - d[:, None, 1] * w[..., 0])  # (k, m)
    near = dist <= tol
    out = []
    for r in range(len(lines)):
        nr = near[r]
        if not nr.any() or nr.all():
            continue
        i = int(np.flatnonzero(nr & ~np.roll(nr, 1))[0])  # first vertex of the run
        j = int(np.flatnonzero(nr & ~np.roll(nr, -1))[0])  # its last
        dr = dist[r]
        ip = (i - 1) % m
        t = (dr[ip] - tol) / max(dr[ip] - dr[i], 1e-300)
        start = s0[ip] + np.clip(t, 0, 1) * L[ip]
        jn = (j + 1) % m
        t = (tol - dr[j]) / max(dr[jn] - dr[j], 1e-300)
        end = s0[j] + np.clip(t, 0, 1) * L[j]
        out.append((start % P, (end - start) % P))
    return np.asarray(out, float).reshape(-1, 2)


def _at(V: np.ndarray, pos: np.ndarray) -> np.ndarray:
    """Boundary points of V at arclengths ``pos`` (mod the perimeter)."""
    e = np.roll(V, -1, axis=0) - V
    L = np.hypot(e[:, 0], e[:, 1])
    s0 = np.concatenate([[0.0], np.cumsum(L)])
    pos = np.asarray(pos, float) % s0[-1]
    k = np.clip(np.searchsorted(s0, pos, side="right") - 1, 0, len(V) - 1)
    return V[k] + ((pos - s0[k]) / np.where(L[k] > 0, L[k], 1.0))[:, None] * e[k]


def clip_halfplane(P: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The part of the convex polygon P (CCW) left of the directed line a -> b (Sutherland–Hodgman)."""
    if not len(P):
        return P
    ab = b - a
    side = ab[0] * (P[:, 1] - a[1]) - ab[1] * (P[:, 0] - a[0])
    if np.all(side >= 0):
        return P
    if np.all(side <= 0):
        return np.zeros((0, 2))
    out = []
    n = len(P)
    for k in range(n):
        p, q, sp, sq = P[k], P[(k + 1) % n], side[k], side[(k + 1) % n]
        if sp >= 0:
            out.append(p)
        if (sp >= 0) != (sq >= 0):
            out.append(p + (sp / (sp - sq)) * (q - p))
    return np.asarray(out, float).reshape(-1, 2)


def inner_bound(V: np.ndarray, lines: np.ndarray, tol: float, sure: np.ndarray | None = None) -> np.ndarray:
    """The sure region I (module docstring) of a convex object with hull V (CCW) and silhouette
    ``lines`` (x0, y0, dx, dy) known to ``tol`` mm: a CCW polygon (K, 2), (0, 2) when empty.
    ``sure``: points known to be on the object (the real corners: lines of 3 or more views pivot
    there), added to I by its convex hull with them."""
    I = _chord_bound(np.asarray(V, float), lines, tol)
    sure = np.zeros((0, 2)) if sure is None else np.asarray(sure, float).reshape(-1, 2)
    if not len(sure):
        return I
    from shapely.geometry import MultiPoint
    from shapely.geometry.polygon import orient

    hull = MultiPoint([tuple(p) for p in np.vstack([I, sure])]).convex_hull
    if hull.geom_type != "Polygon" or hull.area <= 0:
        return I
    return np.asarray(orient(hull, 1.0).exterior.coords)[:-1]


def _chord_bound(V: np.ndarray, lines: np.ndarray, tol: float) -> np.ndarray:
    """I from the touch arcs alone (the chords' half-planes clipped from V)."""
    arcs = touch_arcs(V, np.asarray(lines, float).reshape(-1, 4), tol)
    if len(arcs) < 3:
        return np.zeros((0, 2))
    e = np.roll(V, -1, axis=0) - V
    P = float(np.hypot(e[:, 0], e[:, 1]).sum())
    a = arcs[:, 0]
    delta = (a[None, :] - a[:, None]) % P  # start of arc k after the start of arc i
    after = delta > 1e-9 * P
    reach = np.where(after, delta + arcs[None, :, 1], np.inf)
    b = a + reach.min(axis=1)
    keep = np.isfinite(b) & (b - a < P * (1 - 1e-9))
    if not keep.all():
        return np.zeros((0, 2))  # an arc containing no other's start over the whole boundary: no bound
    A, B = _at(V, a), _at(V, b)
    inner = V.copy()
    for p, q in zip(A, B):
        if np.hypot(*(q - p)) < 1e-9:
            continue
        inner = clip_halfplane(inner, p, q)
        if len(inner) < 3:
            return np.zeros((0, 2))
    return inner


@dataclass
class BoundShape:
    """A bound shape as the metrics read a truth: polygon (CCW), corners (real flags), centroid, shape."""

    polygon: np.ndarray
    corners: np.ndarray
    centroid: np.ndarray = field(init=False)
    shape: object = field(init=False)

    def __post_init__(self):
        from shapely.geometry import Polygon

        self.shape = Polygon(self.polygon)
        c = self.shape.centroid
        self.centroid = np.array([c.x, c.y])


def _inner_flags(inner: np.ndarray, real_points: np.ndarray, corner_mm: float) -> np.ndarray:
    if not len(real_points) or not len(inner):
        return np.zeros(len(inner), bool)
    d = np.linalg.norm(inner[:, None, :] - np.asarray(real_points)[None, :, :], axis=2)
    return d.min(axis=1) <= corner_mm


def decision_bound(choice, hull_vertices: np.ndarray, is_real: np.ndarray, inner: np.ndarray, crit,
                   corner_mm: float, j_tol: float, undecided: list[np.ndarray] | None = None) -> dict:
    """How much the chosen grasp (a GraspResult) can still change between the outer bound (the hull with
    its real/fake decisions) and the inner bound ``inner`` (module docstring).  ``undecided``: the hull
    vertex indices of each undecided corner (:func:`undecided_corners`, the ones the score aims at too).
    Infinite without an inner bound.  Keys: J_bound, theta_bound_deg, J_spread, flat,
    inner_area_fraction, per-shape values."""
    from softgrasp.stages.evaluate import grasp_metrics, truth_lines

    H = np.asarray(hull_vertices, float)
    real = np.asarray(is_real, bool)
    a_h = polygon_area(H)
    a_i = polygon_area(inner) if len(inner) >= 3 else 0.0
    out = {"J_bound": float("inf"), "theta_bound_deg": float("inf"), "J_spread": float("inf"), "flat": False,
           "inner_area_fraction": float(a_i / a_h) if a_h > 0 else 0.0}
    if a_h <= 0 or a_i < MIN_INNER_FRACTION * a_h:
        return out
    k1, k2 = float(crit.k1), float(crit.k2)
    mid = _between(H, inner, H[real])
    shapes = {"outer": BoundShape(H, real), "inner": BoundShape(inner, _inner_flags(inner, H[real], corner_mm)),
              "between": BoundShape(mid, _inner_flags(mid, H[real], corner_mm))}
    groups = [np.asarray(g, int) for g in (undecided or []) if len(g)]
    if groups:  # the edge filter may have missed a corner: the hull with every undecided one real
        mask = np.zeros(len(H), bool)
        mask[np.concatenate(groups)] = True
        shapes["outer, undecided real"] = BoundShape(H, real | mask)
    for name, P in _corner_shapes(H, inner, groups).items():
        shapes[name] = BoundShape(P, _inner_flags(P, H[real], corner_mm))
    import shapely

    phi = np.arange(360) * np.pi / 360
    res = {}
    for name, S in shapes.items():
        try:
            m = grasp_metrics(choice, S, k1, k2, crit, corner_mm, tol_J=j_tol)
        except Exception:  # noqa: BLE001 - a degenerate bound shape: nothing settled
            return out
        scale = float(shapely.minimum_bounding_radius(S.shape)) if crit.normalize else 1.0
        J = truth_lines(S.polygon, S.corners, S.centroid, phi, k1, k2, scale, corner_mm)["J"]
        res[name] = {"J_regret": m["J_regret"], "theta_error_deg": m["grasp_theta_error_deg"],
                     "J_chosen": m["J_true_chosen"], "J_range": float(np.max(J) - m["J_true_optimum"]),
                     "near_optimal_fraction": float(np.mean(J <= m["J_true_optimum"] + j_tol))}
    spread = abs(res["outer"]["J_chosen"] - res["inner"]["J_chosen"])
    out.update(J_bound=max(r["J_regret"] for r in res.values()),
               theta_bound_deg=max(r["theta_error_deg"] for r in res.values()), J_spread=spread,
               flat=all(r["near_optimal_fraction"] >= FLAT_FRACTION for r in res.values()), shapes=res)
    return out


def _corner_shapes(H: np.ndarray, inner: np.ndarray, groups: list[np.ndarray]) -> dict[str, np.ndarray]:
    """The shapes one undecided corner makes: for each undecided corner (``groups``: its hull vertex
    indices, a corner split over a cluster of vertices being one), ``cut v``: H without those vertices
    (the convex hull of I and H's other vertices), convex, inside H and around I.  (The
    opposite, I with v alone, puts a spike on a smooth object's bound that its lines rule out: a circle
    at 36 views would never settle.)  Only shapes with area are returned."""
    from shapely.geometry import MultiPoint
    from shapely.geometry.polygon import orient

    def hull(pts: np.ndarray) -> np.ndarray | None:
        g = MultiPoint([tuple(p) for p in pts]).convex_hull
        return np.asarray(orient(g, 1.0).exterior.coords)[:-1] if g.geom_type == "Polygon" and g.area > 0 else None

    out = {}
    for g in groups:
        P = hull(np.vstack([inner, np.delete(H, g, axis=0)]))
        if P is not None:
            out["cut " + ",".join(str(int(j)) for j in g)] = P
    return out


def _between(H: np.ndarray, inner: np.ndarray, corners: np.ndarray, k: int = 360) -> np.ndarray:
    """A convex shape halfway between the bounds: along k rays from I's centroid, the point halfway
    between I's and H's boundary, with the real corners (on both bounds) kept; their convex hull."""
    from shapely.geometry import MultiPoint
    from shapely.geometry.polygon import orient

    from softgrasp.stages.grasp_score import polar_radius

    c = np.mean(inner, axis=0)
    th = np.arange(k) * 2 * np.pi / k
    r = 0.5 * (polar_radius(H, c, th) + polar_radius(inner, c, th))
    pts = np.vstack([c + r[:, None] * np.stack([np.cos(th), np.sin(th)], 1), corners.reshape(-1, 2)])
    return np.asarray(orient(MultiPoint([tuple(p) for p in pts]).convex_hull, 1.0).exterior.coords)[:-1]


def stop_test(bound: dict, j_tol: float, theta_tol_deg: float) -> tuple[bool, str]:
    """(settled, why): the stop rule of the module docstring on a :func:`decision_bound`."""
    jb, tb = bound["J_bound"], bound["theta_bound_deg"]
    if not np.isfinite(jb):
        return False, "no inner bound yet"
    if jb > j_tol:
        return False, f"J bound {jb:.4g} > j_tol {j_tol:g}"
    if bound.get("flat"):  # first: where every direction is as good, no angle is a decision to report
        return True, (f"settled on J alone: J bound {jb:.4g} <= j_tol {j_tol:g}; J is flat (within j_tol of the best over "
                      f"{FLAT_FRACTION:.0%} or more of the directions on every bound shape), so the angle (bound {tb:.3g}°) is no decision")
    if tb <= theta_tol_deg:
        return True, (f"settled: J bound {jb:.4g} <= j_tol {j_tol:g} and angle bound {tb:.3g}° <= "
                      f"theta_tol_deg {theta_tol_deg:g}")
    return False, f"angle bound {tb:.3g}° > theta_tol_deg {theta_tol_deg:g}"


def undecided_corners(n_vertices: int, evidence, min_turn_deg: float = 10.0, vertices: np.ndarray | None = None
                      ) -> list[np.ndarray]:
    """The undecided corners, each as its hull vertex indices: the edge filter's clusters called fake
    that turn by at least ``min_turn_deg`` (a corner the views have not resolved, or a curve's crossing
    that more views would show as one).  The score aims at them and the decision bound cuts them.

    With the hull's ``vertices`` (n, 2), also each run of neighbouring fake vertices that turn by less
    than ``min_turn_deg`` one by one but by at least that together within :data:`SPLIT_CORNER_MM` of
    the run's first vertex: with few views the hull can spread one corner over two vertices (on random
    polygon 2, a 13.9° corner at 7 views: 9.9° and 4.0°, 4.2 mm apart), and neither alone is undecided."""
    groups: dict[int, list[int]] = {}
    for ev in evidence or ():
        if not ev.real and ev.turn_deg >= min_turn_deg and ev.index < n_vertices:
            groups.setdefault(int(ev.cluster), []).append(int(ev.index))
    out = [np.array(sorted(g), int) for _, g in sorted(groups.items())]
    if vertices is not None and evidence:
        out += _split_corners(np.asarray(vertices, float), evidence, min_turn_deg)
    return out


def _split_corners(V: np.ndarray, evidence, min_turn_deg: float) -> list[np.ndarray]:
    """The runs of :func:`undecided_corners`' second kind, in the hull's (counter-clockwise) order, each
    vertex in one run at most; a cluster's turn counted once however many of its vertices are in it."""
    n = len(V)
    by = {int(ev.index): ev for ev in evidence if ev.index < n}
    weak = {i for i, ev in by.items() if not ev.real and ev.turn_deg < min_turn_deg}
    out, used = [], set()
    for i in sorted(weak):
        if i in used:
            continue
        run, clusters, turn, j = [], set(), 0.0, i
        while j in weak and j not in used and j not in run and float(np.linalg.norm(V[j] - V[i])) <= SPLIT_CORNER_MM:
            run.append(j)
            if int(by[j].cluster) not in clusters:
                clusters.add(int(by[j].cluster))
                turn += float(by[j].turn_deg)
            if turn >= min_turn_deg and len(run) >= 2:
                out.append(np.array(sorted(run), int))
                used.update(run)
                break
            j = (j + 1) % n
    return out


def corner_points(hull_vertices: np.ndarray, groups: list[np.ndarray]) -> np.ndarray:
    """(u, 2): the hull vertices of the corners ``groups`` (each its vertex indices)."""
    H = np.asarray(hull_vertices, float)
    return H[np.concatenate(groups)].reshape(-1, 2) if groups else np.zeros((0, 2))


def undecided_vertices(hull_vertices: np.ndarray, evidence, min_turn_deg: float = 10.0) -> np.ndarray:
    """(u, 2): the hull vertices of the undecided corners (:func:`undecided_corners`)."""
    return corner_points(hull_vertices, undecided_corners(len(hull_vertices), evidence, min_turn_deg, hull_vertices))


def _tangents(apexes: np.ndarray, P: np.ndarray, centre: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The two tangent directions (K, 2, 2) from each apex to the point set P, and the outward normals
    (K, 2, 2) of those lines (pointing away from P)."""
    to_c = centre[None, :] - apexes
    base = np.arctan2(to_c[:, 1], to_c[:, 0])
    w = P[None, :, :] - apexes[:, None, :]
    ang = (np.arctan2(w[..., 1], w[..., 0]) - base[:, None] + np.pi) % (2 * np.pi) - np.pi
    lo, hi = base + ang.min(axis=1), base + ang.max(axis=1)
    dirs = np.stack([np.stack([np.cos(lo), np.sin(lo)], -1), np.stack([np.cos(hi), np.sin(hi)], -1)], 1)
    # the line at lo has P to its left (CCW of it): outward is its right; the one at hi, its left
    nrm = np.stack([np.stack([dirs[:, 0, 1], -dirs[:, 0, 0]], -1), np.stack([-dirs[:, 1, 1], dirs[:, 1, 0]], -1)], 1)
    return dirs, nrm


def score_candidates(apexes: np.ndarray, hull_vertices: np.ndarray, inner: np.ndarray, contacts: np.ndarray,
                     undecided: np.ndarray) -> np.ndarray:
    """The score (mm) of each candidate camera centre (K, 2): module docstring."""
    apexes = np.asarray(apexes, float).reshape(-1, 2)
    H = np.asarray(hull_vertices, float)
    P = np.asarray(inner, float) if len(inner) >= 3 else np.mean(H, axis=0, keepdims=True)
    centre = P.mean(axis=0)
    _, nrm = _tangents(apexes, P, centre)

    def depth(T: np.ndarray) -> np.ndarray:  # (K, t): the deepest cut's reach past each target
        if not len(T):
            return np.zeros((len(apexes), 0))
        w = T[None, :, :] - apexes[:, None, :]
        d = np.einsum("kst,kpt->ksp", nrm, w)  # (K, 2 sides, t)
        return np.maximum(d, 0.0).max(axis=1)

    s = W_CONTACT * depth(np.asarray(contacts, float).reshape(-1, 2)).sum(axis=1)
    s += W_UNDECIDED * depth(np.asarray(undecided, float).reshape(-1, 2)).sum(axis=1)
    s += W_HULL * depth(H).max(axis=1)
    return s
