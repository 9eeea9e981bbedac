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

The camera file (:mod:`softgrasp.camera.files`) holds the ``camera:`` block of the
result and its :meth:`CalibrationResult.calibration_block`; the command line is
:mod:`softgrasp.tools.calibrate`.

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
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import cv2
import numpy as np

from softgrasp.camera.model import CameraModel
from softgrasp.camera.refine import (
    MIRRORS, Refined, XiSupport, fit_all_views, pose_from_rays, refine, refine_pose, view_rms,
)
from softgrasp.errors import InputError

__all__ = [
    "Detection", "RejectedImage", "CalibrationResult", "FIX_FLAGS", "DEFAULT_FIX", "DEFAULT_MIRROR", "MIRRORS",
    "flags_from_fix", "detect_corners", "calibrate_detections", "calibrate_images", "list_images",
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
                "best_xi": round(sup.best_xi, 4), "level": sup.level,
                # every local minimum of the profile: near-equal ones are answers the images do not choose between
                "minima": [{"xi": round(x, 4), "delta_chi2": round(d, 3)} for x, d in sup.minima]},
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
    flags, fixed = _flags_and_fixed(flags, fixed)
    images = [d.path for d in detections]
    if where is None:
        parents = {str(Path(p).parent) for p in images}
        where = parents.pop() if len(parents) == 1 else "calibration images"
    found, rejected = _usable_detections(detections)
    if len(found) < MIN_VIEWS:
        raise _too_few(where, len(found), "with a detected board", rejected)
    obj = _board_points(board, square_mm)
    start = _omnidir_start(found, obj, flags, xi_bounds, where, rejected)
    obj3 = obj.reshape(-1, 3)
    views = _pose_every_view(found, start, obj3, rejected)
    fit = _drop_outliers(start.camera, obj3, views, fixed, xi_bounds, rejected)
    # the profile along ξ (the costly part) once, on the views that stayed
    fit, support = fit_all_views(fit.camera, obj3, [d.corners for d, _, _ in views], fit.rvecs, fit.tvecs,
                                 fixed, xi_bounds)
    try:
        cam = fit.camera
        cam.validate("camera")
    except ValueError as e:
        raise InputError(where, f"the calibration gave an unusable camera: {e}") from None
    used = [d.path for d, _, _ in views]
    order = {p: i for i, p in enumerate(images)}
    rejected.sort(key=lambda r: order.get(r.path, len(order)))
    return CalibrationResult(camera=cam, rms_px=fit.rms_px, per_image_rms_px=dict(zip(used, fit.per_view_rms_px)),
                             rejected=rejected, board=tuple(board), square_mm=float(square_mm), images=images,
                             used=used, rvecs=fit.rvecs, tvecs=fit.tvecs, fixed=fixed, flags=flags,
                             mirror=mirror, xi_bounds=fit.xi_bounds, xi_at_bound=fit.xi_at_bound,
                             xi_support=support, cv2_rms_px=start.rms_px,
                             cv2_used=[found[k].path for k in start.kept])


#: a board view with its board-to-camera pose (Rodrigues rad, mm)
_View = tuple[Detection, np.ndarray, np.ndarray]


@dataclass
class _Start:
    """cv2.omnidir.calibrate's result: the start of the joint fit."""

    camera: CameraModel
    rms_px: float  # over the kept views
    kept: list[int]  # positions, in the usable detections, of the views it kept
    rvecs: list[np.ndarray]  # one per kept view, in the order of ``kept``
    tvecs: list[np.ndarray]


def _flags_and_fixed(flags: int | None, fixed: Sequence[str] | None) -> tuple[int, tuple[str, ...]]:
    """The cv2.omnidir flags and the names of the parameters they hold fixed, from either one."""
    if flags is None:
        fixed = tuple(DEFAULT_FIX if fixed is None else fixed)
        return flags_from_fix(fixed), fixed
    flags = int(flags)
    if fixed is None:  # name what the flags hold fixed, for the camera file
        fixed = tuple(n for n, f in FIX_FLAGS.items() if flags & f)
    return flags, tuple(fixed)


def _usable_detections(detections: Sequence[Detection]) -> tuple[list[Detection], list[RejectedImage]]:
    """The detections with a board, all of one image size, and the rejections of the others."""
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
    return found, rejected


def _too_few(where: str | Path, n_ok: int, stage: str, rejected: Sequence[RejectedImage]) -> InputError:
    """The error for fewer than MIN_VIEWS usable views at ``stage``, listing the rejections so far."""
    lines = "; ".join(f"{Path(r.path).name}: {r.reason}" for r in rejected)
    return InputError(where, f"only {n_ok} usable view(s) {stage}, need at least {MIN_VIEWS}"
                             + (f" (rejected: {lines})" if lines else ""))


def _omnidir_start(found: Sequence[Detection], obj: np.ndarray, flags: int, xi_bounds: tuple[float, float],
                   where: str | Path, rejected: Sequence[RejectedImage]) -> _Start:
    """cv2.omnidir.calibrate on every usable view; InputError when it fails or keeps too few."""
    size = found[0].image_size
    obj_pts = [obj.copy() for _ in found]
    img_pts = [d.corners.reshape(1, -1, 2).astype(np.float64) for d in found]
    # mirror=parabolic: ξ is held in cv2.omnidir's start as well as in the refinement
    cv_flags = flags | (FIX_FLAGS["xi"] if xi_bounds[0] == xi_bounds[1] == 1.0 else 0)
    try:
        rms0, K, xi, D, rvecs, tvecs, idx = cv2.omnidir.calibrate(
            obj_pts, img_pts, size, None, None, None, cv_flags, _CRITERIA)
    except cv2.error as e:
        raise InputError(where, f"cv2.omnidir.calibrate failed: {str(e).strip().splitlines()[-1]}") from None
    idx = [] if idx is None else [int(i) for i in np.asarray(idx).ravel()]
    if len(idx) < MIN_VIEWS:
        raise _too_few(where, len(idx), "after cv2.omnidir.calibrate's initialisation", rejected)
    K = np.asarray(K, float)
    xi_v = float(np.asarray(xi).ravel()[0])
    D = np.asarray(D, float).reshape(1, 4)
    if not (np.all(np.isfinite(K)) and np.isfinite(xi_v) and np.all(np.isfinite(D)) and np.isfinite(rms0)):
        raise InputError(where, "cv2.omnidir.calibrate did not converge (non-finite parameters)")
    camera = CameraModel(width=size[0], height=size[1], fx=float(K[0, 0]), fy=float(K[1, 1]),
                         cx=float(K[0, 2]), cy=float(K[1, 2]), skew=float(K[0, 1]),
                         dist=tuple(float(x) for x in D.ravel()), xi=min(max(xi_v, 0.0), 1.5))
    return _Start(camera, float(rms0), idx, list(rvecs), list(tvecs))


def _pose_every_view(found: Sequence[Detection], start: _Start, obj3: np.ndarray,
                     rejected: list[RejectedImage]) -> list[_View]:
    """Every usable view with a pose; the views no pose fits are appended to ``rejected``.

    omnidir's own pose for the views it kept; for those its linear initialisation
    dropped (Li et al., IROS 2013: initial error >= 100 px), one from the start
    camera's rays, kept when it fits.
    """
    views: list[_View] = []
    pos = {k: j for j, k in enumerate(start.kept)}
    for k, d in enumerate(found):
        if k in pos:
            views.append((d, np.asarray(start.rvecs[pos[k]], float).ravel(),
                          np.asarray(start.tvecs[pos[k]], float).ravel()))
            continue
        try:
            rv, tv = pose_from_rays(start.camera, obj3, d.corners)
            rv, tv, res = refine_pose(start.camera, obj3, d.corners, rv, tv)
            err = view_rms(res)
        except (ValueError, cv2.error, np.linalg.LinAlgError):
            err = math.inf
        if err <= MAX_POSE_RMS_PX:
            views.append((d, rv, tv))
        else:
            rejected.append(RejectedImage(
                d.path, f"cv2.omnidir.calibrate's initialisation dropped it and no board pose fits it with "
                        f"the other views' camera (RMS {err:.1f} px > {MAX_POSE_RMS_PX:g} px)"))
    return views


def _drop_outliers(start: CameraModel, obj3: np.ndarray, views: list[_View], fixed: tuple[str, ...],
                   xi_bounds: tuple[float, float], rejected: list[RejectedImage]) -> Refined:
    """The joint fit of ``views`` after dropping misdetected ones (popped from ``views``, added to ``rejected``).

    One bad board (a corner ordering flipped, a smudge) pulls every parameter: the
    worst view goes while its RMS exceeds both OUTLIER_MIN_PX and OUTLIER_RATIO times
    the median of the others, one at a time with a refit, down to MIN_VIEWS.  The
    outliers are judged on the local fit; the costly profile along ξ comes after.
    """
    while True:
        fit = refine(start, obj3, [d.corners for d, _, _ in views], [v[1] for v in views],
                     [v[2] for v in views], fixed, xi_bounds)
        errs = fit.per_view_rms_px
        worst = int(np.argmax(errs))
        rest = np.median([e for j, e in enumerate(errs) if j != worst])
        if len(views) <= MIN_VIEWS or errs[worst] <= max(OUTLIER_MIN_PX, OUTLIER_RATIO * rest):
            return fit
        rejected.append(RejectedImage(
            views[worst][0].path, f"reprojection RMS {errs[worst]:.2f} px, more than {OUTLIER_RATIO:g}x the "
                                  f"median {rest:.2f} px of the other views (a misdetected board?)"))
        views.pop(worst)


def calibrate_images(paths: Sequence[str | Path], board: tuple[int, int] = (8, 6), square_mm: float = 42.0,
                     flags: int | None = None, fixed: Sequence[str] | None = None,
                     mirror: str = DEFAULT_MIRROR) -> CalibrationResult:
    """Detect the chessboard in each image and fit the unified model (see calibrate_detections).

    Args:
        paths: image files (any format cv2.imread reads; colour is converted to grey).
        board: (cols, rows) of inner corners, e.g. (8, 6) for a 9×7-square board.
        square_mm: side of one square, mm.
        flags: cv2.omnidir calibration flags; default: fix the skew only
            (``flags_from_fix(DEFAULT_FIX)``).  ``fixed`` names them instead.
        fixed: parameter names to hold fixed (keys of FIX_FLAGS); used when flags is None.
        mirror: the bounds of ξ (a key of MIRRORS; default catadioptric, 0 ≤ ξ ≤ 1).

    Detection is ~0.35 s an image at 1280×1024; the CLI (softgrasp.tools.calibrate)
    shows a progress bar over it.

    Returns:
        CalibrationResult with the camera, the RMS and per-image errors (px) and the
        rejected images with reasons ("no 8x6 chessboard found", unreadable, wrong
        size, no pose fits it, an outlier after the joint fit).

    Raises:
        InputError: fewer than 3 usable views; a bad board or square size.
    """
    _check_board(board, square_mm)
    dets = [detect_corners(p, board) for p in paths]
    return calibrate_detections(dets, board, square_mm, flags=flags, fixed=fixed, mirror=mirror)


def _check_board(board: tuple[int, int], square_mm: float) -> None:
    if len(board) != 2 or min(int(board[0]), int(board[1])) < 3:
        raise ValueError(f"board must be (cols, rows) inner corners, each >= 3, got {board}")
    if not (math.isfinite(square_mm) and square_mm > 0):
        raise ValueError(f"square_mm must be a positive length in mm, got {square_mm}")
