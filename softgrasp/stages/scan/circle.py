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

import math
from dataclasses import dataclass, field

import cv2
import numpy as np
from omegaconf import DictConfig, OmegaConf

from softgrasp.camera.model import FLIP, CameraModel
from softgrasp.errors import StageError

__all__ = ["ScanResult", "scan_curve_samples", "find_arcs", "scan_view"]

_TWO_PI = 2.0 * np.pi
_CURVES: dict = {}
_PROBE = np.array([0.0, 1e-4, 1e-6])  # rad: a scan point, its direction, Newton's first difference
#: levels: rows read against each pixel's own background (segment=background) get the row window
#: (scan.background_row_window_px) where their background's part across the object's colour
#: (:func:`hue_contrast`, |B|·sin θ) is below this: there the coverage, read from hue, is noisy, and
#: the pixels beyond the window add only noise.  Elsewhere the whole row: a JPEG's edge spreads wider
#: than the window, and on JPEG 80 the window had cost red, blue and wood 0.001-0.015 of IoU.  A white
#: face in light shade before the off-white wall reads ~18, a wooden one ~60, red and blue ~150-170.
#: Measured on capture=mujoco (n = 36, noise=paper, one frame a view), with the corners anchored
#: (stages/anchor.py), against the default before both: the white prism before stripes, seeds 0-2,
#: 0.941 (3 corners) / 0.902 (1) / fails -> 0.9848 (4) / 0.982 (4) / fails (the views disagree), before
#: the plain wall 0.945 (2) / 0.933 (2) / fails -> 0.977 (3) / 0.984 (4) / 0.980 (5); red, blue and
#: their JPEG copies read the same rows as before (their changes are the anchoring's); wood before
#: stripes 0.989 / 0.988 / 0.982 -> 0.992 / 0.996 / 0.986.  45 gave the white prism the same and cost
#: wood 0.003 (some of its rows fall below; measured with the gate on each row's own two colours).
BACKGROUND_WINDOW_CONTRAST = 30.0
#: px [near, far]: where a pixel row without each pixel's own background (segment=redness, color) reads its
#: object and background colours beside the edge (pixels from near + 0.5 to far + 1.5 px either side of
#: the row's predicted crossing; scan.median_level_px, null: scan.level_px, [1.6, 3.0], which the rows
#: with a background pass keep).  A striped wall's stripes run along a prism's vertical edges, so a stripe
#: boundary 2-4 px beside an edge puts another grey into the row's median background than the one under
#: the edge, for all the edge's rows at once: a bias of up to 0.2° per edge.  Read nearer, fewer edges
#: have one there.  Measured on capture=mujoco (n = 36, noise=paper, seeds 0-2, before stripes), IoU
#: against the exact-cone hull, [1.6, 3.0] -> [1.0, 2.0]: blue by `color` 0.978 / 0.983 / 0.980 -> 0.986 / 0.991 / 0.990,
#: red by `redness` 0.988 / 0.987 / 0.986 -> 0.990 / 0.992 / 0.993 (README: JPEG, plain walls, the ray caster).
MEDIAN_LEVEL_PX = (1.0, 2.0)


@dataclass
class ScanResult:
    theta_s: float  # rad, clockwise from image-up, [0, 2π)
    theta_e: float
    p_s: np.ndarray  # (2,) pixel where the curve enters the object
    p_e: np.ndarray
    arcs_deg: list[tuple[float, float]]  # every candidate arc (start, end) in degrees
    chosen: int  # index into arcs_deg
    method: str  # the method actually used: coverage (both ends in the rows), coverage-mixed (one on the curve),
    # coverage-curve (both), coverage-binary (an end at the mask's whole pixel: no contrast there), binary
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


def _curve_points(cam: CameraModel, theta: np.ndarray) -> np.ndarray:
    """``cam.scan_curve(theta)`` for the few points the refinement evaluates at a time.

    ``plane_dirs_cam`` is linear in (sin θ, cos θ); its 2×3 matrix is taken from it once per
    camera (at θ = π/2 and 0) instead of rebuilding the mounting rotation at every call, and
    it is used only where it reproduces ``scan_curve`` on the cached curve's samples.
    """
    key = ("dirs", cam.key())
    if key not in _CURVES:
        m1 = cam.plane_dirs_cam(np.array(0.0))
        m0 = cam.plane_dirs_cam(np.array(np.pi / 2)) - np.cos(np.pi / 2) * m1
        mat = np.stack([m0, m1])
        th, pts, _ = scan_curve_samples(cam, 360)
        ok = np.allclose(cam.project(np.stack([np.sin(th), np.cos(th)], axis=-1) @ mat), pts, rtol=0, atol=1e-9)
        _CURVES[key] = mat if ok else None
    mat = _CURVES[key]
    if mat is None:
        return cam.scan_curve(theta)
    return cam.project(np.stack([np.sin(theta), np.cos(theta)], axis=-1) @ mat)


def find_arcs(inside: np.ndarray) -> list[tuple[int, int]]:
    """Runs of True on a circular sequence as (first, last) indices; last may be < first (wrap).

    >>> find_arcs(np.array([1, 1, 0, 0, 1], bool))
    [(4, 1)]
    >>> find_arcs(np.zeros(4, bool))
    []
    """
    n = len(inside)
    if not n:
        return []
    x = np.asarray(inside, bool)
    t = (np.flatnonzero(x[1:] != x[:-1]) + 1).tolist()  # q: x[q] differs from x[q - 1]
    if x[0] != x[-1]:
        t.append(0)  # the wrap from the last sample to the first
    if not t:
        return [(0, n - 1)] if n and x[0] else []
    start = int(np.argmin(x))  # the first sample outside the object: the walk begins there
    t.sort(key=lambda q: (q - start - 1) % n)  # (a run that ends at the start closes the walk)
    out, first = [], 0
    for q, enters in zip(t, x[t].tolist()):  # entering: the run begins at q; else it ended at q - 1
        if enters:
            first = q
        else:
            out.append((first, (q - 1) % n))
    return out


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


@dataclass(frozen=True)
class _Params:
    """The scan config read once into plain numbers (each OmegaConf attribute read costs ~10 µs)."""

    method: str
    samples: int
    window_px: float
    level_px: tuple[float, float]
    merge_gap_deg: float
    min_arc_deg: float
    row_window_px: float | None = 1.0
    background_row_window_px: float | None = 1.0
    background_row_window_contrast: float | None = BACKGROUND_WINDOW_CONTRAST
    median_level_px: tuple[float, float] | None = MEDIAN_LEVEL_PX

    @classmethod
    def of(cls, cfg) -> "_Params":
        d = OmegaConf.to_container(cfg, resolve=True) if isinstance(cfg, DictConfig) else None
        get = d.__getitem__ if d is not None else lambda k: getattr(cfg, k)
        lv = get("level_px")
        # (a config written before these keys existed has neither: the defaults)
        rw, bw, bc, ml = ((d.get(k, v) if d is not None else getattr(cfg, k, v))
                          for k, v in (("row_window_px", cls.row_window_px),
                                       ("background_row_window_px", cls.background_row_window_px),
                                       ("background_row_window_contrast", cls.background_row_window_contrast),
                                       ("median_level_px", cls.median_level_px)))
        return cls(str(get("method")), int(get("samples")), float(get("window_px")), (float(lv[0]), float(lv[1])),
                   float(get("merge_gap_deg")), float(get("min_arc_deg")), None if rw is None else float(rw),
                   None if bw is None else float(bw), None if bc is None else float(bc),
                   None if ml is None else (float(ml[0]), float(ml[1])))

    @property
    def beside_level_px(self) -> tuple[float, float]:
        """Where a row without each pixel's background reads its two colours beside the edge."""
        return self.level_px if self.median_level_px is None else self.median_level_px


def _read_box(mx: np.ndarray, my: np.ndarray, h: int, w: int) -> tuple[int, int, int, int]:
    """(y0, y1, x0, x1): the box of an (h, w) image holding every pixel cv2.remap's bilinear reads of
    the points (mx, my) (float32, (1, k)) touch: 2 px past them (floor and floor + 1), clipped at the
    image's border, from even pixels; the whole image where the points do not allow one."""
    if not mx.size:
        return 0, h, 0, w
    # (a NaN or an infinity among the points is one of the extremes: min and max propagate NaN)
    ext = [float(mx.min()), float(mx.max()), float(my.min()), float(my.max())]
    if all(math.isfinite(v) and abs(v) < 2**23 for v in ext):
        cx0 = max(math.floor(ext[0]) - 2, 0) & ~1
        cy0 = max(math.floor(ext[2]) - 2, 0) & ~1
        cx1 = min(math.ceil(ext[1]) + 3, w)
        cy1 = min(math.ceil(ext[3]) + 3, h)
        if cx1 - cx0 >= 2 and cy1 - cy0 >= 2:
            return cy0, cy1, cx0, cx1
    return 0, h, 0, w


def _sample_maps(cam: CameraModel, n: int, shape: tuple[int, int]):
    """The crop (y0, y1, x0, x1) holding every pixel the curve's samples read, and the samples'
    remap coordinates (float32, (1, n)) relative to it; cached per camera and image size.

    cv2.remap then reads the same pixels with the same weights as on the whole image: the
    crop reaches 2 px past the samples (bilinear reads floor and floor + 1), is clipped at the
    image's border (so the border modes still act there), and starts at even pixels, since a
    shift by an even integer keeps OpenCV's round-half-to-even of a nearest-neighbour
    coordinate such as cx = 319.5 exact.
    """
    key = ("maps", cam.key(), n, shape)
    if key not in _CURVES:
        _, pts, _ = scan_curve_samples(cam, n)
        mx = pts[:, 0].astype(np.float32).reshape(1, -1)
        my = pts[:, 1].astype(np.float32).reshape(1, -1)
        y0, y1, x0, x1 = _read_box(mx, my, *shape)
        # subtracting an integer no larger than a float32 below 2**23 from it is exact
        _CURVES[key] = ((y0, y1, x0, x1), mx - np.float32(x0), my - np.float32(y0))
        if len(_CURVES) > 16:
            _CURVES.pop(next(iter(_CURVES)))
    return _CURVES[key]


def _median(a: np.ndarray, valid: np.ndarray | None = None) -> np.ndarray:
    """``np.median`` over axis -2 of ``a`` (..., K, C), of the entries where ``valid`` (M, K).

    One sort for a whole stack of small sets instead of one ``np.median`` call per set,
    giving the same values (the middle one, or the mean of the two middle ones) in a's
    dtype.  With ``valid``, ``a`` is (M, K, C) and an empty set gives +inf.
    """
    if valid is None:
        s = np.sort(a, axis=-2)
        k = a.shape[-2]
        return (s[..., (k - 1) // 2, :] + s[..., k // 2, :]) / 2
    s = np.sort(np.where(valid[..., None], a, np.inf), axis=-2)
    cnt = valid.sum(axis=-1)
    r = np.arange(len(a))
    return (s[r, np.maximum(cnt - 1, 0) // 2] + s[r, cnt // 2]) / 2


def _coverage(colors: np.ndarray, obj_col: np.ndarray, bg_col: np.ndarray) -> np.ndarray:
    """Fraction of each sample (K, 3 BGR) covered by the object, independent of its shading.

    A mixed sample is P = c·s·O + (1 - c)·B with B the local background colour, O the
    object's colour direction and s its (unknown, varying) shading, so
    P - B = (c·s)·O - c·B is linear in the two unknowns (c·s, c): solved by least
    squares per sample.  The object's own shading, which darkens towards a
    column's limb, then does not move the edge.
    """
    return _unmix(colors, obj_col, bg_col, resid=False)[0]


def _unmix(colors: np.ndarray, obj_col: np.ndarray, bg_col: np.ndarray,
           resid: bool = True, clip: bool = True) -> tuple[np.ndarray, np.ndarray | None]:
    """Coverage and the unmixing residual in 8-bit levels (large: not a mix of the two).

    ``colors`` (..., K, 3) are BGR samples, ``obj_col`` and ``bg_col`` (..., 3) the colours
    each stack of K samples is unmixed against; returns (..., K) twice (the residual None
    unless ``resid``).  Each sample's 3×2 least squares [o, -B]·(c·s, c) ≈ P - B with
    o = O/|O| has a closed form: from the normal equations of the unit columns [o, -u],
    u = B/|B| (as well conditioned as the colours' angle allows), c = (P - B)·v for one
    vector v per stack, and the residual is |(P - B)·n| with n the unit normal of o and u.
    That is the solution ``np.linalg.lstsq`` gives, to rounding, in one matrix product for
    all the samples.  The few per-stack vectors are worked out in Python floats (cheaper than
    numpy calls on 3-vectors).  Colours (nearly) parallel, with no colour to unmix by, get
    ``lstsq``'s minimum-norm answer instead.  ``clip``: coverage clipped to [0, 1]; unclipped,
    it stays unbiased under the noise of a per-sample background colour (clipping a noisy
    zero up is a bias towards the object).
    """
    colors = np.asarray(colors, float)
    lead = colors.shape[:-2]
    obj_col, bg_col = np.asarray(obj_col, float), np.asarray(bg_col, float)
    if obj_col.shape != lead + (3,) or bg_col.shape != lead + (3,):
        obj_col, bg_col = np.broadcast_to(obj_col, lead + (3,)), np.broadcast_to(bg_col, lead + (3,))
    if obj_col.size > 3 * _UNMIX_IN_PYTHON:
        a, degenerate = _unmix_vectors(obj_col.reshape(-1, 3), bg_col.reshape(-1, 3))
        a = a.reshape(lead + (8,))
    else:
        a, degenerate = _unmix_vectors_py(obj_col, bg_col, lead)
    # (P - B)·v = P·v - B·v; B·v is -1 and B·n 0 up to rounding, so nothing cancels
    r = colors @ a[..., :6].reshape(lead + (2, 3)).swapaxes(-1, -2) - a[..., None, 6:]  # (..., K, 2)
    c = np.minimum(np.maximum(r[..., 0], 0.0), 1.0) if clip else r[..., 0]
    res = np.abs(r[..., 1]) if resid else None
    if degenerate:
        c, res = c.reshape(-1, colors.shape[-2]), None if res is None else res.reshape(-1, colors.shape[-2])
        flat_c, flat_o, flat_b = colors.reshape(-1, *colors.shape[-2:]), obj_col.reshape(-1, 3), bg_col.reshape(-1, 3)
        for s in degenerate:
            c[s], r_s = _unmix_lstsq(flat_c[s], flat_o[s], flat_b[s], clip)
            if res is not None:
                res[s] = r_s
        c, res = c.reshape(lead + c.shape[-1:]), None if res is None else res.reshape(lead + res.shape[-1:])
    return c, res


#: stacks up to this many get their unmixing vectors in Python floats (a view's few), more in numpy
_UNMIX_IN_PYTHON = 16


def _unmix_vectors(o: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, list[int]]:
    """:func:`_unmix_vectors_py` for many stacks (S, 3) at once: the same operations in the same
    order on arrays (each correctly rounded, as on Python floats), the norms by ``math.hypot``."""
    with np.errstate(divide="ignore", invalid="ignore"):
        no = np.maximum(np.array([math.hypot(*x) for x in o.tolist()]), 1e-9)
        nb = np.array([math.hypot(*x) for x in b.tolist()])
        o0, o1, o2 = o[:, 0] / no, o[:, 1] / no, o[:, 2] / no
        pos = nb > 0
        u0, u1, u2 = (np.where(pos, b[:, i] / nb, 0.0) for i in range(3))
        g, uu, h = o0 * o0 + o1 * o1 + o2 * o2, u0 * u0 + u1 * u1 + u2 * u2, o0 * u0 + o1 * u1 + o2 * u2
        det = g * uu - h * h
        bad = ~(det > 1e-6 * g * uu)
        k, rs = 1.0 / (det * nb), 1.0 / np.sqrt(det)
        v0, v1, v2 = (h * o0 - g * u0) * k, (h * o1 - g * u1) * k, (h * o2 - g * u2) * k
        n0, n1, n2 = (o1 * u2 - o2 * u1) * rs, (o2 * u0 - o0 * u2) * rs, (o0 * u1 - o1 * u0) * rs
        a = np.stack([v0, v1, v2, n0, n1, n2, b[:, 0] * v0 + b[:, 1] * v1 + b[:, 2] * v2,
                      b[:, 0] * n0 + b[:, 1] * n1 + b[:, 2] * n2], axis=1)
    a[bad] = 0.0
    return a, np.flatnonzero(bad).tolist()


def _unmix_vectors_py(obj_col: np.ndarray, bg_col: np.ndarray, lead: tuple) -> tuple[np.ndarray, list[int]]:
    """Per stack, the unmixing's vectors v, n and B·v, B·n (8 numbers; zeros where the colours are
    (nearly) parallel, listed as degenerate), in Python floats: cheaper than numpy calls on a few."""
    vecs, degenerate = [], []
    for s, (o3, b3) in enumerate(zip(obj_col.reshape(-1, 3).tolist(), bg_col.reshape(-1, 3).tolist())):
        no, nb = max(math.hypot(*o3), 1e-9), math.hypot(*b3)
        o0, o1, o2 = o3[0] / no, o3[1] / no, o3[2] / no
        u0, u1, u2 = (b3[0] / nb, b3[1] / nb, b3[2] / nb) if nb > 0 else (0.0, 0.0, 0.0)
        g, uu, h = o0 * o0 + o1 * o1 + o2 * o2, u0 * u0 + u1 * u1 + u2 * u2, o0 * u0 + o1 * u1 + o2 * u2
        det = g * uu - h * h  # of the normal matrix [[g, -h], [-h, uu]]; also |o × u|²
        if not det > 1e-6 * g * uu:
            degenerate.append(s)
            vecs.append((0.0,) * 8)
            continue
        k, rs = 1.0 / (det * nb), 1.0 / math.sqrt(det)
        v = ((h * o0 - g * u0) * k, (h * o1 - g * u1) * k, (h * o2 - g * u2) * k)
        n = ((o1 * u2 - o2 * u1) * rs, (o2 * u0 - o0 * u2) * rs, (o0 * u1 - o1 * u0) * rs)
        vecs.append(v + n + (b3[0] * v[0] + b3[1] * v[1] + b3[2] * v[2], b3[0] * n[0] + b3[1] * n[1] + b3[2] * n[2]))
    return np.array(vecs).reshape(lead + (8,)), degenerate


def _unmix_lstsq(colors: np.ndarray, obj_col: np.ndarray, bg_col: np.ndarray, clip: bool = True
                 ) -> tuple[np.ndarray, np.ndarray]:
    """``_unmix`` of one stack (K, 3) by ``np.linalg.lstsq`` (the degenerate case)."""
    o = obj_col / max(float(np.linalg.norm(obj_col)), 1e-9)
    M = np.stack([o, -bg_col], axis=1)  # (3, 2)
    rhs = (colors - bg_col).T
    sol, *_ = np.linalg.lstsq(M, rhs, rcond=None)
    return np.clip(sol[1], 0.0, 1.0) if clip else sol[1], np.linalg.norm(M @ sol - rhs, axis=0)


def _edges(score: np.ndarray, colors: np.ndarray | None, j_edge: np.ndarray, into: np.ndarray, p: _Params,
           step_px: float, arc_len: int, bg_colors: np.ndarray | None = None
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sub-pixel positions (in samples, may be fractional / outside [0, n)) of arc ends.

    ``j_edge`` (E,) are the end samples inside the mask's arc, ``into`` (E,) +1 where the
    arc continues at larger indices (an entering edge), -1 otherwise.  Returns
    (position, contrast, ok), each (E,).

    An area-integrated step seen through bilinear interpolation spreads over ±1.5 px,
    so the object and background colours are read just beyond that (``level_px``) on
    each side of the current estimate, the coverage is integrated over ±window_px,
    and the estimate is refined twice: a background that changes colour 2 px away
    (a wall's stripe) then does not leak in.  The ends are independent; each step
    reads, sorts and unmixes the samples of all of them in the same numpy calls.  With
    ``bg_colors`` (n, 3), each sample's own background colour, a sample is unmixed against it
    rather than against the background's median beside the edge.  One view's ends through
    :func:`_edges_views`, which takes the ends of many views at once.
    """
    data = score[:, None].astype(float) if colors is None else np.concatenate([colors, score[:, None]], axis=1)
    E = len(j_edge)
    return _edges_views(data[None], colors is not None, score.dtype.type, None if bg_colors is None else
                        bg_colors[None], np.zeros(E, np.int64), j_edge, into, p, step_px, np.full(E, int(arc_len)))


def _edges_views(data: np.ndarray, has_colors: bool, f32: type, bg_colors: np.ndarray | None, view: np.ndarray,
                 j_edge: np.ndarray, into: np.ndarray, p: _Params, step_px: float, arc_len: np.ndarray,
                 base: np.ndarray | None = None, n_samples: int | None = None
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`_edges` of ends on several views' curves at once: ``data`` (V, n, C) each view's curve
    samples (BGR then the score, or the score alone; float64), ``f32`` the score's dtype,
    ``bg_colors`` (V, n, 3) or None, ``view`` (E,) each end's view, ``arc_len`` (E,) its arc's.
    With ``base`` (E,), ``data`` (E, W, C) holds per end only the samples base, base + 1, ...
    (mod ``n_samples``, the curve's samples) of its view's curve, those its steps can read
    (:func:`_end_samples`)."""
    n = data.shape[1] if base is None else int(n_samples)
    j_edge = np.asarray(j_edge, np.int64)
    sgn = np.asarray(into, np.int64)
    E = len(j_edge)
    lv0, lv1 = (v / step_px for v in p.level_px)
    w = p.window_px / step_px
    cw = int(np.ceil(w))
    # the object's level samples stay inside half the arc: ends of arcs of one length share them
    half = [max(1.0, 0.5 * int(a)) for a in np.asarray(arc_len).tolist()]
    reach = [(int(min(lv0, h - 1)), int(min(lv1, h))) for h in half]
    pos, contrast, ok = np.zeros(E), np.zeros(E), np.zeros(E, bool)
    for r in sorted(set(reach)):
        g = np.array([k for k in range(E) if reach[k] == r], np.int64)
        pos[g], contrast[g], ok[g] = _edges_group(data, has_colors, f32, bg_colors, np.asarray(view)[g], j_edge[g],
                                                  sgn[g], np.arange(r[0], r[1] + 1),
                                                  np.arange(int(lv0), int(lv1) + 1), cw, w, p.method, n,
                                                  None if base is None else (g, np.asarray(base)[g]))
    return pos, contrast, ok


def _edges_group(data, has_colors, f32, bg_colors, view, j_edge, sgn, inner, outer, cw: int, w: float, method: str,
                 n: int, per_end: tuple | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`_edges_views` for ends that read the same level samples (``inner``, ``outer``);
    ``per_end``: (each end's row of ``data``, the curve sample its row starts at) when ``data``
    holds per end only the samples its steps can read."""
    E = len(j_edge)
    ki, kb = len(inner), len(outer)
    # per end, the offsets of the object's level samples, the background's, and the window
    s_col = sgn[:, None]
    offs = np.concatenate([s_col * inner, -s_col * outer, np.broadcast_to(np.arange(-cw, cw + 1), (E, 2 * cw + 1))],
                          axis=1)
    # the score is the last channel, so that one sort gives both levels.  Its median is taken
    # in float64 and rounded to the score's float32: exactly the float32 median np.median gives
    pos = j_edge - 0.5 * sgn  # the mask's edge, between samples
    contrast = np.zeros(E)
    ok = np.zeros(E, bool)
    act = np.arange(E)
    for _ in range(3):
        m = len(act)
        e = np.rint(pos[act]).astype(np.int64)  # round half to even, as round() on each
        at = (e[:, None] + offs[act]) % n  # (m, ki + kb + K) samples
        if per_end is None:
            d = data[view[act][:, None], at]  # (m, ki + kb + K, C)
        else:  # the same samples from the end's own row
            local = (at - per_end[1][act][:, None]) % n
            if local.size and int(local.max()) >= data.shape[1]:  # (_edge_reach bounds the steps' reach)
                raise RuntimeError("scan: an edge step read past the samples kept for its end")
            d = data[per_end[0][act][:, None], local]
        if ki == kb:
            lev = _median(d[:, :2 * ki].reshape(m, 2, ki, -1))  # (m, 2, C): object, background
        else:
            lev = np.stack([_median(d[:, :ki]), _median(d[:, ki:ki + kb])], axis=1)
        s_obj = lev[:, 0, -1].astype(f32).astype(float)  # the score's own dtype, as np.median on it
        s_bg = lev[:, 1, -1].astype(f32).astype(float)
        con = s_obj - s_bg
        contrast[act] = con
        measured = ~(con < 10.0)  # as _edges: only a contrast below 10 is none (a NaN one is not)
        # a black background carries no colour to unmix against: those ends use the score
        by_colour = measured & (np.array([math.hypot(*b[:3]) > 20.0 for b in lev[:, 1].tolist()])
                                if has_colors else np.zeros(m, bool))
        new, good, found = pos[act].copy(), np.zeros(m, bool), np.zeros(m, bool)
        rows = np.flatnonzero(by_colour)
        if len(rows) > _STEPS_IN_PYTHON:
            cov = _window_coverage(d, rows, lev, ki + kb, bg_colors, view[act], at)
            i = act[rows]
            new[rows], good[rows], found[rows] = _steps(cov, sgn[i] < 0, e[rows] - cw, pos[i], w, method)
        elif len(rows):  # a view's two ends: the same steps, cheaper in Python floats than numpy calls
            cov = _window_coverage(d, rows, lev, ki + kb, bg_colors, view[act], at)
            for q, r in enumerate(rows.tolist()):
                i = int(act[r])
                step = _step(cov[q], bool(sgn[i] < 0), int(e[r]) - cw, float(pos[i]), w, method)
                if step is not None:
                    new[r], good[r], found[r] = step[0], step[1], True
        for r in np.flatnonzero(measured & ~by_colour).tolist():  # the score's float32 profile, one at a time
            i = int(act[r])
            c = np.clip((d[r, ki + kb:, -1].astype(f32) - f32(s_bg[r])) / f32(con[r]), 0.0, 1.0)
            step = _step(c, sgn[i] < 0, int(e[r]) - cw, float(pos[i]), w, method)
            if step is not None:
                new[r], good[r], found[r] = step[0], step[1], True
        lost = act[~found]  # no contrast, or no crossing: the mask's end
        pos[lost], ok[lost] = j_edge[lost], False
        kept = act[found]
        pos[kept], ok[kept] = new[found], good[found]
        act = kept
        if not len(act):
            break
    return pos, contrast, ok


#: a step's ends up to this many are stepped one by one in Python floats (a view's two), more at once in numpy
_STEPS_IN_PYTHON = 4


def _window_coverage(d: np.ndarray, rows: np.ndarray, lev: np.ndarray, k0: int, bg_colors: np.ndarray | None,
                     view: np.ndarray, at: np.ndarray) -> np.ndarray:
    """The coverage of the window samples (``d[:, k0:]``) of the ends ``rows``, unmixed against the
    median colours beside each edge (``lev``), or each sample against its own background colour."""
    if bg_colors is None:
        return _unmix(d[rows, k0:, :3], lev[rows, 0, :3], lev[rows, 1, :3], resid=False)[0]
    win_c, win_b = d[rows, k0:, :3], bg_colors[view[rows][:, None], at[rows, k0:]]
    K = win_c.shape[1]
    obj = np.repeat(lev[rows, 0, :3], K, axis=0)
    return _unmix(win_c.reshape(-1, 1, 3), obj, win_b.reshape(-1, 3), resid=False, clip=False)[0].reshape(-1, K)


def _steps(c: np.ndarray, flip: np.ndarray, idx0: np.ndarray, pos: np.ndarray, w: float, method: str
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`_step` of float64 profiles ``c`` (m, K), each with its ``flip``, ``idx0`` and ``pos``:
    (position, ok, found) arrays, the same numbers as :func:`_step` row by row (where ``found`` is
    False, :func:`_step` returns None and the others are meaningless).  The window's share is a
    running sum from its first sample, so it adds the same values in the same order."""
    m, K = c.shape
    cl = np.where(flip[:, None], 1.0 - c, c)  # the profile now rises with the index: background -> object
    cross = (cl[:, :-1] < 0.5) & (0.5 <= cl[:, 1:])
    found = cross.any(axis=1)
    # the crossing nearest the estimate (the first of equals, as min() takes)
    dist = np.abs((np.arange(K - 1)[None, :] + idx0[:, None]) - pos[:, None])
    k = np.argmin(np.where(cross, dist, np.inf), axis=1)
    r = np.arange(m)
    a, b = cl[r, k], cl[r, np.minimum(k + 1, K - 1)]
    x50 = (idx0 + k) + (0.5 - a) / np.maximum(b - a, 1e-9)
    if method == "crossing":
        return x50, found.copy(), found
    # coverage integrated over the window: the step sits where the background's share ends
    lo = np.minimum(np.maximum(np.rint(x50 - w).astype(np.int64) - idx0, 0), K - 1)
    hi = np.minimum(np.maximum(np.rint(x50 + w).astype(np.int64) - idx0, 0), K - 1)
    kk = np.arange(K)[None, :]
    share = np.cumsum(np.where((kk >= lo[:, None]) & (kk <= hi[:, None]), 1.0 - cl, 0.0), axis=1)[:, -1]
    new = ((idx0 + lo) - 0.5) + share
    ok = np.abs(new - x50) < w
    return np.where(ok, new, x50), ok & found, found


def _step(c: np.ndarray, flip: bool, idx0: int, pos: float, w: float, method: str) -> tuple[float, bool] | None:
    """One refinement of an arc end from its coverage profile ``c`` (K,) over the samples
    idx0 .. idx0 + K - 1 (``flip``: it falls from background to object); None without a
    crossing.

    A float64 profile (unmixed colours) is stepped in Python floats: 31 values cost less
    that way than in numpy calls.  A float32 one (the score's) keeps numpy's float32
    arithmetic, rounding and all, so that its positions stay those it always gave.
    """
    exact = c.dtype == np.float64
    if exact:
        cl = [1.0 - v for v in c.tolist()] if flip else c.tolist()
    else:
        c = 1.0 - c if flip else c
        cl = c.tolist()
    # the profile now rises with the index: background -> object
    cross = [k for k in range(len(cl) - 1) if cl[k] < 0.5 <= cl[k + 1]]
    if not cross:
        return None
    k = min(cross, key=lambda k: abs(k + idx0 - pos))  # the crossing nearest the estimate
    frac = (0.5 - cl[k]) / max(cl[k + 1] - cl[k], 1e-9) if exact else float((0.5 - c[k]) / max(c[k + 1] - c[k], 1e-9))
    x50 = idx0 + k + frac
    if method == "crossing":
        return x50, True
    # coverage integrated over the window: the step sits where the background's share ends
    lo = min(max(round(x50 - w) - idx0, 0), len(cl) - 1)
    hi = min(max(round(x50 + w) - idx0, 0), len(cl) - 1)
    if exact:  # added in order, one by one (as _steps' running sum; Python 3.12's sum() would compensate)
        share = 0.0
        for v in cl[lo:hi + 1]:
            share += 1.0 - v
    else:
        share = float((1.0 - c[lo:hi + 1]).sum())
    new = idx0 + lo - 0.5 + share
    ok = abs(new - x50) < w
    return (new if ok else x50), ok


def _refine_2d(image: np.ndarray, cam: CameraModel, theta0: np.ndarray, into: np.ndarray, p: _Params,
               max_obj_px: float = np.inf, background: np.ndarray | None = None
               ) -> list[tuple[float, list[float] | None] | None]:
    """Place silhouette edges exactly where the pixels' coverage says, in 2-D.

    Integrating the coverage along the scan curve through bilinear interpolation is
    exact only where the curve runs along a pixel axis.  Along one pixel row,
    though, the summed coverage of an area-integrated straight edge is exactly the
    edge's x at the row's centre line, whatever its tilt.  So the edge is measured
    in the rows (or columns, whichever the edge crosses more squarely) around the
    scan point, a line is fitted through those crossings, and the scan curve is
    intersected with it.  ``max_obj_px`` keeps the rows off the arc's other edge.

    ``theta0`` (E,) are the edges' scan angles (rad), ``into`` (E,) +1 for an entering
    edge (the object at larger θ), -1 for a leaving one; the rows of all the edges are
    read, sorted and unmixed together.  Returns, for each, the refined θ (rad) and its
    pixel on the curve (None if Newton did not settle), or None where it cannot be measured.
    ``background`` (H, W, 3): each pixel's own background colour, when known.  One view's
    edges: :func:`_refine_2d_views` takes many views' at once.
    """
    return _refine_2d_views([(image, np.asarray(theta0, float), into, max_obj_px, background)], cam, p)[0]


def _refine_2d_views(items: list[tuple], cam: CameraModel, p: _Params, again: bool = True) -> list[list]:
    """:func:`_refine_2d` of several views' edges at once, each item (image, theta0, into,
    max_obj_px, background) of a view; the same numbers edge by edge, in the same numpy calls
    for all of them.  ``again``: an edge read with its view's background whose fit lies beyond
    ``window_px`` of its start is read once more there (:data:`RECENTRE_PX`)."""
    out: list[list] = [[None] * len(it[1]) for it in items]
    # a view read with each pixel's background (it[4]) reads the colours at level_px, one without at
    # median_level_px (MEDIAN_LEVEL_PX)
    lvs = [p.level_px if it[4] is not None else p.beside_level_px for it in items]
    win = int(np.ceil(p.window_px + max(p.level_px[1], p.beside_level_px[1]) + 1))
    todo = [k for k, it in enumerate(items) if len(it[1]) and min(lvs[k][1] + 1.5, float(it[3])) >= lvs[k][0] + 1.0]
    if not todo:
        return out
    theta0 = np.concatenate([np.asarray(items[k][1], float) for k in todo])
    # each scan point with θ + 1e-4 (the curve's direction) and θ + 1e-6 (Newton's first step)
    qq = _curve_points(cam, theta0[:, None] + _PROBE)  # (E, 3, 2)
    rows, setup, reach, fits, owner = _EdgeRows(), [], [], [], []
    for g, k in enumerate(todo):
        image, th0, into, max_obj_px, background = items[k]
        m0 = len(setup)
        # with each pixel's own background colour known (segment=background), WIDE_ROWS rows are read:
        # a change of the background along the edge (a table's edge, a stripe) is unmixed pixel by
        # pixel, and the straight-edge fit averages the coverage's noise over them (see WIDE_ROWS)
        wide = background is not None
        setup += _edge_rows(qq[m0:m0 + len(th0)], into, image.shape[:2], win, half=WIDE_ROWS // 2 if wide else 3,
                            found=rows, m0=m0, img=g)
        reach += [min(lvs[k][1] + 1.5, float(max_obj_px))] * len(th0)
        fits += [(dict(drops=WIDE_ROWS // 2 - 1, bend_px=WIDE_BEND_PX, noise_sigmas=3.0), WIDE_ROWS // 2) if wide
                 else ({}, 3)] * len(th0)
        owner += [(k, e) for e in range(len(th0))]
    if not rows.rows:
        return out
    E = len(setup)
    pts = _row_crossings([items[k][0] for k in todo], rows, setup, E, win, p.level_px, reach,
                         [items[k][4] for k in todo], p.row_window_px, p.background_row_window_px,
                         p.background_row_window_contrast, p.beside_level_px)
    # (a wide fit is handed copies: it drops rows from the lists it is given, and its fallback reads them all)
    lines = {m: _fit_edge_line(*((list(v) for v in pts[m]) if fits[m][0] else pts[m]), **fits[m][0])
             for m in range(E) if len(pts[m][0]) >= fits[m][1]}
    for m, ln in lines.items():
        if ln is None and fits[m][0]:  # a wide fit refused: the rows' tangent at the scan point (:func:`_fit_tangent`)
            lines[m] = _fit_tangent(*pts[m], setup[m][3])
    lines = {m: ln for m, ln in lines.items() if ln is not None}
    if not lines:
        return out
    th, root = _curve_on_lines(cam, qq, theta0, lines, setup)
    moved: dict[int, list[int]] = {}
    for m in lines:
        px = abs(th[m] - theta0[m]) * max(setup[m][1] / 1e-4, 1e-9)
        k, e = owner[m]
        if px <= p.window_px:
            out[k][e] = (float(th[m]), root[m])
        elif again and fits[m][0] and px <= RECENTRE_PX * p.window_px:
            moved.setdefault(k, []).append(m)
    if moved:  # read again around where the rows put the edge: kept if they put it there again
        ks = sorted(moved)
        again_out = _refine_2d_views([(items[k][0], np.array([th[m] for m in moved[k]]),
                                       np.array([items[k][2][owner[m][1]] for m in moved[k]]), items[k][3], items[k][4])
                                      for k in ks], cam, p, again=False)
        for k, got in zip(ks, again_out):
            for m, r in zip(moved[k], got):
                if r is not None:
                    out[k][owner[m][1]] = r
    return out


@dataclass
class _EdgeRows:
    """The pixel rows (or columns) read around the edges: one tuple per row, (edge, row, first pixel,
    edge's x, image index y and x of the row's first pixel, its steps along y and x (0/1: a row runs
    along x, a column along y), +1 where the object is at larger pixel index, the image it is read in)."""

    rows: list[tuple] = field(default_factory=list)

    @property
    def where(self) -> list[tuple[int, int, int, float]]:
        """(edge, row, first pixel, edge's x) of each row."""
        return [r[:4] for r in self.rows]


def _edge_rows(qq: list | np.ndarray, into: np.ndarray, shape: tuple[int, int], win: int, half: int = 3,
               found: _EdgeRows | None = None, m0: int = 0, img: int = 0
               ) -> tuple[list[tuple], _EdgeRows] | list[tuple]:
    """Per edge (rows or columns, |dq/dθ|·1e-4 px, object to the right, the scan point's row
    coordinate), and the rows around it.

    Rows when the edge crosses them more squarely than columns; 2·``half`` of them around the
    scan point (six by default), each centred where the edge (perpendicular to the curve) crosses
    it and 2·win + 1 pixels long, those running off the image left out.  With ``found`` the rows
    are added to it (the edges numbered from ``m0``, read in image ``img``) and only the setups
    are returned.
    """
    h, w = shape
    setup: list[tuple[bool, float, bool]] = []
    into_found = found is not None
    found = _EdgeRows() if found is None else found
    for m, ((qx, qy), (px, py), _) in enumerate(np.asarray(qq).tolist()):
        dx, dy = px - qx, py - qy
        nd = math.hypot(dx, dy)
        tx, ty = dx / nd, dy / nd  # direction of increasing θ; the object lies at into·t
        rows = abs(tx) >= abs(ty)  # else columns: the image transposed
        qa, qb, ta, tb = (qx, qy, tx, ty) if rows else (qy, qx, ty, tx)
        n_along, n_across = (h, w) if rows else (w, h)
        obj_right = (int(into[m]) * ta) > 0
        slope = -tb / ta  # d(along)/d(across) of the edge, perpendicular to t
        setup.append((rows, nd, obj_right, qb))
        for i in range(math.floor(qb) - half + 1, math.floor(qb) + half + 1):
            xc = qa + (i - qb) * slope
            j0 = int(round(xc)) - win
            if i < 0 or i >= n_along or j0 < 0 or j0 + 2 * win >= n_across:
                continue
            found.rows.append((m0 + m, i, j0, xc, i if rows else j0, j0 if rows else i, 0 if rows else 1,
                               1 if rows else 0, 1.0 if obj_right else -1.0, img))
    return setup if into_found else (setup, found)


def _row_crossings(images: np.ndarray | list, rows: _EdgeRows, setup: list[tuple[bool, float, bool]], E: int,
                   win: int, level_px: tuple[float, float], obj_reach: float | list[float],
                   backgrounds: np.ndarray | list | None = None, row_window_px: float | None = None,
                   background_row_window_px: float | None = None,
                   background_row_window_contrast: float | None = None,
                   median_level_px: tuple[float, float] | None = None) -> list[tuple[list, list]]:
    """Per edge, the (across, along) pixel positions where its clean rows cross it.

    Each row's colours are unmixed between the object's and the background's (medians
    over the row's pixels well inside each; with ``background``, each pixel's own
    background colour); an edge with a row that lacks either colour is not measured at all.
    ``row_window_px``: the crossing is summed again over the pixels within that many px of the
    row's first estimate (:func:`_window_share`), in the rows read against the median colours;
    ``background_row_window_px`` likewise in those read against their pixels' own background whose
    colours are close in hue (``background_row_window_contrast``: :func:`hue_contrast` below it; None:
    every such row).  ``median_level_px``: where the rows read against the median colours read them
    (None: ``level_px``, which the rows read against their pixels' own background keep).
    ``images`` is one image or a list (each row read in the image its tuple names), ``backgrounds``
    likewise; ``obj_reach`` one number or one per edge.
    """
    if not isinstance(images, list):
        images, backgrounds = [images], [backgrounds]
    backgrounds = backgrounds if backgrounds is not None else [None] * len(images)
    K = 2 * win + 1
    ar = np.arange(K)
    where = rows.where
    R = len(where)
    cols = list(zip(*rows.rows))  # (the rows' fields as columns, in one transposition)
    edge_of, j0s, by, bx, sy, sx, img_of, xcs, sides = (np.array(cols[i]) for i in (0, 2, 4, 5, 6, 7, 9, 3, 8))
    ry = by[:, None] + sy[:, None] * ar
    rx = bx[:, None] + sx[:, None] * ar
    seg = _row_pixels(images, ry, rx, img_of)  # (R, K, 3)
    reach = (np.asarray(obj_reach, float)[edge_of] if np.ndim(obj_reach) else np.full(R, float(obj_reach)))[:, None]
    near_obj = (j0s[:, None] + ar - xcs[:, None]) * sides[:, None]
    known_r = np.array([backgrounds[g] is not None for g in range(len(images))])[img_of]
    beside = level_px if median_level_px is None else median_level_px
    lv0 = np.where(known_r, level_px[0], beside[0])[:, None]
    lv1 = np.where(known_r, level_px[1], beside[1])[:, None]
    o_sel = (near_obj >= lv0 + 0.5) & (near_obj <= reach)
    b_sel = (-near_obj >= lv0 + 0.5) & (-near_obj <= lv1 + 1.5)
    lev = _median(np.concatenate([seg, seg]), np.concatenate([o_sel, b_sel]))  # (2R, 3)
    obj_col, bg_col = lev[:R], lev[R:]
    hue_close = np.ones(R, bool)
    if background_row_window_contrast is not None and known_r.any():
        hue_close = _hue_close_rows(obj_col, bg_col, known_r, backgrounds, img_of, ry, rx, b_sel, edge_of, E,
                                    float(background_row_window_contrast))
    apart_known = known_r & hue_close if background_row_window_px is not None else None
    use = _measurable_rows(lev.tolist(), (o_sel.any(axis=1) & b_sel.any(axis=1)).tolist(), where, E,
                           None if apart_known is None else apart_known.tolist())
    pts: list[tuple[list, list]] = [([], []) for _ in range(E)]
    if not use:
        return pts
    use_a = np.array(use)
    keep = near_obj[use_a] <= reach[use_a]
    known = known_r[use_a]
    c, resid = np.empty((len(use), K)), np.empty((len(use), K))
    noise = None  # with background_row_window_px, each known-background pixel's coverage variance per unit of noise
    if not known.all():  # against the median colours beside the edge
        u = use_a[~known]
        c[~known], resid[~known] = _unmix(seg[u], obj_col[u], bg_col[u])
    if known.any():  # every pixel against its own background colour
        q = np.flatnonzero(known)
        u = use_a[q]
        bgs = np.empty((len(u), K, 3))
        for g in set(img_of[u].tolist()):
            sel = np.flatnonzero(img_of[u] == g)
            bgs[sel] = np.asarray(backgrounds[g])[ry[u[sel]], rx[u[sel]]]  # (converted to float64 by the copy)
        cq, rq = _unmix(seg[u].reshape(-1, 1, 3), np.repeat(obj_col[u], K, axis=0), bgs.reshape(-1, 3), clip=False)
        c[q], resid[q] = cq.reshape(-1, K), rq.reshape(-1, K)
        if background_row_window_px is not None:
            noise = np.zeros((len(use), K))
            noise[q] = _coverage_variance(obj_col[u], bgs)
    # a salt or pepper pixel (or another object) in a row: skip that row
    clean = (~(keep & (resid > 40.0)).any(axis=1)).tolist()
    # each row crosses background then object: the edge is where the background's share ends
    e = -0.5 + np.where(keep, 1.0 - c, 0.0).sum(axis=1)
    windowed = known & hue_close[use_a]
    for half_px, rows_of in ((row_window_px, ~known), (background_row_window_px, windowed)):
        if half_px is not None and rows_of.any():
            w = np.flatnonzero(rows_of)
            e[w] = _window_share(c[w], keep[w], sides[use_a[w]] > 0, e[w], half_px)
    if noise is not None:
        clean = _quiet_rows(noise, keep, sides[use_a] > 0, e, background_row_window_px, edge_of[use_a], windowed,
                            clean)
    for r, ok_r, e_r in zip(use, clean, e.tolist()):
        if ok_r:
            m, i, j0, _ = where[r]
            pts[m][0].append(j0 + e_r if setup[m][2] else j0 + 2 * win - e_r)
            pts[m][1].append(float(i))
    return pts


def _hue_close_rows(obj_col: np.ndarray, bg_col: np.ndarray, known: np.ndarray, backgrounds: list,
                    img_of: np.ndarray, ry: np.ndarray, rx: np.ndarray, b_sel: np.ndarray, edge_of: np.ndarray,
                    E: int, contrast: float) -> np.ndarray:
    """(R,) the rows whose object and background are closer in hue than ``contrast`` (:func:`hue_contrast`):
    the row window's and APART_KNOWN's rows.

    The recorded background beside the edge (``known`` rows; the others keep the image's median
    ``bg_col``) against the object's colour as its edge's rows see it (their median), not the row's two
    colours in the image: where the silhouette bends across the rows (a bottle's shoulder) a row's
    object side is partly background and its background side partly object, and a red bottle's
    shoulder read as hue-close measured 0.9905 / 0.9931 -> 0.950 / 0.980 against the exact-cone slices
    at 100 / 115 mm."""
    behind = bg_col.copy()
    for g in set(img_of[known].tolist()):
        sel = np.flatnonzero(known & (img_of == g))
        behind[sel] = _median(np.asarray(backgrounds[g])[ry[sel], rx[sel]].astype(float), b_sel[sel])
    return hue_contrast(_edge_medians(obj_col, edge_of, E)[edge_of], behind) < contrast


def _edge_medians(values: np.ndarray, edge_of: np.ndarray, E: int) -> np.ndarray:
    """(E, C) each edge's median of its rows' finite ``values`` (R, C) (a row without pixels on one side
    reads +inf there: left out), NaN where an edge has none."""
    out = np.full((E, values.shape[1]), np.nan)
    ok = np.isfinite(values).all(axis=1)
    order = np.argsort(edge_of, kind="stable")
    order = order[ok[order]]
    edges, starts = np.unique(edge_of[order], return_index=True)
    for m, rows in zip(edges.tolist(), np.split(order, starts[1:])):
        out[m] = np.median(values[rows], axis=0)
    return out


def hue_contrast(obj_col: np.ndarray, bg_col: np.ndarray) -> np.ndarray:
    """(R,) levels: |B|·sin θ of each row's background colour B and object colour O (R, 3) each, θ the
    angle between them: B's part across O, which is what the shading-independent unmixing reads the
    coverage from (its noise is σ / that).  A white face in light shade before the off-white wall: ~18;
    wood before it ~60; red or blue ~150-170."""
    o = np.asarray(obj_col, float)
    return np.linalg.norm(np.cross(o, np.asarray(bg_col, float)), axis=1) / np.maximum(np.linalg.norm(o, axis=1), 1e-9)


def _row_pixels(images: list, ry: np.ndarray, rx: np.ndarray, img_of: np.ndarray) -> np.ndarray:
    """(R, K, 3) float64: the BGR pixels (ry, rx) (R, K) of each row, read in the image ``img_of`` (R,)
    names; rows that come by image (as :func:`_refine_2d_views` makes them) are read as slices."""
    if len(images) == 1:
        return images[0][ry, rx].astype(np.float64)
    R, K = ry.shape
    seg = np.empty((R, K, 3))
    if R and bool(np.all(img_of[1:] >= img_of[:-1])):
        cut = np.searchsorted(img_of, np.arange(len(images) + 1)).tolist()
        for g, image in enumerate(images):
            a, b = cut[g], cut[g + 1]
            if b > a:
                seg[a:b] = image[ry[a:b], rx[a:b]]
    else:
        for g, image in enumerate(images):
            sel = np.flatnonzero(img_of == g)
            seg[sel] = image[ry[sel], rx[sel]]
    return seg


def _coverage_variance(obj_col: np.ndarray, bgs: np.ndarray) -> np.ndarray:
    """(U, K): each pixel's coverage variance per unit of colour noise, unmixed against its own
    background ``bgs`` (U, K, 3) and its row's object colour ``obj_col`` (U, 3).  The coverage is
    c = (P - B)·v (:func:`_unmix`) with |v|² = 1 / (|B|² - (o·B)²), o the object's unit colour:
    1 / (|B| sin θ)², θ the angle between the two colours."""
    o = obj_col[:, None, :]
    oo = np.maximum((o * o).sum(-1), 1e-9)
    return 1.0 / np.maximum((bgs * bgs).sum(-1) - (bgs * o).sum(-1) ** 2 / oo, 1e-6)


def _from_background_end(obj_right: np.ndarray, K: int) -> np.ndarray:
    """(U, K): each row's pixel indices counted from its background's end (``obj_right`` (U,): the
    object at larger index)."""
    ar = np.arange(K)
    return np.where(obj_right[:, None], ar[None, :], K - 1 - ar[None, :])


def _quiet_rows(noise: np.ndarray, keep: np.ndarray, obj_right: np.ndarray, e: np.ndarray, half_px: float,
                edge: np.ndarray, known: np.ndarray, clean: list[bool]) -> list[bool]:
    """``clean`` (U,) without the known-background rows whose crossing is predicted more than
    ``NOISY_ROW`` times as noisy as its edge's median row.

    A row's crossing sums the coverage of the pixels within ``half_px`` of it (the row window), each
    of variance ∝ ``noise`` (U, K): 1 / (|B| sin θ)², B its background colour and θ the angle between
    that and the object's.  Where the edge passes a part of the background almost of the object's
    colour (the table below the horizon behind a white prism, a dark stripe), that row is mostly
    noise: an unweighted fit, whose tolerance is three times the rows' scatter, would let it pull."""
    k = _from_background_end(obj_right, noise.shape[1])
    var = np.where((np.abs(k - e[:, None]) <= half_px) & keep, noise, 0.0).sum(axis=1)
    out = list(clean)
    by_edge: dict[int, list[int]] = {}
    for r, (m, kn, ok, v) in enumerate(zip(edge.tolist(), known.tolist(), clean, var.tolist())):
        if kn and ok and v > 0.0:  # (a row with no kept pixel in its window has no prediction: left as it is)
            by_edge.setdefault(m, []).append(r)
    for rs in by_edge.values():
        med = float(np.median(var[rs]))
        for r in rs:
            if var[r] > NOISY_ROW ** 2 * med:
                out[r] = False
    return out


def _window_share(c: np.ndarray, keep: np.ndarray, obj_right: np.ndarray, e: np.ndarray, half_px: float,
                  passes: int = 2) -> np.ndarray:
    """The rows' background shares (U,) summed again over the pixels within ``half_px`` of the
    estimate ``e`` (U,), the pixels beyond counted as wholly background or object.

    ``c`` (U, K) is each pixel's coverage (clipped to [0, 1] without a per-pixel background, unclipped
    with one), ``keep`` (U, K) the pixels the first sum read,
    ``obj_right`` (U,) whether the object lies at larger pixel index.  A pixel k (counted from
    the row's background end) spans [k - 0.5, k + 0.5] in the share's units.  Why: in a row the
    straight edge crosses one or two pixels (blur σ 0.5 px spreads it by a few percent into the
    next), so the pixels further out carry only their coverage's noise and, clipped to [0, 1],
    a bias towards the object: a pixel of the background reads ≥ 0 and one of the object ≤ 1.
    Without a per-pixel background (redness, color) the noise of the two colours read beside
    the edge makes that bias the rows' largest error.  With one (segment=background) the coverage
    is unclipped and unbiased, but each pixel beyond the edge adds its noise to the sum: where the
    two colours are close in hue (a white object before an off-white wall) that noise is the rows'
    largest error, and the window leaves it out.  JPEG's chroma spreads an edge over more than the
    window, so on JPEG images the whole row is better where the hue differs enough for it: the window
    applies to the rows whose :func:`hue_contrast` is below scan.background_row_window_contrast (30
    levels: :data:`BACKGROUND_WINDOW_CONTRAST`); scan.row_window_px, for the rows without a background,
    applies to all of them.
    """
    k = _from_background_end(obj_right, c.shape[1])
    share = 1.0 - c
    for _ in range(passes):
        near = np.abs(k - e[:, None]) <= half_px
        whole_bg = (k < e[:, None]) & ~near
        e = -0.5 + (whole_bg & keep).sum(axis=1) + np.where(near & keep, share, 0.0).sum(axis=1)
    return e


def _measurable_rows(levels: list[list[float]], has: list[bool], where: list[tuple[int, int, int, float]],
                     E: int, known: list[bool] | None = None) -> list[int]:
    """The rows to unmix: those with pixels on both sides, of the edges whose every such row
    shows two colours (at least 20 apart, or ``APART_KNOWN`` where the row's per-pixel background
    is ``known``; the background's not black); ``levels`` are the R rows' object colours, then
    their R background colours."""
    R = len(where)
    apart = [APART_KNOWN if k else 20.0 for k in known] if known is not None else [20.0] * R
    # a row without the two colours: its edge is not measurable here
    flat = [math.dist(o_r, b_r) < d or math.hypot(*b_r) < 20 for o_r, b_r, d in zip(levels[:R], levels[R:], apart)]
    edge = np.array([w[0] for w in where], np.int64)
    has_a = np.asarray(has, bool)
    dead = np.zeros(E, bool)
    dead[edge[has_a & np.asarray(flat, bool)]] = True
    return np.flatnonzero(has_a & ~dead[edge]).tolist()


def _curve_on_lines(cam: CameraModel, qq: np.ndarray, theta0: np.ndarray, lines: dict[int, tuple[float, float]],
                    setup: list[tuple[bool, float, bool]]) -> tuple[list[float], list[list[float] | None]]:
    """θ where the scan curve meets each edge's fitted line (Newton, all the edges at once),
    and the curve's pixel there (None where Newton did not settle in 8 steps)."""
    E = len(theta0)
    todo = sorted(lines)
    th = theta0.tolist()
    root: list[list[float] | None] = [None] * E
    pc = qq[todo][:, [0, 2]].tolist()  # the first step's two points came with the scan points
    for it in range(8):
        if it:
            pc = _curve_points(cam, np.array([th[m] for m in todo])[:, None] + _PROBE[[0, 2]]).tolist()
        nxt = []
        for m, (p0, p1) in zip(todo, pc):
            a, b = lines[m]
            u0, u1 = (p0, p1) if setup[m][0] else (p0[::-1], p1[::-1])
            f0, f1 = u0[0] - (a + b * u0[1]), u1[0] - (a + b * u1[1])
            step = f0 / ((f1 - f0) / 1e-6)
            th[m] -= step
            if abs(step) >= 1e-10:
                nxt.append(m)
            else:  # the curve's point at the root, from the last step's two points: exact to
                # ~1e-14 px (the step is < 1e-10 rad), and one evaluation of the model fewer
                root[m] = [v0 - step * (v1 - v0) / 1e-6 for v0, v1 in zip(p0, p1)]
        todo = nxt
        if not todo:
            break
    return th, root


def _fit_edge_line(x: list[float], y: list[float], tol_px: float = 0.25, drops: int = 1,
                   bend_px: float | None = None, noise_sigmas: float | None = None) -> tuple[float, float] | None:
    """x = a + b·y through the rows' edge crossings (least squares), dropping up to ``drops``
    outlying rows; None when they are not on a straight edge (a corner, noise) within ``tol_px``.

    ``noise_sigmas``: the tolerance is at least that many of the rows' own scatter about the line
    (1.4826·MAD of the residuals: noisy rows widen it, a few stray rows do not), never above 1 px.
    ``bend_px``: also None when the kept rows bend, which a wide tolerance would let through: a
    parabola through them moves the line's middle by more than ``bend_px`` and by more than three
    of that shift's standard errors (a bend the rows' noise could not make)."""
    for _ in range(drops + 1):
        k = len(x)
        ym, xm = sum(y) / k, sum(x) / k
        b = sum((v - ym) * (u - xm) for u, v in zip(x, y)) / sum((v - ym) ** 2 for v in y)
        a = xm - b * ym
        r = [abs(a + b * v - u) for u, v in zip(x, y)]
        tol = tol_px
        if noise_sigmas is not None:
            tol = min(max(tol_px, noise_sigmas * 1.4826 * float(np.median(r))), 1.0)
        if max(r) <= tol:
            return None if bend_px is not None and _bends(x, y, bend_px) else (a, b)
        worst = r.index(max(r))
        del x[worst], y[worst]
        if len(x) < 3:
            return None
    return None


def _fit_tangent(x: list[float], y: list[float], y0: float, noise_sigmas: float = 3.0, min_rows: int = 6
                 ) -> tuple[float, float] | None:
    """x = a + b·y: the tangent at the scan point's row ``y0`` of a parabola through the rows'
    crossings (x at y), fitted within ``noise_sigmas`` times their own scatter (at least 0.25 px,
    at most 1 px, as a wide fit's), the rows beyond dropped and the parabola fitted again (up to
    twice); None with fewer than ``min_rows`` rows.  What a refused wide fit falls back to: a
    silhouette that bends over the rows (a bottle's shoulder, a disc) keeps its place at the scan
    point to second order, where a straight line through it would cut inside the bend, and a
    straight one refused by its noise is read over all its rows."""
    xs, ys = np.asarray(x, float), np.asarray(y, float) - float(y0)
    for _ in range(3):
        if len(xs) < min_rows:
            return None
        c2, c1, c0 = np.polyfit(ys, xs, 2)
        r = np.abs((c2 * ys + c1) * ys + c0 - xs)
        tol = min(max(0.25, noise_sigmas * 1.4826 * float(np.median(r))), 1.0)
        if r.max() <= tol:
            return float(c0 - c1 * float(y0)), float(c1)
        keep = r <= tol
        xs, ys = xs[keep], ys[keep]
    return None


def _bends(x: list[float], y: list[float], bend_px: float) -> bool:
    """Whether rows' crossings (x at y) bend: the parabola's shift of their middle, c·mean((y-ȳ)²),
    exceeds ``bend_px`` and three of its standard errors (from the parabola's residuals)."""
    if len(x) < 6:
        return False
    yc = np.asarray(y, float) - float(np.mean(y))
    coef, cov = np.polyfit(yc, np.asarray(x, float), 2, cov=True)
    m2 = float(np.mean(yc ** 2))
    shift, se = abs(float(coef[0])) * m2, math.sqrt(max(float(cov[0, 0]), 0.0)) * m2
    return shift > bend_px and shift > 3.0 * se


#: rows read across each edge when every pixel's own background colour is known (segment=background),
#: instead of six.  Each row's coverage is read from hue (shading-independent unmixing), whose noise
#: grows as 1/sin of the angle between the object's and the background's colours: wood before a
#: beige wall is 11° apart, a white object before an off-white one 4-5°, red or blue before the same
#: wall 36-37°.  Sixteen rows average it down by 1.6x against six, within a tolerance of three times
#: their own scatter (stray rows dropped, up to half of them); a change of the background along the
#: edge (the table's far edge lies 4-5 px below the horizon on the paper's camera) is unmixed pixel
#: by pixel, which a row's median background colour beside the edge (redness, color) cannot do: those
#: keep six rows.  Rows that bend (a bottle's shoulder) fail the fit and keep the curve's estimate.
#: Measured on capture=mujoco at noise=paper (n=36, the striped wall), IoU against the exact-cone
#: hull, six rows -> sixteen: wood 0.977 -> 0.988, blue 0.985 -> 0.987; JPEG 80: see README.
WIDE_ROWS = 16
#: levels: how far apart a row's median object and background colours must be for its edge to be
#: measured, where each pixel's own background colour is known and its row window is on
#: (scan.background_row_window_px; 20 otherwise).
#: Without a background a row is unmixed against those two medians, which must differ; with it each
#: pixel is unmixed against its own background, and the medians only say that an object is there: a
#: white object before an off-white wall lies 10-20 levels from it where its face is lit like the wall,
#: and those edges (27-31 of 72 on capture=mujoco's white prism before stripes) fell back to the
#: curve's estimate (rms 0.25° against the rows' 0.11°).  5 and 2 measure the same; 20 -> 5 with the
#: row window and 4 frames of the background (seeds 0-2, stripes): 0.981 / 0.965 / 0.973 -> 0.982 /
#: 0.978 / 0.975; the ray caster's white prism, window on: rms 0.159° -> 0.110° (plain wall), 0.233° ->
#: 0.118° (stripes).  Whole rows sum every pixel's noise, and there such a row is worse than the curve's
#: estimate (the ray caster's white prism before the plain wall, rms 0.175° -> 0.233°, IoU 0.978 ->
#: 0.956): without the window the 20 stays.
APART_KNOWN = 5.0
#: px: a wide-row fit refuses rows that bend (dropping their ends would let a bend through the
#: tolerance) where the bend moves the line's middle by more than this, beyond the rows' noise
WIDE_BEND_PX = 0.1
#: With each pixel's background known and its row window on (scan.background_row_window_px), a row whose
#: crossing is predicted more than this many times as noisy as its edge's median row is left out of the
#: edge's fit (:func:`_quiet_rows`).
#: Measured on capture=mujoco's white prism before stripes (4 frames a view and of the background, the
#: window; seeds 0-2): rms bearing error 0.09-0.10° -> 0.06-0.07°, IoU 0.986 / 0.983 / 0.975 -> 0.988 /
#: 0.986 / 0.991 (plain wall 0.986 / 0.986 / 0.983 -> 0.991 / 0.990 / 0.989); the red, blue and wood
#: prisms' rows have the same contrast along an edge and are unchanged.  Without the window every row
#: sums the same 13 pixels' noise, the prediction tells the rows apart less, and leaving rows out cost
#: the white prism's whole rows 0.00-0.013: it is not applied there.  Row weights instead (1 / the
#: predicted variance) measured worse than leaving the rows out.
NOISY_ROW = 2.0
#: A wide fit (each pixel's background known) that puts the edge more than ``scan.window_px`` from where
#: the rows were centred, and at most this many times it, is read again centred there, and kept if the
#: rows put it within ``window_px`` of that again.  The start is the curve's estimate or, where the
#: curve saw no contrast, the mask's whole-pixel edge, which at low contrast lies up to a few px off:
#: on capture=mujoco's white prism (4 frames a view and of the background, the row window, seed 1) one
#: such end was left 1.34° out where its rows had found it to 0.15 px (the hull's IoU unchanged: that
#: end lay outside)
RECENTRE_PX = 3.0
# A wide fit refused (rows that bend beyond their noise: a bottle's shoulder, a disc, or the strip of a
# face seen at grazing view; or rows that scatter beyond 1 px) falls back to the tangent at the scan point
# of a parabola through the rows (:func:`_fit_tangent`), not to the curve's estimate (a reading along the
# curve itself, with several times the rows' scatter: rms 0.25° against 0.11° on capture=mujoco's white
# prism) nor to a straight line through the middle rows (which cuts inside a bend by c·mean(y²)).  A
# 25 px disc, σ = 2 (tests/stages/test_scan_wide_rows.py): the curve's estimate rms 0.028° with a bias
# of -0.019° (the arc narrower) -> 0.025° whole rows, 0.009° with the window, no bias.

#: px: the widest faint fringe an end may start again inside of (a JPEG block's ringing: 8 px)
FRINGE_PX = 8.0


def _retry_inside(s, colors, ends, pos, con, ok, p, step_px, arc_len, bg_colors):
    """An end whose mask edge lies in a faint fringe (JPEG ringing beside a strong edge) read
    no contrast there: start it again from the first sample inward where the score reaches half
    the arc's median, if that is at most ``FRINGE_PX`` inside the mask's edge."""
    f, l = ends
    n = len(s)
    idx = (f + np.arange(arc_len)) % n
    level = float(np.median(s[idx]))
    strong = np.flatnonzero(s[idx] >= 0.5 * level)
    if level < 20.0 or len(strong) == 0:
        return pos, con, ok
    max_k = int(np.ceil(FRINGE_PX / step_px))
    pos, con, ok = pos.copy(), con.copy(), ok.copy()
    for e, (k, sgn) in enumerate(((int(strong[0]), +1), (arc_len - 1 - int(strong[-1]), -1))):
        if ok[e] or k == 0 or k > max_k:
            continue
        j = (f + k) % n if sgn > 0 else (l - k) % n
        p2, c2, o2 = _edges(s, colors, np.array([j]), np.array([sgn]), p, step_px, arc_len - k, bg_colors)
        if o2[0]:
            pos[e], con[e], ok[e] = p2[0], c2[0], True
    return pos, con, ok


def _method_label(refined: tuple, mask_end: tuple[bool, bool]) -> str:
    """ScanResult.method for ends of which at least one the rows did not refine (None in ``refined``):
    each such end stays on the curve's estimate, or at the mask's whole pixel where ``mask_end``."""
    src = sorted("rows" if r is not None else "mask" if m else "curve" for r, m in zip(refined, mask_end))
    if "mask" in src:
        return "binary" if src == ["mask", "mask"] else "coverage-binary"
    return "coverage-curve" if src == ["curve", "curve"] else "coverage-mixed"


@dataclass
class _Curve:
    """One view read along the scan curve (scan_view's first step): the samples and the chosen arc."""

    view: int | None
    th: np.ndarray  # (n,) θ of the samples
    s: np.ndarray  # (n,) the score (float32)
    colors: np.ndarray | None  # (n, 3) BGR float64, with the image (None: not read yet, :func:`_curve_colors`)
    bg_colors: np.ndarray | None  # (n, 3) each sample's background colour, when known
    step_px: float
    arcs: list[tuple[int, int]]
    chosen: int
    image_bgr: np.ndarray | None
    background_bgr: np.ndarray | None
    #: the curve's crop (y0, y1, x0, x1) and the samples' remap coordinates in it (:func:`_sample_maps`)
    maps: tuple | None = None
    maps_key: tuple | None = None  # what _sample_maps cached them by

    @property
    def ends(self) -> tuple[int, int]:
        return self.arcs[self.chosen]

    @property
    def arc_len(self) -> int:
        f, l = self.ends
        return (l - f) % len(self.th) + 1


def _read_curve(mask: np.ndarray, score: np.ndarray, cam: CameraModel, p: _Params, view: int | None,
                image_bgr: np.ndarray | None, no_object: str, background_bgr: np.ndarray | None,
                bg_out: np.ndarray | None = None, colors: bool = True) -> _Curve:
    """The curve's samples of the view and its arcs, the object's chosen (StageError when there is none).

    ``bg_out`` (n, 3) float64: where the background's samples are written (a batch's rows, so that
    the views' samples need no stacking).  ``colors=False``: the image's colours are left unread
    (``_Curve.colors`` None; :func:`_end_samples` reads the samples a batch's edge steps need,
    :func:`_curve_colors` all of them)."""
    th, pts, step_px = scan_curve_samples(cam, p.samples)
    n = len(th)
    # only the band of pixels around the curve is read (and converted)
    (y0, y1, x0, x1), mx, my = _sample_maps(cam, p.samples, mask.shape[:2])
    maps_key = ("maps", cam.key(), p.samples, mask.shape[:2])  # (_sample_maps' own)
    # (np.asarray: a float32 score or a uint8 mask is read in place, not copied first)
    s = cv2.remap(np.asarray(score[y0:y1, x0:x1], np.float32), mx, my, cv2.INTER_LINEAR,
                  borderMode=cv2.BORDER_REPLICATE)[0]
    maps = ((y0, y1, x0, x1), mx, my)
    rgb = _remap_colors(image_bgr, maps).astype(np.float64) if image_bgr is not None and colors else None
    bg_colors = None
    if image_bgr is not None and background_bgr is not None:
        bg_colors = cv2.remap(np.asarray(background_bgr, np.float32)[y0:y1, x0:x1], mx, my, cv2.INTER_LINEAR,
                              borderMode=cv2.BORDER_REPLICATE)[0]
        if bg_out is not None:
            bg_out[:] = bg_colors
            bg_colors = bg_out
        else:
            bg_colors = bg_colors.astype(np.float64)
    inside = cv2.remap(np.asarray(mask[y0:y1, x0:x1], np.uint8), mx, my, cv2.INTER_NEAREST,
                       borderMode=cv2.BORDER_CONSTANT)[0] > 0
    if inside.all():
        raise StageError("scan_circle", "the object covers the whole scan circle "
                         "(is the camera inside or touching the object?)", view)
    deg = np.rad2deg(_TWO_PI / n)
    min_len = max(1, int(round(p.min_arc_deg / deg)))
    found = _merge_arcs(find_arcs(inside), n, int(round(p.merge_gap_deg / deg)), 1)
    arcs = [a for a in found if (a[1] - a[0]) % n + 1 >= min_len]
    if not arcs and found:
        # the mask crosses the curve, only more narrowly than the scan measures: say so, not "nothing"
        widest = max((l - f) % n + 1 for f, l in found) * deg
        raise StageError("scan_circle", f"the object spans {widest:.3g}° on the scan circle in this view, below "
                         f"scan.min_arc_deg={p.min_arc_deg:g} (narrower arcs are taken for noise)", view)
    if not arcs:
        raise StageError("scan_circle", f"no object on the scan circle ({no_object} at the "
                         "grasp plane's height in this view)", view)
    if len(arcs) == 1 and (arcs[0][1] - arcs[0][0]) % n + 1 >= n - 1:
        raise StageError("scan_circle", "the object covers the whole scan circle", view)
    # the object is the arc with the most redness mass: noise blobs are small and pale
    mass = [np.maximum(s[f:l + 1] if f <= l else np.concatenate((s[f:], s[:l + 1])), 0).sum() for f, l in arcs]
    chosen = int(np.argmax(mass))
    f, l = arcs[chosen]
    _check_crossing(mask, cam, inside, f, l, step_px, view)
    return _Curve(view, th, s, rgb, bg_colors, step_px, arcs, chosen, image_bgr, background_bgr, maps, maps_key)


#: px: the object's mask must reach this far above and below the scan curve inside its arc's ends
#: (:func:`_check_crossing`)
CROSSING_PX = 0.5


_CROSSINGS: dict = {}


def _crossing_probes(cam: CameraModel, n: int) -> tuple[np.ndarray, np.ndarray]:
    """For each of the ``n`` scan samples (:func:`scan_curve_samples`' grid): the points ``CROSSING_PX`` above
    and below the curve's point along the image of the vertical there, (2, n, 2) float, and the pixels
    (rounded) twice that far, (2, n, 2) int (-1 where there is none): the check's quick test.  Cached per
    camera, so a view's check is lookups (a per-view projection cost 0.19 ms, most of a band view's
    perception)."""
    key = (cam.key(), n)
    if key not in _CROSSINGS:
        th, p0, _ = scan_curve_samples(cam, n)
        d0 = cam.plane_dirs_cam(th)
        up = np.array([0.0, 0.0, 1.0]) @ (FLIP @ cam.tilt)
        probe = math.radians(0.1)
        out = np.full((2, n, 2), np.nan)
        with np.errstate(all="ignore"):
            for k, sgn in enumerate((1.0, -1.0)):
                q = cam.project(math.cos(probe) * d0 + sgn * math.sin(probe) * up)
                step = np.linalg.norm(q - p0, axis=1)  # px per 0.1° of elevation there
                ok = np.isfinite(step) & (step > 0)
                out[k, ok] = p0[ok] + (q[ok] - p0[ok]) * (CROSSING_PX / step[ok])[:, None]
        far = 2.0 * out - p0[None]  # twice as far from the curve: a pixel whose centre is there is beyond 0.5 px
        quick = np.where(np.isfinite(far), np.rint(np.nan_to_num(far, nan=-1.0)), -1).astype(np.int64)
        _CROSSINGS[key] = (out, quick)
        if len(_CROSSINGS) > 16:
            _CROSSINGS.pop(next(iter(_CROSSINGS)))
    return _CROSSINGS[key]


#: px along the curve inside each arc end where the crossing is probed (:func:`_check_crossing`): where the
#: edge's rows are read, and spread so that a hole of a pixel or two in the mask (a printed label, a
#: highlight) meets one probe at most
CROSSING_PROBES_PX = (1.5, 3.0, 4.5)


def _mask_at(mask: np.ndarray, x: float, y: float) -> float | None:
    """The mask (0/1) read bilinearly at (x, y), or None off the image: its 0.5 level is the pixels' boundary."""
    h, w = mask.shape[:2]
    if not (np.isfinite(x) and np.isfinite(y)):
        return None
    c, r = int(math.floor(x)), int(math.floor(y))
    if not (0 <= c < w - 1 and 0 <= r < h - 1):
        return None
    fx, fy = x - c, y - r
    m = mask[r:r + 2, c:c + 2]
    return ((float(m[0, 0] > 0) * (1 - fx) + float(m[0, 1] > 0) * fx) * (1 - fy)
            + (float(m[1, 0] > 0) * (1 - fx) + float(m[1, 1] > 0) * fx) * fy)


def _check_crossing(mask: np.ndarray, cam: CameraModel, inside: np.ndarray, f: int, l: int, step_px: float,
                    view: int | None) -> None:
    """StageError when the object's silhouette ends at the scan curve instead of crossing it at one of the
    chosen arc's ends (samples ``f`` and ``l`` of ``inside``, the mask on the curve's samples): at two or
    more of the probes :data:`CROSSING_PROBES_PX` inside that end whose own curve sample is the object's,
    the mask read bilinearly ``CROSSING_PX`` above (or below) the curve is not.  Then the grasp plane
    meets the object at a top (or its foot) there: the curve's samples mix the top face's rim with what is
    behind it and the rows across the edge find no edge, so the arc is narrower than the slice by up to
    degrees (measured on the rectangular prism, 138 mm tall, n = 12: at 137.5 mm the hull's IoU against
    the exact-cone hull was 0.52 and the run ended ok; the top is then 0.0-0.1 px above the curve; at
    136.5 mm 0.0-1.0 px, IoU 0.979, and 10 of the 12 views are refused: a slice a fraction of a pixel
    below a top is refused, not measured roughly; at 132 mm 2-3 px, 0.993).  Probing at the ends, not
    only the middle, catches a top that ends part of the slice (the step block's base under its post);
    probing where the curve's own sample is inside, and asking two probes of three, keeps a hole in the
    mask (a print on the object) from reading as a top.  "Above" is towards the world's up, through the
    camera model, whatever its tilt.  Not checked: an arc under 9 px (a thin silhouette whose mask the
    cleaning put back on the scan curve's pixels only).  Not caught: a top a tenth or two of a pixel
    inside the curve on part of the slice only, whose rim then lies on the curve in pieces of arc apart
    from the chosen one (a drawn sector, tests/stages/test_scan_crossing_check.py)."""
    n = len(inside)
    span = (l - f) % n + 1
    if span * step_px < 2.0 * CROSSING_PROBES_PX[-1]:
        return  # an arc a few px wide: a thin silhouette's mask may be put back on the curve alone (clean_mask)
    probes, quick = _crossing_probes(cam, n)
    h, w = mask.shape[:2]
    for end, sgn in ((f, 1), (l, -1)):
        # the quick test (the usual view, 4 reads): at the middle probe, the pixels a whole pixel above and
        # below the curve are the object's: it crosses there, and the careful test below is not needed
        i = (end + sgn * int(round(CROSSING_PROBES_PX[1] / max(step_px, 1e-9)))) % n
        (xu, yu), (xd, yd) = quick[0, i], quick[1, i]
        if (inside[i] and 0 <= xu < w and 0 <= yu < h and 0 <= xd < w and 0 <= yd < h
                and mask[yu, xu] and mask[yd, xd]):
            continue
        fails = {"top": 0, "foot": 0}
        tried = 0
        for px in CROSSING_PROBES_PX:
            k = int(round(px / max(step_px, 1e-9)))
            if k >= span:
                break
            i = (end + sgn * k) % n
            if not inside[i]:
                continue  # a hole on the curve itself: nothing to read above or below it
            tried += 1
            for side, (x, y) in zip(("top", "foot"), probes[:, i]):
                v = _mask_at(mask, x, y)
                if v is not None and v < 0.5:
                    fails[side] += 1
        for side in ("top", "foot"):
            if tried and fails[side] >= min(2, tried):
                where, fix = ("top", "lower") if side == "top" else ("foot (where it stands)", "higher")
                raise StageError("scan_circle", f"the object's silhouette ends at the scan circle instead of crossing "
                                 f"it (its {where} within {CROSSING_PX:g} px of the grasp plane's image at an arc's "
                                 f"end: the plane meets the object at its {side} edge, where no slice can be read): "
                                 f"try capture.grasp_plane_z_mm (or capture.heights_mm) a few mm {fix}", view)


def _remap_colors(image_bgr: np.ndarray, maps: tuple, idx: np.ndarray | None = None,
                  boxes: dict | None = None) -> np.ndarray:
    """The image's colours (float32 BGR, (n, 3), as remapped) at the curve's samples, or at the samples ``idx``
    only: bilinear, as cv2.remap reads them from the curve's crop.

    With ``idx``, the crop is cut to the box :func:`_read_box` gives those samples (an even origin
    inside the curve's crop, clipped at its border, which is the image's or is never read up to), so
    each sample reads the same pixels with the same weights: the same values as the whole curve's
    remap, from a few hundred pixels converted to float32 instead of the curve's whole box.  ``boxes``:
    those boxes by ``idx[0]`` (:func:`_window_boxes`), when ``idx`` is a window of the curve's samples
    (consecutive, mod n) of the memo's length."""
    (y0, y1, x0, x1), mx, my = maps
    if idx is not None:
        mx, my = mx[:, idx], my[:, idx]
        box = None if boxes is None else boxes.get(int(idx[0]))
        if box is None:
            box = _read_box(mx, my, y1 - y0, x1 - x0)
            if boxes is not None:
                boxes[int(idx[0])] = box
        by0, by1, bx0, bx1 = box
        y0, y1, x0, x1 = y0 + by0, y0 + by1, x0 + bx0, x0 + bx1
        # an even integer off a float32 below 2**23: exact, as in _sample_maps
        mx, my = mx - np.float32(bx0), my - np.float32(by0)
    return cv2.remap(image_bgr[y0:y1, x0:x1].astype(np.float32), mx, my, cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_REPLICATE)[0]


def _curve_colors(c: _Curve) -> np.ndarray | None:
    """The curve's colours at every sample (None without the image), read now if they were not."""
    if c.colors is None and c.image_bgr is not None:
        c.colors = _remap_colors(c.image_bgr, c.maps).astype(np.float64)
    return c.colors


@dataclass
class _Ends:
    """Where the curve's estimate put the chosen arc's ends (scan_view's second step)."""

    theta_s: float
    theta_e: float
    method: str
    mask_end: tuple[bool, bool]  # an end left at the mask's whole-pixel edge
    contrast: tuple[float, float]


def _curve_ends(c: _Curve, p: _Params, placed: tuple | None) -> _Ends:
    """The arc's ends from the curve's estimate ``placed`` (position, contrast, ok of the two ends;
    None for scan=binary): an end with no contrast restarted inside a faint fringe, else the mask's."""
    f, l = c.ends
    n = len(c.th)
    method = p.method
    mask_end = (False, False)
    if method == "binary":
        pos_s, pos_e, cs, ce = float(f), float(l), 0.0, 0.0
    else:
        pos, con, ok = placed
        if not ok.all():
            pos, con, ok = _retry_inside(c.s, _curve_colors(c), (f, l), pos, con, ok, p, c.step_px, c.arc_len,
                                         c.bg_colors)
        pos_s, pos_e = float(pos[0]), float(pos[1])
        cs, ce = float(con[0]), float(con[1])
        if not ok.all() and (c.background_bgr is None or c.image_bgr is None):
            method = "binary"
            pos_s, pos_e = float(f), float(l)
        elif not ok.all():
            # with each pixel's background known, only the end with no contrast on the curve keeps the
            # mask's whole-pixel edge (the rows measure it only where its colours are 20 levels apart);
            # the other end keeps its sub-pixel place
            mask_end = (not bool(ok[0]), not bool(ok[1]))
            pos_s, pos_e = (float(f) if mask_end[0] else pos_s), (float(l) if mask_end[1] else pos_e)
    return _Ends((pos_s * _TWO_PI / n) % _TWO_PI, (pos_e * _TWO_PI / n) % _TWO_PI, method, mask_end, (cs, ce))


def _rows_wanted(c: _Curve, e: _Ends) -> bool:
    """Whether the pixel rows are to place the ends (the coverage scan with the image)."""
    return e.method == "coverage" and c.image_bgr is not None


def _result(c: _Curve, e: _Ends, cam: CameraModel, refined: list | None) -> ScanResult:
    """The ScanResult of the view: the rows' ends where they measured them (``refined``, from
    :func:`_refine_2d`), the curve's elsewhere."""
    theta_s, theta_e, method = e.theta_s, e.theta_e, e.method
    p_se = None
    if refined is not None:
        rs, re_ = refined
        # an end the rows cannot measure (a narrow arc, a noisy row) keeps its curve estimate
        if rs is not None:
            theta_s = rs[0] % _TWO_PI
        if re_ is not None:
            theta_e = re_[0] % _TWO_PI
        if rs is None or re_ is None:
            method = _method_label((rs, re_), e.mask_end)
        elif rs[1] is not None and re_[1] is not None:
            p_se = np.array([rs[1], re_[1]])
    if p_se is None:
        p_se = _curve_points(cam, np.array([theta_s, theta_e]))
    deg = np.rad2deg(_TWO_PI / len(c.th))
    return ScanResult(theta_s=float(theta_s), theta_e=float(theta_e), p_s=p_se[0], p_e=p_se[1],
                      arcs_deg=[(float(a * deg), float(b * deg)) for a, b in c.arcs], chosen=c.chosen,
                      method=method, contrast=e.contrast, profile_theta=c.th, profile_score=c.s)


def scan_view(mask: np.ndarray, score: np.ndarray, cam: CameraModel, cfg, view: int | None = None,
              image_bgr: np.ndarray | None = None, no_object: str = "nothing red",
              background_bgr: np.ndarray | None = None) -> ScanResult:
    """Walk the scan curve of one view.  ``cfg`` is a scan stage (CoverageScan, ...) or anything with its fields; angles in radians.

    mask and score come from ``segment``; with ``image_bgr`` the edges are placed by
    colour unmixing (shading-independent), without it by the score alone.  ``no_object``: what
    the error says was found when no object crosses the curve (the segmentation's
    ``Segmentation.no_object``: "nothing red", "nothing differs from the background", ...).
    ``background_bgr`` (H, W, 3): each pixel's colour without the object, when known
    (segment=background): then every sample is unmixed against its own background colour.
    :func:`scan_views` gives the same results for many views at once.
    """
    p = _Params.of(cfg)
    c = _read_curve(mask, score, cam, p, view, image_bgr, no_object, background_bgr)
    placed = None
    if p.method != "binary":
        placed = _edges(c.s, c.colors, np.array(c.ends), np.array([+1, -1]), p, c.step_px, c.arc_len, c.bg_colors)
    e = _curve_ends(c, p, placed)
    refined = None
    if _rows_wanted(c, e):
        refined = _refine_2d(c.image_bgr, cam, np.array([e.theta_s, e.theta_e]), np.array([+1, -1]), p,
                             0.5 * c.arc_len * c.step_px, c.background_bgr)
    return _result(c, e, cam, refined)


def _edge_reach(p: _Params, step_px: float) -> int:
    """How far (samples) from its arc end an edge step of :func:`_edges_group` can read: its first
    estimate is within 1 of the end, each of the two later ones within 2·cw of the one before (the
    crossing lies in the ±cw window, the window's share within w of it), and each reads up to
    max(level, cw) samples beyond; 2 more to spare."""
    cw = int(np.ceil(p.window_px / step_px))
    return 1 + 4 * cw + max(int(p.level_px[1] / step_px), cw) + 2


_WINDOW_BOXES: dict[tuple, dict[int, tuple[int, int, int, int]]] = {}


def _window_boxes(maps_key: tuple, W: int) -> dict[int, tuple[int, int, int, int]]:
    """The read boxes (:func:`_read_box`) of the windows of W consecutive samples (mod n) of the curve
    whose maps _sample_maps cached by ``maps_key``, by the window's first sample: filled as the ends
    ask for them (a function of the camera, the image size and the window alone; 16 curves kept)."""
    key = (maps_key, W)
    if key not in _WINDOW_BOXES:
        _WINDOW_BOXES[key] = {}
        if len(_WINDOW_BOXES) > 16:
            _WINDOW_BOXES.pop(next(iter(_WINDOW_BOXES)))
    return _WINDOW_BOXES[key]


def _end_samples(cs: list[_Curve], ends: np.ndarray, p: _Params) -> tuple[np.ndarray, np.ndarray]:
    """Per end of the curves ``cs`` (two each, in order; ``ends`` their samples), the curve's samples
    its edge steps can read (:func:`_edge_reach`): (E, W, 4) float64, BGR then the score, and the
    sample each row starts at (E,).  The colours are read at those samples only (:func:`_remap_colors`):
    the same values as reading the whole curve, from a few hundred pixels instead of its whole box."""
    n = len(cs[0].th)
    reach = _edge_reach(p, cs[0].step_px)
    W = min(2 * reach + 1, n)
    base = np.asarray(ends, np.int64) - reach
    idx = (base[:, None] + np.arange(W)) % n  # (E, W)
    data = np.empty((len(base), W, 4))
    for e, i in enumerate(idx):
        c = cs[e // 2]
        boxes = _window_boxes(c.maps_key, W)
        data[e, :, :3] = _remap_colors(c.image_bgr, c.maps, i, boxes)  # (float32 to float64: exact)
        data[e, :, 3] = c.s[i]
    return data, base


def scan_views(inputs: list[tuple], cam: CameraModel, cfg) -> list[ScanResult | StageError]:
    """:func:`scan_view` of many views of one camera at once, each input (mask, score, view,
    image_bgr, no_object, background_bgr); a view the scan refuses gives its StageError in its place.

    The same numbers as view by view: the ends of all the views are placed along the curve, then
    in the pixel rows, in the same numpy calls (the per-call cost, not the arithmetic, is what a
    view's scan spends).
    """
    p = _Params.of(cfg)
    V = len(inputs)
    out: list = [None] * V
    curves: dict[int, _Curve] = {}
    # every view's background samples written into one array
    bg_slab = np.empty((V, p.samples, 3)) if any(inp[3] is not None and inp[5] is not None for inp in inputs) else None
    for k, (mask, score, view, image_bgr, no_object, background_bgr) in enumerate(inputs):
        try:
            curves[k] = _read_curve(mask, score, cam, p, view, image_bgr, no_object, background_bgr,
                                    None if bg_slab is None else bg_slab[k], colors=False)
        except StageError as err:
            out[k] = err
    placed: dict[int, tuple] = {}
    if p.method != "binary":
        groups: dict[tuple, list[int]] = {}
        for k, c in curves.items():  # views whose samples stack (the same channels)
            groups.setdefault((c.image_bgr is None, c.bg_colors is None, c.s.dtype.str), []).append(k)
        for (no_colors, no_bg, _), ks in groups.items():
            cs = [curves[k] for k in ks]
            ends = np.array([e for c in cs for e in c.ends])
            base = None
            if no_colors:
                data, view = np.stack([c.s[:, None].astype(float) for c in cs]), np.arange(len(ks))
            else:  # the samples each end's steps can read, per end (the view's colours are read there only)
                data, base = _end_samples(cs, ends, p)
                view = np.array(ks)
            bg = None if no_bg else bg_slab
            pos, con, ok = _edges_views(data, not no_colors, cs[0].s.dtype.type, bg, np.repeat(view, 2), ends,
                                        np.tile([+1, -1], len(cs)), p, cs[0].step_px,
                                        np.repeat([c.arc_len for c in cs], 2), base, len(cs[0].th))
            for q, k in enumerate(ks):
                placed[k] = (pos[2 * q:2 * q + 2], con[2 * q:2 * q + 2], ok[2 * q:2 * q + 2])
    ends = {k: _curve_ends(c, p, placed.get(k)) for k, c in curves.items()}
    rows = [k for k, c in curves.items() if _rows_wanted(c, ends[k])]
    refined = _refine_2d_views([(curves[k].image_bgr, np.array([ends[k].theta_s, ends[k].theta_e]), np.array([1, -1]),
                                 0.5 * curves[k].arc_len * curves[k].step_px, curves[k].background_bgr)
                                for k in rows], cam, p)
    got = dict(zip(rows, refined))
    for k, c in curves.items():
        out[k] = _result(c, ends[k], cam, got.get(k))
    return out
