"""Edge filtering: which hull vertices are real edges of the object, which are fake.

n views give up to 2n hull vertices.  A fake vertex is where two silhouette lines
of neighbouring tangents cross; a real corner is where the silhouette lines of
*many* viewpoints pivot: every view that sees the corner on its silhouette sends
a line through it, and those lines turn by the corner's exterior angle.  What the
views can resolve decides, not a fixed angle.  A vertex (or a tight cluster of
vertices: with noise a corner splits into several) is real when

* at least ``min_lines`` lines of different directions pass within ``tol_mm`` of one point.
  The views sample a corner's lines every view spacing Δ (360°/n: the largest gap between the
  cameras, seen from the hull), so a corner turning by τ sends about τ/Δ of them; a fake vertex
  has 2.  A corner turning by less than about 2Δ can send only 2 and is not resolved by these
  views: it is reported fake, and the reason says so;
* those lines say whether the boundary there is sharper than ``edge_radius_mm`` (the 9 mm
  fingertip, ``execute.tip_radius_mm``: rounder, a soft finger meets it as a smooth surface;
  sharper, it holds it as an edge).  The tangents of an arc of radius ρ miss their least-squares
  point by exactly ρ·g_i, g the unit circle's pattern for the very directions observed; so the
  lines' own signed misses give ρ̂ (0 at a corner, the arc's radius for exact tangents) with a
  standard error σ/‖g‖, σ = tol/4.  |ρ̂| + 2σ/‖g‖ < edge_radius: a corner.  ρ̂ − 2σ/‖g‖ >
  edge_radius: a smooth boundary (the reason gives ρ̂; the paper's column reads 18 mm).  Between,
  these views cannot tell at this line scatter (narrow spans, few lines, noise), and the paper's
  rule decides: a corner when the lines span at least ``min_span_deg`` (35°); and
* the hull itself turns by at least ``min_turn_deg`` there, and by half the lines' span, counted over
  every hull vertex within 2u of the lines' point (u = tol / sin(span/2), how well the lines place
  the corner: noise splits one corner's turn into clusters more than 2·tol apart): this catches a
  least-squares point that drifted off a curve, where near-tangent lines on both sides pass within tol.

The line tolerance: 4σ, σ the lines' scatter measured at the clearest corners (4 or more
directions, surely sharper than the fingertip) as sqrt(Σd² / Σ(k−2)) (the corner's point takes 2
of its k lines' degrees of freedom), within [0.01 mm, ``tol_mm``]; ``tol_mm`` itself when those
corners hold fewer than 8 degrees of freedom (8 views give a right angle 3-4 lines) or none.

Two real clusters are one corner (noise or discretisation split it: the views cannot tell them
apart) when their lines together still pass within ``tol_mm`` of one point, or when they lie
within what their lines can place them of each other: lines known to within tol and spanning s
place a corner to about tol / sin(s/2) (0.5 mm for a right angle's lines, 1.8 mm for 20°).  The
hull vertex of either nearest the common point of all their lines is reported.

Each vertex's evidence says why it was called fake (``reason``).  tol 0.3 mm is about 3σ of
where a silhouette line passes with noise=paper (bearing σ ≈ 0.03° at 200 mm plus the arm's
±0.1 mm).
"""

from __future__ import annotations

import dataclasses
import math

from dataclasses import dataclass, field

from typing import Any

import numpy as np

from softgrasp.errors import ConfigError
from softgrasp.errors import StageError
from softgrasp.objects import turn_deg
from softgrasp.stages.anchor import anchor_corners
from softgrasp.stages.base import RunContext, RunStage, register, upstream

__all__ = ["Edges", "PivotEdges", "VertexEvidence", "EdgeFilterResult", "filter_edges", "line_distances",
           "turning_angles", "view_spacing_deg", "arc_radius_fit"]


@dataclass
class VertexEvidence:
    index: int  # hull vertex index
    cluster: int  # vertices of one corner share a cluster id
    n_lines: int  # distinct silhouette lines through the cluster's point
    span_deg: float  # angular span of those lines
    turn_deg: float  # the cluster's exterior (turning) angle on the hull
    real: bool
    reason: str = ""  # why it is fake ("" for a real corner)

    def to_dict(self) -> dict:
        return {"index": self.index, "cluster": self.cluster, "n_lines": self.n_lines,
                "span_deg": round(self.span_deg, 3), "turn_deg": round(self.turn_deg, 3), "real": self.real,
                "reason": self.reason}


@dataclass
class EdgeFilterResult:
    is_real: np.ndarray  # (m,) bool per hull vertex
    evidence: list[VertexEvidence]
    real_points: np.ndarray  # (r, 2) one hull vertex per real corner, mm
    face_normals: np.ndarray | None = None  # (m, 2) inward normal inferred for edge k (NaN: none)
    view_spacing_deg: float | None = None  # the largest gap between the cameras seen from the hull
    line_scatter_mm: float | None = None  # how closely the lines meet at the clearest corners (None: none)
    line_tol_mm: float | None = None  # what "passes through" meant: 4 × the scatter, within [0.01, tol_mm]

    @property
    def n_real(self) -> int:
        return len(self.real_points)


def line_distances(points: np.ndarray, lines: np.ndarray) -> np.ndarray:
    """(P, L) distances (mm) from points (P, 2) to lines (L, 4) = (x0, y0, dx, dy), d unit: |(px − x0)·dy −
    (py − y0)·dx| on (P, 1) and (L,) component arrays (a (P, L, 2) difference and its strided halves cost
    twice the arithmetic; the same operations on the same numbers)."""
    px, py = points[:, 0:1], points[:, 1:2]
    return np.abs((px - lines[:, 0]) * lines[:, 3] - (py - lines[:, 1]) * lines[:, 2])


def _point_distances(points: np.ndarray, others: np.ndarray) -> np.ndarray:
    """(P, m) distances (mm) from points (P, 2) to others (m, 2): row k is _row_norms(others − points[k])
    (the same differences, squares and sum, elementwise; a difference's sign does not change its square),
    on component arrays without a (P, m, 2) array and its reduction."""
    dx = others[:, 0] - points[:, 0:1]
    dy = others[:, 1] - points[:, 1:2]
    return np.sqrt(dx * dx + dy * dy)


def _row_norms(d: np.ndarray) -> np.ndarray:
    """np.linalg.norm(d, axis=1) of (K, 2) rows, the same arithmetic (sqrt(x² + y²)) without its overhead."""
    return np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1])


def turning_angles(vertices: np.ndarray) -> np.ndarray:
    """Exterior angle (deg, positive for a convex CCW turn) at each polygon vertex (objects.turn_deg)."""
    return turn_deg(vertices)


#: deg: two lines closer in direction than this are one piece of evidence (period 180°)
SAME_DIRECTION_DEG = 1.0


#: :meth:`_LineSet.prime` decides up to this many line sets one by one in Python floats (~3–4 µs each; its
#: padded arrays cost ~25 µs however few)
PRIME_IN_PYTHON = 8


def _directions_of(angles: list[float], sel: list[int]) -> tuple[int, float]:
    """:meth:`_LineSet.directions` of the lines ``sel`` (at least one, every angle finite) from their
    angles (deg, period 180°) as Python floats: the same sort, gaps (the wrap-round one last, from the
    first angle + 180°), count above SAME_DIRECTION_DEG and span."""
    a = sorted([angles[i] for i in sel])
    gaps = [y - x for x, y in zip(a, a[1:])]
    gaps.append((a[0] + 180.0) - a[-1])
    count = max(1, sum(1 for g in gaps if g > SAME_DIRECTION_DEG))
    return count, (180.0 - max(gaps)) if len(a) > 1 else 0.0


class _LineSet:
    """One run's silhouette lines (L, 4) with what the rule asks of a subset of them, each computed once:
    the same cluster's lines are asked about by the line tolerance, the ownership and the reasons."""

    def __init__(self, lines: np.ndarray, centre: np.ndarray):
        self.lines, self.centre = lines, centre
        self.angle_deg = np.rad2deg(np.arctan2(lines[:, 3], lines[:, 2])) % 180.0  # period 180°
        self._dirs: dict[bytes, tuple[int, float]] = {}
        self._arcs: dict[bytes, tuple[float, float]] = {}
        # each line's share of a common point's and an arc fit's sums, in Python floats: a cluster's few
        # lines are summed in a Python loop (cheaper than a dozen numpy calls), the same arithmetic as
        # _common_point and arc_radius_fit on the cluster's rows
        self.rows = lines.tolist()
        self._point_terms = _point_terms_np(lines)
        self._arc_terms = _arc_terms_np(lines, centre)
        self.projector_terms = _projector_terms(lines)
        self._finite = bool(np.isfinite(self.angle_deg).all())
        self.angle_list = self.angle_deg.tolist()

    def prime(self, fits: list) -> None:
        """:meth:`directions` of every fit's lines at once (a fit list's clusters are asked about in turn
        by the line tolerance, the ownership and the reasons): the same arithmetic, row by row."""
        if not self._finite:  # (a line of no direction: directions() decides each alone)
            return
        sels = [np.asarray(sel) for sel, _ in fits]
        keys = [sel.tobytes() for sel in sels]
        todo = [i for i, key in enumerate(keys) if key not in self._dirs and len(sels[i])]
        if len(todo) <= PRIME_IN_PYTHON:  # a refit changes a few clusters' lines: Python floats cost less
            for i in todo:
                self._dirs[keys[i]] = _directions_of(self.angle_list, sels[i].tolist())
            return
        n = np.array([len(sels[i]) for i in todo])
        a = np.full((len(todo), int(n.max()) + 1), np.inf)  # each row's angles, sorted, then padding
        row = np.repeat(np.arange(len(todo)), n)
        col = np.arange(len(row)) - np.repeat(np.cumsum(n) - n, n)  # 0, 1, ... within each row
        a[row, col] = np.take(self.angle_deg, np.concatenate([sels[i] for i in todo]))
        a.sort(axis=1)
        r = np.arange(len(todo))
        a[r, n] = a[:, 0] + 180.0  # the wrap-round gap closes each row, as directions() appends it
        with np.errstate(invalid="ignore"):  # (the padding's inf − inf, masked next)
            gaps = np.diff(a, axis=1)
        gaps[np.arange(a.shape[1] - 1)[None, :] >= n[:, None]] = -np.inf  # past the row's own gaps
        count = np.maximum(1, np.sum(gaps > SAME_DIRECTION_DEG, axis=1)).tolist()
        span = (180.0 - gaps.max(axis=1)).tolist()
        for j, i in enumerate(todo):
            self._dirs[keys[i]] = (count[j], span[j] if n[j] > 1 else 0.0)

    def directions(self, sel: np.ndarray) -> tuple[int, float]:
        """Of the lines ``sel`` (indices): how many different directions (period 180°) they have, closer
        than SAME_DIRECTION_DEG counted once (the left silhouette of one view and the right of another can be the
        same line to a fraction of a degree: one piece of evidence, not two); and their span, the smallest
        arc (deg) holding every direction (0 for fewer than 2 lines)."""
        key = np.asarray(sel).tobytes()
        if key not in self._dirs:
            if self._finite and len(sel):  # (Python's sort orders finite floats as np.sort does)
                self._dirs[key] = _directions_of(self.angle_list, np.asarray(sel).tolist())
                return self._dirs[key]
            a = np.sort(self.angle_deg[sel])
            if len(a) == 0:
                self._dirs[key] = (0, 0.0)
            else:
                gaps = np.diff(np.concatenate([a, [a[0] + 180.0]]))
                self._dirs[key] = (max(1, int(np.sum(gaps > SAME_DIRECTION_DEG))), float(180.0 - gaps.max()) if len(a) > 1 else 0.0)
        return self._dirs[key]

    def distinct(self, sel: np.ndarray) -> int:
        """The directions of ``sel`` that count as evidence: 0 or 1 line is that many."""
        return self.directions(sel)[0] if len(sel) >= 2 else len(sel)

    def arc(self, sel: np.ndarray, point: np.ndarray) -> tuple[float, float]:
        """arc_radius_fit of the lines ``sel`` about ``point``."""
        key = np.asarray(sel).tobytes() + np.asarray(point, float).tobytes()
        if key not in self._arcs:
            t = self._arc_terms
            self._arcs[key] = _arc_fit([t[i] for i in np.asarray(sel).tolist()], *np.asarray(point, float).tolist())
        return self._arcs[key]

    def point(self, sel) -> np.ndarray:
        """_common_point of the lines ``sel`` (indices: an array or a list)."""
        t = self._point_terms
        return _solve_point([t[i] for i in (sel if isinstance(sel, list) else np.asarray(sel).tolist())])

    def all_within(self, sel, point: np.ndarray, tol: float) -> bool:
        """Whether every line of ``sel`` (indices: an array or a list) passes within ``tol`` (mm) of ``point``:
        line_distances' arithmetic in Python floats, stopping at the first that does not (two corners' lines
        mostly fail at once)."""
        px, py = np.asarray(point, float).tolist()
        rows = self.rows
        for i in (sel if isinstance(sel, list) else np.asarray(sel).tolist()):
            x0, y0, dx, dy = rows[i]
            if not abs((px - x0) * dy - (py - y0) * dx) <= tol:
                return False
        return True


def _solve_points(k: np.ndarray, S: np.ndarray, r: np.ndarray) -> np.ndarray:
    """(C, 2): row by row, x solving [[a, b], [b, c]] x = r, a = k − Sxx, b = −Sxy, c = k − Syy, by
    Cramer's rule: ((c·r0 − b·r1) / det, (a·r1 − b·r0) / det), det = a·c − b·b (a 2×2 is cheaper
    written out than through np.linalg's batched LAPACK call: this runs hundreds of times a run).
    k (C,), S (C, 3: xx, xy, yy), r (C, 2); the columns side by side, the same products elementwise."""
    ca = k[:, None] - S[:, 2::-2]  # (c, a)
    b = -S[:, 1]
    det = ca[:, 1] * ca[:, 0] - b * b
    if not det.all():
        raise np.linalg.LinAlgError("Singular matrix: the lines are parallel")
    return (ca * r - b[:, None] * r[:, ::-1]) / det[:, None]


def _projector_terms(lines: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each line's d dᵀ (L, 3: xx, xy, yy) and (I − d dᵀ) x (L, 2), what :func:`_common_points` sums."""
    d, x = lines[:, 2:], lines[:, :2]
    dd = np.stack([d[:, 0] * d[:, 0], d[:, 0] * d[:, 1], d[:, 1] * d[:, 1]], axis=1)  # (L, 3)
    along = d * (d[:, 0] * x[:, 0] + d[:, 1] * x[:, 1])[:, None]  # d (d·x), (L, 2)
    return dd, x - along


def _common_points(W: np.ndarray, lines: np.ndarray, terms: tuple | None = None,
                   count: np.ndarray | None = None) -> np.ndarray:
    """(C, 2): for each row of the weights W (C, L), 1 on the lines (L, 4) it holds, the least-squares
    point nearest to those lines: Σ (I − d dᵀ) p = Σ (I − d dᵀ) x over the row's lines.  ``terms``:
    :func:`_projector_terms` of the lines, when the caller has them; ``count``: each row's number of
    lines (W.sum(axis=1), exact), when the caller has it."""
    dd, xa = _projector_terms(lines) if terms is None else terms
    W = np.asarray(W, float)
    k = W.sum(axis=1) if count is None else count.astype(float)
    return _solve_points(k, W @ dd, W @ xa)


def _point_terms(rows: list) -> list[tuple[float, float, float, float, float]]:
    """Each line's (x0, y0, dx, dy) share of its least-squares point's sums: the rows of I − d dᵀ and of
    (I − d dᵀ) x."""
    out = []
    for x0, y0, dx, dy in rows:
        t = dx * x0 + dy * y0
        out.append((1.0 - dx * dx, dx * dy, 1.0 - dy * dy, x0 - dx * t, y0 - dy * t))
    return out


def _point_terms_np(lines: np.ndarray) -> list[list[float]]:
    """:func:`_point_terms` of the lines (L, 4) in numpy: the same products and sums, each correctly
    rounded as on Python floats, for a run's dozens of lines at a third of the loop's cost."""
    x0, y0, dx, dy = (np.ascontiguousarray(lines[:, i], float) for i in range(4))
    with np.errstate(all="ignore"):  # (as Python floats: an infinite line's NaN without a warning)
        t = dx * x0 + dy * y0
        return np.stack([1.0 - dx * dx, dx * dy, 1.0 - dy * dy, x0 - dx * t, y0 - dy * t], axis=1).tolist()


def _solve_point(terms) -> np.ndarray:
    """The least-squares point of the lines whose :func:`_point_terms` are ``terms``, summed in order."""
    a = b = c = r0 = r1 = 0.0
    for ta, tb, tc, t0, t1 in terms:
        a += ta
        b -= tb
        c += tc
        r0 += t0
        r1 += t1
    det = a * c - b * b
    if det == 0:
        raise np.linalg.LinAlgError("Singular matrix: the lines are parallel")
    return np.array([(c * r0 - b * r1) / det, (a * r1 - b * r0) / det])


def _common_point(lines: np.ndarray) -> np.ndarray:
    """Least-squares point nearest to all lines (L, 4), mm: :func:`_common_points` of one row of ones,
    summed in Python floats (a cluster's few lines cost less that way than a dozen numpy calls)."""
    return _solve_point(_point_terms(np.asarray(lines, float).tolist()))


def view_spacing_deg(lines: np.ndarray, centre: np.ndarray) -> float:
    """The largest angle (deg) between neighbouring cameras seen from ``centre`` (360/n on a ring).

    lines: (L, 4) silhouette lines whose (x0, y0) are the camera centres, mm; centre: (2,), mm.
    A corner's lines come one a spacing, so it bounds how obtuse a corner the views resolve.

    >>> a = np.deg2rad(np.arange(36) * 10.0)
    >>> cams = 200 * np.stack([np.cos(a), np.sin(a)], 1)
    >>> round(view_spacing_deg(np.hstack([cams, np.zeros((36, 2))]), np.zeros(2)), 6)
    10.0
    """
    r = np.ascontiguousarray(np.round(np.asarray(lines, float)[:, :2], 9))
    # the distinct centres, each (x, y) pair read as one complex number (np.unique's axis=0 costs 10× this)
    apex = np.unique(r.view(np.complex128).ravel(), equal_nan=False).view(np.float64).reshape(-1, 2)
    if len(apex) < 2:
        return 360.0
    a = np.sort(np.rad2deg(np.arctan2(*(apex - centre).T[::-1])) % 360.0)
    return float(np.diff(np.concatenate([a, [a[0] + 360.0]])).max())


def arc_radius_fit(lines: np.ndarray, point: np.ndarray, centre: np.ndarray) -> tuple[float, float]:
    """The radius (mm) of the circular arc whose tangents best explain how ``lines`` (K, 4) miss their
    least-squares common ``point`` (2,), and how strongly the lines pin it: (ρ̂, ‖g‖).

    Tangents of an arc of radius ρ along the lines' outward normals n_i miss their least-squares point
    by exactly ρ·g_i (signed), g_i = n_i·q − 1 the unit circle's pattern (q its tangents' least-squares
    point); so ρ̂ = Σ s_i g_i / Σ g_i², s_i the lines' own signed misses, is 0 for lines through one
    point, the arc's radius for exact tangents, and with lines scattered by σ its standard error is
    σ / ‖g‖.  ``centre`` (2,) is inside the hull (it orients the normals).  ‖g‖ = 0: too close to say.

    >>> t = np.deg2rad([-20.0, -5.0, 10.0, 20.0])          # tangents of a 18 mm circle about 0
    >>> n = np.stack([np.cos(t), np.sin(t)], 1)
    >>> L = np.hstack([18 * n, np.stack([-n[:, 1], n[:, 0]], 1)])
    >>> round(arc_radius_fit(L, _common_point(L), np.zeros(2))[0], 9)
    18.0
    """
    return _arc_fit(_arc_terms(np.asarray(lines, float).tolist(), centre), *np.asarray(point, float).tolist())


def _arc_terms(rows: list, centre: np.ndarray) -> list[tuple[float, float, float, float]]:
    """Each line's (x0, y0, dx, dy) outward normal (away from ``centre``, inside the hull) and its (x0, y0)."""
    cx, cy = (float(v) for v in np.asarray(centre, float))
    out = []
    for x0, y0, dx, dy in rows:
        nx, ny = dy, -dx
        if nx * (x0 - cx) + ny * (y0 - cy) < 0:  # outward: away from the inside
            nx, ny = -nx, -ny
        out.append((nx, ny, x0, y0))
    return out


def _arc_terms_np(lines: np.ndarray, centre: np.ndarray) -> list[list[float]]:
    """:func:`_arc_terms` of the lines (L, 4) in numpy: the same arithmetic, elementwise."""
    cx, cy = (float(v) for v in np.asarray(centre, float))
    x0, y0, dx, dy = (np.ascontiguousarray(lines[:, i], float) for i in range(4))
    nx, ny = dy, -dx
    with np.errstate(all="ignore"):  # (as Python floats: an infinite line's NaN without a warning)
        flip = nx * (x0 - cx) + ny * (y0 - cy) < 0  # outward: away from the inside
    return np.stack([np.where(flip, -nx, nx), np.where(flip, -ny, ny), x0, y0], axis=1).tolist()


def _arc_fit(terms: list, px: float, py: float) -> tuple[float, float]:
    """:func:`arc_radius_fit` of the lines whose :func:`_arc_terms` are ``terms`` about (px, py), in Python
    floats (a cluster's few lines cost less that way than two dozen numpy calls)."""
    nrm = []  # each line's outward normal and its signed miss of the point, mm
    a = b = c = r0 = r1 = 0.0
    for nx, ny, x0, y0 in terms:
        nrm.append((nx, ny, nx * (px - x0) + ny * (py - y0)))
        a += nx * nx
        b += nx * ny
        c += ny * ny
        r0 += nx
        r1 += ny
    # the 2-norm condition number of the symmetric A = nrm.T @ nrm: the ratio of its eigenvalues
    half_gap = math.hypot(0.5 * (a - c), b)
    lo, hi = 0.5 * (a + c) - half_gap, 0.5 * (a + c) + half_gap
    if not lo > 0 or hi / lo > 1e12:
        return 0.0, 0.0
    det = a * c - b * b
    if det == 0:
        raise np.linalg.LinAlgError("Singular matrix: the lines are parallel")
    qx, qy = (c * r0 - b * r1) / det, (a * r1 - b * r0) / det
    gg = sg = 0.0
    for nx, ny, miss in nrm:
        g = nx * qx + ny * qy - 1.0
        gg += g * g
        sg += miss * g
    if gg <= 1e-24:
        return 0.0, 0.0
    return sg / gg, math.sqrt(gg)


#: the least distance (mm) within which a line counts as passing through a point: only exact lines
#: (the exact-cone hull) scatter less
TOL_FLOOR_MM = 0.01


#: the least number of residual degrees of freedom behind a measured scatter (the clearest corners'
#: lines beyond the 2 that fix each corner's point): fewer, and the lines cannot tell their own scatter
#: (8 views give a right angle 3-4 lines, 1-2 each), so edges.tol_mm stands
MIN_SCATTER_DOF = 8


def _line_scatter(fits, ls: _LineSet, at_least: int, edge_r: float, tol: float) -> float | None:
    """How far (mm, one σ) a silhouette line passes from the corner it comes from, pooled over the
    clearest corners: clusters with at least ``at_least`` line directions whose lines fit an arc surely
    sharper than ``edge_r`` at σ = tol / 4 (a smooth boundary's lines, fewer or closer in direction,
    would read as a small scatter and shrink the tolerance that let them through):
    sqrt(Σ d² / Σ (k − 2)), d the distances of each cluster's k lines from their least-squares point
    (the point takes 2 of the k degrees of freedom: the plain RMS reads σ·sqrt(1/3) low at 3 lines).
    None when those clusters hold fewer than MIN_SCATTER_DOF degrees of freedom in all."""
    ss, dof, d = 0.0, 0, None
    for c, (sel, p) in enumerate(fits):
        if len(sel) < 3 or ls.directions(sel)[0] < at_least:
            continue
        rho, g = ls.arc(sel, p)
        if g > 0 and abs(rho) + 2.0 * (tol / 4.0) / g < edge_r:
            if d is None:  # every fit's point to every line, once
                d = line_distances(np.array([q for _, q in fits]), ls.lines)
            dc = np.take(d[c], sel)
            ss += float((dc * dc).sum())  # (** 2 is a square, .sum() np.sum's reduction without its wrapper)
            dof += len(sel) - 2
    return float(np.sqrt(ss / dof)) if dof >= MIN_SCATTER_DOF else None


def _membership(vertices: np.ndarray, cluster: np.ndarray, ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """What every refit of the clusters starts from, whatever the tolerance: which hull vertices each
    cluster holds (C, m, as 0/1 floats) and each cluster's first member (C, 2), mm."""
    member = cluster[None, :] == ids[:, None]  # (C, m)
    return member.astype(float), vertices[np.argmax(member, axis=1)].astype(float)


def _cluster_fits(vertices: np.ndarray, cluster: np.ndarray, ids: np.ndarray, dist: np.ndarray,
                  lines: np.ndarray, tol: float, terms: tuple | None = None,
                  membership: tuple | None = None) -> list[tuple[np.ndarray, np.ndarray]]:
    """Every cluster's lines and their common point, all clusters at once: the lines within tol of a
    member, refitted twice on those within tol of the least-squares point (a cluster stops refitting
    when fewer than 2 lines pass that close).  A cluster with fewer than 2 lines keeps its first
    member as the point.  ``membership``: :func:`_membership` of the clusters, when the caller has it.
    Returns [(line indices, point (2,)), ...] in the order of ``ids``."""
    member, first = _membership(vertices, cluster, ids) if membership is None else membership
    sel = (member @ (dist <= tol).astype(float)) > 0  # (C, L)
    count = sel.sum(axis=1)
    active = count >= 2
    p = _refit_active(first.copy(), active, sel, count, lines, terms)
    for _ in range(2):  # refit on the lines that really pass through the common point
        near = line_distances(p, lines) <= tol
        count = near.sum(axis=1)
        active &= count >= 2
        if not active.any():
            break
        if active.all():  # (usually: every cluster has its 2 lines; no rows to pick)
            sel = near
        else:
            sel[active] = near[active]
        p = _refit_active(p, active, near, count, lines, terms)
    r, cols = np.nonzero(sel)  # every cluster's line indices at once, cut into rows
    cut = np.searchsorted(r, np.arange(len(sel) + 1)).tolist()
    return [(cols[a:b], q) for a, b, q in zip(cut[:-1], cut[1:], p)]


def _refit_active(p: np.ndarray, active: np.ndarray, W: np.ndarray, count: np.ndarray, lines: np.ndarray,
                  terms) -> np.ndarray:
    """``p`` (C, 2) with its ``active`` rows replaced by :func:`_common_points` of those rows of ``W``
    (``count``: each row's lines): the same matrix handed to the same product whether every row is
    active (no rows picked) or some."""
    if active.all():
        return _common_points(W, lines, terms, count)
    if active.any():
        p[active] = _common_points(W[active], lines, terms, count[active])
    return p


def _placement_mm(tol: float, span_deg: float) -> float:
    """How well (mm) lines known to within ``tol`` and spanning ``span_deg`` place their common point:
    tol / sin(span / 2) along their bisector (0.42 mm for a right angle's lines at 0.3 mm)."""
    return tol / max(np.sin(np.deg2rad(span_deg) / 2), 1e-9)


def _clusters(vertices: np.ndarray, tol: float) -> np.ndarray:
    """(m,) cluster id per hull vertex: runs of consecutive vertices closer than 2·tol (cyclic)."""
    m = len(vertices)
    # to the previous vertex: np.linalg.norm(vertices − np.roll(vertices, 1, axis=0), axis=1)'s arithmetic
    step = _row_norms(vertices - np.concatenate([vertices[-1:], vertices[:-1]]))
    breaks = step > 2 * tol
    if not breaks.any():
        return np.zeros(m, int)
    first = int(np.flatnonzero(breaks)[0])
    order = (np.arange(m) + first) % m
    cluster = np.empty(m, int)
    cluster[order] = np.cumsum(breaks[order]) - 1
    return cluster


def _line_tolerance(refit, ls: _LineSet, cfg) -> tuple[float, float | None, str]:
    """(what "a line passes through a point" means, mm; the lines' measured scatter or None; why, for the
    reasons).  4 × the scatter at the clearest corners (more lines than a corner needs, sharper than the
    fingertip), within [TOL_FLOOR_MM, tol_mm]: exact lines leave no room for a third line crossing two by
    coincidence.  Measured twice: the first pass, at tol_mm, also counts lines near but not through a
    corner.  ``refit(tol)`` gives every cluster's (lines, point) at a tolerance."""
    tol_mm, at_least, edge_r = float(cfg.tol_mm), int(cfg.min_lines) + 1, float(cfg.edge_radius_mm)
    scatter = _line_scatter(refit(tol_mm), ls, at_least, edge_r, tol_mm)
    tol = float(np.clip(4.0 * scatter, TOL_FLOOR_MM, tol_mm)) if scatter is not None else tol_mm
    if scatter is not None and tol < tol_mm:  # once more on the lines that pass within that
        s2 = _line_scatter(refit(tol), ls, at_least, edge_r, tol)
        if s2 is not None:
            scatter, tol = s2, float(np.clip(4.0 * s2, TOL_FLOOR_MM, tol_mm))
    why = (f"{tol:.3f} mm, 4 × the lines' measured scatter" if scatter is not None and tol < tol_mm
           else f"edges.tol_mm, {tol:g} mm" + ("" if scatter is not None else ": no corner to measure the scatter at"))
    return tol, scatter, why


def _own_lines(fits, ls: _LineSet, tol: float, min_lines: int) -> list:
    """Each cluster's (lines, point), keeping of a corner candidate's lines those it passes nearest.

    A line is evidence for the corner candidate whose common point it passes nearest (and for those
    that are the same corner: their common points lie within tol, or within what their lines can place
    them): a line along a face passes within tol of both of its corners, but through only one of them;
    a corner split in two by noise keeps all its lines.  (A corner candidate only: the two lines that
    make a fake vertex pass exactly through it.)"""
    lines = ls.lines
    if not len(lines):
        return fits
    pts = np.array([p for _, p in fits])
    cand = np.array([len(sel) >= 2 and ls.directions(sel)[0] >= min_lines for sel, _ in fits])
    d = line_distances(pts, lines)
    d[~cand] = np.inf
    nearest = np.argmin(d, axis=0)  # (L,)
    reach = np.array([_placement_mm(tol, ls.directions(sel)[1]) for sel, _ in fits])
    gap = _point_distances(pts, pts)
    same = (gap <= tol) | (gap <= reach[:, None] + reach[None, :])  # (clusters, clusters)
    out = []
    for k, (sel, p) in enumerate(fits):
        if cand[k]:  # (a cluster that is no corner candidate keeps every line: its sel, not refitted)
            own = sel[same[k, nearest[sel]]]
            if ls.directions(own)[0] >= 2 and len(own) < len(sel):
                sel, p = own, ls.point(own)
        out.append((sel, p))
    return out


def _fake_reason(sel: np.ndarray, p: np.ndarray, turn_deg: float, ls: _LineSet, spacing: float, tol: float,
                 tol_why: str, cfg) -> str:
    """Why the cluster whose lines are ``sel`` (meeting near ``p``) is no corner; "" for a corner.
    The rule: the module docstring."""
    min_lines, min_span, edge_r = int(cfg.min_lines), float(cfg.min_span_deg), float(cfg.edge_radius_mm)
    n_lines, span = ls.distinct(sel), ls.directions(sel)[1]
    if n_lines < min_lines:
        return (f"{n_lines} line{'s' if n_lines != 1 else ''}, span {span:.1f}° (view spacing "
                f"{spacing:.1f}°): where neighbouring tangents cross; a corner turning by less than "
                f"{min_lines - 1} view spacings sends no more, so these views cannot resolve one here")
    # how round an arc the lines fit, ± 2 standard errors at σ = tol / 4 (what tol means)
    rho, g = ls.arc(sel, p)
    pm = 2.0 * (tol / 4.0) / g if g > 0 else np.inf
    if rho - pm > edge_r:
        return (f"span {span:.1f}°: its {n_lines} lines are the tangents of a {rho:.3g} ± {pm / 2:.2g} mm "
                f"arc, rounder than the {edge_r:g} mm fingertip, which meets it as a smooth boundary")
    if not abs(rho) + pm < edge_r and span < min_span:  # (ρ̂ < 0: noise, no concave arc)
        fit = (f"an arc of {rho:.3g} ± {pm / 2:.2g} mm" if rho >= 0 else  # (a concave fit is the scatter's)
               f"a radius of {rho:.3g} ± {pm / 2:.2g} mm (below 0: the lines' scatter)")
        return (f"span {span:.1f}°: its {n_lines} lines fit {fit}, so "
                f"at this line tolerance ({tol_why}) these views cannot tell a corner from a "
                f"boundary as round as the {edge_r:g} mm fingertip, and its lines span less than "
                f"the {min_span:g}° that make a corner by the paper's rule (edges.min_span_deg)")
    least = max(float(cfg.min_turn_deg), span / 2)
    if turn_deg < least:
        return (f"turn {turn_deg:.1f}°: the hull turns less here than a corner would (at least "
                f"{least:.1f}°: half its lines' span, and edges.min_turn_deg): "
                f"lines near-tangent on both sides cross here, not at a corner")
    return ""


def _add_corner(corners: list[dict], here: dict, vertices: np.ndarray, ls: _LineSet, tol: float) -> None:
    """Add a real cluster to ``corners``, or merge it into the corner it is: a corner split into
    neighbouring clusters by noise or discretisation is one corner when the lines of both pass within
    tol of one point, or when each lies within what the views can place it of the other.  The merged
    corner is where all its lines meet: the vertex of either nearest that point is reported.
    (Each corner keeps its lines as a Python set too, ``line_set``: the union is asked of every pair.)"""
    mine = here.setdefault("line_set", set(here["lines"].tolist()))
    for j, q in enumerate(corners):
        # np.union1d's sorted union, a few dozen indices: cheaper through a Python set
        union = q["line_set"] | mine
        both = sorted(union)
        pq = ls.point(both)
        # (the placement test first: it is cheap, and either test merges)
        if (math.dist(q["point"], here["point"]) <= q["u"] + here["u"]
                or ls.all_within(both, pq, tol)):
            keep = q if q["n"] >= here["n"] else here
            pool = np.concatenate([q["members"], here["members"]])
            best = pool[np.argmin(_row_norms(vertices[pool] - pq))]
            corners[j] = {**keep, "lines": np.array(both, dtype=np.asarray(q["lines"]).dtype), "line_set": union,
                          "members": pool, "vertex": vertices[best]}
            return
    corners.append(here)


def filter_edges(vertices: np.ndarray, lines: np.ndarray, cfg) -> EdgeFilterResult:
    """Label every hull vertex real or fake.  ``cfg`` is a PivotEdges (or anything with its fields).

    vertices: (m, 2) CCW hull vertices, mm; lines: (L, 4) every view's silhouette
    lines, (x0, y0) the camera centre.  Consecutive vertices closer than 2·tol form one cluster
    (one corner).  The rule and its reasons: the module docstring.
    """
    m, tol_mm = len(vertices), float(cfg.tol_mm)
    centre = vertices.mean(axis=0)
    spacing = view_spacing_deg(lines, centre) if len(lines) else 360.0
    turn = turning_angles(vertices)
    dist = line_distances(vertices, lines)
    cluster = _clusters(vertices, tol_mm)
    ids = np.unique(cluster)

    fits_at: dict[float, list] = {}
    membership = _membership(vertices, cluster, ids)  # (the same at every tolerance)

    def refit(t: float) -> list:  # (the line tolerance asks for the same t more than once)
        if t not in fits_at:
            fits_at[t] = _cluster_fits(vertices, cluster, ids, dist, lines, t, ls.projector_terms, membership)
            ls.prime(fits_at[t])
        return fits_at[t]

    ls = _LineSet(lines, centre)
    tol, scatter, tol_why = _line_tolerance(refit, ls, cfg)
    fits = _own_lines(refit(tol), ls, tol, int(cfg.min_lines))
    is_real = np.zeros(m, bool)
    evidence: list[VertexEvidence] = []
    corners: list[dict] = []  # one per corner: its lines, point, placement, members and reported vertex
    # each cluster's members, ascending (np.flatnonzero(cluster == c) of each, from one stable sort)
    by_cluster = np.argsort(cluster, kind="stable")
    cuts = np.searchsorted(cluster[by_cluster], ids).tolist() + [m]
    min_lines = int(cfg.min_lines)
    # every fit's point to every hull vertex, mm (C, m): _row_norms(vertices − p) of each, in one pass
    to_vertex = _point_distances(np.array([p for _, p in fits]).reshape(-1, 2), vertices)
    for k, (c, (sel, p)) in enumerate(zip(ids, fits)):
        members = by_cluster[cuts[k]:cuts[k + 1]]
        n_lines, span = ls.distinct(sel), ls.directions(sel)[1]
        u = _placement_mm(tol, span)
        # the hull's turn at the corner: over the cluster and every vertex within 2u of the lines' point
        # (the point and a hull vertex at the corner each lie within u of it): noise splits one corner's
        # turn into clusters more than 2·tol apart (0.64 mm at a right angle seen by 8 views through MJPG)
        near = np.zeros(m, bool)
        near[members] = True
        if n_lines >= min_lines and span > 0:  # (a vertex of 2 lines is decided by its count alone)
            near |= to_vertex[k] <= 2 * u
        turn_c = float(turn[near].sum())
        reason = _fake_reason(sel, p, turn_c, ls, spacing, tol, tol_why, cfg)
        if not reason:
            is_real[members] = True
            # the corner as the hull vertex nearest the lines' common point: exactly the corner for
            # exact cones, and the point the grasp can use
            vertex = vertices[members[np.argmin(to_vertex[k, members])]]
            _add_corner(corners, {"lines": sel, "point": p, "vertex": vertex, "n": n_lines, "u": u,
                                  "members": members}, vertices, ls, tol)
        evidence += [VertexEvidence(int(i), int(c), int(n_lines), span, turn_c, not reason, reason) for i in members]
    evidence.sort(key=lambda e: e.index)
    return EdgeFilterResult(is_real=is_real, evidence=evidence,
                            real_points=np.array([q["vertex"] for q in corners]).reshape(-1, 2),
                            face_normals=_cap_normals(vertices, lines, is_real, dist, tol_mm),
                            view_spacing_deg=spacing, line_scatter_mm=scatter, line_tol_mm=tol)


def _cap_normals(vertices: np.ndarray, lines: np.ndarray, is_real: np.ndarray, dist: np.ndarray,
                 tol: float) -> np.ndarray:
    """Inward normals of the faces hidden under caps.

    No view saw a flat face exactly edge-on, so above it the hull has a shallow
    tent of fake vertices, each made by silhouette lines through the face's two
    corners.  The face itself is then the chord between those real corners: its
    normal, not the tent's, is what a finger pressing there meets.  A run of fake
    vertices between two real ones is such a cap when every line that makes one of
    them passes through one of the two corners; an arc (lines tangent all along)
    is not.
    """
    m = len(vertices)
    out = np.full((m, 2), np.nan)
    real_idx = np.flatnonzero(is_real)
    if len(real_idx) < 2:
        return out
    through = dist[real_idx] <= tol  # (real vertices, lines): line_distances of the real vertices
    # run i: the fake vertices after real vertex i up to the next; a line of one of them that passes
    # through neither end, for all runs at once (boolean logic: the same decisions as run by run)
    run_of = np.searchsorted(real_idx, np.arange(m), side="right") - 1  # (m,) -1: before the first real one
    run_of[run_of < 0] = len(real_idx) - 1  # (those close the last run, round the polygon)
    ends_ok = through | np.concatenate([through[1:], through[:1]])  # (runs, lines): through run i's start or end
    stray = np.any((dist <= tol) & ~ends_ok[run_of], axis=1) & ~is_real  # (m,)
    spoilt = np.zeros(len(real_idx), bool)
    spoilt[run_of[stray]] = True
    starts = real_idx.tolist()
    for a, b, bad in zip(starts, starts[1:] + starts[:1], spoilt.tolist()):
        if (b - a) % m <= 1 or bad:  # no fake vertex between them, or not a cap
            continue
        e = vertices[b] - vertices[a]
        n = np.array([-e[1], e[0]]) / np.sqrt(e.dot(e))  # (np.linalg.norm(e)'s own arithmetic)
        out[np.arange(a, a + (b - a) % m) % m] = n
    return out


@dataclass
class Edges:
    """The hull with each vertex decided real (an edge of the object) or fake.

    hull: the :class:`~softgrasp.stages.hull.Hull`; is_real: (m,) bool per hull vertex;
    real_points: (r, 2) one hull vertex per real corner, world mm; evidence: per vertex, what
    decided it; face_normals: (m, 2) inward normal inferred for hull edge k (NaN: none), or None.
    """

    hull: Any
    is_real: np.ndarray
    real_points: np.ndarray
    evidence: list[VertexEvidence] = field(default_factory=list)
    face_normals: np.ndarray | None = None
    view_spacing_deg: float | None = None  # the largest gap between the cameras, seen from the hull
    line_scatter_mm: float | None = None  # how closely the lines meet at the clearest corners (None: none)
    line_tol_mm: float | None = None  # what "a line passes through a point" meant in this run
    anchoring: Any = None  # the corners' lines turned onto their points (stages.anchor.Anchoring), or None

    @property
    def source(self):
        return self.hull

    @property
    def n_real(self) -> int:
        return len(self.real_points)


@register("edges", "pivot")
@dataclass
class PivotEdges(RunStage):
    """A vertex is real where the silhouette lines of many views pivot (thresholds: module docstring)."""

    name = "edge_filter"
    tol_mm: float = 0.3  # a silhouette line "passes through" a vertex within this distance
    min_lines: int = 3  # a fake vertex is touched by 2 lines; a corner by many
    edge_radius_mm: float = 9.0  # the lines must fit no arc rounder than this: the fingertip (execute.tip_radius_mm)
    min_span_deg: float = 35.0  # where the views cannot tell sharp from round, a corner spans this (the paper's rule)
    min_turn_deg: float = 10.0  # the hull turns at a corner by this and half its lines' span (a curve: ~2°)
    anchor_corners: bool = True  # turn each real corner's lines onto their common point (stages/anchor.py)
    anchor_max_sigma_deg: float = 0.3  # ... unless the lines scatter by more than this (deg)

    def __post_init__(self) -> None:
        if not (np.isfinite(float(self.tol_mm)) and float(self.tol_mm) > 0):
            raise ConfigError("tol_mm", f"must be > 0, got {self.tol_mm:g}")
        if int(self.min_lines) < 2:
            raise ConfigError("min_lines", "must be >= 2 (every hull vertex has 2 lines)")
        if not float(self.edge_radius_mm) > 0:  # nan fails too; inf: every concurrent set is a corner
            raise ConfigError("edge_radius_mm", f"is a radius in mm, > 0, got {self.edge_radius_mm}")
        for key in ("min_span_deg", "min_turn_deg"):
            v = float(getattr(self, key))
            if not (np.isfinite(v) and 0.0 <= v <= 360.0):
                raise ConfigError(key, f"is an angle in degrees in [0, 360], got {v:g}")
        if not isinstance(self.anchor_corners, (bool, np.bool_)):
            raise ConfigError("anchor_corners", f"is true or false, got {self.anchor_corners!r}")
        s = self.anchor_max_sigma_deg
        if isinstance(s, bool) or not isinstance(s, (int, float)) or not (np.isfinite(s) and s > 0):
            raise ConfigError("anchor_max_sigma_deg", f"is an angle in degrees, > 0 and finite, got {s!r}")

    def __call__(self, x, ctx: RunContext) -> Edges:
        from softgrasp.stages.hull import Hull

        hull = upstream(x, Hull)
        if hull is None:
            raise StageError(self.name, "no hull before the edge filter in pipeline.stages")
        ef = filter_edges(hull.vertices, hull.lines, self)
        anchoring = None
        if self.anchor_corners and ef.n_real and len(hull.lines) and getattr(hull.source, "cones", None):
            anchoring = anchor_corners(hull.lines, ef.real_points, hull.centroid, float(self.anchor_max_sigma_deg))
            ef, anchoring = self._at_the_lines_scatter(hull, ef, anchoring)
            if anchoring.n_lines:
                hull, ef = _anchored(hull, ef, anchoring)
        return Edges(hull=hull, is_real=ef.is_real, real_points=ef.real_points, evidence=ef.evidence,
                     face_normals=ef.face_normals, view_spacing_deg=ef.view_spacing_deg,
                     line_scatter_mm=ef.line_scatter_mm, line_tol_mm=ef.line_tol_mm, anchoring=anchoring)

    def _at_the_lines_scatter(self, hull, ef: EdgeFilterResult, a) -> tuple[EdgeFilterResult, Any]:
        """The filter once more at a line tolerance of RETOL_SIGMAS times the scatter the anchoring
        measured (mm at the cameras' median range, at most RETOL_MAX_MM), where that exceeds ``tol_mm``;
        kept when it calls more corners real (and those anchored in turn).  At a bearing scatter of
        0.1-0.2° (0.35-0.7 mm at 200 mm) only 2-3 of a corner's lines pass within 0.3 mm of one point, and
        the filter left some corners fake: capture=mujoco's white prism before stripes (seed 0, its 4th
        corner), wood before the plain wall and two JPEG 80 copies (red, blue before stripes)."""
        if a.spread_deg is None or a.spread_deg > float(self.anchor_max_sigma_deg):
            return ef, a
        rho = float(np.median(_row_norms(hull.lines[:, :2] - hull.centroid)))
        tol = min(RETOL_SIGMAS * math.radians(a.sigma_deg) * rho, RETOL_MAX_MM)
        if tol <= float(self.tol_mm):
            return ef, a
        wider = filter_edges(hull.vertices, hull.lines, dataclasses.replace(self, tol_mm=tol))
        if wider.n_real <= ef.n_real:
            return ef, a
        return wider, anchor_corners(hull.lines, wider.real_points, hull.centroid, float(self.anchor_max_sigma_deg))


#: the line tolerance of the filter's second look, in the anchoring's measured scatter, and its cap (mm)
RETOL_SIGMAS, RETOL_MAX_MM = 3.0, 1.0


def _anchored(hull, ef: EdgeFilterResult, a) -> tuple[Any, EdgeFilterResult]:
    """The hull of the anchored lines and the filter's decisions carried over to it.

    The filter is not run again: the anchored corners' lines now meet exactly, and the line tolerance
    it would measure there (4 × their scatter) would be the floor, too tight for the corners left as
    they were.  Each real corner is the new hull's vertices within the run's line tolerance of its point
    (the anchored point, or the filter's corner where it was refused), and, where lines left as they
    were cut that point off, within twice the cut's depth (at most RETOL_MAX_MM more); its reported
    point is the nearest of them.  The other vertices are fake, with the evidence of the old vertex
    nearest them."""
    from softgrasp.stages.cones import Cone
    from softgrasp.stages.hull import visual_hull

    sil = hull.source
    L = a.lines
    cones = [Cone(view=c.view, apex=c.apex, dir_s=L[2 * k, 2:].copy(), dir_e=L[2 * k + 1, 2:].copy())
             for k, c in enumerate(sil.cones)]
    new = visual_hull(cones)
    new.source = sil
    V, tol = new.vertices, float(ef.line_tol_mm or 0.3)
    targets = np.where(np.isfinite(a.points), a.points, ef.real_points)
    is_real = np.zeros(len(V), bool)
    picked = []
    from shapely.geometry import Point
    for q in targets:
        d = _row_norms(V - q)
        # a line left as measured (cutting the point by more than the turned lines' reach) chamfers the
        # corner: the chamfer's vertices, up to ~2x its depth from the point, are the corner's
        # (measured: the ray caster's blue prism before stripes by segment=color kept 2 of its 4 corners)
        pt = Point(float(q[0]), float(q[1]))
        depth = 0.0 if new.polygon.covers(pt) else float(new.polygon.exterior.distance(pt))
        near = np.flatnonzero((d <= tol + min(2.0 * depth, RETOL_MAX_MM)) & ~is_real)
        if len(near):
            is_real[near] = True
            picked.append(int(near[np.argmin(d[near])]))
    old_real = np.flatnonzero(ef.is_real)
    to_old = _point_distances(V, hull.vertices)  # (new, old)
    evidence = []
    for i in range(len(V)):
        if is_real[i]:
            j = int(old_real[np.argmin(to_old[i, old_real])])
            e = ef.evidence[j]
            evidence.append(VertexEvidence(i, e.cluster, e.n_lines, e.span_deg, e.turn_deg, True, ""))
        else:
            j = int(np.argmin(to_old[i]))
            e = ef.evidence[j]
            reason = e.reason or "a vertex beside a corner whose lines were turned onto it (edges.anchor_corners)"
            evidence.append(VertexEvidence(i, e.cluster, e.n_lines, e.span_deg, e.turn_deg, False, reason))
    new_ef = EdgeFilterResult(is_real=is_real, evidence=evidence, real_points=V[picked].reshape(-1, 2),
                              face_normals=_cap_normals(V, new.lines, is_real, line_distances(V, new.lines), tol),
                              view_spacing_deg=ef.view_spacing_deg, line_scatter_mm=ef.line_scatter_mm,
                              line_tol_mm=ef.line_tol_mm)
    return new, new_ef
