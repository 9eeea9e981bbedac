"""``checks=views``: does the hull rest on views that agree? Never a confident wrong answer.

A segmentation that does not fit the scene (a blue object under ``segment=redness``, clutter,
another renderer's shadows) still gives *some* arcs, and the wedges of a few still intersect:
a hull the views do not support.  After the hull this stage checks, and fails the run in one
line saying what it saw and what to try, when

* far fewer views gave a silhouette than were taken (``min_used_fraction``), or
* the cameras surround a region and the hull's centroid lies outside it: the silhouettes are
  not of one object in front of the cameras, or
* the views disagree: every silhouette ray of a convex object touches the object, which lies in
  the hull, so each ray must touch the hull; a ray that other views leave far outside the hull
  (its *gap*, the angle from the ray to the hull seen from that camera, above
  ``max_edge_gap_deg``) saw something the others did not.  More than ``max_gap_fraction`` of
  the rays with such a gap fails the run (a segmentation that cut part of the object in some
  views, or took a background edge for the object's).

Before it judges, one view whose silhouette alone disagrees with every other is left out
(``drop_views``, at most one by default): where leaving out that view makes every other ray
touch the hull of the rest (:func:`lone_culprit`), the many views that agree outvote the one
that does not (a face missed at low contrast, an image at another pose), the hull is rebuilt
without it and the run says so (a note, ``consistency.dropped_views``, the view's ``status``
``dropped``).  A disagreement that no one view explains is judged as it is.

Either way it reports how consistent the views were (result.json ``consistency``): views
taken and used, the skip reasons with their counts, the views left out, and where the hull lies.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from shapely.geometry import MultiPoint, Point

from softgrasp.errors import ConfigError, StageError
from softgrasp.stages.base import RunContext, RunStage, register, upstream
from softgrasp.stages.cones import Silhouettes
from softgrasp.stages.hull import Hull, _ranges, describe_skips, skip_reasons

__all__ = ["ViewChecks", "ViewConsistency", "surround", "ring_centre", "edge_gaps_deg", "ends_off_the_mask"]


@dataclass
class ViewConsistency:
    """How consistent the views were (``report``: result.json ``consistency``), and the hull checked."""

    report: dict
    source: Any = field(default=None, repr=False)


def surround(points: np.ndarray, p: np.ndarray) -> bool:
    """Do ``points`` (k, 2) surround ``p`` (2,): no gap of 180° or more between their directions seen from p?"""
    d = np.asarray(points, float) - np.asarray(p, float)
    if len(d) < 3:
        return False
    a = np.sort(np.arctan2(d[:, 1], d[:, 0]))
    gaps = np.diff(np.concatenate([a, a[:1] + 2 * np.pi]))
    return bool(gaps.max() < np.pi)


def ring_centre(points: np.ndarray) -> np.ndarray:
    """The centre (2,) of the circle through camera positions ``points`` (k, 2) by least squares (Kåsa's
    fit: x² + y² + D·x + E·y + F = 0), or their mean where they fit no circle (fewer than 3, or in a line).

    Not their mean: on a partial arc of the circle (capture.path.arc_deg=120) the mean lies beyond the
    arc's chord, the cameras seen from it span more than 180° and seemed to surround it, and an object
    at the circle's centre was refused as lying outside the ring."""
    P = np.asarray(points, float).reshape(-1, 2)
    if len(P) < 3:
        return P.mean(axis=0) if len(P) else np.zeros(2)
    A = np.c_[P, np.ones(len(P))]
    sol, _, rank, _ = np.linalg.lstsq(A, -(P ** 2).sum(axis=1), rcond=None)
    c = -0.5 * sol[:2]
    if rank < 3 or not np.all(np.isfinite(c)) or np.linalg.norm(c - P.mean(axis=0)) > 10 * np.ptp(P, axis=0).max():
        return P.mean(axis=0)  # (nearly) in a line: no circle to speak of
    return c


def edge_gaps_deg(cones: list, vertices: np.ndarray) -> np.ndarray:
    """(len(cones), 2): per cone, the angle (degrees) from its entering and its leaving ray inwards
    to the nearest vertex of the hull (``vertices`` (k, 2), world mm), seen from its apex.

    0 where the ray touches the hull; a hull inside every wedge gives gaps >= 0 (to rounding).
    """
    out = np.zeros((len(cones), 2))
    V = np.asarray(vertices, float)
    for i, c in enumerate(cones):
        d = V - np.asarray(c.apex, float)
        a = np.arctan2(d[:, 1], d[:, 0])
        a_s = np.arctan2(c.dir_s[1], c.dir_s[0])
        a_e = np.arctan2(c.dir_e[1], c.dir_e[0])
        # the wedge runs clockwise from dir_s to dir_e: clockwise angles from dir_s, to dir_e
        from_s = (a_s - a + np.pi) % (2 * np.pi) - np.pi
        to_e = (a - a_e + np.pi) % (2 * np.pi) - np.pi
        out[i] = np.rad2deg([from_s.min(), to_e.min()])
    return out


def low_contrast_edges(views: list, below: float) -> list[tuple[int, list[str]]]:
    """(view index, the ends ``"s"``/``"e"``) of the used views whose scan placed an end where the
    object's score exceeded the background's by less than ``below`` (``ScanResult.contrast``).  A
    scan that measured no contrast (``scan=binary``: (0, 0)) is left out."""
    out = []
    for v in views:
        sc = getattr(v, "scan", None)
        con = getattr(sc, "contrast", None)
        if con is None or (sc.method == "binary" and tuple(con) == (0.0, 0.0)):
            continue
        ends = [end for end, c in zip("se", con) if c < below]
        if ends:
            out.append((int(v.index), ends))
    return out


def _px_per_deg(cam, cache: dict) -> float:
    """Pixels of the scan curve per degree on ``cam`` (2π·r / 360, r the curve's mean radius), cached in ``cache``
    per camera (the views share one, or a crop of it: 360 projections each)."""
    if id(cam) not in cache:
        cache[id(cam)] = cam.scan_radius_px() * np.pi / 180.0
    return cache[id(cam)]


def _median_arc_px(views: list) -> float | None:
    """The median width (px of the scan curve) of the used views' arcs: each one's angular width times
    its camera's pixels per degree along the curve, or None without any."""
    radius: dict = {}
    px = []
    for v in views:
        cam = getattr(v, "camera", None)
        if getattr(v, "scan", None) is None or cam is None:
            continue
        px.append(float(v.scan.width_deg) * _px_per_deg(cam, radius))
    return float(np.median(px)) if px else None


#: px: an end the sub-pixel scan placed farther than this from the mask's own whole-pixel edge is "off the mask"
#: (:func:`ends_off_the_mask`).  Measured on capture=mujoco (n = 36, noise=paper, one frame): red, blue, wood
#: and white prisms, every segmentation, at most 1.9 px (90 % within 1.3 px); a printed many-coloured prism
#: (object.texture=print) 17 of 72 ends beyond 2 px, up to 6 px: its edges are unmixed against one object
#: colour, which a print does not have.
OFF_MASK_PX = 2.0
#: a disagreement with at least this share of the ends off the mask is put down to the scan's unmixing
OFF_MASK_FRACTION = 0.1


def ends_off_the_mask(views: list, px: float = OFF_MASK_PX) -> tuple[int, int, float]:
    """(how many ends, of how many, the largest distance in px): the used views' scan ends placed more than
    ``px`` pixels of the scan curve from the chosen arc's whole-pixel ends in the mask (``ScanResult.arcs_deg``).
    Views scanned from the mask alone (``scan=binary``) or without a camera are left out."""
    radius: dict = {}
    d: list[float] = []
    for v in views:
        sc, cam = getattr(v, "scan", None), getattr(v, "camera", None)
        if sc is None or cam is None or sc.method == "binary" or not sc.arcs_deg:
            continue
        a, b = sc.arcs_deg[sc.chosen]
        for got, mask in ((np.rad2deg(sc.theta_s), a), (np.rad2deg(sc.theta_e), b)):
            d.append(abs((got - mask + 180.0) % 360.0 - 180.0) * _px_per_deg(cam, radius))
    d_a = np.asarray(d)
    return int((d_a > px).sum()), len(d), float(d_a.max()) if len(d) else 0.0


#: deg: the turns of every wedge about its camera that a disagreement is tried against (:func:`common_turn_deg`)
TURNS_DEG = np.arange(-15.0, 15.0 + 1e-9, 0.25)


#: a common turn is claimed where, turned, at most this share of the rays (and at least 1) is out of line, and
#: it is at least MIN_TURN_DEG: a turn of 0.25° that only brought a one-view error under the limit is none
TURN_AGREE_FRACTION, MIN_TURN_DEG = 0.02, 0.5


def common_turn_deg(cones: list, max_gap_deg: float) -> float | None:
    """The turn (deg, CCW) of every view's wedge about its own camera after which nearly every ray
    (:data:`TURN_AGREE_FRACTION`) touches the hull, within ``max_gap_deg``: of the turns that leave the
    fewest out of line, the one whose rays agree best (the least median gap); None when that is a turn
    under :data:`MIN_TURN_DEG`.  A yaw offset of the poses, or a camera mounted
    turned, turns every wedge the same way: the views then disagree (a dataset's yaw_deg 1° off failed as
    "the segmentation does not find the same object in every view") and agree again turned back.  One
    intersection of the cones a turn tried (~1 ms each): run only when the views disagree."""
    import dataclasses

    from softgrasp.stages.hull import visual_hull

    best = None
    for t in TURNS_DEG:
        a = np.deg2rad(t)
        R = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
        turned = [dataclasses.replace(c, dir_s=R @ np.asarray(c.dir_s, float), dir_e=R @ np.asarray(c.dir_e, float))
                  for c in cones]
        try:
            h = visual_hull(turned)
        except StageError:
            continue
        g = edge_gaps_deg(turned, h.vertices)
        key = (int((g > max_gap_deg).sum()), float(np.median(g)))  # the fewest out of line, then the best agreement
        if best is None or key < best[0]:
            best = (key, float(t))
    allowed = max(1, int(TURN_AGREE_FRACTION * 2 * len(cones)))
    if best is None or best[0][0] > allowed or abs(best[1]) < MIN_TURN_DEG:
        return None
    return best[1]


def turn_says(turn_deg: float, meet: bool = False) -> str:
    """The diagnosis of a common turn (:func:`common_turn_deg`), for the checks' and the hull's errors."""
    return (f"they {'meet and ' if meet else ''}agree once every view is turned by {turn_deg:+.2f}° about its "
            "camera: the poses' yaw (the arm's, or a dataset's yaw_deg) or the camera's mounting "
            "(camera.tilt_rpy_deg, its calibration) is off by about that")


def _why_disagree(sil, low: int, below: float, hull=None, far: np.ndarray | None = None, max_gap: float = 1.5) -> str:
    """What the views' disagreement most likely is, and what to try: an object close to the background's
    colour (many ends placed at low contrast), one view (leaving it out makes every other ray agree), every
    view turned the same way against its pose (the turn that makes them all agree,
    :func:`common_turn_deg`), or a segmentation that finds different things in different views."""
    used = len(sil.used)
    off, ends, worst = ends_off_the_mask(sil.used)
    if ends and off >= max(2, OFF_MASK_FRACTION * ends):
        return (f"{off} of {ends} edges were placed more than {OFF_MASK_PX:g} px from the mask's own edge (up to "
                f"{worst:.1f} px): the sub-pixel scan unmixes each edge against one object colour, which an object "
                "printed or painted in many colours does not have; try scan=binary (each edge at the mask's whole "
                "pixel: coarser, from the mask alone)")
    if low and low >= 0.1 * 2 * used:
        has_pass = any(getattr(v, "background", None) is not None for v in sil.used)
        more = (" more frames at each view and of the background pass (capture.view_frames=4 "
                "capture.background_frames=4), or" if has_pass else "")
        return (f"{low} of {2 * used} edges were placed where the object differs from the background by less "
                f"than {below:g} (the score's units), an object that close to the background's colour; "
                f"try{more} a more contrasting background or light")
    if hull is not None and far is not None:
        culprit = lone_culprit(sil.cones, hull, far, max_gap)
        if culprit is not None:
            return _culprit_says(sil.cones, far, culprit)
        turn = common_turn_deg(sil.cones, max_gap)
        if turn is not None:
            return turn_says(turn)
    return ("the segmentation does not find the same object in every view; check the recording's segment/mask, "
            "try another segmentation, or a plainer or more contrasting background")


@register("checks", "views")
@dataclass
class ViewChecks(RunStage):
    """Fail a hull the views do not support (module docstring); report how consistent they were."""

    name = "checks"
    min_used_fraction: float = 0.5  # at least this share of the views taken must give a silhouette
    hull_inside_cameras: bool = True  # cameras that surround a region must see the object inside it
    max_edge_gap_deg: float = 1.5  # a silhouette ray farther than this from the hull disagrees with the others
    max_gap_fraction: float = 0.1  # more than this share of the rays disagreeing fails the run
    low_contrast: float = 20.0  # an edge placed where object and background differ by less (score units) is noted
    min_arc_px: float = 4.0  # an object spanning fewer pixels of the scan circle (the views' median) is noted
    drop_views: int = 1  # at most this many views that alone disagree with all the others are left out (0: none)

    def __post_init__(self) -> None:
        f = float(self.min_used_fraction)
        if not 0.0 <= f <= 1.0:
            raise ConfigError("min_used_fraction", f"is a fraction of the views, in [0, 1], got {f:g}")
        if not float(self.max_edge_gap_deg) > 0:
            raise ConfigError("max_edge_gap_deg", f"must be > 0, got {self.max_edge_gap_deg}")
        if not (np.isfinite(float(self.low_contrast)) and float(self.low_contrast) >= 0):
            raise ConfigError("low_contrast", f"must be finite and >= 0 (0: no note), got {self.low_contrast}")
        if not (np.isfinite(float(self.min_arc_px)) and float(self.min_arc_px) >= 0):
            raise ConfigError("min_arc_px", f"must be finite and >= 0 (0: no note), got {self.min_arc_px}")
        if not 0.0 <= float(self.max_gap_fraction) <= 1.0:
            raise ConfigError("max_gap_fraction", f"is a fraction of the rays, in [0, 1], got {self.max_gap_fraction}")
        if isinstance(self.drop_views, bool) or not isinstance(self.drop_views, int) or not 0 <= self.drop_views <= 3:
            raise ConfigError("drop_views", f"is a number of views, 0 (never leave one out) to 3, got {self.drop_views!r}")

    def __call__(self, x: Any, ctx: RunContext) -> ViewConsistency | None:
        hull, sil = upstream(x, Hull), upstream(x, Silhouettes)
        if hull is None or sil is None:  # nothing was seen (the oracle): nothing to check
            return None
        # the cameras and the skips of the views as they came (a view left out below is neither)
        cams = np.array([v.pose.as_tuple()[:2] for v in sil.used]).reshape(-1, 2)
        skipped = {why: len(views) for why, views in skip_reasons(sil)}
        gaps = edge_gaps_deg(sil.cones, hull.vertices) if len(sil.cones) and len(hull.vertices) else np.zeros((0, 2))
        sil, hull, gaps, dropped = self._leave_out(sil, hull, gaps, ctx)
        far = gaps > float(self.max_edge_gap_deg)
        n, used = len(sil.views), len(sil.cones)
        centre = ring_centre(cams) if len(cams) else None
        around = surround(cams, centre) if len(cams) else False
        inside = bool(MultiPoint([tuple(c) for c in cams]).convex_hull.contains(Point(*hull.centroid))) \
            if around else None
        report = {"views_taken": n, "views_used": used, "used_fraction": used / n if n else 0.0,
                  "skipped": skipped, "cameras_surround": around, "hull_inside_cameras": inside,
                  "hull_centroid_from_cameras_mm": float(np.linalg.norm(hull.centroid - centre))
                  if len(cams) else None, "dropped_views": dropped}
        report.update(edge_gap_median_deg=float(np.median(gaps)) if gaps.size else None,
                      edge_gap_max_deg=float(gaps.max()) if gaps.size else None,
                      edges_disagreeing=int(far.sum()))
        weak = low_contrast_edges(sil.used, float(self.low_contrast))
        report["edges_low_contrast"] = sum(len(w) for _, w in weak)
        report["ends_off_mask"] = ends_off_the_mask(sil.used)[0]
        report["arc_median_px"] = _median_arc_px(sil.used)  # (before the failures below: a failed run reports it too)
        result = ViewConsistency(report=report, source=hull)
        if used < float(self.min_used_fraction) * n:
            err = StageError(self.name, f"only {used} of {n} views show an object ({describe_skips(sil)}); "
                                        f"a hull from so few is not to be trusted "
                                        f"(checks.min_used_fraction={float(self.min_used_fraction):g})")
            err.partial_result = result
            raise err
        if self.hull_inside_cameras and inside is False:
            err = StageError(self.name, f"the hull lies outside the ring of cameras (its centroid is "
                                        f"{report['hull_centroid_from_cameras_mm']:.0f} mm from their centre): the "
                                        "silhouettes are not of one object in front of the cameras; check what the "
                                        "segmentation finds (the recording's segment/mask), or try segment=background "
                                        "or segment=color")
            err.partial_result = result
            raise err
        px = report["arc_median_px"]
        if px is not None and px < float(self.min_arc_px):
            ctx.note(f"checks: the object spans only {px:.2g} px of the scan circle (the views' median): each "
                     "silhouette edge is placed to a fraction of a pixel, a large part of an object seen that small, "
                     "so its hull and grasp are rough; a closer camera (capture.path.radius_mm) or a larger image "
                     f"resolves more (checks.min_arc_px={float(self.min_arc_px):g})")
        if weak:
            k = report["edges_low_contrast"]
            ctx.note(f"checks: {k} of {2 * used} silhouette edges were placed where the object differs from the "
                     f"background by less than {float(self.low_contrast):g} (the score's units; views "
                     f"{_ranges([v for v, _ in weak])}): a face that close to the background's colour can be missed, "
                     "and the hull then cuts the object there; a more contrasting background or light is safer "
                     f"(checks.low_contrast={float(self.low_contrast):g})")
        if gaps.size and float(np.median(gaps)) > 0.25 * float(self.max_edge_gap_deg):
            ctx.note(f"checks: the views agree only to {np.median(gaps):.2f}° (the median gap between a "
                     "silhouette edge and the hull; a clean run's is a few hundredths): the hull is less accurate "
                     "than the views' number suggests")
        if gaps.size and far.sum() > float(self.max_gap_fraction) * gaps.size:
            views = sorted({int(c.view) for c, row in zip(sil.cones, far) if row.any()})
            why = (_why_disagree(sil, report["edges_low_contrast"], float(self.low_contrast), hull, far,
                                 float(self.max_edge_gap_deg)) if getattr(ctx, "explain", True)
                   else "the views disagree")
            err = StageError(self.name, f"the views disagree: {int(far.sum())} of {gaps.size} silhouette edges lie "
                                        f"more than {float(self.max_edge_gap_deg):g}° outside the hull the other "
                                        f"views allow (up to {gaps.max():.1f}°; views {_ranges(views)}): "
                                        f"{why}"
                                        f" (checks.max_edge_gap_deg={float(self.max_edge_gap_deg):g})")
            err.partial_result = result
            raise err
        if far.any() and getattr(ctx, "explain", True):
            ctx.note(_few_disagree_note(sil, hull, gaps, far, float(self.max_edge_gap_deg)))
        return result


    def _leave_out(self, sil: Silhouettes, hull, gaps: np.ndarray, ctx: RunContext) -> tuple:
        """(silhouettes, hull, gaps, the views left out): up to ``drop_views`` times, the one view without which
        every other edge agrees is left out (:func:`leave_out_lone_culprit`), each with a note."""
        dropped: list[dict] = []
        max_gap = float(self.max_edge_gap_deg)
        while (gaps > max_gap).any() and len(dropped) < int(self.drop_views):
            out = leave_out_lone_culprit(sil, hull, gaps, max_gap)
            if out is None:
                break
            sil, hull, row = out
            dropped.append(row)
            gaps = edge_gaps_deg(sil.cones, hull.vertices)
            ctx.note(f"checks: view {row['view']} left out: {row['why']}; without it every other edge agrees "
                     f"(checks.drop_views={int(self.drop_views)}; 0 keeps every view)")
        return sil, hull, gaps, dropped


def _suspects(cones: list, hull, far: np.ndarray, cap: int = 8) -> list[int]:
    """The cone indices a left-out hull is tried without (:func:`lone_culprit`): each out-of-line ray's own
    cone, and the cones whose rays pass through the hull vertex nearest that ray (the ones that keep it off
    the hull: a cone cutting the hull there bounds it there), at most ``cap``.  Not every cone: leaving out
    each of n costs n hulls (n = 360: 1.6 s)."""
    V = np.asarray(hull.vertices, float)
    L = np.asarray(hull.lines, float)
    owner = np.repeat(np.arange(len(cones)), 2)
    scale = float(np.ptp(V, axis=0).max()) if len(V) else 1.0
    out: list[int] = []
    for i, side in zip(*np.nonzero(far)):
        if i not in out:
            out.append(int(i))
        c = cones[i]
        ray = np.asarray(c.dir_s if side == 0 else c.dir_e, float)
        d = V - np.asarray(c.apex, float)
        ang = np.abs(np.arctan2(ray[0] * d[:, 1] - ray[1] * d[:, 0], d @ ray))
        v = V[int(np.argmin(ang))]
        # the lines through that vertex (to rounding): p + t·u with the perpendicular distance ~0
        w = v - L[:, :2]
        dist = np.abs(L[:, 2] * w[:, 1] - L[:, 3] * w[:, 0]) / np.maximum(np.hypot(L[:, 2], L[:, 3]), 1e-12)
        for j in owner[dist <= 1e-6 * max(scale, 1.0)]:
            if int(j) not in out:
                out.append(int(j))
    return out[:cap]


def lone_culprit(cones: list, hull, far: np.ndarray, max_gap: float) -> tuple[int, float] | None:
    """(the index in ``cones`` of the one cone without which every other ray touches the hull of the rest,
    the area (mm²) of that hull), or None: tried on :func:`_suspects` only."""
    from softgrasp.stages.hull import visual_hull

    found = []
    for i in _suspects(cones, hull, far):
        rest = cones[:i] + cones[i + 1:]
        try:
            h = visual_hull(rest)
        except StageError:
            continue
        if not (edge_gaps_deg(rest, h.vertices) > max_gap).any():
            found.append((i, float(h.polygon.area)))
    if len(found) > 1:  # a cone that cut the hull and the one whose ray it left out of line: the cutter
        found = [f for f in found if f[1] > float(hull.polygon.area) * (1.0 + 1e-3)]
    return found[0] if len(found) == 1 else None


def leave_out_lone_culprit(sil: Silhouettes, hull, gaps: np.ndarray, max_gap: float
                           ) -> tuple[Silhouettes, Any, dict] | None:
    """The silhouettes and hull without the one view whose leaving out makes every other ray touch the hull
    of the rest (:func:`lone_culprit`), and what result.json says of it ({view, why, gap_deg}); None when no one
    view explains the disagreement.  ``gaps``: :func:`edge_gaps_deg` of ``sil``'s cones on ``hull``.

    The view is copied with ``status`` ``dropped`` and its reason as ``error`` (the views given are left as they
    are); the new hull's ``source`` is the new silhouettes, so every later stage reads the views it rests on."""
    import dataclasses

    from softgrasp.stages.hull import visual_hull

    far = gaps > max_gap
    culprit = lone_culprit(sil.cones, hull, far, max_gap)
    if culprit is None or len(sil.cones) <= 3:
        return None
    i = culprit[0]
    v = int(sil.cones[i].view)
    others = np.delete(far, i, axis=0)
    if others.any():
        why = (f"its silhouette cut the hull the other views allow ({int(others.sum())} of their edges lay up to "
               f"{float(np.delete(gaps, i, axis=0).max()):.1f}° outside it): a segmentation that missed part of the "
               "object there, or an image at another pose")
    else:
        why = ("its silhouette reached beyond the hull the other views allow (up to "
               f"{float(gaps[i].max()):.1f}°, and its other edge may have cut it): something beside the object in "
               "that view, or an image at another pose")
    gap = float(gaps.max())
    views = [dataclasses.replace(w, status="dropped", error=f"checks, view {w.index}: left out: {why}")
             if w.index == v and w.status == "used" else w for w in sil.views]
    cones = sil.cones[:i] + sil.cones[i + 1:]
    new_sil = dataclasses.replace(sil, views=views, cones=cones)
    new_hull = visual_hull(cones)
    new_hull.source = new_sil
    return new_sil, new_hull, {"view": v, "why": why, "gap_deg": gap}


def _culprit_says(cones: list, far: np.ndarray, culprit: tuple[int, float]) -> str:
    """What a lone culprit cone did: others' rays kept off the hull by it (it cuts the hull), or only its own
    rays out of line (it reaches beyond the hull the others allow: something beside the object, or an image
    at another pose, which may cut the hull with its other edge)."""
    i = culprit[0]
    v = int(cones[i].view)
    others = np.delete(far, i, axis=0).any()
    if not others:
        return (f"without view {v} every edge agrees: its silhouette reaches beyond the hull the others allow "
                "(something beside the object in that view, or an image taken at another pose, whose other edge "
                f"may then cut the hull): check view {v}")
    return (f"without view {v} every edge agrees: its silhouette cuts the hull the others allow (an image at "
            f"another pose, or a segmentation that missed part of the object), so the hull is likely cut there: "
            f"check view {v}")


def _few_disagree_note(sil, hull, gaps: np.ndarray, far: np.ndarray, max_gap: float) -> str:
    """The note for a few disagreeing rays (not enough to fail the run): which views' rays lie outside the
    hull and, when leaving out one view makes every other ray agree, what that view did."""
    views = sorted({int(c.view) for c, row in zip(sil.cones, far) if row.any()})
    k = int(far.sum())
    text = (f"checks: {k} of {gaps.size} silhouette edges {'lies' if k == 1 else 'lie'} more than {max_gap:g}° outside "
            f"the hull the other views allow (up to {gaps.max():.1f}°; view{'s' if len(views) > 1 else ''} {_ranges(views)})")
    culprit = lone_culprit(sil.cones, hull, far, max_gap)
    if culprit is not None:
        return text + "; " + _culprit_says(sil.cones, far, culprit)
    return text + ": the hull may be cut where they are; check those views"

