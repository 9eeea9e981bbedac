"""Render chessboard calibration images through a unified-model camera.

The renderer is the inverse of calibration: every pixel's ray comes from
``CameraModel.lift`` and is intersected with the board plane, so a calibration of
these images must give back the model they were rendered with.  A real sensor
integrates light over each pixel's area, and that is what puts sub-pixel
information into the corner positions, so each pixel is integrated with
``supersample**2`` staggered rays (an n-rooks pattern: no two rays share a row or
column offset; a regular grid would quantise edge coverage in 1/supersample
steps).

Frames: the board frame has its inner corners at (i·square, j·square, 0) mm,
i = 0..cols-1, j = 0..rows-1 (the ``objectPoints`` OpenCV calibration uses).  A
board point X maps to the camera frame (docs/frames.md; z_cam is the optical
axis, pointing down for the nominal mount) by X_cam = R(rvec)·X + tvec, mm.
"""

from __future__ import annotations

import cv2
import numpy as np

from softgrasp.camera.model import CameraModel

__all__ = ["render_chessboard", "board_points", "board_pose_facing", "nrooks_offsets"]

#: grey levels (0..255): black squares, white squares, the board's white margin,
#: the room behind the board, and pixels whose ray misses the mirror.
DARK, LIGHT, MARGIN, BACKGROUND, OUTSIDE = 30.0, 220.0, 220.0, 120.0, 0.0

# Rows of pixels lifted per chunk: bounds the memory of supersample**2 rays a pixel.
_CHUNK_PIXELS = 65536


def board_points(board: tuple[int, int], square_mm: float) -> np.ndarray:
    """The board's inner corners in the board frame, (cols·rows, 3) mm, row-major.

    ``board`` is (cols, rows) of inner corners, as OpenCV's ``patternSize``.
    The order (x fastest) is the one cv2.findChessboardCorners reports.
    """
    cols, rows = board
    jj, ii = np.mgrid[0:rows, 0:cols]
    pts = np.zeros((rows * cols, 3))
    pts[:, 0] = ii.ravel() * square_mm
    pts[:, 1] = jj.ravel() * square_mm
    return pts


def nrooks_offsets(supersample: int) -> np.ndarray:
    """(s², 2) sub-pixel offsets in (-0.5, 0.5): one per s×s stratum, all rows and columns distinct."""
    s = int(supersample)
    n = s * s
    i, j = np.divmod(np.arange(n), s)
    # Sample (i, j) of the s×s strata sits at column i·s + j and row j·s + i of the
    # n×n sub-grid: each stratum holds one sample, no two share a row or a column.
    x = (i * s + j + 0.5) / n - 0.5
    y = (j * s + i + 0.5) / n - 0.5
    return np.stack([x, y], axis=1)


def board_pose_facing(azimuth_deg: float, elevation_deg: float, distance_mm: float,
                      board: tuple[int, int], square_mm: float,
                      tilt_deg: tuple[float, float] = (0.0, 0.0), roll_deg: float = 0.0
                      ) -> tuple[np.ndarray, np.ndarray]:
    """(rvec, tvec) of a board whose centre is seen in a given direction, facing the camera.

    Args:
        azimuth_deg: direction of the board centre about the optical axis, degrees
            (camera frame: 0 = +x_cam, 90 = +y_cam).
        elevation_deg: above the camera's horizon (the plane z_cam = 0), degrees;
            negative = below it, i.e. towards the optical axis (+z_cam).
        distance_mm: camera centre to board centre, mm.
        tilt_deg: rotations of the board about its own x and y axes, degrees
            (0 = the board squarely faces the camera).
        roll_deg: rotation about the board normal, degrees.
    """
    a, e = np.deg2rad(azimuth_deg), np.deg2rad(elevation_deg)
    # z_cam points down, so "up" (positive elevation) is -z_cam.
    d = np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), -np.sin(e)])
    bx = np.array([-np.sin(a), np.cos(a), 0.0])
    bz = d  # the board normal points away from the camera
    by = np.cross(bz, bx)
    R0 = np.stack([bx, by, bz], axis=1)
    tx, ty = np.deg2rad(tilt_deg)
    r = np.deg2rad(roll_deg)
    Rl = (cv2.Rodrigues(np.array([tx, 0.0, 0.0]))[0] @ cv2.Rodrigues(np.array([0.0, ty, 0.0]))[0]
          @ cv2.Rodrigues(np.array([0.0, 0.0, r]))[0])
    R = R0 @ Rl
    cols, rows = board
    centre_board = np.array([(cols - 1) / 2 * square_mm, (rows - 1) / 2 * square_mm, 0.0])
    t = distance_mm * d - R @ centre_board
    return cv2.Rodrigues(R)[0].ravel(), t


def _shade(camera: CameraModel, rays: np.ndarray, R: np.ndarray, t: np.ndarray,
           board: tuple[int, int], square_mm: float) -> np.ndarray:
    """Grey level (M,) of camera-frame unit rays (M, 3) against the board and room."""
    cols, rows = board
    n = R[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = (n @ t) / (rays @ n)  # ray length to the board plane, mm
    hit = np.isfinite(lam) & (lam > 0)
    p = (lam[:, None] * rays - t) @ R  # board-frame point, rows of R^T·(λd − t)
    # Squares ix = floor(x/s) from -1 to cols-1 (cols+1 squares) carry the inner corners.
    ix = np.floor(p[:, 0] / square_mm)
    iy = np.floor(p[:, 1] / square_mm)
    on_board = hit & (ix >= -1) & (ix <= cols - 1) & (iy >= -1) & (iy <= rows - 1)
    # A white margin of one square around the pattern, as on a printed board: the
    # detectors need the outer black squares to stand against white.
    on_margin = hit & (ix >= -2) & (ix <= cols) & (iy >= -2) & (iy <= rows)
    g = np.full(len(rays), BACKGROUND)
    g[on_margin] = MARGIN
    parity = (ix + iy).astype(np.int64) % 2 == 0
    g[on_board & parity] = DARK
    g[on_board & ~parity] = LIGHT
    # Rays that miss the mirror (too high) or see the camera itself (too steep down).
    elev = np.rad2deg(np.arcsin(np.clip(-rays[:, 2], -1.0, 1.0)))
    g[(elev > camera.max_elevation_deg) | (-elev > camera.min_depression_deg)] = OUTSIDE
    return g


def render_chessboard(camera: CameraModel, board: tuple[int, int], square_mm: float,
                      rvec: np.ndarray, tvec: np.ndarray, supersample: int = 4,
                      noise_sigma: float = 0.0, rng: np.random.Generator | None = None) -> np.ndarray:
    """Render a chessboard seen by ``camera``: (H, W, 3) uint8 BGR (grey).

    Args:
        camera: the unified model; pixel rays come from ``camera.lift``.
        board: (cols, rows) of inner corners, e.g. (8, 6).
        square_mm: side of one square, mm.
        rvec, tvec: board-to-camera pose (Rodrigues vector, rad; translation, mm),
            as ``cv2.omnidir.projectPoints`` takes it.
        supersample: rays per pixel = supersample², staggered; 1 = pixel centres only.
        noise_sigma: std of additive Gaussian sensor noise, grey levels (0 = none).
        rng: generator for the noise (default: seeded 0, so renders are reproducible).
    """
    if supersample < 1:
        raise ValueError(f"supersample must be >= 1, got {supersample}")
    R = cv2.Rodrigues(np.asarray(rvec, float).reshape(3))[0]
    t = np.asarray(tvec, float).reshape(3)
    H, W = camera.height, camera.width
    offs = nrooks_offsets(supersample) if supersample > 1 else np.zeros((1, 2))
    # Pixel (i, j) has its centre at (u, v) = (j, i) (OpenCV); one ray per pixel first,
    # then the full sub-sample integration only where a 3×3 neighbourhood is not
    # uniform (board edges, squares, the mirror rim): elsewhere every sub-ray would
    # return the same grey.
    jj, ii = np.meshgrid(np.arange(W, dtype=float), np.arange(H, dtype=float))
    centre = _shade(camera, camera.lift(np.stack([jj.ravel(), ii.ravel()], axis=1)), R, t,
                    board, square_mm).reshape(H, W)
    img = centre.copy()
    if len(offs) > 1:
        c32 = centre.astype(np.float32)
        k = np.ones((3, 3), np.uint8)
        busy = cv2.dilate(c32, k) != cv2.erode(c32, k)
        idx = np.flatnonzero(busy.ravel())
        flat = img.ravel()
        for s in range(0, len(idx), _CHUNK_PIXELS):
            part = idx[s:s + _CHUNK_PIXELS]
            px = np.stack([part % W, part // W], axis=1).astype(float)
            sub = px[:, None, :] + offs[None, :, :]
            g = _shade(camera, camera.lift(sub.reshape(-1, 2)), R, t, board, square_mm)
            flat[part] = g.reshape(len(part), len(offs)).mean(axis=1)
        img = flat.reshape(H, W)
    if noise_sigma > 0:
        rng = np.random.default_rng(0) if rng is None else rng
        img = img + rng.normal(0.0, noise_sigma, img.shape)
    grey = np.clip(np.round(img), 0, 255).astype(np.uint8)
    return cv2.cvtColor(grey, cv2.COLOR_GRAY2BGR)
