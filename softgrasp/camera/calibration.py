"""Calibrate an omnidirectional camera from chessboard images.

Pipeline: find the board's inner corners in each image (cv2.findChessboardCornersSB,
or cv2.findChessboardCorners where it finds nothing, both refined by
cv2.cornerSubPix with a window sized to each corner); fit the unified (Mei) model
with ``cv2.omnidir.calibrate`` as a start; then refine every view together
(:mod:`softgrasp.camera.refine`): the views cv2.omnidir's initialisation dropped get
a pose from the start camera's rays, and one bounded least-squares fit (scipy)
refines all intrinsics and poses, with ξ held within what the mirror allows.  The
result is a :class:`~softgrasp.camera.model.CameraModel` (K, D, ξ in the camera
frame of docs/frames.md), the RMS reprojection error, each used image's own RMS, every
rejected image with the reason, and how well the images determine ξ.

The camera file written by :func:`write_camera_file` holds a ``camera:`` block
exactly like a dataset.yaml's (``CameraModel.to_dict``) and a ``calibration:``
block that says where the numbers came from.

On ξ (``mirror=``): with the radial distortion k1, k2 free, ξ trades off against the
focal length and k1 along an almost flat valley of the reprojection error, with
shallow side minima (cv2.omnidir alone stops at ξ = 1.27 on the shipped parabolic
images; their own optimum is ξ = 1.02, and every ξ from 0.92 to 1.34 fits within
the noise).  So ξ is bounded by the mirror: ``catadioptric`` (default) 0 ≤ ξ ≤ 1,
which every central catadioptric mirror satisfies (ξ = 1: a paraboloid);
``parabolic`` ξ = 1; ``free`` 0 ≤ ξ ≤ 1.5 (a fisheye approximated by the unified
model).  The profile of the fit along ξ (``xi_support``) is reported whatever the
bound, and a warning says when the images exclude the mirror's range.  The
pixel-to-ray mapping, which is all the pipeline uses, is the same along the valley.

CLI: ``python -m softgrasp calibrate <image folder> board=8x6 square_mm=42
[out=camera.yaml] [mirror=catadioptric|parabolic|free] [fix=skew]``.
"""

from __future__ import annotations

import math
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import cv2
import numpy as np
import yaml
from tqdm import tqdm

from softgrasp.camera.model import CameraModel
from softgrasp.camera.refine import MIRRORS, XiSupport, fit_all_views, pose_from_rays, refine, refine_pose, view_rms
from softgrasp.io.atomic import writable_reason
from softgrasp.io.dataset import atomic_write_text, resolve_dataset, yaml_key_line
from softgrasp.errors import InputError, SoftgraspError

__all__ = [
    "Detection", "RejectedImage", "CalibrationResult", "FIX_FLAGS", "DEFAULT_FIX", "DEFAULT_MIRROR", "MIRRORS",
    "flags_from_fix", "detect_corners", "calibrate_detections", "calibrate_images",
    "write_camera_file", "write_report_plot", "read_camera_file", "list_images", "main",
]

#: parameter names accepted by ``fix=``, and the cv2.omnidir flag that holds each fixed
FIX_FLAGS: dict[str, int] = {
    "skew": cv2.omnidir.CALIB_FIX_SKEW,
    "k1": cv2.omnidir.CALIB_FIX_K1,
    "k2": cv2.omnidir.CALIB_FIX_K2,
    "p1": cv2.omnidir.CALIB_FIX_P1,
    "p2": cv2.omnidir.CALIB_FIX_P2,
    "xi": cv2.omnidir.CALIB_FIX_XI,
    "gamma": cv2.omnidir.CALIB_FIX_GAMMA,
    "center": cv2.omnidir.CALIB_FIX_CENTER,
}
#: fixed by default: sensor pixels are square-cornered (skew 0); everything else is fitted
DEFAULT_FIX: tuple[str, ...] = ("skew",)
#: by default ξ is bounded to what a central catadioptric mirror can have (0 ≤ ξ ≤ 1)
DEFAULT_MIRROR = "catadioptric"
#: a view cv2.omnidir dropped is put back when a pose-only fit with the start camera
#: reaches this RMS (px); on the shipped images those views reach 0.42 px
MAX_POSE_RMS_PX = 5.0
#: after the joint fit a view is dropped as misdetected when its RMS exceeds both
#: OUTLIER_MIN_PX and OUTLIER_RATIO times the median of the other views
OUTLIER_MIN_PX = 1.0
OUTLIER_RATIO = 4.0

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm", ".ppm")

# cv2.omnidir.calibrate is an undamped Gauss-Newton: run to convergence (relative
# step 1e-8, ~300 iterations on 10 views) but never past it — with a pure
# iteration count it can wander off after converging.
_CRITERIA = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 1000, 1e-8)
_CLASSIC_FLAGS = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
_SB_FLAGS = cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY
MIN_VIEWS = 3


@dataclass(frozen=True)
class RejectedImage:
    """An image the calibration did not use, and why."""

    path: str
    reason: str


@dataclass
class Detection:
    """The board corners found in one image.

    Attributes:
        path: the image file.
        image_size: (width, height), pixels.
        corners: (cols·rows, 2) pixel positions (u, v) = (column, row) of the inner
            corners in cv2.findChessboardCorners order; None when no board was found.
        method: "sb" (findChessboardCornersSB) or "classic" (findChessboardCorners),
            each refined by cornerSubPix; None when no board was found.
        reason: why there are no corners (None when found).
    """

    path: str
    image_size: tuple[int, int] | None
    corners: np.ndarray | None
    method: str | None = None
    reason: str | None = None


@dataclass
class CalibrationResult:
    """The fitted camera and the evidence for it.

    Attributes:
        camera: the unified model (K and D in pixels / dimensionless, ξ), camera
            frame of docs/frames.md; mounting tilt 0 and the default mirror limits,
            which a chessboard calibration does not measure.
        rms_px: RMS reprojection error over every corner of the used images, px
            (√ mean |projected − detected|²), after the joint refinement.
        per_image_rms_px: RMS reprojection error of each used image, px, by path.
        rejected: the images not used, with the reason.
        board: (cols, rows) inner corners.
        square_mm: square side, mm.
        images: every source image, in the order given.
        used: the images the fit used, in the order of ``rvecs``/``tvecs``.
        rvecs, tvecs: board-to-camera pose of each used image (Rodrigues rad, mm).
        fixed: names of the parameters held fixed (see FIX_FLAGS).
        flags: the cv2.omnidir flags of the start.
        mirror: the mirror type (a key of MIRRORS) that bounded ξ.
        xi_bounds: (lo, hi) of ξ in the fit.
        xi_at_bound: ξ ended on a bound (the images would have it beyond).
        xi_support: the ξ range these images cannot tell apart from the best fit.
        cv2_rms_px: cv2.omnidir.calibrate's own RMS (over cv2_used), px: the start.
        cv2_used: the images cv2.omnidir.calibrate kept.
    """

    camera: CameraModel
    rms_px: float
    per_image_rms_px: dict[str, float]
    rejected: list[RejectedImage]
    board: tuple[int, int]
    square_mm: float
    images: list[str]
    used: list[str]
    rvecs: list[np.ndarray] = field(repr=False)
    tvecs: list[np.ndarray] = field(repr=False)
    fixed: tuple[str, ...] = DEFAULT_FIX
    flags: int = cv2.omnidir.CALIB_FIX_SKEW
    mirror: str = DEFAULT_MIRROR
    xi_bounds: tuple[float, float] = MIRRORS[DEFAULT_MIRROR]
    xi_at_bound: bool = False
    xi_support: XiSupport | None = field(default=None, repr=False)
    cv2_rms_px: float = math.nan
    cv2_used: list[str] = field(default_factory=list, repr=False)

    def calibration_block(self) -> dict:
        """The ``calibration:`` block of a camera file (plain YAML types)."""
        sup = self.xi_support
        return {
            "method": "cv2.omnidir.calibrate start, joint bounded refinement of every view "
                      "(scipy.optimize.least_squares)",
            "opencv_version": cv2.__version__,
            "rms_px": float(self.rms_px),
            "mirror": self.mirror,
            "xi_bounds": [float(b) for b in self.xi_bounds],
            "xi_at_bound": bool(self.xi_at_bound),
            "xi_supported_range": None if sup is None else {
                "lo": round(sup.lo, 4), "hi": round(sup.hi, 4), "lo_open": sup.lo_open, "hi_open": sup.hi_open,
                "best_xi": round(sup.best_xi, 4), "level": sup.level},
            "cv2_start": {"rms_px": float(self.cv2_rms_px), "images": [Path(p).name for p in self.cv2_used]},
            "per_image_rms_px": {Path(p).name: float(e) for p, e in self.per_image_rms_px.items()},
            "rejected": [{"image": Path(r.path).name, "reason": r.reason} for r in self.rejected],
            "board": [int(self.board[0]), int(self.board[1])],
            "square_mm": float(self.square_mm),
            "fixed": list(self.fixed),
            "source_images": [str(p) for p in self.images],
        }


# ------------------------------------------------------------------ helpers
def flags_from_fix(fix: Sequence[str]) -> int:
    """cv2.omnidir flags holding the named parameters fixed; ValueError on an unknown name."""
    flags = 0
    for name in fix:
        key = name.strip().lower()
        if key not in FIX_FLAGS:
            raise ValueError(f"unknown parameter {name!r} to fix (known: {', '.join(FIX_FLAGS)})")
        flags |= FIX_FLAGS[key]
    return flags


def list_images(folder: str | Path) -> list[Path]:
    """The image files directly in ``folder``, sorted by name; InputError if none."""
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(folder, "no such folder")
    files = sorted(p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES)
    if not files:
        raise InputError(folder, f"no images in this folder (looked for {', '.join(IMAGE_SUFFIXES)})")
    return files


def _board_points(board: tuple[int, int], square_mm: float) -> np.ndarray:
    """Inner corners in the board frame (1, cols·rows, 3) mm, x fastest (detector order)."""
    cols, rows = board
    jj, ii = np.mgrid[0:rows, 0:cols]
    pts = np.zeros((1, rows * cols, 3))
    pts[0, :, 0] = ii.ravel() * square_mm
    pts[0, :, 1] = jj.ravel() * square_mm
    return pts


def _subpix_windows(corners: np.ndarray, board: tuple[int, int]) -> np.ndarray:
    """Half-size (px) of each corner's cornerSubPix window: half its nearest neighbour's distance.

    The window must hold only the four squares around its corner (a neighbouring
    corner inside it pulls the estimate), yet be as large as that allows (more edge
    pixels, less noise).  Squares in an omnidirectional image range from a few
    pixels to tens of pixels within one board, so one fixed size is wrong for part
    of every board: on the shipped parabolic images a fixed 5 px fitted at 0.375 px
    RMS, 3 px at 0.54 px and 8 px at 1.37 px.
    """
    cols, rows = board
    g = corners.reshape(rows, cols, 2)
    pad = np.full((rows + 2, cols + 2, 2), np.nan)
    pad[1:-1, 1:-1] = g
    near = np.full((rows, cols), np.inf)
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            if dr or dc:
                nb = pad[1 + dr:1 + dr + rows, 1 + dc:1 + dc + cols]
                near = np.fmin(near, np.linalg.norm(nb - g, axis=2))  # fmin skips off-grid NaNs
    return np.clip(np.floor(0.5 * near.ravel()), 2, 11).astype(int)


def _refine_corners(gray: np.ndarray, corners: np.ndarray, board: tuple[int, int]) -> np.ndarray:
    """cornerSubPix with a window per corner (see _subpix_windows); (N, 2) float64."""
    c = corners.reshape(-1, 1, 2).astype(np.float32)
    w = _subpix_windows(c.reshape(-1, 2).astype(np.float64), board)
    out = c.copy()
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 100, 1e-4)
    for size in np.unique(w):
        sel = np.flatnonzero(w == size)
        out[sel] = cv2.cornerSubPix(gray, np.ascontiguousarray(c[sel]), (int(size), int(size)), (-1, -1), crit)
    return out.reshape(-1, 2).astype(np.float64)


def detect_corners(path: str | Path, board: tuple[int, int]) -> Detection:
    """Find the board's inner corners in one image file (never raises on a bad image)."""
    path = str(path)
    gray = cv2.imread(path, cv2.IMREAD_GRAYSCALE)
    if gray is None or gray.size == 0:
        return Detection(path, None, None, reason="cannot be read as an image")
    size = (int(gray.shape[1]), int(gray.shape[0]))
    # The sector-based detector first: it finds every corner to within a fraction of a
    # pixel even on the tiny, sheared squares near the image centre, where the
    # classic quad detector starts corners up to ~3 px off (too far for cornerSubPix
    # to recover).  Both are then refined by cornerSubPix with per-corner windows,
    # which brought rendered boards from 0.04-0.14 px RMS (max 0.57) to 0.06-0.08
    # (max 0.2).  The classic detector is the fallback.
    ok, c = cv2.findChessboardCornersSB(gray, board, flags=_SB_FLAGS)
    if ok:
        return Detection(path, size, _refine_corners(gray, c, board), "sb")
    ok, c = cv2.findChessboardCorners(gray, board, flags=_CLASSIC_FLAGS)
    if ok:
        return Detection(path, size, _refine_corners(gray, c, board), "classic")
    return Detection(path, size, None, reason=f"no {board[0]}x{board[1]} chessboard found")


def calibrate_detections(detections: Sequence[Detection], board: tuple[int, int], square_mm: float,
                         flags: int | None = None, fixed: Sequence[str] | None = None,
                         where: str | Path | None = None, mirror: str = DEFAULT_MIRROR) -> CalibrationResult:
    """Fit the unified model to detected corners.

    cv2.omnidir.calibrate gives the start; every view with a board then gets a pose
    and one bounded least-squares fit refines all views together (see the module
    docstring and :mod:`softgrasp.camera.refine`).

    Args:
        detections: one per source image (those without corners become rejections).
        board: (cols, rows) inner corners.
        square_mm: square side, mm (sets the unit of the board poses only).
        flags: cv2.omnidir flags of the start; default ``flags_from_fix(fixed)``.
        fixed: parameter names to hold fixed (default DEFAULT_FIX); recorded in the result.
        where: the folder named in errors (default: the images' common parent).
        mirror: a key of MIRRORS, the bounds of ξ: "catadioptric" 0 ≤ ξ ≤ 1,
            "parabolic" ξ = 1, "free" 0 ≤ ξ ≤ 1.5.

    Raises:
        InputError: fewer than MIN_VIEWS usable views, before or after the calibration.
        ValueError: an unknown mirror.
    """
    if mirror not in MIRRORS:
        raise ValueError(f"unknown mirror {mirror!r} (known: {', '.join(MIRRORS)})")
    xi_bounds = MIRRORS[mirror]
    if flags is None:
        fixed = tuple(DEFAULT_FIX if fixed is None else fixed)
        flags = flags_from_fix(fixed)
    else:
        flags = int(flags)
        if fixed is None:  # name what the flags hold fixed, for the camera file
            fixed = tuple(n for n, f in FIX_FLAGS.items() if flags & f)
        fixed = tuple(fixed)
    images = [d.path for d in detections]
    if where is None:
        parents = {str(Path(p).parent) for p in images}
        where = parents.pop() if len(parents) == 1 else "calibration images"
    rejected = [RejectedImage(d.path, d.reason or "no corners") for d in detections if d.corners is None]
    found = [d for d in detections if d.corners is not None]
    if found:
        # One calibration is one sensor: images of another size cannot share K.
        size = found[0].image_size
        for d in found[1:]:
            if d.image_size != size:
                rejected.append(RejectedImage(
                    d.path, f"size {d.image_size[0]}x{d.image_size[1]} differs from "
                            f"{Path(found[0].path).name}'s {size[0]}x{size[1]}"))
        found = [d for d in found if d.image_size == size]

    def too_few(stage: str) -> InputError:
        lines = "; ".join(f"{Path(r.path).name}: {r.reason}" for r in rejected)
        return InputError(where, f"only {n_ok} usable view(s) {stage}, need at least {MIN_VIEWS}"
                                 + (f" (rejected: {lines})" if lines else ""))

    n_ok = len(found)
    if n_ok < MIN_VIEWS:
        raise too_few("with a detected board")
    obj = _board_points(board, square_mm)
    obj_pts = [obj.copy() for _ in found]
    img_pts = [d.corners.reshape(1, -1, 2).astype(np.float64) for d in found]
    cv_flags = flags | (FIX_FLAGS["xi"] if xi_bounds[0] == xi_bounds[1] == 1.0 else 0)
    try:
        rms0, K, xi, D, rvecs, tvecs, idx = cv2.omnidir.calibrate(
            obj_pts, img_pts, size, None, None, None, cv_flags, _CRITERIA)
    except cv2.error as e:
        raise InputError(where, f"cv2.omnidir.calibrate failed: {str(e).strip().splitlines()[-1]}") from None
    idx = [] if idx is None else [int(i) for i in np.asarray(idx).ravel()]
    if len(idx) < MIN_VIEWS:
        n_ok = len(idx)
        raise too_few("after cv2.omnidir.calibrate's initialisation")
    K = np.asarray(K, float)
    xi_v = float(np.asarray(xi).ravel()[0])
    D = np.asarray(D, float).reshape(1, 4)
    if not (np.all(np.isfinite(K)) and np.isfinite(xi_v) and np.all(np.isfinite(D)) and np.isfinite(rms0)):
        raise InputError(where, "cv2.omnidir.calibrate did not converge (non-finite parameters)")
    start = CameraModel(width=size[0], height=size[1], fx=float(K[0, 0]), fy=float(K[1, 1]),
                        cx=float(K[0, 2]), cy=float(K[1, 2]), skew=float(K[0, 1]),
                        dist=tuple(float(x) for x in D.ravel()), xi=min(max(xi_v, 0.0), 1.5))
    # Every view gets a pose: omnidir's own for the views it kept; for those its
    # linear initialisation dropped (Li et al., IROS 2013: initial error >= 100 px),
    # one from the start camera's rays, kept when it fits.
    obj3 = obj.reshape(-1, 3)
    views: list[tuple[Detection, np.ndarray, np.ndarray]] = []
    pos = {k: j for j, k in enumerate(idx)}
    for k, d in enumerate(found):
        if k in pos:
            views.append((d, np.asarray(rvecs[pos[k]], float).ravel(), np.asarray(tvecs[pos[k]], float).ravel()))
            continue
        try:
            rv, tv = pose_from_rays(start, obj3, d.corners)
            rv, tv, res = refine_pose(start, obj3, d.corners, rv, tv)
            err = view_rms(res)
        except (ValueError, cv2.error, np.linalg.LinAlgError):
            err = math.inf
        if err <= MAX_POSE_RMS_PX:
            views.append((d, rv, tv))
        else:
            rejected.append(RejectedImage(
                d.path, f"cv2.omnidir.calibrate's initialisation dropped it and no board pose fits it with "
                        f"the other views' camera (RMS {err:.1f} px > {MAX_POSE_RMS_PX:g} px)"))
    while True:
        # outliers on the local fit; the profile along ξ (the costly part) once, at the end
        fit = refine(start, obj3, [d.corners for d, _, _ in views], [v[1] for v in views],
                     [v[2] for v in views], fixed, xi_bounds)
        errs = fit.per_view_rms_px
        worst = int(np.argmax(errs))
        rest = np.median([e for j, e in enumerate(errs) if j != worst])
        if len(views) <= MIN_VIEWS or errs[worst] <= max(OUTLIER_MIN_PX, OUTLIER_RATIO * rest):
            break
        # One bad board (a corner ordering flipped, a smudge) pulls every parameter: drop
        # the worst view and refit, one at a time.
        rejected.append(RejectedImage(
            views[worst][0].path, f"reprojection RMS {errs[worst]:.2f} px, more than {OUTLIER_RATIO:g}x the "
                                  f"median {rest:.2f} px of the other views (a misdetected board?)"))
        views.pop(worst)
    fit, support = fit_all_views(fit.camera, obj3, [d.corners for d, _, _ in views], fit.rvecs, fit.tvecs,
                                 fixed, xi_bounds)
    errs = fit.per_view_rms_px
    try:
        cam = fit.camera
        cam.validate("camera")
    except ValueError as e:
        raise InputError(where, f"the calibration gave an unusable camera: {e}") from None
    used = [d.path for d, _, _ in views]
    order = {p: i for i, p in enumerate(images)}
    rejected.sort(key=lambda r: order.get(r.path, len(order)))
    return CalibrationResult(camera=cam, rms_px=fit.rms_px, per_image_rms_px=dict(zip(used, errs)),
                             rejected=rejected, board=tuple(board), square_mm=float(square_mm), images=images,
                             used=used, rvecs=fit.rvecs, tvecs=fit.tvecs, fixed=fixed, flags=flags,
                             mirror=mirror, xi_bounds=fit.xi_bounds, xi_at_bound=fit.xi_at_bound,
                             xi_support=support, cv2_rms_px=float(rms0),
                             cv2_used=[found[k].path for k in idx])


def calibrate_images(paths: Sequence[str | Path], board: tuple[int, int] = (8, 6), square_mm: float = 42.0,
                     flags: int | None = None, fixed: Sequence[str] | None = None,
                     mirror: str = DEFAULT_MIRROR, progress: bool = False) -> CalibrationResult:
    """Detect the chessboard in each image and fit the unified model (see calibrate_detections).

    Args:
        paths: image files (any format cv2.imread reads; colour is converted to grey).
        board: (cols, rows) of inner corners, e.g. (8, 6) for a 9×7-square board.
        square_mm: side of one square, mm.
        flags: cv2.omnidir calibration flags; default: fix the skew only
            (``flags_from_fix(DEFAULT_FIX)``).  ``fixed`` names them instead.
        fixed: parameter names to hold fixed (keys of FIX_FLAGS); used when flags is None.
        mirror: the bounds of ξ (a key of MIRRORS; default catadioptric, 0 ≤ ξ ≤ 1).
        progress: show a progress bar over the images on stderr (detection is ~0.35 s
            an image at 1280×1024).

    Returns:
        CalibrationResult with the camera, the RMS and per-image errors (px) and the
        rejected images with reasons ("no 8x6 chessboard found", unreadable, wrong
        size, no pose fits it, an outlier after the joint fit).

    Raises:
        InputError: fewer than 3 usable views; a bad board or square size.
    """
    _check_board(board, square_mm)
    dets = [detect_corners(p, board) for p in tqdm(list(paths), desc="corners", unit="image",
                                                    disable=not progress, leave=False)]
    return calibrate_detections(dets, board, square_mm, flags=flags, fixed=fixed, mirror=mirror)


def _check_board(board: tuple[int, int], square_mm: float) -> None:
    if len(board) != 2 or min(int(board[0]), int(board[1])) < 3:
        raise ValueError(f"board must be (cols, rows) inner corners, each >= 3, got {board}")
    if not (math.isfinite(square_mm) and square_mm > 0):
        raise ValueError(f"square_mm must be a positive length in mm, got {square_mm}")


def write_report_plot(path: str | Path, result: CalibrationResult) -> Path:
    """The calibration's report PNG (softgrasp.viz.plots.calibration_plot) at ``path``."""
    from softgrasp.viz.plots import calibration_plot

    sup = result.xi_support
    calibration_plot(Path(path), result.per_image_rms_px, [r.path for r in result.rejected],
                     [] if sup is None else sup.profile, result.camera.xi, result.xi_bounds,
                     (result.camera.xi, result.camera.xi) if sup is None else (sup.lo, sup.hi), result.rms_px)
    return Path(path)


# ------------------------------------------------------------- camera file
def write_camera_file(path: str | Path, result: CalibrationResult) -> Path:
    """Write the camera file (atomically): ``camera:`` as in dataset.yaml, plus ``calibration:``."""
    doc = {"camera": result.camera.to_dict(), "calibration": result.calibration_block()}
    text = ("# softgrasp camera file: unified (Mei) model, cv2.omnidir conventions\n"
            + yaml.safe_dump(doc, sort_keys=False, default_flow_style=None, width=100))
    path = Path(path)
    atomic_write_text(path, text)
    return path


def read_camera_file(path: str | Path) -> CameraModel:
    """Read the ``camera:`` block of a camera file (or of a dataset.yaml).

    Raises:
        InputError: missing file, bad YAML, no ``camera:`` block, or a bad camera
            block (message names the file and, where it can, the line of the key).
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(path, "no such camera file") from None
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(path, f"cannot read: {e}") from None
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as e:
        line = getattr(getattr(e, "problem_mark", None), "line", None)
        raise InputError(path, f"not valid YAML: {getattr(e, 'problem', e)}",
                         None if line is None else line + 1) from None
    if not isinstance(doc, dict) or not isinstance(doc.get("camera"), dict):
        raise InputError(path, "no 'camera:' block (a mapping with model, image_size, K, D, xi)")
    try:
        return CameraModel.from_dict(doc["camera"], where="camera")
    except ValueError as e:
        raise InputError(path, str(e), yaml_key_line(text, str(e))) from None


# -------------------------------------------------------------------- CLI
_USAGE = ("usage: python -m softgrasp calibrate <image folder> board=8x6 square_mm=42 "
          "[out=camera.yaml] [mirror=catadioptric|parabolic|free] [fix=skew[,k1,k2,p1,p2,xi,gamma,center]]")


def _parse_args(argv: Sequence[str]) -> dict:
    folder = None
    opts = {"board": "8x6", "square_mm": "42", "out": "camera.yaml", "fix": ",".join(DEFAULT_FIX),
            "mirror": DEFAULT_MIRROR}
    for a in argv:
        if "=" in a:
            k, v = a.split("=", 1)
            k = k.strip().lstrip("+")
            if k not in opts:
                raise ValueError(f"unknown option {k!r}; {_USAGE}")
            opts[k] = v.strip()
        elif folder is None:
            folder = a
        else:
            raise ValueError(f"more than one image folder given ({folder!r}, {a!r}); {_USAGE}")
    if folder is None:
        raise ValueError(f"no image folder given; {_USAGE}")
    m = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", opts["board"])
    if not m:
        raise ValueError(f"board={opts['board']!r}: give inner corners as COLSxROWS, e.g. board=8x6")
    board = (int(m.group(1)), int(m.group(2)))
    if min(board) < 3:
        raise ValueError(f"board={opts['board']!r}: need at least 3 inner corners each way")
    try:
        square = float(opts["square_mm"])
    except ValueError:
        raise ValueError(f"square_mm={opts['square_mm']!r}: not a number") from None
    if not (math.isfinite(square) and square > 0):
        raise ValueError(f"square_mm={opts['square_mm']!r}: must be a positive length in mm")
    fix = tuple(s for s in (x.strip() for x in opts["fix"].split(",")) if s)
    flags_from_fix(fix)  # validates the names
    mirror = opts["mirror"].lower()
    if mirror not in MIRRORS:
        raise ValueError(f"mirror={opts['mirror']!r}: give one of {', '.join(MIRRORS)} "
                         f"(catadioptric: 0 <= xi <= 1; parabolic: xi = 1; free: 0 <= xi <= 1.5)")
    return {"folder": folder, "board": board, "square_mm": square, "out": opts["out"], "fix": fix,
            "mirror": mirror}


def _report(result: CalibrationResult, out: Path) -> str:
    cam = result.camera
    n = len(result.images)
    lines = [f"calibrated {len(result.used)} of {n} images (board {result.board[0]}x{result.board[1]}, "
             f"{result.square_mm:g} mm squares; fixed: {', '.join(result.fixed) or 'none'})",
             f"RMS reprojection error: {result.rms_px:.3f} px",
             "per-image RMS (px):"]
    lines += [f"  {Path(p).name:<28} {e:.3f}" for p, e in result.per_image_rms_px.items()]
    if result.rejected:
        lines.append("rejected:")
        lines += [f"  {Path(r.path).name:<28} {r.reason}" for r in result.rejected]
    lines.append(f"camera: fx={cam.fx:.2f} fy={cam.fy:.2f} cx={cam.cx:.2f} cy={cam.cy:.2f} "
                 f"xi={cam.xi:.4f} D=[{', '.join(f'{x:.5f}' for x in cam.dist)}] "
                 f"size={cam.width}x{cam.height}")
    lines += _xi_lines(result)
    lines.append(f"wrote {out}")
    return "\n".join(lines)


def _xi_lines(result: CalibrationResult) -> list[str]:
    """What the fit says about ξ, in words: the bound, and the range the images support."""
    lo, hi = result.xi_bounds
    if lo == hi:
        head = f"xi held at {lo:g} (mirror={result.mirror})" if "xi" not in result.fixed else f"xi held at {result.camera.xi:g} (fix=xi)"
    elif result.xi_at_bound:
        head = f"xi on its bound {result.camera.xi:g} (mirror={result.mirror}: {lo:g} <= xi <= {hi:g})"
    else:
        head = f"xi fitted within mirror={result.mirror}'s bounds {lo:g}..{hi:g}"
    out = [head]
    sup = result.xi_support
    if sup is not None:
        rng = (f"{'<= ' if sup.lo_open else ''}{sup.lo:.3f}" + " .. " + f"{sup.hi:.3f}{' or more' if sup.hi_open else ''}")
        out.append(f"xi supported by these images: {rng} ({sup.level:.0%}, profile of the fit; best {sup.best_xi:.3f}); "
                   "along that range the focal length and k1 trade off with xi and the pixel-to-ray mapping stays the same")
        if sup.hi < lo - 1e-9 or sup.lo > hi + 1e-9:
            out.append(f"warning: the images exclude xi in [{lo:g}, {hi:g}]: this is not a mirror={result.mirror} "
                       "camera as modelled (try mirror=free)")
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """``calibrate`` subcommand; argv are the arguments after it.  Returns the exit code.

    Bad input (no folder, no images, a board spec not like 8x6, fewer than 3
    usable views, ...) prints one ``error:`` line on stderr and returns 2.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        args = _parse_args(argv)
        folder = Path(args["folder"])
        if not folder.exists():
            # A bare name may be a folder under the repository's datasets/.
            try:
                folder = resolve_dataset(args["folder"])
            except InputError:
                raise InputError(args["folder"], "no such folder") from None
        files = list_images(folder)
        why = writable_reason(args["out"])
        if why is not None:  # before the fit, not after it
            raise InputError(f"out={args['out']}", why)
        result = calibrate_images(files, args["board"], args["square_mm"], fixed=args["fix"],
                                  mirror=args["mirror"], progress=sys.stderr.isatty())
        out = write_camera_file(args["out"], result)
        plot = write_report_plot(out.with_name(out.stem + "_report.png"), result)
    except (SoftgraspError, ValueError, OSError) as e:
        print(f"softgrasp: error: {e}", file=sys.stderr)
        return 2
    print(_report(result, out))
    print(f"wrote {plot} (per-image errors, the profile of the fit along xi)")
    return 0


if __name__ == "__main__":  # python -m softgrasp.camera.calibration <folder> board=8x6 ...
    raise SystemExit(main())
