"""Edge filtering: which hull vertices are real edges of the object, which are fake.

n views give up to 2n hull vertices.  A fake vertex is where two silhouette lines
of neighbouring tangents cross; a real corner is where the silhouette lines of
*many* viewpoints pivot: every view that sees the corner on its silhouette sends
a line through it, and those lines turn by the corner's exterior angle.  So a
vertex (or a tight cluster of vertices: with noise a corner splits into several)
is real when

* at least ``min_lines`` distinct lines pass within ``tol_mm`` of one point, and
* those lines' directions span at least ``min_span_deg``.

Why these defaults: a fake vertex is touched by exactly 2 lines, so 3 is the least
evidence that can tell them apart.  A smooth boundary of curvature radius ρ also
sends near-concurrent lines, within tol over a span of 2·acos(1 - tol/ρ); for the
paper's column (ρ = 18 mm) at tol 0.3 mm that is 21°, so a corner must turn the
lines by more than that: 35° (a regular octagon's corner, 45°, still counts).
tol 0.3 mm is about 3σ of where a silhouette line passes with noise=paper
(bearing σ ≈ 0.03° at 200 mm plus the arm's ±0.1 mm).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["VertexEvidence", "EdgeFilterResult", "filter_edges", "line_distances", "turning_angles"]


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
    real_points: np.ndarray  # (r, 2) one point per real corner (the lines' common point), mm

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


def _common_point(lines: np.ndarray) -> np.ndarray:
    """Least-squares point nearest to all lines."""
    d = lines[:, 2:]
    P = np.eye(2)[None] - d[:, :, None] * d[:, None, :]
    A = P.sum(axis=0)
    b = np.einsum("kij,kj->i", P, lines[:, :2])
    return np.linalg.solve(A, b)


def filter_edges(vertices: np.ndarray, lines: np.ndarray, cfg) -> EdgeFilterResult:
    """Label every hull vertex real or fake.  ``cfg`` is an EdgeFilterConfig.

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
    real_points = []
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
            n_lines, span = len(sel), _span_deg(lines[sel, 2:])
        real = n_lines >= int(cfg.min_lines) and span >= float(cfg.min_span_deg)
        if real:
            is_real[members] = True
            # a corner split into neighbouring clusters by discretisation is still one corner
            dup = [k for k, q in enumerate(real_points) if np.linalg.norm(q - p) <= 2 * tol]
            if dup:
                real_points[dup[0]] = 0.5 * (real_points[dup[0]] + p)
            else:
                real_points.append(p)
        t = float(turn[members].sum())
        evidence += [VertexEvidence(int(i), int(c), int(n_lines), span, t, bool(real)) for i in members]
    evidence.sort(key=lambda e: e.index)
    return EdgeFilterResult(is_real=is_real, evidence=evidence,
                            real_points=np.array(real_points).reshape(-1, 2))
