"""Render what the omnidirectional camera sees: a red prism on a checkered table in a room.

Each pixel's ray comes from the camera model (``CameraModel.lift``), so the
renderer and the perception agree on the model exactly (unless a calibration
error is injected on purpose).  A real sensor integrates light over each pixel's
area; one ray per pixel would give hard steps with no sub-pixel information
(docs/accuracy.md), so pixels where it matters — the band the scan reads and every
pixel on an object edge — are integrated with 16 staggered rays (no two share a
row or column offset).  Per-camera rays are cached (lifting is the slow part).
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass

import cv2
import numpy as np

from softgrasp.camera.model import CameraModel, camera_to_world
from softgrasp.objects import SceneObject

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


_CACHE: "OrderedDict[tuple, _CameraCache]" = OrderedDict()


def _camera_cache(cam: CameraModel, band_px: int) -> _CameraCache:
    key = (cam.key(), band_px)
    if key not in _CACHE:
        _CACHE[key] = _CameraCache(cam, band_px)
        while len(_CACHE) > 4:
            _CACHE.popitem(last=False)
    _CACHE.move_to_end(key)
    return _CACHE[key]


def _sub_rays(cam: CameraModel, idx: np.ndarray) -> np.ndarray:
    """(len(idx), 16, 3) camera rays through the sub-sample points of pixels idx."""
    jj, ii = idx % cam.width, idx // cam.width
    pts = np.stack([jj, ii], axis=1)[:, None, :] + SUBSAMPLE_OFFSETS[None, :, :]
    return cam.lift(pts)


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
                q = d[:, :2] @ piece.A.T  # (M, E)
                w = piece.b - piece.A @ o[:2]  # (E,)
                t = w / q
                enter = np.where(q < 0, t, -np.inf)
                leave = np.where(q > 0, t, np.inf)
                blocked = (q == 0) & (w < 0)
                leave = np.where(blocked, -np.inf, leave)
                k = np.argmax(enter, axis=1)
                te = enter[np.arange(M), k]
                use = te > t_in
                n_in[use, :2] = piece.A[k[use]]
                n_in[use, 2] = 0.0
                t_in = np.maximum(t_in, te)
                t_out = np.minimum(t_out, leave.min(axis=1))
            if piece.ellipse_Q is not None:
                Q, c = piece.ellipse_Q, piece.ellipse_c
                dx, oc = d[:, :2], o[:2] - c
                A = np.einsum("mi,ij,mj->m", dx, Q, dx)
                B = 2.0 * dx @ (Q @ oc)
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
                p = o[:2] + e0[use, None] * dx[use]
                g = (p - c) @ Q
                n_in[use, :2] = g / np.linalg.norm(g, axis=1, keepdims=True)
                n_in[use, 2] = 0.0
                t_in = np.maximum(t_in, e0)
                t_out = np.minimum(t_out, e1)
            hit = (t_in <= t_out) & (t_out > 0) & (t_in > 0)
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
        dr = d[rows]
        q = dr @ piece.A.T  # (m, E)
        w = piece.b - piece.A @ o  # (E,)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = w / q
        enter = np.where(q < 0, t, -np.inf)
        leave = np.where(q > 0, t, np.inf)
        leave = np.where((q == 0) & (w < 0), -np.inf, leave)  # parallel to a face, outside it
        k = np.argmax(enter, axis=1)
        t_in = enter[np.arange(len(rows)), k]
        t_out = leave.min(axis=1)
        hit = (t_in <= t_out) & (t_in > 0)
        closer = hit & (t_in < best_t[rows])
        best_t[rows[closer]] = t_in[closer]
        best_n[rows[closer]] = piece.A[k[closer]]
    return best_t, best_n


def _shade(o: np.ndarray, d: np.ndarray, scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    """Colour (M, 3) float BGR 0..255 and label (M,) of world rays d from point o."""
    M = len(d)
    col = np.empty((M, 3), np.float32)
    # Walls and ceiling: a cylinder around the room; stripes so nothing is uniform.
    with np.errstate(divide="ignore", invalid="ignore"):
        a = d[:, 0] ** 2 + d[:, 1] ** 2
        bq = 2 * (o[0] * d[:, 0] + o[1] * d[:, 1])
        cq = o[0] ** 2 + o[1] ** 2 - scene.wall_radius_mm**2
        tw = (-bq + np.sqrt(np.maximum(bq * bq - 4 * a * cq, 0))) / (2 * a)
    pw = o + np.where(np.isfinite(tw), tw, 0)[:, None] * d
    az = np.arctan2(pw[:, 1], pw[:, 0])
    if scene.wall_stripes:  # hard colour edges: a background edge next to a silhouette biases it
        wall_cols = np.array([[150, 160, 120], [120, 150, 110], [170, 170, 160]], np.float32)
        col[:] = wall_cols[np.floor(np.rad2deg(az) / 15.0).astype(int) % 3]
    else:  # a painted wall: colour varies smoothly with azimuth and height
        wz = np.clip(pw[:, 2] / 1500.0, -1, 1)
        col[:, 0] = 140 + 25 * np.sin(3 * az) + 10 * wz
        col[:, 1] = 155 + 15 * np.cos(2 * az + 0.5)
        col[:, 2] = 130 + 20 * np.sin(az + 1.0) - 10 * wz
    ceiling = ~np.isfinite(tw) | (pw[:, 2] > 1500)
    col[ceiling] = (225, 225, 225)
    # Table top (z = 0) with a grey checker.
    with np.errstate(divide="ignore", invalid="ignore"):
        tt = np.where(d[:, 2] < 0, -o[2] / d[:, 2], np.inf)
    pt = o[:2] + np.where(np.isfinite(tt), tt, 0)[:, None] * d[:, :2]
    on_table = np.isfinite(tt) & (np.hypot(pt[:, 0], pt[:, 1]) < scene.table_radius_mm)
    chk = (np.floor(pt[:, 0] / scene.checker_mm) + np.floor(pt[:, 1] / scene.checker_mm)).astype(int) % 2
    table_cols = np.array([[135, 140, 140], [95, 100, 100]], np.float32)
    col[on_table] = table_cols[chk[on_table]]
    floor = np.isfinite(tt) & ~on_table & (tt < np.where(np.isfinite(tw), tw, np.inf))
    col[floor] = (60, 70, 75)
    # The object, Lambertian under two lights plus ambient; only rays in its wedge can hit it.
    cand = _in_object_wedge(o, d, scene.obj)
    hit_fn = _hit_object if scene.obj.solid is None else _hit_solids
    t_obj, n_obj = hit_fn(o, d[cand].astype(np.float64), scene.obj)
    hit = np.zeros(M, bool)
    hit[cand] = np.isfinite(t_obj)
    shade = 0.35 + np.clip(n_obj[np.isfinite(t_obj)] @ _LIGHTS.T, 0, None) @ _LIGHT_GAIN
    col[hit] = np.asarray(scene.obj.color_bgr, np.float32)[None, :] * shade[:, None].astype(np.float32)
    label = np.where(hit, _OBJ, _BG).astype(np.uint8)
    return col, label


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


def render_view(cam: CameraModel, scene: Scene, pose_xyz_yaw: tuple[float, float, float, float],
                supersample: bool = True) -> np.ndarray:
    """Render one view: (H, W, 3) float32 BGR in 0..255, noise-free.

    ``pose_xyz_yaw`` is the camera centre (mm, world) and the hand yaw (deg).
    """
    cache = _camera_cache(cam, scene.band_px)
    x, y, z, yaw = pose_xyz_yaw
    o = np.array([x, y, z], float)
    R = camera_to_world(np.deg2rad(yaw), cam.tilt).astype(np.float32)
    img = np.zeros((cam.height * cam.width, 3), np.float32)
    vidx = np.flatnonzero(cache.valid)
    col, label = _shade(o, cache.rays[vidx] @ R.T, scene)
    img[vidx] = col
    if supersample:
        lab = np.zeros(cam.height * cam.width, np.uint8)
        lab[vidx] = label
        lab2 = lab.reshape(cam.height, cam.width)
        edge = (cv2.dilate(lab2, np.ones((3, 3), np.uint8)) != cv2.erode(lab2, np.ones((3, 3), np.uint8)))
        edge_idx = np.flatnonzero(edge.ravel() & cache.valid)
        edge_idx = np.setdiff1d(edge_idx, cache.band_idx, assume_unique=True)
        for idx, sub in ((cache.band_idx, cache.band_sub), (edge_idx, None)):
            if len(idx) == 0:
                continue
            if sub is None:
                sub = _sub_rays(cam, idx)
            c, _ = _shade(o, sub.reshape(-1, 3) @ R.T, scene)
            img[idx] = c.reshape(len(idx), _N_SUB, 3).mean(axis=1)
    return img.reshape(cam.height, cam.width, 3)
