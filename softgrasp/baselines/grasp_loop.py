"""The grasp criterion one angle at a time, in plain Python (the benchmark's baseline).

The same maths as :func:`softgrasp.stages.grasp_score.evaluate_lines` and the same
search as :func:`~softgrasp.stages.grasp_score.score_grasp` (a grid over [0°, 180°),
two refinements around its minimum, every vertex direction exactly), written as
the per-angle loop a first implementation would be: for each angle, for each
edge, intersect; then the normal and α at each contact.
"""

from __future__ import annotations

import math

import numpy as np
import shapely
from shapely.geometry import Polygon

__all__ = ["LoopScorer", "score_grasp_loop"]

_TWO_PI = 2.0 * math.pi


class LoopScorer:
    """J(φ) for lines through ``p`` across the CCW convex polygon V, one φ per call."""

    def __init__(self, V, real, p, k1: float, k2: float, scale: float, capture_mm: float = 0.0,
                 face_normals=None):
        self.V = [(float(x), float(y)) for x, y in np.asarray(V, float)]
        self.real = [bool(r) for r in real]
        self.p = (float(p[0]), float(p[1]))
        self.k1, self.k2, self.scale = float(k1), float(k2), float(scale)
        self.cap = max(float(capture_mm), 1e-7)
        m = len(self.V)
        self.e, self.L, self.n, self.ang = [], [], [], []
        for i in range(m):
            (x0, y0), (x1, y1) = self.V[i], self.V[(i + 1) % m]
            ex, ey = x1 - x0, y1 - y0
            L = math.hypot(ex, ey)
            self.e.append((ex, ey))
            self.L.append(L)
            self.n.append((-ey / L, ex / L))
            self.ang.append(math.atan2(ex / L, -ey / L))
        self.face = None
        if face_normals is not None:
            self.face = [None if not math.isfinite(float(f[0])) else (float(f[0]), float(f[1]))
                         for f in np.asarray(face_normals, float)]

    def _hit(self, ux: float, uy: float):
        best = (math.inf, -1, 0.0)
        px, py = self.p
        for j, ((vx, vy), (ex, ey)) in enumerate(zip(self.V, self.e)):
            den = ux * ey - uy * ex
            if den == 0.0:
                continue
            wx, wy = vx - px, vy - py
            t = (wx * ey - wy * ex) / den
            s = (wx * uy - wy * ux) / den
            if -1e-12 <= s <= 1 + 1e-12 and t > 0 and t < best[0]:
                best = (t, j, min(max(s, 0.0), 1.0))
        if best[1] < 0:
            raise ValueError("the centre is not inside the polygon")
        return best

    @staticmethod
    def _angle(ax, ay, bx, by) -> float:
        a = math.degrees(math.atan2(abs(ax * by - ay * bx), ax * bx + ay * by))
        return 0.0 if a < 1e-12 else a  # grasp_score.ANGLE_ZERO_DEG

    def _alpha(self, k: int, s: float, cx: float, cy: float) -> tuple[float, bool]:
        m, L, real = len(self.V), self.L, self.real
        k0, k1 = (k - 1) % m, (k + 1) % m
        at_start = s * L[k] <= self.cap and real[k]
        at_end = (1 - s) * L[k] <= self.cap and real[k1] and not at_start
        first = s < 0.5
        nb = k0 if first else k1
        smooth = not (real[k] if first else real[k1])
        f = ((0.5 - s) * L[k] if first else (s - 0.5) * L[k]) / (0.5 * (L[k] + L[nb]))
        dang = (self.ang[nb] - self.ang[k] + math.pi) % _TWO_PI - math.pi
        a = self.ang[k] + (f * dang if smooth else 0.0)
        nx, ny = math.cos(a), math.sin(a)
        if self.face is not None and self.face[k] is not None:
            nx, ny = self.face[k]
        alpha = self._angle(nx, ny, cx, cy)
        vtx = k if at_start else (k1 if at_end else -1)
        if vtx >= 0:
            na, nb_ = self.n[(vtx - 1) % m], self.n[vtx]
            a_a = math.atan2(na[1], na[0])
            beta = (math.atan2(nb_[1], nb_[0]) - a_a) % _TWO_PI
            delta = (math.atan2(cy, cx) - a_a) % _TWO_PI
            alpha = 0.0 if delta <= beta + 1e-12 else min(self._angle(*na, cx, cy), self._angle(*nb_, cx, cy))
        return alpha, vtx >= 0

    def J(self, phi: float) -> tuple[float, float, float]:
        """(J, d_mm, α_deg) of the line at direction ``phi`` (rad)."""
        ux, uy = math.cos(phi), math.sin(phi)
        ta, ka, sa = self._hit(ux, uy)
        tb, kb, sb = self._hit(-ux, -uy)
        a1, _ = self._alpha(ka, sa, -ux, -uy)
        a2, _ = self._alpha(kb, sb, ux, uy)
        d = ta + tb
        alpha = max(a1, a2)
        return self.k1 * d / self.scale + self.k2 * alpha, d, alpha


def score_grasp_loop(vertices, is_real, k1: float, k2: float, cfg, centroid=None,
                     face_normals=None) -> dict:
    """score_grasp's search, one angle at a time: ``theta_deg``, ``J``, ``d_mm``, ``alpha_deg``, ``curve_J``."""
    V = np.asarray(vertices, float)
    poly = Polygon(V)
    p = np.array(poly.centroid.coords[0]) if centroid is None else np.asarray(centroid, float)
    scale = float(shapely.minimum_bounding_radius(poly)) if cfg.normalize else 1.0
    sc = LoopScorer(V, is_real, p, k1, k2, scale, float(cfg.vertex_capture_mm), face_normals)
    G = int(cfg.grid)
    grid = [i * math.pi / G for i in range(G)]
    vdir = [math.atan2(y - p[1], x - p[0]) % math.pi for x, y in V]
    curve = [sc.J(phi)[0] for phi in grid + vdir]
    j = min(range(G), key=curve.__getitem__)
    lo, hi = grid[j] - math.pi / G, grid[j] + math.pi / G
    best = grid[j]
    for _ in range(2):
        fine = [lo + (hi - lo) * i / 200 for i in range(201)]
        Jf = [sc.J(phi)[0] for phi in fine]
        i = min(range(201), key=Jf.__getitem__)
        best = fine[i]
        w = (hi - lo) / 200
        lo, hi = fine[i] - w, fine[i] + w
    cand = [best] + vdir
    res = [sc.J(phi) for phi in cand]
    i = min(range(len(cand)), key=lambda k: res[k][0])
    return {"theta_deg": math.degrees(cand[i] % math.pi) % 180.0, "J": res[i][0], "d_mm": res[i][1],
            "alpha_deg": res[i][2], "curve_J": curve}
