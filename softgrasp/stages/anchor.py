"""Corner anchoring: the silhouette lines of a real corner turned to pass through the corner's own point.

Every view that sees a corner on its silhouette sends a line through it.  With noise, each line misses
the corner by its own bearing error, and the visual hull, an intersection, keeps the innermost of them:
a corner seen by 18 lines with a scatter σ is cut by a chamfer about 2σ deep (the least of 18 draws),
and the shallow tents of fake vertices above each face grow or shrink with the noise of the two lines
that make them.  Once the edge filter has called a corner real, its lines say where it is far better
than any one of them: their least-squares common point (each line weighted by 1/range², its bearing
error in mm growing with the camera's distance) is placed to about σ·range/√k.

This module finds, for each real corner, the lines that pass through it within the noise, places the
corner at their common point, and turns those lines about their own camera centre so that they pass
through it (a correction of the line's bearing, the only thing that was measured with error):

* **Which lines.**  Each line belongs to the real corner it cuts most (for a convex polygon of those
  corners, the corner it is tangent to).  Its residual is the signed angle, seen from its camera,
  from the line to the corner's point: positive where the line cuts the corner off.
* **The spread** of the lines is measured on the residuals' first differences between neighbouring
  lines of one corner (in the order of their directions), 1.4826·MAD/√2: a smooth trend (the
  tangents of a curve running on from a corner) does not inflate it.  Above ``max_sigma_deg`` nothing
  is anchored: at that scatter the filter's corners are themselves uncertain (the white prism before
  an off-white wall read by whole rows: 0.6–1.7°).
* **The point** is fitted on the lines within 3 robust spreads of it (moving a point the filter
  reported on a chamfer, up to a few σ·range off, onto its lines), then 5 times on the lines within
  3σ, σ re-measured each time on those lines (1.4826·median |r|) and never raised: on a hexagon with
  chamfered edges, without noise, the spread reads 0.17° from the lines of the vertex a short face
  away, and σ falls to the floor (0.02°) on the corner's own exact lines.
* **Which lines are turned.**  A line that cuts the corner (residual > 0) by up to 6σ, and one that
  passes outside it by up to 1σ.  A line passing further outside is left: it can be tangent to
  something beyond the corner (a curve, a corner the filter missed), and turning it inward would cut
  that (measured: turning every line within ±3σ cost the half cylinder 0.006 of IoU).
* **Refused** (its lines left as they are): a corner whose lines to be turned meet at two points
  rather than one, farther apart than 6σ·range (the best split of them, in the order of their
  directions, into two sets each with a point of its own leaves so much less misfit that one point
  is rejected at the 1e-3 level of an F test: a short face between two corners the filter took for
  one; turned onto one point outside both, the chamfered hexagon's hull grew by 3 mm); a corner whose
  point moved more than 8σ·range from where the filter reported it (its lines do not agree on one
  point); a corner with fewer than 3 lines through it.

Exact lines through a corner meet at it: their residuals are 0 to rounding, and nothing changes.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["Anchoring", "anchor_corners", "corner_residuals_deg"]

_MAD = 1.4826
#: deg: the least σ anchoring assumes (a noiseless render's lines still scatter by 8-bit rounding)
SIGMA_FLOOR_DEG = 0.02
#: the fit's and the turned lines' reach, in σ: lines within K_FIT·σ of a corner place it
K_FIT = 3.0
#: rounds of fitting the points and re-measuring σ on the lines within K_FIT·σ of them (see the module doc)
SIGMA_ROUNDS = 5
#: a line passing outside its corner by up to this many σ is turned inward onto it (see the module doc)
K_OUTSIDE = 1.0
#: two points that explain a corner's lines better than one are two corners when they lie farther apart than
#: this many σ·range (closer, the hull cannot tell them from one: a 1-1.4 mm "split" of noisy red lines)
K_APART = 6.0
#: a corner whose point moved more than this many σ·range from the filter's is left as it was
K_MOVE = 8.0


@dataclass
class Anchoring:
    """What :func:`anchor_corners` did.

    lines: (L, 4) the silhouette lines (x0, y0, dx, dy), the anchored ones turned about (x0, y0);
    points: (K, 2) each real corner's common point, world mm (NaN where it was refused);
    owner: (L,) the corner each turned line now passes through, -1 for the lines left as they were;
    sigma_deg: the scatter of the lines through the corners (None: no corner with 3 lines to measure it on);
    spread_deg: the scatter of all the corners' lines, from their first differences (what the limit
    ``max_sigma_deg`` is measured against: it includes lines that pass near but not through a corner,
    and a scatter too wide for one); the move guard (K_MOVE), the two points' gap (K_APART) and the
    lines turned are measured in ``sigma_deg``;
    refused: per corner, why it was left ("" where it was anchored);
    moved_mm: (K,) how far each corner's point lies from where the filter reported it.
    """

    lines: np.ndarray
    points: np.ndarray
    owner: np.ndarray
    sigma_deg: float | None
    refused: list[str] = field(default_factory=list)
    moved_mm: np.ndarray = field(default_factory=lambda: np.zeros(0))
    spread_deg: float | None = None

    @property
    def n_lines(self) -> int:
        return int((self.owner >= 0).sum())

    def to_dict(self) -> dict:
        """For result.json (``edges.anchoring``)."""
        return {"sigma_deg": None if self.sigma_deg is None else round(float(self.sigma_deg), 4),
                "spread_deg": None if self.spread_deg is None else round(float(self.spread_deg), 4),
                "lines_turned": self.n_lines,
                "corners": [{"point_mm": None if not np.isfinite(p).all() else [round(float(v), 4) for v in p],
                             "moved_mm": round(float(m), 4), "lines": int((self.owner == k).sum()),
                             "refused": why}
                            for k, (p, m, why) in enumerate(zip(self.points, self.moved_mm, self.refused))]}


def _outward_normals(lines: np.ndarray, inside: np.ndarray) -> np.ndarray:
    """(L, 2) each line's unit normal pointing away from ``inside`` (a point inside the hull)."""
    n = np.stack([-lines[:, 3], lines[:, 2]], axis=1)
    flip = ((inside - lines[:, :2]) * n).sum(axis=1) > 0
    n[flip] *= -1.0
    return n


def corner_residuals_deg(lines: np.ndarray, normals: np.ndarray, points: np.ndarray
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each line's corner (the point of ``points`` (K, 2) it cuts most), the signed angle (deg) seen
    from its camera from the line to that point (> 0: the line cuts it off) and the range (mm)."""
    c = (normals * lines[:, :2]).sum(axis=1)
    gap = normals @ points.T - c[:, None]  # (L, K) mm
    gap[:, ~np.isfinite(points).all(axis=1)] = -np.inf  # (a refused corner's point is NaN: it owns no line)
    # a line through two corners at once (a face seen edge-on) is the first one's: rounding alone (1e-13 mm,
    # the band's crop against the whole image) must not hand it from one to the other
    own = np.argmax(gap >= gap.max(axis=1, keepdims=True) - OWN_TIE_MM, axis=1)
    rng = np.linalg.norm(points[own] - lines[:, :2], axis=1)
    return own, np.degrees(gap[np.arange(len(lines)), own] / np.maximum(rng, 1e-9)), rng


def _diff_sigma_deg(normals: np.ndarray, own: np.ndarray, r: np.ndarray, K: int) -> float | None:
    """σ of the residuals from their first differences along each corner's lines (in direction order)."""
    phi = np.arctan2(normals[:, 1], normals[:, 0])
    d = []
    for k in range(K):
        sel = np.flatnonzero(own == k)
        if len(sel) >= 3:
            d.append(np.diff(r[sel[np.argsort(phi[sel])]]))
    if not d:
        return None
    d = np.concatenate(d)
    return _MAD * float(np.median(np.abs(d - np.median(d)))) / np.sqrt(2.0)


def _fit_points(lines: np.ndarray, normals: np.ndarray, P: np.ndarray, sigma_deg: float, rounds: int) -> None:
    """Refit each corner of ``P`` (in place) to the lines within K_FIT·σ of it, weighted by 1/range²."""
    c = (normals * lines[:, :2]).sum(axis=1)
    for _ in range(rounds):
        own, r, rng = corner_residuals_deg(lines, normals, P)
        near = np.abs(r) <= K_FIT * sigma_deg
        for k in range(len(P)):
            sel = np.flatnonzero(near & (own == k))
            if len(sel) < 3:
                continue
            w = 1.0 / rng[sel] ** 2
            M = (normals[sel].T * w) @ normals[sel]
            if np.linalg.cond(M) > 1e8:  # (nearly) parallel lines: no point to speak of
                continue
            P[k] = np.linalg.solve(M, (normals[sel].T * w) @ c[sel])


def _ls_point(normals: np.ndarray, c: np.ndarray, w: np.ndarray) -> np.ndarray | None:
    M = (normals.T * w) @ normals
    if np.linalg.cond(M) > 1e8:
        return None
    return np.linalg.solve(M, (normals.T * w) @ c)


#: mm: gaps to two corners this close are a tie (:func:`corner_residuals_deg`)
OWN_TIE_MM = 1e-6

#: the level at which one point is rejected for a corner's lines in favour of two (:func:`_two_points`)
SPLIT_LEVEL = 1e-3


def _two_points(lines: np.ndarray, normals: np.ndarray, sel: np.ndarray, p: np.ndarray) -> float | None:
    """How far apart (mm) two points lie that explain the lines ``sel`` significantly better than the
    one point ``p`` (an F test at :data:`SPLIT_LEVEL` on the angular residuals, the lines split in the
    order of their directions, at least 3 on each side), or None when one point is enough."""
    from scipy.stats import f as f_dist

    k = len(sel)
    if k < 6:
        return None
    o = sel[np.argsort(np.arctan2(normals[sel, 1], normals[sel, 0]))]
    # (directions wrap at ±180°: start the order after the largest gap between them)
    phi = np.arctan2(normals[o, 1], normals[o, 0])
    gaps = np.diff(np.concatenate([phi, phi[:1] + 2 * np.pi]))
    o = np.roll(o, -(int(np.argmax(gaps)) + 1))
    A, n = lines[o, :2], normals[o]
    c = (n * A).sum(axis=1)

    def resid(q, idx):
        rng = np.linalg.norm(q - A[idx], axis=1)
        return (n[idx] @ q - c[idx]) / rng

    ssr1 = float((resid(p, np.arange(k)) ** 2).sum())
    best = (np.inf, 0.0)
    for j in range(3, k - 2):
        a, b = np.arange(j), np.arange(j, k)
        pts = []
        for idx in (a, b):
            w = 1.0 / np.linalg.norm(p - A[idx], axis=1) ** 2
            pts.append(_ls_point(n[idx], c[idx], w))
        if any(q is None for q in pts):
            continue
        ssr2 = float((resid(pts[0], a) ** 2).sum() + (resid(pts[1], b) ** 2).sum())
        if ssr2 < best[0]:
            best = (ssr2, float(np.linalg.norm(pts[0] - pts[1])))
    ssr2, apart = best
    if not np.isfinite(ssr2):
        return None
    F = ((ssr1 - ssr2) / 2.0) / max(ssr2 / (k - 4), 1e-30)
    return apart if F > f_dist.ppf(1.0 - SPLIT_LEVEL, 2, k - 4) else None


def anchor_corners(lines: np.ndarray, corners: np.ndarray, inside: np.ndarray,
                   max_sigma_deg: float = 0.3) -> Anchoring:
    """Turn the lines of each real corner onto the corner's common point (the module's doc).

    lines: (L, 4) silhouette lines, (x0, y0) the camera centre, world mm; corners: (K, 2) the edge
    filter's real corners, world mm; inside: (2,) a point inside the hull (its centroid)."""
    lines = np.asarray(lines, float)
    P0 = np.asarray(corners, float).reshape(-1, 2)
    K = len(P0)
    out = Anchoring(lines=lines.copy(), points=np.full((K, 2), np.nan), owner=-np.ones(len(lines), int),
                    sigma_deg=None, refused=["no lines"] * K, moved_mm=np.zeros(K))
    if K == 0 or len(lines) < 3:
        return out
    normals = _outward_normals(lines, np.asarray(inside, float))
    P = P0.copy()
    own, r, _ = corner_residuals_deg(lines, normals, P)
    sigma = _diff_sigma_deg(normals, own, r, K)
    if sigma is None:
        return out
    sigma = sigma_diff = max(sigma, SIGMA_FLOOR_DEG)
    out.sigma_deg = out.spread_deg = sigma
    _fit_points(lines, normals, P, max(_MAD * float(np.median(np.abs(r))), sigma), 3)  # off a chamfer
    for _ in range(SIGMA_ROUNDS):  # then on the lines through the corners, σ re-measured on them
        _fit_points(lines, normals, P, sigma, 1)
        own, r, _ = corner_residuals_deg(lines, normals, P)
        # on the lines within K_FIT·σ, and never up: the lines of a neighbouring vertex a short face away
        # (a chamfered hexagon's), of a curve running on or of a corner the filter missed lie beyond the
        # corner's own and would widen it round after round
        near = np.abs(r) <= K_FIT * sigma
        if near.sum() < 3:
            break
        sigma = max(min(sigma, _MAD * float(np.median(np.abs(r[near])))), SIGMA_FLOOR_DEG)
    out.sigma_deg = sigma
    own, r, rng = corner_residuals_deg(lines, normals, P)
    out.moved_mm = np.linalg.norm(P - P0, axis=1)
    reach = K_MOVE * np.radians(sigma) * float(np.median(rng))
    refused = []
    for k in range(K):
        sel = np.flatnonzero((own == k) & (np.abs(r) <= K_FIT * sigma))
        # one point or two, tested on the lines that would be turned onto it (a short face's second set
        # of lines, a neighbouring vertex's, lies partly beyond K_FIT·σ of the one point)
        turned_k = np.flatnonzero((own == k) & (r >= -K_OUTSIDE * sigma) & (r <= 2.0 * K_FIT * sigma))
        apart = _two_points(lines, normals, turned_k, P[k]) if sigma_diff <= float(max_sigma_deg) else None
        if sigma_diff > float(max_sigma_deg):
            refused.append(f"the lines scatter by {sigma_diff:.2f}° (edges.anchor_max_sigma_deg={float(max_sigma_deg):g})")
        elif out.moved_mm[k] > reach:
            refused.append(f"its lines meet {out.moved_mm[k]:.2f} mm from the filter's corner, beyond "
                           f"{K_MOVE:g}σ·range ({reach:.2f} mm)")
        elif len(sel) < 3:
            refused.append("fewer than 3 lines pass through it")
        elif apart is not None and apart > K_APART * np.radians(sigma) * float(np.median(rng)):
            refused.append(f"its lines meet at two points {apart:.2f} mm apart, not one (a short face)")
        else:
            refused.append("")
    out.refused = refused
    ok = np.array([not why for why in refused])
    turn = ok[own] & (r >= -K_OUTSIDE * sigma) & (r <= 2.0 * K_FIT * sigma)
    out.points[ok] = P[ok]
    for i in np.flatnonzero(turn):
        d = P[own[i]] - lines[i, :2]
        d /= np.linalg.norm(d)
        out.lines[i, 2:] = d if d @ lines[i, 2:] > 0 else -d
        out.owner[i] = own[i]
    return out
