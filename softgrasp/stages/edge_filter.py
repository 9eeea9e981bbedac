"""Edge filtering: which hull vertices are real edges of the object, which are fake.

n views give up to 2n hull vertices.  A fake vertex is where two silhouette lines
of neighbouring tangents cross; a real corner is where the silhouette lines of
*many* viewpoints pivot: every view that sees the corner on its silhouette sends
a line through it, and those lines turn by the corner's exterior angle.  So a
vertex (or a tight cluster of vertices: with noise a corner splits into several)
is real when

* at least ``min_lines`` lines of different directions pass within ``tol_mm`` of one point,
* those lines' directions span at least ``min_span_deg``, and
* the hull itself turns by at least ``min_turn_deg`` there.

Why these defaults: a fake vertex is touched by exactly 2 lines, so 3 is the least
evidence that can tell them apart.  A smooth boundary of curvature radius ρ also
sends near-concurrent lines, within tol over a span of 2·acos(1 - tol/ρ); for the
paper's column (ρ = 18 mm) at tol 0.3 mm that is 21°, so a corner must turn the
lines by more than that: 35° (a regular octagon's corner, 45°, still counts).
tol 0.3 mm is about 3σ of where a silhouette line passes with noise=paper
(bearing σ ≈ 0.03° at 200 mm plus the arm's ±0.1 mm).  The turn test catches a least-
squares point that drifted off a curve, where near-tangent lines on both sides pass
within tol: within a cluster (2·tol across) a smooth boundary turns the hull by at most
2·tol/ρ (1.9° for the column), a corner by its exterior angle, shared at worst with
one neighbouring fake vertex of a cap: 15° keeps every corner of 45° or sharper.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from typing import Any

import numpy as np

from softgrasp.errors import ConfigError
from softgrasp.errors import StageError
from softgrasp.stages.base import RunContext, RunStage, register, upstream

__all__ = ["Edges", "PivotEdges", "VertexEvidence", "EdgeFilterResult", "filter_edges", "line_distances",
           "turning_angles"]


@dataclass
class VertexEvidence:
    index: int  # hull vertex index
    cluster: int  # vertices of one corner share a cluster id
    n_lines: int  # distinct silhouette lines through the cluster's point
    span_deg: float  # angular span of those lines
    turn_deg: float  # the cluster's exterior (turning) angle on the hull
    real: bool

    def to_dict(self) -> dict:
        return {"index": self.index, "cluster": self.cluster, "n_lines": self.n_lines,
                "span_deg": round(self.span_deg, 3), "turn_deg": round(self.turn_deg, 3), "real": self.real}


@dataclass
class EdgeFilterResult:
    is_real: np.ndarray  # (m,) bool per hull vertex
    evidence: list[VertexEvidence]
    real_points: np.ndarray  # (r, 2) one hull vertex per real corner, mm
    face_normals: np.ndarray | None = None  # (m, 2) inward normal inferred for edge k (NaN: none)

    @property
    def n_real(self) -> int:
        return len(self.real_points)


def line_distances(points: np.ndarray, lines: np.ndarray) -> np.ndarray:
    """(P, L) distances (mm) from points (P, 2) to lines (L, 4) = (x0, y0, dx, dy), d unit."""
    rel = points[:, None, :] - lines[None, :, :2]
    return np.abs(rel[..., 0] * lines[None, :, 3] - rel[..., 1] * lines[None, :, 2])


def turning_angles(vertices: np.ndarray) -> np.ndarray:
    """Exterior angle (deg, positive for a convex CCW turn) at each polygon vertex."""
    e_in = vertices - np.roll(vertices, 1, axis=0)
    e_out = np.roll(vertices, -1, axis=0) - vertices
    a = np.arctan2(e_in[:, 0] * e_out[:, 1] - e_in[:, 1] * e_out[:, 0], np.einsum("ij,ij->i", e_in, e_out))
    return np.rad2deg(a)


def _span_deg(dirs: np.ndarray) -> float:
    """Smallest arc (deg) holding every undirected line direction (period 180°)."""
    if len(dirs) < 2:
        return 0.0
    a = np.sort(np.rad2deg(np.arctan2(dirs[:, 1], dirs[:, 0])) % 180.0)
    gaps = np.diff(np.concatenate([a, [a[0] + 180.0]]))
    return float(180.0 - gaps.max())


def _distinct_directions(dirs: np.ndarray, sep_deg: float = 1.0) -> int:
    """How many different directions (period 180°) the lines have, closer than sep_deg counted once.

    The left silhouette of one view and the right of another can be the same line to a
    fraction of a degree; that is one piece of evidence, not two.
    """
    if len(dirs) == 0:
        return 0
    a = np.sort(np.rad2deg(np.arctan2(dirs[:, 1], dirs[:, 0])) % 180.0)
    gaps = np.diff(np.concatenate([a, [a[0] + 180.0]]))
    return max(1, int(np.sum(gaps > sep_deg)))


def _common_point(lines: np.ndarray) -> np.ndarray:
    """Least-squares point nearest to all lines."""
    d = lines[:, 2:]
    P = np.eye(2)[None] - d[:, :, None] * d[:, None, :]
    A = P.sum(axis=0)
    b = np.einsum("kij,kj->i", P, lines[:, :2])
    return np.linalg.solve(A, b)


def filter_edges(vertices: np.ndarray, lines: np.ndarray, cfg) -> EdgeFilterResult:
    """Label every hull vertex real or fake.  ``cfg`` is a PivotEdges (or anything with its fields).

    vertices: (m, 2) CCW hull vertices, mm; lines: (L, 4) every view's silhouette
    lines.  Consecutive vertices closer than 2·tol form one cluster (one corner).
    """
    m, tol = len(vertices), float(cfg.tol_mm)
    turn = turning_angles(vertices)
    dist = line_distances(vertices, lines)
    # clusters of consecutive close vertices (cyclic)
    step = np.linalg.norm(vertices - np.roll(vertices, 1, axis=0), axis=1)  # to the previous vertex
    breaks = step > 2 * tol
    if not breaks.any():
        cluster = np.zeros(m, int)
    else:
        first = int(np.flatnonzero(breaks)[0])
        order = (np.arange(m) + first) % m
        cluster = np.empty(m, int)
        cluster[order] = np.cumsum(breaks[order]) - 1
    is_real = np.zeros(m, bool)
    evidence: list[VertexEvidence] = []
    real_points: list[np.ndarray] = []
    common: list[np.ndarray] = []
    gaps: list[float] = []
    for c in np.unique(cluster):
        members = np.flatnonzero(cluster == c)
        sel = np.flatnonzero((dist[members] <= tol).any(axis=0))
        n_lines, span = len(sel), 0.0
        if n_lines >= 2:
            p = _common_point(lines[sel]) if n_lines >= 2 else vertices[members[0]]
            for _ in range(2):  # refit on the lines that really pass through the common point
                near = np.flatnonzero(line_distances(p[None], lines)[0] <= tol)
                if len(near) < 2:
                    break
                sel = near
                p = _common_point(lines[sel])
            n_lines, span = _distinct_directions(lines[sel, 2:]), _span_deg(lines[sel, 2:])
        turn_c = float(turn[members].sum())
        real = (n_lines >= int(cfg.min_lines) and span >= float(cfg.min_span_deg)
                and turn_c >= float(cfg.min_turn_deg))
        if real:
            is_real[members] = True
            # report the corner as the hull vertex nearest the lines' common point: it is
            # exactly the corner for exact cones, and the point the grasp can use
            dv = np.linalg.norm(vertices[members] - p, axis=1)
            v, gap = vertices[members[np.argmin(dv)]], float(dv.min())
            # a corner split into neighbouring clusters by discretisation is still one corner:
            # keep the vertex that lies closest to the lines' common point
            dup = [k for k, q in enumerate(common) if np.linalg.norm(q - p) <= 2 * tol]
            if not dup:
                common.append(p)
                real_points.append(v)
                gaps.append(gap)
            elif gap < gaps[dup[0]]:
                real_points[dup[0]], gaps[dup[0]] = v, gap
        t = float(turn[members].sum())
        evidence += [VertexEvidence(int(i), int(c), int(n_lines), span, t, bool(real)) for i in members]
    evidence.sort(key=lambda e: e.index)
    return EdgeFilterResult(is_real=is_real, evidence=evidence,
                            real_points=np.array(real_points).reshape(-1, 2),
                            face_normals=_cap_normals(vertices, lines, is_real, dist, tol))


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
    for a, b in zip(real_idx, np.roll(real_idx, -1)):
        run = (np.arange(a + 1, a + (b - a) % m) % m)
        if len(run) == 0:
            continue
        pa, pb = vertices[a], vertices[b]
        near_a = line_distances(pa[None], lines)[0] <= tol
        near_b = line_distances(pb[None], lines)[0] <= tol
        if all(np.all((near_a | near_b)[dist[v] <= tol]) for v in run):
            e = pb - pa
            n = np.array([-e[1], e[0]]) / np.linalg.norm(e)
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
    min_span_deg: float = 35.0  # the lines through a real corner turn by its exterior angle
    min_turn_deg: float = 15.0  # ... and so does the hull there (a smooth curve: ~2°)

    def __post_init__(self) -> None:
        if not (np.isfinite(float(self.tol_mm)) and float(self.tol_mm) > 0):
            raise ConfigError("tol_mm", f"must be > 0, got {self.tol_mm:g}")
        if int(self.min_lines) < 2:
            raise ConfigError("min_lines", "must be >= 2 (every hull vertex has 2 lines)")

    def __call__(self, x, ctx: RunContext) -> Edges:
        from softgrasp.stages.hull import Hull

        hull = upstream(x, Hull)
        if hull is None:
            raise StageError(self.name, "no hull before the edge filter in pipeline.stages")
        ef = filter_edges(hull.vertices, hull.lines, self)
        return Edges(hull=hull, is_real=ef.is_real, real_points=ef.real_points, evidence=ef.evidence,
                     face_normals=ef.face_normals)
