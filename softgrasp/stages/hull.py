"""Hull: the 2-D visual hull, the intersection of every view's silhouette wedge."""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import shapely
from shapely.geometry import Polygon

from softgrasp.errors import StageError
from softgrasp.stages.base import RunContext, RunStage, register
from softgrasp.stages.cones import Cone, Silhouettes, wedge_polygons
from softgrasp.stages.segment.redness import NO_RED_HINT

__all__ = ["Hull", "PolygonHull", "visual_hull", "ccw_vertices", "hull_of_shape"]


@dataclass
class Hull:
    polygon: Polygon
    vertices: np.ndarray  # (m, 2) CCW, world mm, not closed
    centroid: np.ndarray  # (2,) area centroid p_g
    lines: np.ndarray  # (2n, 4) every silhouette line (x0, y0, dx, dy)
    line_views: np.ndarray  # (2n,) view of each line
    source: Any = field(default=None, repr=False)  # the Silhouettes it was built from (None: not from views)

    @property
    def area(self) -> float:
        return float(self.polygon.area)


def ccw_vertices(poly: Polygon, dup_mm: float = 1e-6, sin_tol: float = 1e-9) -> np.ndarray:
    """Exterior vertices, CCW, without the closing repeat, near-duplicates or collinear points.

    Many silhouette lines pass through a true corner, so the intersection repeats it
    at micrometre-scale distances: duplicates go first, then vertices whose turn has
    a sine below ``sin_tol`` (a relative test, so a corner between two nearly
    coincident copies is not mistaken for a straight run).
    """
    poly = shapely.orient_polygons(shapely.remove_repeated_points(poly, tolerance=dup_mm))
    return _drop_straight(np.asarray(poly.exterior.coords)[:-1], sin_tol)


def _drop_straight(v: np.ndarray, sin_tol: float = 1e-9) -> np.ndarray:
    """``v`` (m, 2) CCW without the vertices whose turn has a sine below ``sin_tol``, one at a time."""
    while len(v) > 3:
        e_out = np.diff(v, axis=0, append=v[:1])  # v[i+1] - v[i], cyclically
        e_in = np.concatenate([e_out[-1:], e_out[:-1]])
        cross = e_in[:, 0] * e_out[:, 1] - e_in[:, 1] * e_out[:, 0]
        sin = cross / (np.linalg.norm(e_in, axis=1) * np.linalg.norm(e_out, axis=1))
        straight = np.abs(sin) < sin_tol
        if not straight.any():
            break
        v = np.delete(v, int(np.flatnonzero(straight)[0]), axis=0)
    return v


def _cone_arrays(cones: list[Cone]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(n, 2) apexes, entering and leaving directions of ``cones``: three arrays made from lists of the
    cones' (2,) arrays (unpacking each into numpy scalars cost three times as much)."""
    apex, d_s, d_e = (np.array([getattr(c, key) for c in cones], float).reshape(-1, 2)
                      for key in ("apex", "dir_s", "dir_e"))
    return apex, d_s, d_e


def halfplanes(apex: np.ndarray, d_s: np.ndarray, d_e: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Every wedge (apexes and entering/leaving directions, (n, 2) each) as two half-planes N·x <= c
    (world mm): (2n, 2) outward unit normals and (2n,) offsets, the entering line of each view then
    its leaving one (Hull.lines' order).  The wedge runs counter-clockwise from dir_e to dir_s: left
    of the leaving ray, right of the entering one."""
    N = np.empty((2 * len(apex), 2))
    N[0::2, 0], N[0::2, 1] = -d_s[:, 1], d_s[:, 0]  # right of dir_s
    N[1::2, 0], N[1::2, 1] = d_e[:, 1], -d_e[:, 0]  # left of dir_e
    c = np.einsum("ij,ij->i", N, np.repeat(apex, 2, axis=0))
    return N, c


def _inside_point(apex: np.ndarray, d_s: np.ndarray, d_e: np.ndarray) -> np.ndarray:
    """A point near every wedge's bisector (least squares): inside the hull of views around an object."""
    b = d_s + d_e
    b /= np.hypot(b[:, 0], b[:, 1])[:, None]
    nb = np.stack([b[:, 1], -b[:, 0]], axis=1)  # each bisector's normal
    M = nb.T @ nb
    if abs(np.linalg.det(M)) < 1e-12 * max(np.trace(M), 1.0) ** 2:  # the bisectors are parallel
        return np.full(2, np.nan)
    return np.linalg.solve(M, nb.T @ np.einsum("ij,ij->i", nb, apex))


def _halfplane_intersection(N: np.ndarray, c: np.ndarray, p: np.ndarray) -> np.ndarray | None:
    """The vertices (m, 2), CCW, of {x : N·x <= c}, given a point ``p`` strictly inside every
    half-plane; None when the intersection is unbounded, or when the duals' hull is not one this
    can read (the caller then asks GEOS).

    By polar duality about p, the half-plane N_i·(x - p) <= s_i (s_i > 0) is the point N_i / s_i, and
    the intersection's edges are the lines whose points are vertices of those points' convex hull, in
    the hull's counter-clockwise order (one GEOS convex hull of 2n points, instead of 2n - 1 polygon
    overlays).  Each vertex is then solved from its two lines themselves, so the duality's divisions
    do not reach the coordinates.
    """
    slack = c - N @ p
    q = N / slack[:, None]
    # (GEOS's hull of points given twice, a view repeated, can come back as a ring through every copy,
    # turning both ways: the test below and the caller's check of the vertices send it to the overlay)
    ring = shapely.convex_hull(shapely.multipoints(q))
    if ring.geom_type != "Polygon":  # all the lines' duals on one line: no closed intersection
        return None
    hq = np.asarray(shapely.orient_polygons(ring).exterior.coords)
    # the origin (p) strictly inside the dual hull, or p's polar is not closed: unbounded
    if not (hq[:-1, 0] * hq[1:, 1] - hq[:-1, 1] * hq[1:, 0] > 0).all():
        return None
    hq = hq[:-1]
    # the hull's points are the input's own coordinates: look their lines up
    same = (hq[:, None, 0] == q[None, :, 0]) & (hq[:, None, 1] == q[None, :, 1])
    if not same.any(axis=1).all():
        return None
    idx = np.argmax(same, axis=1)
    order = np.arange(1, len(idx) + 1) % len(idx)
    Na, ca = N[idx], c[idx]
    Nb, cb = Na[order], ca[order]
    det = Na[:, 0] * Nb[:, 1] - Na[:, 1] * Nb[:, 0]
    x = (ca * Nb[:, 1] - cb * Na[:, 1]) / det
    y = (Na[:, 0] * cb - Nb[:, 0] * ca) / det
    return np.stack([x, y], axis=1)


_NO_COMMON_AREA = ("the silhouette cones have no common area (inconsistent poses, calibration, or a "
                   "different object in some views)")
_UNBOUNDED = ("the visual hull is not bounded by the views (are the cameras all on one side of the "
              "object?)")


def _geos_hull(cones: list[Cone], reach: float) -> np.ndarray:
    """The wedges' intersection by GEOS (each truncated at ``reach``): CCW vertices, cleaned.  The
    path when no point inside every wedge was found (an empty intersection says so) or the duals'
    hull could not be read."""
    inter = shapely.intersection_all(wedge_polygons(cones, reach))
    if inter.is_empty or inter.area <= 1e-9:
        raise StageError("hull", _NO_COMMON_AREA)
    if inter.geom_type != "Polygon":
        inter = max(shapely.get_parts(inter), key=lambda g: g.area)
    return ccw_vertices(inter)


def visual_hull(cones: list[Cone]) -> Hull:
    """Intersect the wedges of ``cones`` (at least 3); raise StageError when they miss.

    The vertices are counter-clockwise from the lowest one (least y, then least x), micrometre
    repeats and collinear points removed (:func:`ccw_vertices`).
    """
    if len(cones) < 3:
        raise StageError("hull", f"need at least 3 views, got {len(cones)}")
    apexes, d_s, d_e = _cone_arrays(cones)
    reach = 20.0 * (float(np.ptp(apexes, axis=0).max()) + 1.0)
    N, c = halfplanes(apexes, d_s, d_e)
    p = _inside_point(apexes, d_s, d_e)
    verts = None
    if np.isfinite(p).all() and (c - N @ p > 1e-9 * reach).all():
        raw = _halfplane_intersection(N, c, p)
        if raw is not None:
            verts = ccw_vertices(Polygon(raw)) if np.isfinite(raw).all() else raw
            # every vertex inside every half-plane (to rounding), or it is not the intersection
            if not (np.isfinite(verts).all() and (N @ verts.T <= c[:, None] + 1e-9 * reach).all()):
                verts = None
    if verts is None:  # no point inside every wedge found, or the duals' hull unreadable: GEOS's overlay
        verts = _geos_hull(cones, reach)
    if np.linalg.norm(verts - apexes.mean(axis=0), axis=1).max() > 0.25 * reach:
        # far beyond the cameras: nothing closes the hull on some side
        raise StageError("hull", _UNBOUNDED)
    first = int(np.lexsort((verts[:, 0], verts[:, 1]))[0])
    verts = np.concatenate([verts[first:], verts[:first]])
    poly = Polygon(verts)
    if not poly.area > 1e-9:
        raise StageError("hull", _NO_COMMON_AREA)
    cen = poly.centroid
    lines = np.empty((2 * len(cones), 4))
    lines[:, :2] = np.repeat(apexes, 2, axis=0)
    lines[0::2, 2:], lines[1::2, 2:] = d_s, d_e
    views = np.repeat([cc.view for cc in cones], 2)
    return Hull(polygon=poly, vertices=verts, centroid=np.array([cen.x, cen.y]), lines=lines, line_views=views)


def hull_of_shape(vertices: np.ndarray, centroid: np.ndarray) -> Hull:
    """A "hull" that is a known polygon (the oracle's exact cross-section): no silhouette lines."""
    v = np.asarray(vertices, float)
    return Hull(polygon=Polygon(v), vertices=v, centroid=np.asarray(centroid, float),
                lines=np.zeros((0, 4)), line_views=np.zeros(0, int))


_NUMBER = re.compile(r"\d+(?:\.\d+)?")


def skip_reasons(sil: Silhouettes) -> list[tuple[str, list[int]]]:
    """The skipped views grouped by reason (the stage's message without its "stage, view i: "),
    most common first: [(reason, [view, ...]), ...].

    Reasons that differ only in their numbers (what a stage measured in each view: "over 95 % of
    the image", "over 97 % ...") are one reason, each number given as its range over the views
    ("over 95–97 % ...")."""
    groups: dict[str, list[tuple[int, list[str]]]] = {}
    for v in sil.views:
        if v.status == "used":
            continue
        why = str(v.error or "skipped")
        head = f", view {v.index}: "
        why = why.split(head, 1)[-1] if head in why else why
        groups.setdefault(_NUMBER.sub("\0", why), []).append((v.index, _NUMBER.findall(why)))
    out = []
    for template, items in groups.items():
        pieces = template.split("\0")
        text = pieces[0]
        for k, piece in enumerate(pieces[1:]):
            text += _span([nums[k] for _, nums in items]) + piece
        out.append((text, [i for i, _ in items]))
    return sorted(out, key=lambda kv: -len(kv[1]))


def _span(numbers: list[str]) -> str:
    """'95' for ['95', '95'], '95–97' for ['97', '95', '96'] (as written, smallest to largest)."""
    if len(set(numbers)) == 1:
        return numbers[0]
    values = [float(x) for x in numbers]
    return f"{numbers[values.index(min(values))]}–{numbers[values.index(max(values))]}"


#: what to try when no view shows an object on the scan circle (segment=redness's; each
#: segmentation says its own: ``Segmentation.no_object_hint``)
NO_OBJECT_HINT = NO_RED_HINT


def describe_skips(sil: Silhouettes) -> str:
    """The skipped views in one clause: each reason once, with how many of the views it hit, then
    what to try (the reason's own advice after its ": ", or the segmentation's when no view shows
    an object)."""
    n = len(sil.views)
    parts = []
    for why, views in skip_reasons(sil):
        which = "" if len(views) == n else f" (view{'s' if len(views) > 1 else ''} {_ranges(views)})"
        what, advice = _split_advice(why)
        parts.append(f"{what} in {len(views)} of {n} views{which}" + (f": {advice}" if advice else ""))
    text = "; ".join(parts)
    blind = [v for v in sil.views if v.status != "used" and "no object on the scan circle" in str(v.error or "")]
    if blind:
        text += ": " + (getattr(blind[0].segmentation, "no_object_hint", None) or NO_OBJECT_HINT)
    return text


_ADVICE = ("try ", "check ", "use ", "re-record", "record ", "set ", "is ", "are ", "was ")


def _split_advice(why: str) -> tuple[str, str]:
    """A reason's finding and its advice: split at the first ": " outside parentheses that starts
    advice (a question, or "try ...", "check ...", ...); "fake camera: no frame within 50 ms" is
    one finding (a device and what it said), not a finding and advice."""
    depth = 0
    for i, ch in enumerate(why):
        depth += (ch == "(") - (ch == ")")
        if depth == 0 and why.startswith(": ", i):
            tail = why[i + 2:]
            if tail.startswith(_ADVICE) or "?" in tail.split(";")[0]:
                return why[:i], tail
    return why, ""


def _ranges(views: list[int]) -> str:
    """[0, 1, 2, 5, 7, 8] -> '0-2, 5, 7, 8' (runs of three or more as ranges)."""
    runs, run = [], [views[0]]
    for v in views[1:]:
        if v == run[-1] + 1:
            run.append(v)
        else:
            runs.append(run)
            run = [v]
    runs.append(run)
    return ", ".join(f"{r[0]}-{r[-1]}" if len(r) > 2 else ", ".join(map(str, r)) for r in runs)


def _no_common_area_why(sil: Silhouettes) -> str:
    """What the views say about why their cones miss each other: every wedge turned the same way against
    its pose (the turn that makes them meet and agree, :func:`softgrasp.stages.checks.common_turn_deg`), or
    arcs of very different widths (a segmentation that found only part of the object in some views: a
    dark red prism under segment=redness, arcs of 1-8°), else the arcs' range."""
    from softgrasp.stages.checks import _median_arc_px, common_turn_deg, turn_says

    turn = common_turn_deg(sil.cones, 1.5)  # (checks.max_edge_gap_deg's default: the hull stage has no checks)
    if turn is not None:
        return turn_says(turn, meet=True)
    w = [float(v.scan.width_deg) for v in sil.used if getattr(v, "scan", None) is not None]
    if not w:
        return "check the poses and the camera's calibration"
    lo, hi = min(w), max(w)
    px = _median_arc_px(sil.used)
    if px is not None and px < 4.0:  # checks.min_arc_px's default: a few pixels, a fraction of one off
        return (f"the object spans only {px:.2g} px of the scan circle (the views' median): too "
                "small in the images for their silhouettes to meet; a closer camera (capture.path.radius_mm) or a "
                "larger image resolves it")
    if hi > 3.0 * lo:
        return (f"the views' arcs span {lo:.2g}° to {hi:.2g}° on the scan circle: a segmentation that finds only "
                "part of the object in some views does this (check the recording's segment/mask; try "
                "segment=background or segment=color)")
    return (f"the views' arcs span {lo:.2g}° to {hi:.2g}°: check what the segmentation finds (the recording's "
            "segment/mask), the poses and the camera's calibration")


def _too_few(sil: Silhouettes) -> str:
    """Why fewer than 3 views are usable, for the one-line error."""
    if any(v.status != "used" for v in sil.views):
        return describe_skips(sil)
    return (f"the capture gave only {sil.n_captured} view(s)"
            + (f" (capture.dataset={sil.dataset} has {sil.n_captured})" if sil.dataset else ""))


@register("hull", "polygon")
@dataclass
class PolygonHull(RunStage):
    """The visual hull: the intersection of every used view's silhouette wedge (a convex polygon)."""

    name = "hull"

    def __call__(self, sil: Silhouettes, ctx: RunContext) -> Hull:
        if len(sil.cones) < 3:
            raise StageError("hull", f"only {len(sil.cones)} usable views, need at least 3; {_too_few(sil)}")
        try:
            hull = visual_hull(sil.cones)
        except StageError as e:
            if str(e) != f"hull: {_NO_COMMON_AREA}":
                raise
            if not getattr(ctx, "explain", True):
                raise
            raise StageError("hull", f"{_NO_COMMON_AREA}; {_no_common_area_why(sil)}") from None
        hull.source = sil
        return hull
