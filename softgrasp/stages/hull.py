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
    v = np.asarray(poly.exterior.coords)[:-1]
    while len(v) > 3:
        e_in = v - np.roll(v, 1, axis=0)
        e_out = np.roll(v, -1, axis=0) - v
        cross = e_in[:, 0] * e_out[:, 1] - e_in[:, 1] * e_out[:, 0]
        sin = cross / (np.linalg.norm(e_in, axis=1) * np.linalg.norm(e_out, axis=1))
        straight = np.abs(sin) < sin_tol
        if not straight.any():
            break
        v = np.delete(v, int(np.flatnonzero(straight)[0]), axis=0)
    return v


def visual_hull(cones: list[Cone]) -> Hull:
    """Intersect the wedges of ``cones`` (at least 3); raise StageError when they miss."""
    if len(cones) < 3:
        raise StageError("hull", f"need at least 3 views, got {len(cones)}")
    apexes = np.array([c.apex for c in cones])
    reach = 20.0 * (float(np.ptp(apexes, axis=0).max()) + 1.0)
    inter = shapely.intersection_all(wedge_polygons(cones, reach))
    if inter.is_empty or inter.area <= 1e-9:
        raise StageError("hull", "the silhouette cones have no common area (inconsistent poses, "
                         "calibration, or a different object in some views)")
    if inter.geom_type != "Polygon":
        inter = max(shapely.get_parts(inter), key=lambda g: g.area)
    verts = ccw_vertices(inter)
    if np.linalg.norm(verts - apexes.mean(axis=0), axis=1).max() > 0.25 * reach:
        # the wedges' truncation shows: nothing closes the hull on some side
        raise StageError("hull", "the visual hull is not bounded by the views (are the cameras all "
                         "on one side of the object?)")
    poly = Polygon(verts)
    c = poly.centroid
    lines = np.concatenate([c.lines() for c in cones])
    views = np.repeat([c.view for c in cones], 2)
    return Hull(polygon=poly, vertices=verts, centroid=np.array([c.x, c.y]), lines=lines, line_views=views)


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
        hull = visual_hull(sil.cones)
        hull.source = sil
        return hull
