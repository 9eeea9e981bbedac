"""Grasp score: the paper's criterion J = k1·d + k2·α over lines through the centroid.

Each line through the hull's centroid p_g, at direction φ ∈ [0°, 180°) CCW from +x,
meets the boundary at c1 (along +u) and c2 (along -u).  d = |c1 c2| (divided by
the radius of the hull's smallest enclosing circle when ``normalize``); α [deg] is
the larger of the two angles between the inward normal at c_i and the chord.

* On an edge the normal is the edge's — except across a *fake* vertex, where the
  boundary is treated as smooth: each edge touches the object near its midpoint and
  the normal turns linearly with arclength from one edge's midpoint to the next
  (as on a circle), so the hull of a column has α ≈ 0 through its centre.
* At a *real* vertex the normal is the interval between the two edges' normals and
  α_i is the smallest angle in it (0 when the chord lies inside): a soft finger
  envelops the edge.  J then dips at exactly the vertex direction, which a grid
  never hits, so every vertex direction is evaluated exactly besides the grid.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import shapely
from shapely.geometry import Polygon

from typing import Any

from softgrasp.errors import ConfigError, StageError
from softgrasp.rows import rows
from softgrasp.stages.base import RunContext, RunStage, register, upstream

__all__ = ["Grasp", "PaperCriterion", "GraspResult", "evaluate_lines", "score_grasp", "polar_radius"]


@dataclass
class GraspResult:
    theta_deg: float  # closing line direction, CCW from +x, [0, 180)
    contacts: np.ndarray  # (2, 2) c1 (along +u), c2, world mm
    d_mm: float
    d: float  # the d that enters J (normalised or mm)
    alpha_deg: float
    alphas_deg: np.ndarray  # (2,) per contact
    J: float
    contact_kinds: tuple[str, str]  # "edge" or "vertex"
    normals_in: np.ndarray  # (2, 2) inward normals the fingers meet at c1, c2 (as scored)
    scale_mm: float  # what d was divided by (1 when not normalised)
    centroid: np.ndarray
    curve_phi_deg: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0))
    curve_J: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0))
    curve_d: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0))
    curve_alpha: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0))
    rejected: int = 0  # better-scoring lines the hand could not execute
    leans_deg: np.ndarray = field(default_factory=lambda: np.zeros(0))  # (2,) the boundary's lean at c1, c2 (slices)

    def to_dict(self) -> dict:
        return {
            "theta_deg": float(self.theta_deg),
            "theta_paper_deg": float(paper_angle_deg(self.theta_deg)),
            "contacts_mm": self.contacts.tolist(),
            "d_mm": float(self.d_mm),
            "d": float(self.d),
            "alpha_deg": float(self.alpha_deg),
            "alphas_deg": [float(a) for a in self.alphas_deg],
            "J": float(self.J),
            "contact_kinds": list(self.contact_kinds),
            "normals_in": self.normals_in.tolist(),
            "scale_mm": float(self.scale_mm),
            "rejected_candidates": int(self.rejected),
            # slices only: the lean at each contact, included in alphas_deg (with_lean)
            **({"leans_deg": [float(v) for v in self.leans_deg]} if len(self.leans_deg) else {}),
        }


def paper_angle_deg(theta_deg: float) -> float:
    """Our closing-line angle (CCW from +x) in the paper's frame: clockwise from image-up, [0, 180)."""
    return float((90.0 - theta_deg) % 180.0)


def _edges(V: np.ndarray):
    """Each edge's vector e (m, 2), length L (m,) and inward normal (m, 2) of the CCW polygon V, mm: the
    arithmetic of np.roll(V, −1, axis=0) − V and np.linalg.norm(e, axis=1) (sqrt(ex² + ey²)) without
    their overhead."""
    e = np.concatenate([V[1:], V[:1]]) - V
    ex, ey = e[:, 0], e[:, 1]
    L = np.sqrt(ex * ex + ey * ey)
    n_in = np.stack([-ey, ex], axis=1) / L[:, None]  # left of a CCW edge is inside
    return e, L, n_in


def _polar(V: np.ndarray, p: np.ndarray):
    """The vertices seen from p: (w = V − p, their angles, the first vertex by angle, every vertex's angle
    from it, the vertex order from it, whether the angles increase along the polygon: p inside a convex
    one)."""
    w = V - p
    ang = np.arctan2(w[:, 1], w[:, 0])
    start = int(np.argmin(ang))
    rel = (ang - ang[start]) % (2 * np.pi)
    order = (np.arange(len(V)) + start) % len(V)
    return w, ang[start], rel[order], order, bool(np.all(np.diff(rel[order]) > 0))


class _PolarLookup:
    """The convex path's edge lookup from :func:`_polar` of a polygon: the vertex order from the first by
    angle with the last one first (a direction before the first vertex's angle is on the last vertex's
    edge), and the vertices seen from p and the edges as component arrays."""

    def __init__(self, e: np.ndarray, polar):
        w, self.ang0, self.rel_o, order, self.convex = polar
        self.order_ext = np.concatenate([order[-1:], order])
        self.wx, self.wy = np.ascontiguousarray(w[:, 0]), np.ascontiguousarray(w[:, 1])
        self.ex, self.ey = np.ascontiguousarray(e[:, 0]), np.ascontiguousarray(e[:, 1])


def _wrap_2pi(x: np.ndarray) -> np.ndarray:
    """x % 2π for x in (−2π, 2π], as numpy's remainder gives it (x + 2π below 0, 0 at 2π: a direction
    at π seen from a vertex at −π), without its cost."""
    return np.where(x < 0, x + 2 * np.pi, np.where(x >= 2 * np.pi, x - 2 * np.pi, x))


def _convex_hits_xy(b: _PolarLookup, ux: np.ndarray, uy: np.ndarray, bearing: np.ndarray | None = None):
    """The convex path of :func:`_hits`, on component arrays: each direction (ux, uy)'s edge by binary
    search over the vertices' angles; (k, s, t, good): ``good`` where the hit is on its edge in front
    of p.  ``bearing``: np.arctan2(uy, ux) (rad), when the caller has it (a fixed grid's are cached)."""
    ua = _wrap_2pi((np.arctan2(uy, ux) if bearing is None else bearing) - b.ang0)
    k = np.take(b.order_ext, np.searchsorted(b.rel_o, ua, side="right"))
    ekx, eky, wkx, wky = np.take(b.ex, k), np.take(b.ey, k), np.take(b.wx, k), np.take(b.wy, k)
    den = ux * eky - uy * ekx
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (wkx * eky - wky * ekx) / den
        s = (wkx * uy - wky * ux) / den
    return k, s, t, np.isfinite(t) & (t > 0) & (s > -1e-9) & (s < 1 + 1e-9)


def _hits(V: np.ndarray, e: np.ndarray, p: np.ndarray, u: np.ndarray, polar=None):
    """For unit directions u (K, 2) from p inside the polygon: edge index, param s, distance t.

    Seen from a point inside a convex polygon the vertices' polar angles increase
    monotonically, so each direction's edge is found by binary search (O(K log m): a
    2048-vertex cross-section costs what a square does).  Other polygons (a non-convex
    truth) take the brute-force nearest hit over all edges.  ``polar``: :func:`_polar` of V, p.
    """
    polar = _polar(V, p) if polar is None else polar
    if polar[-1]:
        k, s, t, good = _convex_hits_xy(_PolarLookup(e, polar), u[:, 0], u[:, 1])
        if np.all(good):
            return k, np.clip(s, 0.0, 1.0), t
    wb = polar[0][None, :, :]
    den = u[:, None, 0] * e[None, :, 1] - u[:, None, 1] * e[None, :, 0]  # cross(u, e)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (wb[..., 0] * e[None, :, 1] - wb[..., 1] * e[None, :, 0]) / den
        s = (wb[..., 0] * u[:, None, 1] - wb[..., 1] * u[:, None, 0]) / den
    ok = (s >= -1e-12) & (s <= 1 + 1e-12) & (t > 0) & np.isfinite(t)
    t_ok = np.where(ok, t, np.inf)
    k = np.argmin(t_ok, axis=1)
    r = np.arange(len(u))
    if not np.all(np.isfinite(t_ok[r, k])):
        raise StageError("grasp_score", "the centroid is not inside the hull (degenerate hull?)")
    return k, np.clip(s[r, k], 0.0, 1.0), t_ok[r, k]


def _hits_both(V: np.ndarray, e: np.ndarray, p: np.ndarray, u: np.ndarray):
    """:func:`_hits` for the directions u and −u, in one pass where the polygon allows: ((k, s, t) along
    u, (k, s, t) along −u).  Each half is checked as a call of its own would check it, and a half that
    fails the convex path takes the brute-force one alone, as it would."""
    polar = _polar(V, p)
    if not polar[-1]:
        return _hits(V, e, p, u, polar), _hits(V, e, p, -u, polar)
    k, s, t, good = _convex_hits_xy(_PolarLookup(e, polar), np.concatenate([u[:, 0], -u[:, 0]]),
                                    np.concatenate([u[:, 1], -u[:, 1]]))
    K, out = len(u), []
    for half, sign in ((slice(0, K), 1.0), (slice(K, 2 * K), -1.0)):
        out.append((k[half], np.clip(s[half], 0.0, 1.0), t[half]) if np.all(good[half])
                   else _hits(V, e, p, sign * u, polar))
    return out[0], out[1]


def _angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Unsigned angle (deg) between unit vectors, row-wise: atan2(|a × b|, a · b), exact to rounding at
    every angle (arccos of the dot product loses half the digits near 0°, where a good grasp's α lies:
    at α = 0.0007° one rounding of the cosine moves it by 5e-10°, and below 1e-6° it is 0).  Angles
    under ANGLE_ZERO_DEG are 0: the rounding of the unit vectors themselves, so that two contacts
    square to their faces by construction tie exactly, as they did under arccos."""
    return _angle_xy(a[:, 0], a[:, 1], b[:, 0], b[:, 1])


#: deg: an angle between unit vectors below this is rounding (their components' 1e-16 is 6e-15°)
ANGLE_ZERO_DEG = 1e-12


class _Boundary:
    """A hull prepared for many lines through one point p: what :func:`evaluate_lines` reads per edge,
    computed once per hull instead of once a pass (the grasp score makes three).

    Per edge k: its vector, length, inward normal and the normal's angle; the polar lookup of the
    convex path; and per edge and side (index 2k + side, side 0 for a contact nearer the edge's start,
    1 nearer its end): whether the boundary is smooth across that vertex (a fake vertex: the normal
    turns), half the two edges' lengths, how far the normal turns to the neighbour's, and the unit
    normal a contact there meets when it does not turn (the edge's, or a face normal inferred under a
    cap, ``face_n``).  Each entry is computed as the per-contact arithmetic computed it, so the
    contacts' values are the same to the bit."""

    def __init__(self, V: np.ndarray, real: np.ndarray, p: np.ndarray, face_n: np.ndarray | None):
        self.real = real
        self.e, self.L, self.n_in = _edges(V)
        self.polar = _polar(V, p)
        m = len(V)
        i = np.arange(m)
        self.prev, self.next = (i - 1) % m, (i + 1) % m
        self.real_next = real[self.next]
        ang = self.ang = np.arctan2(self.n_in[:, 1], self.n_in[:, 0])
        kk, nb = np.repeat(i, 2), np.stack([self.prev, self.next], 1).ravel()
        self.smooth2 = ~np.stack([real, self.real_next], 1).ravel()
        self.span2 = 0.5 * (self.L[kk] + self.L[nb])
        self.dang2 = (ang[nb] - ang[kk] + np.pi) % (2 * np.pi) - np.pi
        # a contact's normal where it does not turn: the edge's, at the angle the interpolation gives
        # with no turn (ang + 0·dang: NaN beside an edge of no length, +0 for −0), per edge and side
        a2 = ang[kk] + 0.0 * self.dang2
        self.nx2, self.ny2 = np.cos(a2), np.sin(a2)
        self.turns2 = self.smooth2.copy()  # the contacts whose normal is interpolated
        if face_n is not None:  # a face inferred under a cap of fake vertices: its normal, not the tent's
            has = np.repeat(np.isfinite(face_n[:, 0]), 2)
            self.nx2 = np.where(has, np.repeat(face_n[:, 0], 2), self.nx2)
            self.ny2 = np.where(has, np.repeat(face_n[:, 1], 2), self.ny2)
            self.turns2 &= ~has
        self.look = _PolarLookup(self.e, self.polar)


def _angle_xy(ax, ay, bx, by) -> np.ndarray:
    """:func:`_angle` on component arrays (the dot product + 0.0: a sum of two −0 products is +0, as
    numpy's einsum gave it before)."""
    ang = np.rad2deg(np.arctan2(np.abs(ax * by - ay * bx), ax * bx + ay * by + 0.0))
    return np.where(ang < ANGLE_ZERO_DEG, 0.0, ang)


def _alpha(b: _Boundary, k, s, cx, cy, capture):
    """α_i (deg), whether the contact holds a vertex, and the normal it meets as components (Nx, Ny), for
    contacts on edge k at param s whose chord towards the other contact is (cx, cy)."""
    Lk = np.take(b.L, k)
    # Smooth boundary across fake vertices: each hull edge is tangent to the object near
    # its midpoint, and between neighbouring midpoints the normal turns linearly with
    # arclength, as on a circle.  At a real vertex the edge keeps its own normal.
    j = 2 * k + (s >= 0.5)  # the contact's side of its edge
    Nx, Ny = np.take(b.nx2, j), np.take(b.ny2, j)
    t = np.flatnonzero(np.take(b.turns2, j))
    if len(t):
        st, jt = np.take(s, t), np.take(j, t)
        f = np.abs(st - 0.5) * np.take(Lk, t) / np.take(b.span2, jt)  # 0 at this midpoint, 1 at the other
        a = np.take(b.ang, np.take(k, t)) + f * np.take(b.dang2, jt)
        Nx[t], Ny[t] = np.cos(a), np.sin(a)
    # an edge's own normal is within 90° of the chord that crosses it, but one interpolated towards
    # a neighbour far round a sharp fake vertex can turn past it: the finger then meets the
    # boundary no better than tangentially, and 90° is the worst α there is
    alpha = np.minimum(_angle_xy(Nx, Ny, cx, cy), 90.0)
    on_v = np.zeros(len(k), bool)
    sL, eL = s * Lk, (1 - s) * Lk
    near = np.flatnonzero((sL <= capture) | (eL <= capture))
    if len(near):
        kn = np.take(k, near)
        at_start = (np.take(sL, near) <= capture) & np.take(b.real, kn)
        at_end = (np.take(eL, near) <= capture) & np.take(b.real_next, kn) & ~at_start
        hold = at_start | at_end
        near, at_start, kn = near[hold], at_start[hold], kn[hold]
    if len(near):
        on_v[near] = True
        vtx = np.where(at_start, kn, np.take(b.next, kn))
        na, nb = rows(b.n_in, np.take(b.prev, vtx)), rows(b.n_in, vtx)  # the incoming and outgoing edges' normals
        c = np.stack([np.take(cx, near), np.take(cy, near)], axis=1)
        a_a = np.arctan2(na[:, 1], na[:, 0])
        beta = (np.arctan2(nb[:, 1], nb[:, 0]) - a_a) % (2 * np.pi)  # exterior angle, CCW
        delta = (np.arctan2(c[:, 1], c[:, 0]) - a_a) % (2 * np.pi)
        inside = delta <= beta + 1e-12
        aa, ab = _angle(na, c), _angle(nb, c)
        alpha[near] = np.where(inside, 0.0, np.minimum(aa, ab))
        # the normal the finger meets: the chord itself inside the interval, else the nearer edge's
        met = np.where(inside[:, None], c, np.where((aa <= ab)[:, None], na, nb))
        Nx[near], Ny[near] = met[:, 0], met[:, 1]
    return alpha, on_v, (Nx, Ny)


def with_lean(alpha_deg: np.ndarray, lean_deg: np.ndarray) -> np.ndarray:
    """The angle (deg) between the closing line and a contact's 3-D normal, from its in-plane angle α
    and the lean λ of the boundary there from the vertical: cos γ = cos α · cos λ.  The friction
    the contact needs to hold is tan γ, so a face leaning by 15° needs μ >= tan 15° = 0.27 even
    for a chord along its in-plane normal (the squeeze pushes the object up or down the face)."""
    a, lam = np.deg2rad(alpha_deg), np.deg2rad(lean_deg)
    # sin²γ = 1 - cos²α·cos²λ = sin²α + cos²α·sin²λ: γ by atan2, exact near 0° (see _angle)
    return np.rad2deg(np.arctan2(np.hypot(np.sin(a), np.cos(a) * np.sin(lam)), np.cos(a) * np.cos(lam)))


class _Lines:
    """What :func:`evaluate_lines` finds for K lines, kept as the component arrays it computes: J, d_mm
    and alpha (K,) as arrays, each line's contacts, normals and flags built only for the lines asked
    about (:meth:`at`) or all at once (:meth:`as_dict`).  A line's values are the same arithmetic on the
    same numbers either way (one element of each elementwise operation)."""

    def __init__(self, p: np.ndarray, ux: np.ndarray, uy: np.ndarray, ta: np.ndarray, tb: np.ndarray,
                 a1: np.ndarray, a2: np.ndarray, v: np.ndarray, Nx: np.ndarray, Ny: np.ndarray,
                 leans: np.ndarray | None, J: np.ndarray, d_mm: np.ndarray, alpha: np.ndarray):
        """p (2,) mm; (ux, uy) the K directions; ta, tb (K,) mm from p to c1 and c2; a1, a2 (K,) deg; v, Nx, Ny
        (2K,) for c1's contacts then c2's: vertex flags and inward normals; leans (K, 2) deg or None
        (no lean term); J, d_mm, alpha (K,)."""
        self.p, self.ux, self.uy, self.ta, self.tb = p, ux, uy, ta, tb
        self.a1, self.a2, self.v, self.Nx, self.Ny, self.leans = a1, a2, v, Nx, Ny, leans
        self.J, self.d_mm, self.alpha = J, d_mm, alpha
        self.K = len(ta)

    def at(self, r: int) -> dict:
        """Line r's values, as ``as_dict()[key][r]`` gives them."""
        K, p = self.K, self.p
        ta, tb, ux, uy = self.ta[r], self.tb[r], self.ux[r], self.uy[r]
        return {"J": self.J[r], "d_mm": self.d_mm[r], "alpha": self.alpha[r],
                "alphas": np.array([self.a1[r], self.a2[r]]),
                "c1": np.array([p[0] + ta * ux, p[1] + ta * uy]), "c2": np.array([p[0] - tb * ux, p[1] - tb * uy]),
                "vertex": np.array([self.v[r], self.v[K + r]]),
                "n1": np.array([self.Nx[r], self.Ny[r]]), "n2": np.array([self.Nx[K + r], self.Ny[K + r]]),
                "leans": np.zeros(2) if self.leans is None else self.leans[r].copy()}

    def as_dict(self) -> dict:
        """Every line's values: :func:`evaluate_lines`' arrays."""
        K, p, ta, tb, ux, uy = self.K, self.p, self.ta, self.tb, self.ux, self.uy
        N1 = np.stack([self.Nx[:K], self.Ny[:K]], axis=1)
        N2 = np.stack([self.Nx[K:], self.Ny[K:]], axis=1)
        return {"J": self.J, "d_mm": self.d_mm, "alpha": self.alpha, "alphas": np.stack([self.a1, self.a2], 1),
                "c1": np.stack([p[0] + ta * ux, p[1] + ta * uy], axis=1),
                "c2": np.stack([p[0] - tb * ux, p[1] - tb * uy], axis=1),
                "vertex": np.stack([self.v[:K], self.v[K:]], 1), "n1": N1, "n2": N2,
                "leans": np.zeros((K, 2)) if self.leans is None else self.leans}


def evaluate_lines(V: np.ndarray, real: np.ndarray, p: np.ndarray, phi: np.ndarray, k1: float, k2: float,
                   scale: float, capture_mm: float = 0.0, face_normals: np.ndarray | None = None,
                   lean=None, boundary: _Boundary | None = None, units: tuple | None = None) -> dict:
    """J and its parts for lines through p at directions phi (rad), vectorised.

    V: (m, 2) CCW convex polygon, mm; real: (m,) bool; scale: what d is divided by.
    face_normals: optional (m, 2) inward normal per edge overriding the hull's (NaN: none).
    lean: optional callable, outward unit directions (K, 2) -> the boundary's lean from the vertical
    facing them (deg, from the neighbouring slices: softgrasp.stages.slices.lean_deg); each α_i
    becomes the angle to the contact's 3-D normal (:func:`with_lean`).
    boundary: the :class:`_Boundary` of (V, real, p, face_normals) when the caller evaluates the same
    hull again; units: (cos phi, sin phi) when the caller has them.
    Returns arrays J, d_mm, alpha, alphas (K, 2), c1, c2 (K, 2), vertex flags (K, 2),
    n1, n2 (K, 2): the inward normals the fingers meet at c1, c2, and leans (K, 2) deg (0 without lean).
    """
    return _evaluate(V, real, p, phi, k1, k2, scale, capture_mm, face_normals, lean, boundary, units).as_dict()


def _evaluate(V: np.ndarray, real: np.ndarray, p: np.ndarray, phi: np.ndarray, k1: float, k2: float,
              scale: float, capture_mm: float = 0.0, face_normals: np.ndarray | None = None,
              lean=None, boundary: _Boundary | None = None, units: tuple | None = None,
              bearings: np.ndarray | None = None) -> _Lines:
    """:func:`evaluate_lines` as a :class:`_Lines` (the grasp score reads every line's J but the contacts
    of a few).  ``bearings``: np.arctan2 of the directions u then −u (2K,), rad, when the caller has them."""
    b = _Boundary(V, real, p, face_normals) if boundary is None else boundary
    ux, uy = (np.cos(phi), np.sin(phi)) if units is None else units
    K = len(phi)
    # both contacts of every line in the same calls (each row's arithmetic is its own: the same values
    # as one call a contact, at half the calls' overhead): the chord at c1 points back along −u
    cx, cy = np.concatenate([-ux, ux]), np.concatenate([-uy, uy])
    hit = _convex_hits_xy(b.look, -cx, -cy, bearings) if b.polar[-1] else None
    if hit is not None and np.all(hit[3]):
        k, s, t = hit[0], np.clip(hit[1], 0.0, 1.0), hit[2]
    else:  # a non-convex polygon, or a direction off the convex path: each half as _hits_both takes it
        u = np.stack([ux, uy], axis=1)
        (ka, sa, ta), (kb, sb, tb) = _hits_both(V, b.e, p, u)
        k, s, t = np.concatenate([ka, kb]), np.concatenate([sa, sb]), np.concatenate([ta, tb])
    ta, tb = t[:K], t[K:]
    cap = max(float(capture_mm), 1e-7)
    a, v, (Nx, Ny) = _alpha(b, k, s, cx, cy, cap)
    a1, a2 = a[:K], a[K:]
    d_mm = ta + tb
    leans = None
    if lean is not None:
        leans = np.stack([lean(-np.stack([Nx[:K], Ny[:K]], axis=1)), lean(-np.stack([Nx[K:], Ny[K:]], axis=1))], 1)
        a1, a2 = with_lean(a1, leans[:, 0]), with_lean(a2, leans[:, 1])
    alpha = np.maximum(a1, a2)
    J = k1 * d_mm / scale + k2 * alpha
    return _Lines(p, ux, uy, ta, tb, a1, a2, v, Nx, Ny, leans, J, d_mm, alpha)


def polar_radius(V: np.ndarray, p: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """h(θ): distance (mm) from p to the boundary along directions θ (rad, CCW from +x)."""
    return _hits(V, np.roll(V, -1, axis=0) - V, p, np.stack([np.cos(theta), np.sin(theta)], axis=1))[2]


#: directions of the recorded h(θ) (Grasp.h_theta_rad)
H_DIRECTIONS = 720
_H_DIRS: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}


def _h_directions(K: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """h(θ)'s K directions, once per K (every run records h(θ) on the same ones; their cos, sin and
    arctan2 were a third of its cost), read-only: θ = ``np.linspace(0, 2π, K, endpoint=False)`` (rad),
    their unit vectors (K, 2), and the bearings np.arctan2 gives those (rad), as :func:`_hits` computes them."""
    if K not in _H_DIRS:
        th = np.linspace(0, 2 * np.pi, K, endpoint=False)
        u = np.stack([np.cos(th), np.sin(th)], axis=1)
        bearing = np.arctan2(u[:, 1], u[:, 0])
        for a in (th, u, bearing):
            a.flags.writeable = False
        _H_DIRS[K] = (th, u, bearing)
    return _H_DIRS[K]


def _polar_radius_on(V: np.ndarray, b: _Boundary, p: np.ndarray, K: int) -> np.ndarray:
    """:func:`polar_radius` of the hull ``b`` was made of (V, p) on h(θ)'s K directions, reading the polar
    lookup ``b`` has and the directions' cached bearings: the same hits."""
    _, u, bearing = _h_directions(K)
    if b.polar[-1]:
        _, _, t, good = _convex_hits_xy(b.look, u[:, 0], u[:, 1], bearing)
        if np.all(good):
            return t
    return _hits(V, b.e, p, u, b.polar)[2]


_GRID_UNITS: dict[int, tuple] = {}


def _grid_units(G: int) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray]]:
    """The grid's G directions over [0, π) (rad) and their unit vectors, computed once per G (every run
    scores its hull on the same grid; cos and sin are most of a pass's arithmetic)."""
    if G not in _GRID_UNITS:
        grid = np.arange(G) * (np.pi / G)
        for a in (grid, c := np.cos(grid), s := np.sin(grid)):
            a.flags.writeable = False
        _GRID_UNITS[G] = (grid, (c, s))
    return _GRID_UNITS[G]


_GRID_BEARINGS: dict[int, tuple[np.ndarray, np.ndarray]] = {}


def _grid_and_vertex_bearings(G: int, vx: np.ndarray, vy: np.ndarray) -> np.ndarray:
    """np.arctan2 of the grid pass's directions u then −u (rad): the grid's G and the vertex directions'
    (vx, vy) each way, as :func:`_convex_hits_xy` takes them.  The grid's are computed once per G (every
    run scores on the same grid; an arctan2 of 7 200 values was a tenth of the pass); elementwise, they
    are the values the whole pass's arctan2 gave."""
    if G not in _GRID_BEARINGS:
        _, (c, s) = _grid_units(G)
        pair = (np.arctan2(s, c), np.arctan2(-s, -c))
        for a in pair:
            a.flags.writeable = False
        _GRID_BEARINGS[G] = pair
    fwd, back = _GRID_BEARINGS[G]
    nv = len(vx)
    vb = np.arctan2(np.concatenate([vy, -vy]), np.concatenate([vx, -vx]))
    return np.concatenate([fwd, vb[:nv], back, vb[nv:]])


def _choose(J: np.ndarray, at, feasible) -> tuple[int, int]:
    """(the candidate chosen, how many better ones the hand rejected): the first of the least J (what a
    stable ranking puts first), the whole ranking made only when ``feasible`` rejects it; each candidate
    is asked once.  ``at(j)``: candidate j's values (c1, c2, n1, n2, ...)."""
    i = int(np.argmin(J))
    ranked = np.argsort(J, kind="stable") if np.isnan(J[i]) else None
    i = int(ranked[0]) if ranked is not None else i

    def ok(j: int) -> bool:
        c = at(j)
        return feasible(np.stack([c["c1"], c["c2"]]), np.stack([c["n1"], c["n2"]]))

    if feasible is None or ok(i):
        return i, 0
    ranked = np.argsort(J, kind="stable") if ranked is None else ranked
    for rejected, j in enumerate(ranked[1:].tolist(), start=1):  # ranked[0] is i, just rejected
        if ok(j):
            return j, rejected
    raise StageError("grasp_score", "no line through the centroid gives a grasp the hand can execute "
                     f"(all {len(ranked)} candidates rejected: aperture or approach)")


def score_grasp(vertices: np.ndarray, is_real: np.ndarray, k1: float, k2: float, cfg,
                centroid: np.ndarray | None = None, face_normals: np.ndarray | None = None,
                feasible=None, lean=None) -> GraspResult:
    """Choose the line through the centroid that minimises J.  ``cfg`` is a PaperCriterion (or anything with normalize, grid, vertex_capture_mm).

    ``feasible(contacts (2, 2), normals_in (2, 2)) -> bool``, when given, rejects lines the
    hand cannot execute (too wide, or the open fingers hit the hull on the way down):
    the best remaining one is chosen and ``rejected`` counts the better ones passed over.

    >>> sq = np.array([[0, 0], [10, 0], [10, 10], [0, 10]], float)
    >>> g = score_grasp(sq, np.ones(4, bool), 1.0, 0.01, type("G", (), dict(normalize=True, grid=360, vertex_capture_mm=0.0)))
    >>> round(g.d_mm, 6), round(g.alpha_deg, 6), round(g.theta_deg % 90, 6)
    (10.0, 0.0, 0.0)
    """
    return _score_grasp(vertices, is_real, k1, k2, cfg, centroid, face_normals, feasible, lean)[0]


def _score_grasp(vertices: np.ndarray, is_real: np.ndarray, k1: float, k2: float, cfg,
                 centroid: np.ndarray | None = None, face_normals: np.ndarray | None = None,
                 feasible=None, lean=None) -> tuple[GraspResult, _Boundary]:
    """:func:`score_grasp`, and the :class:`_Boundary` it scored (h(θ) reads its polar lookup)."""
    V = np.asarray(vertices, float)
    real = np.asarray(is_real, bool)
    if len(V) < 3:
        raise StageError("grasp_score", f"the hull has {len(V)} vertices; need a polygon")
    poly = Polygon(V)
    p = np.array(poly.centroid.coords[0]) if centroid is None else np.asarray(centroid, float)
    scale = float(shapely.minimum_bounding_radius(poly)) if cfg.normalize else 1.0
    if not scale > 0:
        raise StageError("grasp_score", "the hull has no extent")
    cap = float(cfg.vertex_capture_mm)
    G = int(cfg.grid)
    grid, (gx, gy) = _grid_units(G)
    vdir = np.arctan2(V[:, 1] - p[1], V[:, 0] - p[0]) % np.pi
    b = _Boundary(V, real, p, face_normals)  # the three passes below evaluate the same hull
    vx, vy = np.cos(vdir), np.sin(vdir)
    units = (np.concatenate([gx, vx]), np.concatenate([gy, vy]))
    ev = _evaluate(V, real, p, np.concatenate([grid, vdir]), k1, k2, scale, cap, face_normals, lean, b, units,
                   _grid_and_vertex_bearings(G, vx, vy))
    Jg = ev.J[:G]
    # refine the continuous minimum between grid neighbours (twice, 1/200 of a step each time)
    j = int(np.argmin(Jg))
    lo, hi = grid[j] - np.pi / G, grid[j] + np.pi / G
    for _ in range(2):
        fine = np.linspace(lo, hi, 201)
        ef = _evaluate(V, real, p, fine, k1, k2, scale, cap, face_normals, lean, b)
        i = int(np.argmin(ef.J))
        best_phi, best, best_i = [fine[i]], ef, i
        w = (hi - lo) / 200
        lo, hi = fine[i] - w, fine[i] + w
    # the candidates: the refined minimum, then every vertex direction and the grid, all of whose lines
    # are evaluated already (each line's values are its own: evaluated again they come out the same)
    cand = np.concatenate([best_phi, vdir, grid])
    Jc = np.concatenate([best.J[best_i:best_i + 1], ev.J[G:], ev.J[:G]])
    nv = len(vdir)

    asked: dict[int, dict] = {}  # (the hand's check and the result read the chosen candidate's values)

    def at(j: int) -> dict:  # candidate j's values: the refined minimum, then the vertex directions, then the grid
        if j not in asked:
            asked[j] = best.at(best_i) if j == 0 else ev.at(G + j - 1) if j <= nv else ev.at(j - 1 - nv)
        return asked[j]

    i, rejected = _choose(Jc, at, feasible)
    ec = at(i)
    phi = float(cand[i] % np.pi)
    # the curve in angle order (grid and vertex lines at the same angle are the same line, so the order
    # among equal angles does not change a value; the stable sort runs through the sorted grid at once)
    order = np.argsort(np.concatenate([grid, vdir]), kind="stable")
    allphi = np.concatenate([grid, vdir])[order]
    return (GraspResult(
        theta_deg=float(np.rad2deg(phi)) % 180.0,
        contacts=np.stack([ec["c1"], ec["c2"]]),
        d_mm=float(ec["d_mm"]), d=float(ec["d_mm"] / scale), alpha_deg=float(ec["alpha"]),
        alphas_deg=ec["alphas"].copy(), J=float(ec["J"]),
        contact_kinds=tuple("vertex" if v else "edge" for v in ec["vertex"]),
        normals_in=np.stack([ec["n1"], ec["n2"]]),
        scale_mm=scale, centroid=p,
        curve_phi_deg=np.rad2deg(allphi), curve_J=ev.J[order], curve_d=ev.d_mm[order],
        curve_alpha=ev.alpha[order], rejected=rejected, leans_deg=ec["leans"].copy() if lean is not None else np.zeros(0),
    ), b)


@dataclass
class Grasp:
    """The chosen grasp (``choice``) on ``edges``' hull, and what execution needs to plan it.

    h_theta_rad / h_mm: the polar form h(θ) of the hull about the centroid (720 directions);
    z_mm: the grasp plane; top_mm: the object's top (its true height where known, else 2·z).
    """

    choice: GraspResult
    edges: Any
    criterion: Any  # the stage that chose it (k1, k2, normalize, grid, vertex_capture_mm)
    z_mm: float
    top_mm: float
    h_theta_rad: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0))
    h_mm: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0))

    @property
    def source(self):
        return self.edges

    def plan_with(self, hand, ctx: RunContext):
        """The motion ``hand`` (an execute stage) would make for this grasp."""
        g = self.choice
        return hand.plan(g.contacts, g.normals_in, self.edges.hull.polygon, self.z_mm, self.top_mm)


#: the finest grid: 0.005° apart, four times finer than the bearings' noise (σ ≈ 0.02°); J is
#: refined between grid neighbours and evaluated exactly at every vertex direction, so a finer grid
#: finds nothing new, and the cost is grid × hull vertices (36 000 × 72 lines: ~0.2 s; 10⁹ asked
#: for gigabytes)
GRID_MAX = 36_000


@register("grasp", "paper")
@dataclass
class PaperCriterion(RunStage):
    """J = k1·d + k2·α over the lines through the hull's centroid (module docstring)."""

    name = "grasp_score"
    k1: float = 1.0  # weight of the contact distance d
    k2: float = 0.01  # weight of the contact angle α [deg]
    normalize: bool = True  # divide d by the radius of the hull's smallest enclosing circle
    grid: int = 3600  # line directions over [0, 180°) besides the exact vertex directions (36..GRID_MAX)
    vertex_capture_mm: float = 0.0  # a contact this close to a real vertex holds the vertex
    lean: bool = True  # with views at several heights: α counts how far the faces lean (slices.lean_deg)

    def __post_init__(self) -> None:
        if not 36 <= int(self.grid) <= GRID_MAX:
            raise ConfigError("grid", f"must lie in [36, {GRID_MAX}] directions, got {self.grid} (past {GRID_MAX}, "
                                      "0.005° apart, a finer grid finds nothing: the minimum is refined between "
                                      "neighbours and every vertex direction is exact; each costs a line per hull vertex)")
        v = float(self.vertex_capture_mm)
        if not (np.isfinite(v) and v >= 0):
            raise ConfigError("vertex_capture_mm", f"must be >= 0, got {v:g}")
        for key in ("k1", "k2"):
            v = float(getattr(self, key))
            if not (np.isfinite(v) and v >= 0):
                raise ConfigError(key, f"must be >= 0, got {v:g}")
        if float(self.k1) == 0 and float(self.k2) == 0:
            raise ConfigError("k1", "k1 and k2 are both 0: the criterion J would be constant")

    def __call__(self, x, ctx: RunContext) -> Grasp:
        from softgrasp.stages.edge_filter import Edges

        edges = upstream(x, Edges)
        if edges is None:
            raise StageError(self.name, "no real/fake vertex decision (edges, or the oracle) before the grasp "
                                        "score in pipeline.stages")
        hull = edges.hull
        z = float(ctx.z_mm)
        top = float(ctx.truth.height_mm) if ctx.truth is not None else 2 * z
        feasible = None
        if ctx.hand is not None:
            def feasible(contacts: np.ndarray, normals_in: np.ndarray) -> bool:
                return ctx.hand.feasible(contacts, normals_in, hull.polygon, z, top)
        lean = ctx.lean if bool(self.lean) else None  # set by the slices (views at several heights)
        g, boundary = _score_grasp(hull.vertices, edges.is_real, float(self.k1), float(self.k2), self,
                                   centroid=hull.centroid, face_normals=edges.face_normals, feasible=feasible,
                                   lean=lean)
        th = _h_directions(H_DIRECTIONS)[0].copy()  # (the run's own array: a caller may write to it)
        h = _polar_radius_on(np.asarray(hull.vertices, float), boundary, g.centroid, H_DIRECTIONS)
        if g.rejected:
            ctx.note(f"{g.rejected} better-scoring grasp lines were rejected: the hand could not "
                     "open wide enough or the open fingers would hit the hull")
        return Grasp(choice=g, edges=edges, criterion=self, z_mm=z, top_mm=top, h_theta_rad=th, h_mm=h)
