"""Visual hulls by carving: a 2-D occupancy grid of the grasp plane, and 3-D voxels.

Both are given the work space for free (the polygon hull's bounding box plus a
margin, and for voxels z from the table to the object's top), which favours them:
a user would have to carve a larger box.  Both keep only the cells still occupied
after each view (the usual early-out), so later views test fewer cells.

* :func:`carve_grid_2d` tests each cell centre against each view's silhouette wedge
  (the same cones the polygon intersection uses), so its only error is the cell.
* :func:`carve_voxels_3d` projects each voxel centre into each view with the camera
  model and keeps it where the view's continuous object coverage (the segment
  score, bilinear between pixels) is at least one half: the usual 3-D
  shape-from-silhouette, with sub-pixel silhouettes.
* :func:`grid_iou` is the exact area IoU of a carved grid (a union of square cells)
  against a convex polygon.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import shapely
from shapely.geometry import Polygon

from softgrasp.camera.model import CameraModel, camera_to_world
from softgrasp.stages.cones import Cone

__all__ = ["Grid", "make_grid", "carve_grid_2d", "Silhouette", "silhouette", "carve_voxels_3d",
           "grid_iou"]


@dataclass(frozen=True)
class Grid:
    """Cell centres x0 + (i + 0.5)·cell (i < nx), likewise y; mm."""

    x0: float
    y0: float
    cell: float
    nx: int
    ny: int

    def centres(self) -> tuple[np.ndarray, np.ndarray]:
        return (self.x0 + (np.arange(self.nx) + 0.5) * self.cell,
                self.y0 + (np.arange(self.ny) + 0.5) * self.cell)


def make_grid(bounds: tuple[float, float, float, float], cell: float, margin: float = 5.0) -> Grid:
    """A grid over ``bounds`` (minx, miny, maxx, maxy) grown by ``margin`` mm."""
    x0, y0, x1, y1 = bounds
    x0, y0, x1, y1 = x0 - margin, y0 - margin, x1 + margin, y1 + margin
    return Grid(x0, y0, cell, int(np.ceil((x1 - x0) / cell)), int(np.ceil((y1 - y0) / cell)))


def carve_grid_2d(cones: list[Cone], grid: Grid) -> np.ndarray:
    """(ny, nx) bool: cells whose centre lies in every view's wedge."""
    xs, ys = grid.centres()
    X, Y = np.meshgrid(xs, ys)
    px, py = X.ravel(), Y.ravel()
    idx = np.arange(px.size)
    for c in cones:
        qx, qy = px - c.apex[0], py - c.apex[1]
        # inside: clockwise of the entering ray, counter-clockwise of the leaving one
        keep = ((c.dir_s[0] * qy - c.dir_s[1] * qx) <= 0) & ((c.dir_e[0] * qy - c.dir_e[1] * qx) >= 0)
        idx, px, py = idx[keep], px[keep], py[keep]
    occ = np.zeros(grid.nx * grid.ny, bool)
    occ[idx] = True
    return occ.reshape(grid.ny, grid.nx)


@dataclass
class Silhouette:
    """One view for voxel carving: pose and the object coverage image (0..1, float32)."""

    pose_xyz_yaw: tuple[float, float, float, float]
    coverage: np.ndarray  # (H, W) float32


def silhouette(score: np.ndarray, mask: np.ndarray, pose_xyz_yaw, window_px: int = 7,
               min_contrast: float = 30.0) -> Silhouette:
    """The view's object coverage, 0.5 on the sub-pixel silhouette edge.

    Near the mask's boundary (pixels whose ``window_px`` neighbourhood holds both
    object and background) the coverage is the segment score between the local
    background (minimum) and object (maximum) levels, so the object's shading does
    not move the edge; elsewhere it is the mask.
    """
    ker = np.ones((window_px, window_px), np.uint8)
    lo, hi = cv2.erode(score, ker), cv2.dilate(score, ker)
    mixed = (cv2.dilate(mask, ker) != cv2.erode(mask, ker)) & (hi - lo > min_contrast)
    cov = mask.astype(np.float32)
    cov[mixed] = np.clip((score[mixed] - lo[mixed]) / (hi[mixed] - lo[mixed]), 0.0, 1.0)
    return Silhouette(tuple(float(v) for v in pose_xyz_yaw), cov)


def _project(cam: CameraModel, xc: np.ndarray, yc: np.ndarray, zc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """CameraModel.project on separate coordinate arrays (no (N, 3) temporaries)."""
    inv = 1.0 / np.sqrt(xc * xc + yc * yc + zc * zc)
    den = 1.0 / (zc * inv + cam.xi)
    mx, my = xc * inv * den, yc * inv * den
    if any(cam.dist):
        mx, my = cam._distort(mx, my)
    return cam.fx * mx + cam.skew * my + cam.cx, cam.fy * my + cam.cy


def carve_voxels_3d(views: list[Silhouette], cam: CameraModel, grid: Grid, z_levels: np.ndarray,
                    chunk: int = 1 << 20) -> np.ndarray:
    """(nz, ny, nx) bool: voxels whose centre projects inside every view's silhouette.

    Layers are carved in chunks of at most ``chunk`` voxels (memory); every voxel is
    projected with the unified model (the formula of ``CameraModel.project``).
    """
    xs, ys = grid.centres()
    zs = np.asarray(z_levels, float)
    X, Y = np.meshgrid(xs, ys)
    layer = X.size
    out = np.zeros((len(zs), layer), bool)
    per = max(1, chunk // layer)
    Rs = [camera_to_world(np.deg2rad(v.pose_xyz_yaw[3]), cam.tilt) for v in views]
    for z0 in range(0, len(zs), per):
        zz = zs[z0:z0 + per]
        px, py, pz = np.tile(X.ravel(), len(zz)), np.tile(Y.ravel(), len(zz)), np.repeat(zz, layer)
        idx = np.arange(len(px))
        for v, R in zip(views, Rs):
            ox, oy, oz = v.pose_xyz_yaw[:3]
            dx, dy, dz = px - ox, py - oy, pz - oz
            # world -> camera: x_cam = R.T @ (p - o)
            u, w = _project(cam, R[0, 0] * dx + R[1, 0] * dy + R[2, 0] * dz,
                            R[0, 1] * dx + R[1, 1] * dy + R[2, 1] * dz,
                            R[0, 2] * dx + R[1, 2] * dy + R[2, 2] * dz)
            keep = _sample(v.coverage, u, w) >= 0.5
            idx, px, py, pz = idx[keep], px[keep], py[keep], pz[keep]
        blk = np.zeros(len(zz) * layer, bool)
        blk[idx] = True
        out[z0:z0 + len(zz)] = blk.reshape(len(zz), layer)
    return out.reshape(len(zs), grid.ny, grid.nx)


def _sample(img: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Bilinear samples of ``img`` at pixels (u, v); 0 outside (cv2.remap wants < 32767 columns)."""
    k = len(u)
    w = 4096
    m = np.full((k + (-k) % w, 2), -10.0, np.float32)
    m[:k, 0], m[:k, 1] = u, v
    m = m.reshape(-1, w, 2)
    return cv2.remap(img, m, None, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT).ravel()[:k]


def grid_iou(occ: np.ndarray, grid: Grid, poly: Polygon) -> float:
    """Exact IoU between the union of the occupied cells and the polygon ``poly``."""
    iy, ix = np.nonzero(occ)
    if len(ix) == 0:
        return 0.0
    c = grid.cell
    x0 = grid.x0 + ix * c
    y0 = grid.y0 + iy * c
    corners = np.stack([np.stack([x0, y0], 1), np.stack([x0 + c, y0], 1), np.stack([x0, y0 + c], 1),
                        np.stack([x0 + c, y0 + c], 1)])
    inside = np.all([shapely.contains_xy(poly, q[:, 0], q[:, 1]) for q in corners], axis=0)
    inter = float(inside.sum()) * c * c  # a convex polygon holds a cell whose corners it holds
    edge = ~inside
    if edge.any():
        boxes = shapely.box(x0[edge], y0[edge], x0[edge] + c, y0[edge] + c)
        inter += float(shapely.area(shapely.intersection(boxes, poly)).sum())
    area_g = len(ix) * c * c
    return inter / (area_g + poly.area - inter)
