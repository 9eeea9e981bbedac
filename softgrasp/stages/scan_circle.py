"""Scan-circle: where the object enters and leaves the grasp plane's image curve.

The grasp plane's directions image to a curve (the paper's circle of radius r
about p_c); it comes from the camera model, never from a typed radius.  The
curve is walked clockwise from image-up (θ = 0): θ_s is where the walk enters the
object, θ_e where it leaves.  The binary mask says which arc is the object; the
continuous score places each end to a few hundredths of a pixel:

* ``coverage`` (default): the score is turned into the fraction of object colour
  between the local object and background levels, and the edge is placed where
  the integrated coverage across ±window_px says it is.  A blurred or
  area-integrated step keeps its integral, so this is unbiased for any symmetric
  blur and independent of the object's shading.
* ``crossing``: linear 50 % crossing of that coverage.
* ``binary``: the paper's way, the first and last sample inside the mask.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from ..camera_model import CameraModel
from ..errors import StageError

__all__ = ["ScanResult", "scan_curve_samples", "find_arcs", "scan_view"]

_TWO_PI = 2.0 * np.pi
_CURVES: dict = {}


@dataclass
class ScanResult:
    theta_s: float  # rad, clockwise from image-up, [0, 2π)
    theta_e: float
    p_s: np.ndarray  # (2,) pixel where the curve enters the object
    p_e: np.ndarray
    arcs_deg: list[tuple[float, float]]  # every candidate arc (start, end) in degrees
    chosen: int  # index into arcs_deg
    method: str  # the method actually used (coverage falls back to binary on no contrast)
    contrast: tuple[float, float] = (0.0, 0.0)  # object - background level at each end
    profile_theta: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)
    profile_score: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)

    @property
    def width_deg(self) -> float:
        return float(np.rad2deg((self.theta_e - self.theta_s) % _TWO_PI))


def scan_curve_samples(cam: CameraModel, n: int) -> tuple[np.ndarray, np.ndarray, float]:
    """θ grid (n,), curve pixels (n, 2) and the mean pixel spacing; cached per camera."""
    key = (cam.key(), n)
    if key not in _CURVES:
        th = np.arange(n) * (_TWO_PI / n)
        pts = cam.scan_curve(th)
        step = float(np.mean(np.linalg.norm(np.diff(pts, axis=0, append=pts[:1]), axis=1)))
        _CURVES[key] = (th, pts, step)
        if len(_CURVES) > 16:
            _CURVES.pop(next(iter(_CURVES)))
    return _CURVES[key]


def find_arcs(inside: np.ndarray) -> list[tuple[int, int]]:
    """Runs of True on a circular sequence as (first, last) indices; last may be < first (wrap).

    >>> find_arcs(np.array([1, 1, 0, 0, 1], bool))
    [(4, 1)]
    >>> find_arcs(np.zeros(4, bool))
    []
    """
    n = len(inside)
    if inside.all():
        return [(0, n - 1)]
    if not inside.any():
        return []
    start = int(np.flatnonzero(~inside)[0])  # begin the walk outside the object
    rolled = np.roll(inside, -start).astype(np.int8)
    d = np.diff(np.concatenate([[0], rolled, [0]]))
    firsts, lasts = np.flatnonzero(d == 1), np.flatnonzero(d == -1) - 1
    return [(int((f + start) % n), int((l + start) % n)) for f, l in zip(firsts, lasts)]


def _merge_arcs(arcs: list[tuple[int, int]], n: int, gap: int, min_len: int) -> list[tuple[int, int]]:
    if not arcs:
        return []
    arcs = sorted(arcs, key=lambda a: a[0])
    merged = [list(arcs[0])]
    for f, l in arcs[1:]:
        if (f - merged[-1][1]) % n - 1 <= gap:
            merged[-1][1] = l
        else:
            merged.append([f, l])
    if len(merged) > 1 and (merged[0][0] - merged[-1][1]) % n - 1 <= gap:
        merged[0][0] = merged.pop()[0]
    return [(f, l) for f, l in merged if (l - f) % n + 1 >= min_len]


def _coverage(colors: np.ndarray, obj_col: np.ndarray, bg_col: np.ndarray) -> np.ndarray:
    """Fraction of each sample (K, 3 BGR) covered by the object, independent of its shading.

    A mixed sample is P = c·s·O + (1 - c)·B with B the local background colour, O the
    object's colour direction and s its (unknown, varying) shading, so
    P - B = (c·s)·O - c·B is linear in the two unknowns (c·s, c): solved by least
    squares per sample.  The object's own shading, which darkens towards a
    column's limb, then does not move the edge.
    """
    return _unmix(colors, obj_col, bg_col)[0]


def _unmix(colors: np.ndarray, obj_col: np.ndarray, bg_col: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Coverage (K,) and the unmixing residual (K,) in 8-bit levels (large: not a mix of the two)."""
    o = obj_col / max(float(np.linalg.norm(obj_col)), 1e-9)
    M = np.stack([o, -bg_col], axis=1)  # (3, 2)
    rhs = (colors - bg_col).T
    sol, *_ = np.linalg.lstsq(M, rhs, rcond=None)
    resid = np.linalg.norm(M @ sol - rhs, axis=0)
    return np.clip(sol[1], 0.0, 1.0), resid


def _edge(score: np.ndarray, colors: np.ndarray | None, j_edge: int, into: int, cfg, step_px: float,
          arc_len: int) -> tuple[float, float, bool]:
    """Sub-pixel position (in samples, may be fractional / outside [0, n)) of one arc end.

    ``j_edge`` is the end sample inside the mask's arc, ``into`` +1 if the arc continues
    at larger indices (an entering edge), -1 otherwise.  Returns (position, contrast, ok).

    An area-integrated step seen through bilinear interpolation spreads over ±1.5 px,
    so the object and background colours are read just beyond that (``level_px``) on
    each side of the current estimate, the coverage is integrated over ±window_px,
    and the estimate is refined twice: a background that changes colour 2 px away
    (a wall's stripe) then does not leak in.
    """
    n = len(score)
    lv0, lv1 = (float(v) / step_px for v in cfg.level_px)
    w = float(cfg.window_px) / step_px
    half_arc = max(1.0, 0.5 * arc_len)
    pos = float(j_edge) - 0.5 * into  # the mask's edge, between samples
    contrast, ok = 0.0, False
    for it in range(3):
        e = int(round(pos))
        inner = np.arange(int(min(lv0, half_arc - 1)), int(min(lv1, half_arc)) + 1)
        obj_idx = (e + into * inner) % n
        bg_idx = (e - into * np.arange(int(lv0), int(lv1) + 1)) % n
        s_obj, s_bg = float(np.median(score[obj_idx])), float(np.median(score[bg_idx]))
        contrast = s_obj - s_bg
        if contrast < 10.0:
            return float(j_edge), contrast, False
        idx = np.arange(e - int(np.ceil(w)), e + int(np.ceil(w)) + 1)
        bg_col = None if colors is None else np.median(colors[bg_idx], axis=0)
        if bg_col is not None and np.linalg.norm(bg_col) > 20.0:
            c = _coverage(colors[idx % n], np.median(colors[obj_idx], axis=0), bg_col)
        else:  # a black background carries no colour to unmix against: use the score
            c = np.clip((score[idx % n] - s_bg) / contrast, 0.0, 1.0)
        if into < 0:  # make the profile rise with the index: background -> object
            c = 1.0 - c
        above = c >= 0.5
        cross = np.flatnonzero(~above[:-1] & above[1:])
        if len(cross) == 0:
            return float(j_edge), contrast, False
        k = cross[np.argmin(np.abs(cross + idx[0] - pos))]
        x50 = idx[0] + k + (0.5 - c[k]) / max(c[k + 1] - c[k], 1e-9)
        if cfg.method == "crossing":
            pos, ok = float(x50), True
            continue
        # coverage integrated over the window: the step sits where the background's share ends
        lo = int(np.clip(round(x50 - w) - idx[0], 0, len(c) - 1))
        hi = int(np.clip(round(x50 + w) - idx[0], 0, len(c) - 1))
        new = idx[0] + lo - 0.5 + float(np.sum(1.0 - c[lo:hi + 1]))
        ok = abs(new - x50) < w
        pos = new if ok else float(x50)
    return float(pos), contrast, ok


def _refine_2d(image: np.ndarray, cam: CameraModel, theta0: float, into: int, cfg,
               max_obj_px: float = np.inf) -> float | None:
    """Place one silhouette edge exactly where the pixels' coverage says, in 2-D.

    Integrating the coverage along the scan curve through bilinear interpolation is
    exact only where the curve runs along a pixel axis.  Along one pixel row,
    though, the summed coverage of an area-integrated straight edge is exactly the
    edge's x at the row's centre line, whatever its tilt.  So the edge is measured
    in the rows (or columns, whichever the edge crosses more squarely) around the
    scan point, a line is fitted through those crossings, and the scan curve is
    intersected with it.  ``max_obj_px`` keeps the rows off the arc's other edge.
    Returns the refined θ (rad) or None when it cannot.
    """
    h, w = image.shape[:2]
    win = int(np.ceil(float(cfg.window_px) + float(cfg.level_px[1]) + 1))
    q = cam.scan_curve(np.array([theta0]))[0]
    dq = cam.scan_curve(np.array([theta0 + 1e-4]))[0] - q
    t = dq / np.linalg.norm(dq)  # direction of increasing θ; the object lies at into·t
    rows = abs(t[0]) >= abs(t[1])
    img = image if rows else image.transpose(1, 0, 2)
    qa, qb, ta, tb = (q[0], q[1], t[0], t[1]) if rows else (q[1], q[0], t[1], t[0])
    obj_right = (into * ta) > 0
    slope = -tb / ta  # d(along)/d(across) of the edge, perpendicular to t
    lv0, lv1 = (float(v) for v in cfg.level_px)
    obj_reach = min(lv1 + 1.5, float(max_obj_px))
    if obj_reach < lv0 + 1.0:
        return None
    pts = []
    for i in range(int(np.floor(qb)) - 2, int(np.floor(qb)) + 4):
        xc = qa + (i - qb) * slope
        j0, j1 = int(round(xc)) - win, int(round(xc)) + win
        if i < 0 or i >= img.shape[0] or j0 < 0 or j1 >= img.shape[1]:
            continue
        seg = img[i, j0:j1 + 1].astype(np.float64)
        jj = np.arange(j0, j1 + 1)
        near_obj = (jj - xc) * (1 if obj_right else -1)
        o_sel = (near_obj >= lv0 + 0.5) & (near_obj <= obj_reach)
        b_sel = (-near_obj >= lv0 + 0.5) & (-near_obj <= lv1 + 1.5)
        if not o_sel.any() or not b_sel.any():
            continue
        obj_col, bg_col = np.median(seg[o_sel], axis=0), np.median(seg[b_sel], axis=0)
        if np.linalg.norm(obj_col - bg_col) < 20 or np.linalg.norm(bg_col) < 20:
            return None
        keep = near_obj <= obj_reach
        seg, jj = seg[keep], jj[keep]
        c, resid = _unmix(seg, obj_col, bg_col)
        if resid.max() > 40.0:  # a salt or pepper pixel (or another object) in this row: skip it
            continue
        if not obj_right:
            c = c[::-1]
        # the row crosses background then object: the edge is where the background's share ends
        e = -0.5 + float(np.sum(1.0 - c))
        pts.append((jj[0] + e if obj_right else jj[-1] - e, float(i)))
    if len(pts) < 3:
        return None
    P = np.array(pts)
    for _ in range(2):  # fit the edge line, drop an outlying row once
        A = np.stack([np.ones(len(P)), P[:, 1]], axis=1)
        (a, b), *_ = np.linalg.lstsq(A, P[:, 0], rcond=None)
        r = np.abs(A @ [a, b] - P[:, 0])
        if r.max() <= 0.25:
            break
        P = np.delete(P, int(np.argmax(r)), axis=0)
        if len(P) < 3:
            return None
    else:
        return None  # not a straight edge here (a corner, noise)
    th = theta0
    for _ in range(8):  # Newton on: the curve point lies on the fitted edge line
        p = cam.scan_curve(np.array([th, th + 1e-6]))
        if not rows:
            p = p[:, ::-1]
        f = p[:, 0] - (a + b * p[:, 1])
        step = f[0] / ((f[1] - f[0]) / 1e-6)
        th -= step
        if abs(step) < 1e-10:
            break
    if abs(th - theta0) > float(cfg.window_px) / max(float(np.linalg.norm(dq)) / 1e-4, 1e-9):
        return None
    return float(th)


def scan_view(mask: np.ndarray, score: np.ndarray, cam: CameraModel, cfg, view: int | None = None,
              image_bgr: np.ndarray | None = None) -> ScanResult:
    """Walk the scan curve of one view.  ``cfg`` is a ScanConfig; angles come back in radians.

    mask and score come from ``segment``; with ``image_bgr`` the edges are placed by
    colour unmixing (shading-independent), without it by the score alone.
    """
    th, pts, step_px = scan_curve_samples(cam, int(cfg.samples))
    n = len(th)
    mx = pts[:, 0].astype(np.float32).reshape(1, -1)
    my = pts[:, 1].astype(np.float32).reshape(1, -1)
    s = cv2.remap(score.astype(np.float32), mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)[0]
    colors = None
    if image_bgr is not None:
        colors = cv2.remap(image_bgr.astype(np.float32), mx, my, cv2.INTER_LINEAR,
                           borderMode=cv2.BORDER_REPLICATE)[0].astype(np.float64)
    inside = cv2.remap(mask.astype(np.uint8), mx, my, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT)[0] > 0
    if inside.all():
        raise StageError("scan_circle", "the object covers the whole scan circle "
                         "(is the camera inside or touching the object?)", view)
    deg = np.rad2deg(_TWO_PI / n)
    arcs = _merge_arcs(find_arcs(inside), n, int(round(cfg.merge_gap_deg / deg)),
                       max(1, int(round(cfg.min_arc_deg / deg))))
    if not arcs:
        raise StageError("scan_circle", "no object on the scan circle (nothing red at the "
                         "grasp plane's height in this view)", view)
    if len(arcs) == 1 and (arcs[0][1] - arcs[0][0]) % n + 1 >= n - 1:
        raise StageError("scan_circle", "the object covers the whole scan circle", view)
    # the object is the arc with the most redness mass: noise blobs are small and pale
    mass = [np.clip(s[np.arange(f, f + (l - f) % n + 1) % n], 0, None).sum() for f, l in arcs]
    chosen = int(np.argmax(mass))
    f, l = arcs[chosen]
    arc_len = (l - f) % n + 1
    method = cfg.method
    if method == "binary":
        pos_s, pos_e, cs, ce = float(f), float(l), 0.0, 0.0
    else:
        pos_s, cs, ok_s = _edge(s, colors, f, +1, cfg, step_px, arc_len)
        pos_e, ce, ok_e = _edge(s, colors, l, -1, cfg, step_px, arc_len)
        if not (ok_s and ok_e):
            method = "binary"
            pos_s, pos_e = float(f), float(l)
    theta_s = (pos_s * _TWO_PI / n) % _TWO_PI
    theta_e = (pos_e * _TWO_PI / n) % _TWO_PI
    if method == "coverage" and image_bgr is not None:
        half_px = 0.5 * arc_len * step_px
        ts = _refine_2d(image_bgr, cam, theta_s, +1, cfg, half_px)
        te = _refine_2d(image_bgr, cam, theta_e, -1, cfg, half_px)
        # an end the rows cannot measure (a narrow arc, a noisy row) keeps its curve estimate
        if ts is not None:
            theta_s = ts % _TWO_PI
        if te is not None:
            theta_e = te % _TWO_PI
        if ts is None or te is None:
            method = "coverage-curve" if ts is None and te is None else "coverage-mixed"
    p = cam.scan_curve(np.array([theta_s, theta_e]))
    return ScanResult(theta_s=float(theta_s), theta_e=float(theta_e), p_s=p[0], p_e=p[1],
                      arcs_deg=[(float(a * deg), float(b * deg)) for a, b in arcs], chosen=chosen,
                      method=method, contrast=(cs, ce), profile_theta=th, profile_score=s)
