"""Render what the omnidirectional camera sees: a red prism on a checkered table in a room.

Each pixel's ray comes from the camera model (``CameraModel.lift``), so the
renderer and the perception agree on the model exactly (unless a calibration
error is injected on purpose).  A real sensor integrates light over each pixel's
area; one ray per pixel would give hard steps with no sub-pixel information
(docs/accuracy.md), so pixels where it matters are integrated with 16 staggered rays
(no two share a row or column offset): every pixel on an object edge, and in the band
the scan reads, every pixel in the object's angular wedge and every pixel whose 3×3
neighbourhood crosses an edge of the room's colours (a stripe, the table's checker, the
ceiling line).  Elsewhere in the band the pixel's centre ray is its mean to 0.003
levels (the painted wall is smooth), so ``band_rays="edges"`` (the default since
issue 17) gives what ``"all"`` (16 rays in every band pixel, the renderer before it)
gives at a fraction of its cost.

``box`` renders a part of the image (the band path of issue 17: the pixels the view stages
read): each of its pixels gets exactly the bits a whole-image render gives it.  So nothing
here may depend on which other rays are shaded with it: rays are rotated and dotted
elementwise (a BLAS product's rounding depends on the matrix's size), and every decision a
pixel's value depends on (its 3×3 neighbourhood) is read from a rim one pixel wider that is
shaded but not returned.  Per-camera rays are cached (lifting is the slow part), and so,
for boxes, is the room seen from each pose (:func:`_room`).
"""

from __future__ import annotations

from collections import OrderedDict
import dataclasses
import threading
from dataclasses import dataclass

import cv2
import numpy as np

from softgrasp.camera.model import CameraModel, camera_to_world
from softgrasp.objects import SceneObject
from softgrasp.rows import put_rows as _put_rows, rows as _rows, rows_where as _rows_where

__all__ = ["Scene", "render_view", "SUBSAMPLE_OFFSETS"]

_N_SUB = 16
# n-rooks pattern: x offsets i/16, y offsets (5 i mod 16)/16, centred in the pixel.
SUBSAMPLE_OFFSETS = np.stack(
    [(np.arange(_N_SUB) + 0.5) / _N_SUB - 0.5, ((5 * np.arange(_N_SUB)) % _N_SUB + 0.5) / _N_SUB - 0.5],
    axis=1,
)
_LIGHTS = np.array([[0.5, 0.3, 0.8], [-0.6, -0.4, 0.7]])
_LIGHTS /= np.linalg.norm(_LIGHTS, axis=1, keepdims=True)
_LIGHT_GAIN = np.array([0.45, 0.25])
_OBJ, _BG = 1, 0
#: a band pixel whose centre ray is within this of the object's bearings (deg) gets 16 rays: a pixel
#: of the paper camera's scan curve spans ~0.8°, so its sub-rays stay within ±0.6° of its centre's
_WEDGE_PIXEL_DEG = 2.0


@dataclass(frozen=True)
class Scene:
    """What is in the room besides the camera (world frame, mm)."""

    obj: SceneObject
    table_radius_mm: float = 700.0
    checker_mm: float = 40.0
    wall_radius_mm: float = 1200.0
    band_px: int = 4  # half-width of the supersampled band around the scan curve
    wall_stripes: bool = False


class _CameraCache:
    """Per-camera precomputation shared by every view and run of a process."""

    def __init__(self, cam: CameraModel, band_px: int):
        # float32 is ample for rendering (1e-7 rad is 2e-5 mm at 200 mm) and halves the work
        self.rays = cam.pixel_rays().reshape(-1, 3).astype(np.float32)
        elev = np.rad2deg(np.arcsin(np.clip(-self.rays[:, 2], -1, 1)))
        self.valid = (elev <= cam.max_elevation_deg) & (-elev <= cam.min_depression_deg)
        curve = cam.scan_curve(np.linspace(0, 2 * np.pi, 2048, endpoint=False))
        band = np.zeros((cam.height, cam.width), np.uint8)
        pts = np.round(curve * 16).astype(np.int32).reshape(-1, 1, 2)
        cv2.polylines(band, [pts], True, 1, thickness=2 * band_px + 1, shift=4)
        self.band_idx = np.flatnonzero(band.ravel() & self.valid)
        self.band_sub = _sub_rays(cam, self.band_idx).astype(np.float32)
        self.in_band = np.zeros(cam.height * cam.width, bool)
        self.in_band[self.band_idx] = True
        self.band_row = np.full(cam.height * cam.width, -1, np.int64)  # pixel -> its row in band_idx
        self.band_row[self.band_idx] = np.arange(len(self.band_idx))
        self.boxes: "OrderedDict[tuple, tuple]" = OrderedDict()

    def box(self, x0: int, y0: int, x1: int, y1: int, W: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """For the pixel box [x0, x1) × [y0, y1): (the positions of its valid pixels in the box,
        row-major; those pixels' flat indices in the image; their camera rays); cached."""
        key = (x0, y0, x1, y1)
        with _CACHE_LOCK:
            hit = self.boxes.get(key)
            if hit is not None:
                self.boxes.move_to_end(key)
                return hit
        ys, xs = np.mgrid[y0:y1, x0:x1]
        full = (ys * W + xs).ravel()
        vloc = np.flatnonzero(self.valid[full])
        hit = (vloc, full[vloc], np.ascontiguousarray(self.rays[full[vloc]]))
        with _CACHE_LOCK:
            self.boxes[key] = hit
            while len(self.boxes) > 8:
                self.boxes.popitem(last=False)
        return hit


_CACHE: "OrderedDict[tuple, _CameraCache]" = OrderedDict()
#: the caches' dictionaries are shared by the threads that render views ahead (capture.render_threads)
_CACHE_LOCK = threading.Lock()


def _camera_cache(cam: CameraModel, band_px: int) -> _CameraCache:
    key = (cam.key(), band_px)
    with _CACHE_LOCK:
        hit = _CACHE.get(key)
        if hit is not None:
            _CACHE.move_to_end(key)
            return hit
    made = _CameraCache(cam, band_px)  # (two threads may both make it: the same arrays, one kept)
    with _CACHE_LOCK:
        _CACHE[key] = made
        while len(_CACHE) > 4:
            _CACHE.popitem(last=False)
    return made


def _sub_rays(cam: CameraModel, idx: np.ndarray) -> np.ndarray:
    """(len(idx), 16, 3) camera rays through the sub-sample points of pixels idx."""
    jj, ii = idx % cam.width, idx // cam.width
    pts = np.stack([jj, ii], axis=1)[:, None, :] + SUBSAMPLE_OFFSETS[None, :, :]
    return cam.lift(pts)


def _dot(x: np.ndarray, A: np.ndarray) -> np.ndarray:
    """x (M, k) · A (E, k)ᵀ -> (M, E), column by column: each entry the same sum of products whatever
    M is (a BLAS product's rounding depends on the matrix's size, and a pixel's bits must not)."""
    cols = [np.ascontiguousarray(x[:, k]) for k in range(x.shape[1])]
    out = np.empty((len(x), len(A)), np.result_type(x, A))
    for e in range(len(A)):  # one output column at a time: contiguous 1-D products, fast
        acc = cols[0] * A[e, 0]
        for k in range(1, len(cols)):
            acc = acc + cols[k] * A[e, k]
        out[:, e] = acc
    return out


def _rotate(d: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Camera-frame rays (M, 3) to the world: R (3, 3) applied elementwise (see :func:`_dot`)."""
    return _dot(d, R)


def _enter_leave(enter: np.ndarray, leave: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per ray (row of the (M, E) face distances): the entering distance (the largest of ``enter``), its
    face (the first of equal maxima, as argmax) and the leaving distance (the smallest of ``leave``),
    a column at a time: numpy's reductions along rows of E ≈ 4 cost more than the arithmetic."""
    te, k, lv = enter[:, 0], np.zeros(len(enter), np.intp), leave[:, 0]
    for e in range(1, enter.shape[1]):
        later = enter[:, e] > te
        te, k = np.where(later, enter[:, e], te), np.where(later, e, k)
        lv = np.minimum(lv, leave[:, e])
    return te, k, lv


def _hit_object(o: np.ndarray, d: np.ndarray, obj: SceneObject) -> tuple[np.ndarray, np.ndarray]:
    """Ray-prism intersection: distance t (inf on a miss) and the surface normal (M, 3)."""
    M = len(d)
    best_t = np.full(M, np.inf)
    best_n = np.zeros((M, 3))
    with np.errstate(divide="ignore", invalid="ignore"):
        # z slab [0, h]: entering through the top cap when looking down.
        tz0, tz1 = (0.0 - o[2]) / d[:, 2], (obj.height_mm - o[2]) / d[:, 2]
        zin, zout = np.minimum(tz0, tz1), np.maximum(tz0, tz1)
        flat = np.abs(d[:, 2]) < 1e-12
        inside_z = 0.0 <= o[2] <= obj.height_mm
        zin = np.where(flat, -np.inf if inside_z else np.inf, zin)
        zout = np.where(flat, np.inf if inside_z else -np.inf, zout)
        zn = np.zeros((M, 3))
        zn[:, 2] = np.where(d[:, 2] < 0, 1.0, -1.0)
        for piece in obj.pieces:
            t_in, t_out, n_in = zin.copy(), zout.copy(), zn.copy()
            if len(piece.A):
                q = _dot(d[:, :2], piece.A)  # (M, E)
                w = piece.b - piece.A @ o[:2]  # (E,)
                t = w / q
                enter = np.where(q < 0, t, -np.inf)
                leave = np.where(q > 0, t, np.inf)
                blocked = (q == 0) & (w < 0)
                leave = np.where(blocked, -np.inf, leave)
                te, k, lv = _enter_leave(enter, leave)
                use = te > t_in
                n_in[:, :2] = np.where(use[:, None], _rows(piece.A, k), n_in[:, :2])
                n_in[:, 2] = np.where(use, 0.0, n_in[:, 2])
                t_in = np.maximum(t_in, te)
                t_out = np.minimum(t_out, lv)
            if piece.ellipse_Q is not None:
                Q, c = piece.ellipse_Q, piece.ellipse_c
                dx, oc = d[:, :2], o[:2] - c
                A = dx[:, 0] * (Q[0, 0] * dx[:, 0] + Q[0, 1] * dx[:, 1]) + dx[:, 1] * (Q[1, 0] * dx[:, 0] + Q[1, 1] * dx[:, 1])
                qo = Q @ oc
                B = 2.0 * (dx[:, 0] * qo[0] + dx[:, 1] * qo[1])
                C = oc @ Q @ oc - 1.0
                disc = B * B - 4 * A * C
                ok = (disc >= 0) & (A > 1e-15)
                sq = np.sqrt(np.where(ok, disc, 0.0))
                e0 = np.where(ok, (-B - sq) / (2 * A), np.inf)
                e1 = np.where(ok, (-B + sq) / (2 * A), -np.inf)
                vertical = A <= 1e-15
                e0 = np.where(vertical, -np.inf if C <= 0 else np.inf, e0)
                e1 = np.where(vertical, np.inf if C <= 0 else -np.inf, e1)
                use = e0 > t_in
                p = o[:2] + e0[use, None] * _rows_where(dx, use)
                g = _dot(p - c, Q.T)
                n_in[use, :2] = g / np.linalg.norm(g, axis=1, keepdims=True)
                n_in[use, 2] = 0.0
                t_in = np.maximum(t_in, e0)
                t_out = np.minimum(t_out, e1)
            hit = (t_in <= t_out) & (t_out > 0) & (t_in > 0)
            if len(obj.pieces) == 1:  # one convex piece (most objects): its hits are the answer
                return np.where(hit, t_in, np.inf), np.where(hit[:, None], n_in, 0.0)
            closer = hit & (t_in < best_t)
            best_t[closer] = t_in[closer]
            best_n[closer] = n_in[closer]
    return best_t, best_n


def _hit_solids(o: np.ndarray, d: np.ndarray, obj: SceneObject) -> tuple[np.ndarray, np.ndarray]:
    """Ray intersection with an object made of convex polyhedra (a frustum, a bottle:
    softgrasp/solids.py): distance t (inf on a miss) and the entering face's normal (M, 3).

    A solid is tested only on the rays whose height, where they pass within the object's radius
    of its axis, overlaps the solid's [z0, z1]: a bottle's many truncated cones cost about one each.
    """
    M = len(d)
    best_t = np.full(M, np.inf)
    best_n = np.zeros((M, 3))
    sol = obj.solid
    axis = sol.axis_mm
    with np.errstate(divide="ignore", invalid="ignore"):
        # the stretch of each ray within the cylinder of radius radius_max about the axis
        oc = o[:2] - axis
        a = d[:, 0] ** 2 + d[:, 1] ** 2
        bq = 2 * (d[:, :2] @ oc)
        cq = oc @ oc - (sol.radius_max_mm + 1e-6) ** 2
        disc = bq * bq - 4 * a * cq
        near = (disc >= 0) & (a > 0)
        sq = np.sqrt(np.where(near, disc, 0.0))
        ta, tb = (-bq - sq) / (2 * a), (-bq + sq) / (2 * a)
        za, zb = o[2] + ta * d[:, 2], o[2] + tb * d[:, 2]
        zlo, zhi = np.minimum(za, zb), np.maximum(za, zb)
    for piece in sol.solids:
        rows = np.flatnonzero(near & (zhi >= piece.z0) & (zlo <= piece.z1) & (tb > 0))
        if not len(rows):
            continue
        dr = _rows(d, rows)
        q = _dot(dr, piece.A)  # (m, E)
        w = piece.b - piece.A @ o  # (E,)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = w / q
        enter = np.where(q < 0, t, -np.inf)
        leave = np.where(q > 0, t, np.inf)
        leave = np.where((q == 0) & (w < 0), -np.inf, leave)  # parallel to a face, outside it
        t_in, k, t_out = _enter_leave(enter, leave)
        hit = (t_in <= t_out) & (t_in > 0)
        closer = hit & (t_in < best_t[rows])
        best_t[rows[closer]] = t_in[closer]
        best_n[rows[closer]] = _rows(piece.A, k[closer])
    return best_t, best_n


#: surface ids (:func:`_shade`): a pixel whose 3×3 neighbourhood holds two of them crosses a colour edge
SURF_NONE, SURF_CEILING, SURF_FLOOR, SURF_TABLE, SURF_WALL, SURF_STRIPE, SURF_OBJECT = 0, 1, 2, 3, 5, 8, 255
_STRIPE_DEG = 15.0
_COS_HALF, _SIN_HALF, _COS_ONE, _SIN_ONE = np.cos(0.5), np.sin(0.5), np.cos(1.0), np.sin(1.0)


def _shade(o: np.ndarray, d: np.ndarray, scene: Scene) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Colour (M, 3) float BGR 0..255, label (M,) and surface id (M,) uint8 of world rays d from point o.

    Each ray's colour is a function of that ray alone (elementwise arithmetic only): shading a
    subset of the rays gives each the bits it gets among all.  Each surface is shaded only on the
    rays that end on it (the object first, then the table and floor, the walls and ceiling on
    the rest), so a ray costs what its own surface costs.
    """
    M = len(d)
    col = np.empty((M, 3), np.float32)
    surf = np.empty(M, np.uint8)
    hit_idx, hit_col = _shade_object(o, d, scene.obj)
    _put_rows(col, hit_idx, hit_col)
    surf[hit_idx] = SURF_OBJECT
    hit = np.zeros(M, bool)
    hit[hit_idx] = True
    rest = np.flatnonzero(~hit)
    rest_col, surf[rest] = _shade_room(o, _rows(d, rest), scene)
    _put_rows(col, rest, rest_col)
    return col, np.where(hit, _OBJ, _BG).astype(np.uint8), surf


def _shade_object(o: np.ndarray, d: np.ndarray, obj: SceneObject) -> tuple[np.ndarray, np.ndarray]:
    """(the rays of d that hit the object, their colours (K, 3) float32): Lambertian under two lights
    plus ambient; only rays in its wedge (and, for a prism, its height) are intersected."""
    cand = np.flatnonzero(_in_object_wedge(o, d, obj))
    if obj.solid is None and len(cand):
        cand = cand[_may_reach_prism(o, _rows(d, cand), obj)]
    hit_fn = _hit_object if obj.solid is None else _hit_solids
    t_obj, n_obj = hit_fn(o, _rows(d, cand).astype(np.float64), obj)
    got = np.isfinite(t_obj)
    lam = np.clip(_dot(_rows_where(n_obj, got), _LIGHTS), 0, None)
    shade = 0.35 + (lam[:, 0] * _LIGHT_GAIN[0] + lam[:, 1] * _LIGHT_GAIN[1])
    return cand[got], np.asarray(obj.color_bgr, np.float32)[None, :] * shade[:, None].astype(np.float32)


def _shade_room(o: np.ndarray, d: np.ndarray, scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    """Colour (M, 3) float32 and surface id (M,) of rays d that miss the object: the table's checker,
    the floor beyond it, the walls (a cylinder around the room) and the ceiling."""
    M = len(d)
    col = np.empty((M, 3), np.float32)
    surf = np.empty(M, np.uint8)
    # where a ray leaves the walls' cylinder: needed to tell the floor from the wall
    with np.errstate(divide="ignore", invalid="ignore"):
        a = d[:, 0] ** 2 + d[:, 1] ** 2
        bq = 2 * (o[0] * d[:, 0] + o[1] * d[:, 1])
        cq = o[0] ** 2 + o[1] ** 2 - scene.wall_radius_mm**2
        tw = (-bq + np.sqrt(np.maximum(bq * bq - 4 * a * cq, 0))) / (2 * a)
    # table top (z = 0) with a grey checker, and the floor beyond it, on the rays going down
    down = np.flatnonzero(d[:, 2] < 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        tt = -o[2] / np.take(d[:, 2], down)
    fin = np.isfinite(tt)
    tt0 = np.where(fin, tt, 0)
    ptx, pty = o[0] + tt0 * np.take(d[:, 0], down), o[1] + tt0 * np.take(d[:, 1], down)
    on_table = fin & (ptx * ptx + pty * pty < scene.table_radius_mm**2)
    tab = down[on_table]
    chk = (np.floor(ptx[on_table] / scene.checker_mm) + np.floor(pty[on_table] / scene.checker_mm)).astype(int) % 2
    _put_rows(col, tab, _rows(np.array([[135, 140, 140], [95, 100, 100]], np.float32), chk))
    surf[tab] = SURF_TABLE + chk
    twd = tw[down]
    flo = down[fin & ~on_table & (tt < np.where(np.isfinite(twd), twd, np.inf))]
    _put_rows(col, flo, (60, 70, 75))
    surf[flo] = SURF_FLOOR
    on_wall = np.ones(M, bool)
    on_wall[tab] = on_wall[flo] = False
    w = np.flatnonzero(on_wall)
    wall_col, surf[w] = _shade_walls(o, _rows(d, w), tw[w], scene)
    _put_rows(col, w, wall_col)
    return col, surf


def _shade_walls(o: np.ndarray, d: np.ndarray, tw: np.ndarray, scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    """Colour (M, 3) float32 and surface id (M,) of rays d leaving the room's cylinder at distance tw
    (inf: never, so the ceiling)."""
    tw0 = np.where(np.isfinite(tw), tw, 0)
    pwx, pwy, pwz = o[0] + tw0 * d[:, 0], o[1] + tw0 * d[:, 1], o[2] + tw0 * d[:, 2]
    wc = np.empty((len(d), 3), np.float32)
    if scene.wall_stripes:  # hard colour edges: a background edge next to a silhouette biases it
        wall_cols = np.array([[150, 160, 120], [120, 150, 110], [170, 170, 160]], np.float32)
        k = np.floor(np.rad2deg(np.arctan2(pwy, pwx)) / _STRIPE_DEG).astype(int)
        wc[:] = _rows(wall_cols, k % 3)
        ws = (SURF_STRIPE + k % int(round(360 / _STRIPE_DEG))).astype(np.uint8)
    else:  # a painted wall: colour varies smoothly with azimuth az and height
        # sin(3 az), cos(2 az + 0.5), sin(az + 1) from cos az and sin az by the angle-sum identities:
        # the same colours to ~1e-13 levels at a tenth of the cost of arctan2 and three sines
        with np.errstate(divide="ignore", invalid="ignore"):
            r = np.sqrt(pwx * pwx + pwy * pwy)
            ca, sa = pwx / r, pwy / r
        wz = np.clip(pwz / 1500.0, -1, 1)
        wc[:, 0] = 140 + 25 * (sa * (3 - 4 * sa * sa)) + 10 * wz
        wc[:, 1] = 155 + 15 * ((ca * ca - sa * sa) * _COS_HALF - 2 * sa * ca * _SIN_HALF)
        wc[:, 2] = 130 + 20 * (sa * _COS_ONE + ca * _SIN_ONE) - 10 * wz
        ws = np.full(len(d), SURF_WALL, np.uint8)
    ceiling = ~np.isfinite(tw) | (pwz > 1500)
    _put_rows(wc, np.flatnonzero(ceiling), (225, 225, 225))
    ws[ceiling] = SURF_CEILING
    return wc, ws


def _in_object_wedge(o: np.ndarray, d: np.ndarray, obj: SceneObject, margin_deg: float = 1.0) -> np.ndarray:
    """Rays whose horizontal direction lies in the object's angular extent seen from o (+ margin).

    A cheap cull before the exact intersection: the object subtends ~20° of the 360°.
    """
    rel = obj.polygon - o[:2]
    ref = np.arctan2(*(obj.centroid - o[:2])[::-1])
    ang = (np.arctan2(rel[:, 1], rel[:, 0]) - ref + np.pi) % (2 * np.pi) - np.pi
    lo, hi = ang.min() - np.deg2rad(margin_deg), ang.max() + np.deg2rad(margin_deg)
    if hi - lo >= np.deg2rad(170.0) or np.hypot(*rel.T).min() < 1e-6:
        return np.ones(len(d), bool)  # too wide to cull with one wedge
    ulo = np.array([np.cos(ref + lo), np.sin(ref + lo)])
    uhi = np.array([np.cos(ref + hi), np.sin(ref + hi)])
    c1 = ulo[0] * d[:, 1] - ulo[1] * d[:, 0]
    c2 = d[:, 0] * uhi[1] - d[:, 1] * uhi[0]
    return (c1 >= 0) & (c2 >= 0)


def _may_reach_prism(o: np.ndarray, d: np.ndarray, obj: SceneObject) -> np.ndarray:
    """Rays (M, 3) that pass between the table and the prism's top somewhere within the horizontal
    distances [nearest, farthest] of its footprint from o (± 1 mm): the others cannot hit it.  A cull
    like the wedge's, on height (most rays of a view look above or below a prism 200 mm away)."""
    P = np.asarray(obj.polygon, float)
    rel = P - o[:2]
    far = float(np.sqrt((rel * rel).sum(axis=1)).max()) + 1.0
    seg = np.roll(P, -1, axis=0) - P
    tq = np.clip(((o[:2] - P) * seg).sum(axis=1) / np.maximum((seg * seg).sum(axis=1), 1e-300), 0.0, 1.0)
    near_pts = P + tq[:, None] * seg
    near = max(float(np.sqrt(((near_pts - o[:2]) ** 2).sum(axis=1)).min()) - 1.0, 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        slope = d[:, 2] / np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1])
        z1, z2 = o[2] + near * slope, o[2] + far * slope
    return ~((np.minimum(z1, z2) > obj.height_mm + 1.0) | (np.maximum(z1, z2) < -1.0))


def render_view(cam: CameraModel, scene: Scene, pose_xyz_yaw: tuple[float, float, float, float],
                supersample: bool = True, band_rays: str = "edges",
                box: tuple[int, int, int, int] | None = None, room_cache: bool | str = True) -> np.ndarray:
    """Render one view: (H, W, 3) float32 BGR in 0..255, noise-free.

    ``pose_xyz_yaw`` is the camera centre (mm, world) and the hand yaw (deg).  ``band_rays``:
    which pixels of the scan band get 16 rays — ``"edges"`` (those within ``_WEDGE_PIXEL_DEG`` of
    the object's bearings and those next to a colour edge of the room) or ``"all"``.  ``box``
    (x0, y0, x1, y1; pixels, x1 and y1 exclusive): render only that part of the image and return
    it, (y1 - y0, x1 - x0, 3), every pixel bit-identical to the whole image's.  ``room_cache``: how a box is
    rendered — True: as the room seen from this pose (made once and cached) plus the object's zone, which
    pays when the pose comes back (a sweep's runs without pose noise: ~6.5 ms against ~12 a crop);
    ``"again"``: so only from the pose's second request on, the first rendered at once (with the arm's
    pose noise most poses come once, and the room and the zone cost ~15 ms); False: at once.  The same
    pixels every way.
    """
    if band_rays not in ("edges", "all"):
        raise ValueError(f"band_rays must be 'edges' or 'all', got {band_rays!r}")
    if room_cache not in (True, False, "again"):
        raise ValueError(f"room_cache must be True, False or 'again', got {room_cache!r}")
    cache = _camera_cache(cam, scene.band_px)
    H, W = cam.height, cam.width
    x0, y0, x1, y1 = (0, 0, W, H) if box is None else (int(v) for v in box)
    if not (0 <= x0 < x1 <= W and 0 <= y0 < y1 <= H):
        raise ValueError(f"box {box} is not inside the {W}x{H} image")
    # the box and a rim of one pixel: a pixel's 3×3 decisions read its neighbours
    gx0, gy0, gx1, gy1 = max(x0 - 1, 0), max(y0 - 1, 0), min(x1 + 1, W), min(y1 + 1, H)
    gw, gh = gx1 - gx0, gy1 - gy0
    vloc, vfull, rays = cache.box(gx0, gy0, gx1, gy1, W)
    x, y, z, yaw = pose_xyz_yaw
    o = np.array([x, y, z], float)
    R = camera_to_world(np.deg2rad(yaw), cam.tilt).astype(np.float32)
    dv = _rotate(rays, R)
    inner = np.ones((gh, gw), bool)  # the box itself, not its rim
    inner[:y0 - gy0] = inner[gh - (gy1 - y1):] = False
    inner[:, :x0 - gx0] = inner[:, gw - (gx1 - x1):] = False
    inner = inner.ravel()[vloc]
    geo = _Geometry(cam, cache, o, R, gh, gw, vloc, vfull, dv, inner, band_rays)
    if box is not None and supersample and room_cache and (room_cache is True or _room_pays(
            _room_key(geo, scene, pose_xyz_yaw, box))):
        near = _in_object_wedge(o, dv, scene.obj, margin_deg=_WEDGE_PIXEL_DEG)
        if not near.all():  # the room from the per-pose cache, the object's zone shaded anew
            img = _render_zone(geo, scene, pose_xyz_yaw, box, near)
            return img.reshape(gh, gw, 3)[y0 - gy0:y1 - gy0, x0 - gx0:x1 - gx0]
    img = _render_all(geo, scene, supersample)
    return img.reshape(gh, gw, 3)[y0 - gy0:y1 - gy0, x0 - gx0:x1 - gx0]


@dataclass
class _Geometry:
    """One view's rays over the box and its rim (``vloc``: the valid pixels' places in the grown box,
    ``vfull``: their flat indices in the image, ``dv``: their world rays, ``inner``: not rim)."""

    cam: CameraModel
    cache: _CameraCache
    o: np.ndarray
    R: np.ndarray
    gh: int
    gw: int
    vloc: np.ndarray
    vfull: np.ndarray
    dv: np.ndarray
    inner: np.ndarray
    band_rays: str

    def on_box(self, values: np.ndarray, at: np.ndarray | None = None) -> np.ndarray:
        """uint8 ``values`` of the valid pixels (at positions ``at`` in vloc; None: all) laid on the grown
        box, (gh·gw,), 0 elsewhere."""
        img = np.zeros(self.gh * self.gw, np.uint8)
        img[self.vloc if at is None else self.vloc[at]] = values
        return img

    def differs(self, img: np.ndarray) -> np.ndarray:
        """Per valid pixel: does its 3×3 neighbourhood of ``img`` (uint8 over the grown box) hold two
        different values?"""
        k3 = np.ones((3, 3), np.uint8)
        im = img.reshape(self.gh, self.gw)
        return (cv2.dilate(im, k3) != cv2.erode(im, k3)).ravel()[self.vloc]

    def integrate(self, img: np.ndarray, scene: Scene, band_at: np.ndarray, edge_at: np.ndarray) -> None:
        """16 rays a pixel for the band pixels ``band_at`` (their cached sub-rays) and the other pixels
        ``edge_at`` (lifted now), positions in vloc; written into ``img`` (grown box, (gh·gw, 3))."""
        if len(band_at):
            sub = _rows(self.cache.band_sub, self.cache.band_row[self.vfull[band_at]])
            c, _, _ = _shade(self.o, _rotate(sub.reshape(-1, 3), self.R), scene)
            _put_rows(img, self.vloc[band_at], c.reshape(len(band_at), _N_SUB, 3).mean(axis=1))
        if len(edge_at):
            sub = _sub_rays(self.cam, self.vfull[edge_at])  # float64, as they always were
            c, _, _ = _shade(self.o, _rotate(sub.reshape(-1, 3), self.R), scene)
            _put_rows(img, self.vloc[edge_at], c.reshape(len(edge_at), _N_SUB, 3).mean(axis=1))


def _supersample(g: _Geometry, img: np.ndarray, scene: Scene, label: np.ndarray, surf: np.ndarray,
                 within: np.ndarray | None = None, near: np.ndarray | None = None) -> None:
    """Integrate with 16 rays the pixels that need it, into ``img`` (grown box, (gh·gw, 3)).

    ``label`` and ``surf`` (uint8 over the grown box): each pixel's object label and surface id, 0
    where nothing is.  Outside the band: the pixels on an object edge (the labels differ in their
    3×3 neighbourhood); in the band: every pixel (band_rays=all), or those whose neighbourhood
    crosses a surface edge or whose centre ray is within _WEDGE_PIXEL_DEG of the object's bearings
    (``near``, per valid pixel; computed here when not given).  ``within`` (per valid pixel): only
    those pixels are considered (the object's zone); None: all.
    """
    in_band = g.cache.in_band[g.vfull]
    mask = g.inner if within is None else g.inner & within
    band = in_band & mask
    if g.band_rays == "all":
        band_at = np.flatnonzero(band)
    else:
        if near is None:
            near = np.zeros(len(g.vloc), bool)
            cand = np.flatnonzero(band)
            near[cand] = _in_object_wedge(g.o, g.dv[cand], scene.obj, margin_deg=_WEDGE_PIXEL_DEG)
        band_at = np.flatnonzero(band & (g.differs(surf) | near))
    edge_at = np.flatnonzero(g.differs(label) & mask & ~in_band)
    g.integrate(img, scene, band_at, edge_at)


def _render_all(g: _Geometry, scene: Scene, supersample: bool) -> np.ndarray:
    """Every valid pixel of the grown box: (gh·gw, 3)."""
    img = np.zeros((g.gh * g.gw, 3), np.float32)
    col, label, surf = _shade(g.o, g.dv, scene)
    _put_rows(img, g.vloc, col)
    if supersample:
        _supersample(g, img, scene, g.on_box(label), g.on_box(surf))
    return img


#: rendered rooms (the scene without its object) per camera, pose and box: a sweep's runs take the
#: same poses (no pose noise), and only the object's zone of each view is shaded anew
_ROOMS: "OrderedDict[tuple, tuple[np.ndarray, np.ndarray]]" = OrderedDict()
ROOM_CACHE_BYTES = 256 * 2**20  # ~350 rooms of the crop: 5 seeds × 36 poses at noise=paper and those without fit


#: the room keys asked for once and not cached (:func:`_room_pays`), most recent last
_SEEN: "OrderedDict[tuple, None]" = OrderedDict()
_SEEN_MAX = 4096


def _room_key(g: _Geometry, scene: Scene, pose: tuple, box: tuple) -> tuple:
    return (g.cam.key(), scene.band_px, scene.table_radius_mm, scene.checker_mm, scene.wall_radius_mm,
            scene.wall_stripes, tuple(float(v) for v in pose), tuple(box), g.band_rays)


def _room_pays(key: tuple) -> bool:
    """``room_cache="again"``: is the room of ``key`` cached, or asked for before (then it is made and cached
    now)?  The first time a pose is asked for, no: it is noted, and the view rendered at once."""
    with _CACHE_LOCK:
        if key in _ROOMS:
            return True
        if key in _SEEN:
            del _SEEN[key]
            return True
        _SEEN[key] = None
        while len(_SEEN) > _SEEN_MAX:
            _SEEN.popitem(last=False)
        return False


def _room(g: _Geometry, scene: Scene, pose: tuple, box: tuple) -> tuple[np.ndarray, np.ndarray]:
    """(the room's image over the grown box (gh·gw, 3), its surface ids (gh·gw,)): the view without
    the object, cached.  Its band pixels get 16 rays where the room's colours cross."""
    key = _room_key(g, scene, pose, box)
    with _CACHE_LOCK:
        hit = _ROOMS.get(key)
        if hit is not None:
            _ROOMS.move_to_end(key)
            return hit
    room = empty_scene(scene)
    img = np.zeros((g.gh * g.gw, 3), np.float32)
    col, _, surf = _shade(g.o, g.dv, room)
    _put_rows(img, g.vloc, col)
    sf = g.on_box(surf)
    no_object = np.zeros(len(g.vloc), bool)
    _supersample(g, img, room, np.zeros(g.gh * g.gw, np.uint8), sf, near=no_object)
    with _CACHE_LOCK:
        _ROOMS[key] = (img, sf)
        size = sum(a.nbytes + b.nbytes for a, b in _ROOMS.values())
        while size > ROOM_CACHE_BYTES and len(_ROOMS) > 1:
            a, b = _ROOMS.popitem(last=False)[1]
            size -= a.nbytes + b.nbytes
    return img, sf


def empty_scene(scene: Scene) -> Scene:
    """The scene with the object taken away (a prism with no pieces: every ray misses it)."""
    return dataclasses.replace(scene, obj=dataclasses.replace(scene.obj, pieces=(), solid=None))


def _render_zone(g: _Geometry, scene: Scene, pose: tuple, box: tuple, near: np.ndarray) -> np.ndarray:
    """The room (cached) with the object's zone shaded: the pixels within two of one whose centre ray
    is within _WEDGE_PIXEL_DEG of the object's bearings (``near``).  Outside the zone no pixel nor
    any of its neighbours can see the object (the renderer's own cull is 1°), so the room's value
    and decisions are the view's there; inside it, everything is as :func:`_render_all` does."""
    room_img, room_sf = _room(g, scene, pose, box)
    grown = cv2.dilate(g.on_box(near.astype(np.uint8)).reshape(g.gh, g.gw), np.ones((5, 5), np.uint8))
    zone = grown.ravel()[g.vloc] > 0  # near, grown by two pixels
    zi = np.flatnonzero(zone)
    img = room_img.copy()
    col, label, surf = _shade(g.o, _rows(g.dv, zi), scene)
    _put_rows(img, g.vloc[zi], col)
    sf = room_sf.copy()
    sf[g.vloc[zi]] = surf
    _supersample(g, img, scene, g.on_box(label, zi), sf, within=zone, near=near)  # outside the zone: labels 0
    return img
