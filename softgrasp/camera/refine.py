"""Joint refinement of the unified (Mei) model over every board view, with ξ bounded.

``cv2.omnidir.calibrate`` gives a good start but has two limits this module removes:

* its linear initialisation drops views it cannot fit from scratch (on the shipped
  parabolic images, the two boards nearest the image centre), and it has no way to
  put them back;
* its Gauss–Newton has no bounds, so ξ goes wherever the flat (ξ, focal, k1) valley
  of the reprojection error lets it drift — past 1, which no central catadioptric
  mirror has (ξ = d/√(d² + 4p²) ≤ 1; ξ = 1 is the parabola, Geyer & Daniilidis 2000).

Here every view with a detected board gets a pose (from the rays of the start camera
and a PnP), and one bounded least-squares problem (scipy's trust-region reflective
solver, cv2.omnidir.projectPoints for the residuals and their analytic Jacobian)
fits all intrinsics and poses together, ξ within the bounds the mirror allows.
:func:`xi_support` then says how well the images pin ξ down at all: the profile of
the fit along ξ.

Units: pixels for the image, the board's unit (mm) for the poses; rvecs are
Rodrigues vectors (rad) of board-to-camera rotations, camera frame of docs/frames.md.
Pure functions: no files, no printing.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import cv2
import numpy as np
from scipy.optimize import least_squares
from scipy.stats import chi2

from softgrasp.camera.model import CameraModel

__all__ = ["INTRINSICS", "MIRRORS", "FIX_GROUPS", "Refined", "XiSupport", "pose_from_rays", "refine_pose",
           "refine", "xi_support", "fit_all_views", "view_rms"]

#: intrinsic parameters, in the column order of cv2.omnidir.projectPoints' Jacobian
#: (columns 6..15 after the rotation and translation of the view)
INTRINSICS: tuple[str, ...] = ("fx", "fy", "skew", "cx", "cy", "xi", "k1", "k2", "p1", "p2")
#: bounds of ξ for each mirror type.  catadioptric: any central mirror (plane 0,
#: hyperboloid/ellipsoid in between, paraboloid 1); parabolic: exactly 1; free: the
#: unified model's whole range that CameraModel accepts (a fisheye can need ξ > 1).
MIRRORS: dict[str, tuple[float, float]] = {"catadioptric": (0.0, 1.0), "parabolic": (1.0, 1.0),
                                           "free": (0.0, 1.5)}
#: what each name of ``fix=`` holds fixed (cv2.omnidir's flag names)
FIX_GROUPS: dict[str, tuple[str, ...]] = {
    "skew": ("skew",), "k1": ("k1",), "k2": ("k2",), "p1": ("p1",), "p2": ("p2",), "xi": ("xi",),
    "gamma": ("fx", "fy"), "center": ("cx", "cy"),
}
_TOL = dict(ftol=1e-12, xtol=1e-12, gtol=1e-12)


@dataclass
class Refined:
    """A refined calibration.

    Attributes:
        camera: the unified model (K, D, ξ), camera frame of docs/frames.md.
        rvecs, tvecs: (3,) board-to-camera Rodrigues rotation (rad) and translation
            (board units) of each view, in the order given.
        residuals: (N, 2) projected minus detected corner positions of each view, px.
        rms_px: √(mean |residual|²) over every corner of every view, px.
        xi_bounds: (lo, hi) the fit was held to.
        xi_at_bound: ξ ended on one of its bounds (the bound is active; lo == hi too).
        n_params: number of fitted parameters (intrinsics and 6 per view).
        xi_std: standard error of ξ from the Jacobian at the fit (σ̂²·(JᵀJ)⁻¹,
            linearised; nan when ξ is held).
    """

    camera: CameraModel
    rvecs: list[np.ndarray]
    tvecs: list[np.ndarray]
    residuals: list[np.ndarray]
    rms_px: float
    xi_bounds: tuple[float, float]
    xi_at_bound: bool
    n_params: int
    xi_std: float = float("nan")

    @property
    def sse(self) -> float:
        """Sum of squared residual coordinates, px²."""
        return float(sum(np.sum(r * r) for r in self.residuals))

    @property
    def per_view_rms_px(self) -> list[float]:
        return [view_rms(r) for r in self.residuals]


def view_rms(residual: np.ndarray) -> float:
    """√(mean |e|²) of one view's (N, 2) corner residuals, px."""
    return float(np.sqrt(np.mean(np.sum(np.asarray(residual) ** 2, axis=1))))


def _intrinsics(cam: CameraModel) -> np.ndarray:
    return np.array([cam.fx, cam.fy, cam.skew, cam.cx, cam.cy, cam.xi, *cam.dist], float)


def _camera(base: CameraModel, p: np.ndarray) -> CameraModel:
    fx, fy, skew, cx, cy, xi, k1, k2, p1, p2 = (float(v) for v in p)
    return base.with_changes(fx=fx, fy=fy, skew=skew, cx=cx, cy=cy, xi=xi, dist=(k1, k2, p1, p2))


def _project(obj: np.ndarray, rv: np.ndarray, tv: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pixels (N, 2) of board points obj (N, 3) and the (2N, 16) Jacobian of cv2.omnidir."""
    fx, fy, skew, cx, cy, xi = p[:6]
    K = np.array([[fx, skew, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
    img, jac = cv2.omnidir.projectPoints(obj.reshape(1, -1, 3), rv.reshape(3, 1), tv.reshape(3, 1),
                                         K, float(xi), p[6:10].reshape(1, 4))
    return img.reshape(-1, 2), jac


def pose_from_rays(cam: CameraModel, obj: np.ndarray, corners: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A board pose from its corners alone, the camera's intrinsics known.

    The corners are lifted to rays; the rays are turned so that their mean lies on
    the optical axis of a virtual pinhole (rays of an omnidirectional image may point
    sideways or backwards); a PnP on that pinhole gives the pose, turned back.

    Args:
        cam: the camera model.
        obj: (N, 3) board points, board frame (z = 0 plane), board units.
        corners: (N, 2) detected pixels (u, v).

    Returns:
        (rvec (3,), tvec (3,)) board-to-camera.
    """
    rays = cam.lift(np.asarray(corners, float))
    m = rays.mean(axis=0)
    m /= np.linalg.norm(m)
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(m, z)
    s, c = float(np.linalg.norm(axis)), float(m @ z)
    if s < 1e-12:
        R0 = np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    else:
        R0 = cv2.Rodrigues(axis / s * np.arctan2(s, c))[0]
    rr = rays @ R0.T
    pn = (rr[:, :2] / rr[:, 2:3]).astype(np.float64)
    ok, rv, tv = cv2.solvePnP(np.asarray(obj, np.float64), pn, np.eye(3), None, flags=cv2.SOLVEPNP_ITERATIVE)
    if not ok:
        raise ValueError("solvePnP found no pose")
    R = R0.T @ cv2.Rodrigues(rv)[0]
    return cv2.Rodrigues(R)[0].ravel(), (R0.T @ tv.ravel())


def refine_pose(cam: CameraModel, obj: np.ndarray, corners: np.ndarray, rvec: np.ndarray,
                tvec: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Refine one board pose with the intrinsics held; returns (rvec, tvec, residual (N, 2))."""
    p = _intrinsics(cam)
    corners = np.asarray(corners, float)

    def f(x):
        return (_project(obj, x[:3], x[3:], p)[0] - corners).ravel()

    def jac(x):
        return _project(obj, x[:3], x[3:], p)[1][:, :6]

    sol = least_squares(f, np.r_[rvec, tvec], jac=jac, method="lm", **_TOL)
    return sol.x[:3].copy(), sol.x[3:].copy(), sol.fun.reshape(-1, 2)


def refine(cam: CameraModel, obj: np.ndarray, corners: Sequence[np.ndarray], rvecs: Sequence[np.ndarray],
           tvecs: Sequence[np.ndarray], fixed: Sequence[str] = ("skew",),
           xi_bounds: tuple[float, float] = MIRRORS["catadioptric"]) -> Refined:
    """Fit intrinsics and every view's pose together, ξ held within ``xi_bounds``.

    Args:
        cam: the start camera (its ξ is clipped into the bounds); image size and the
            fields a board does not measure are kept.
        obj: (N, 3) board points, board units.
        corners: per view, (N, 2) detected pixels.
        rvecs, tvecs: per view, the start pose (3,) each.
        fixed: intrinsic names held at the start value (see INTRINSICS; ``gamma``
            and ``center`` as in FIX_GROUPS are accepted too).
        xi_bounds: (lo, hi) for ξ; lo == hi holds ξ at that value.

    Returns:
        Refined.

    Raises:
        ValueError: an unknown parameter name, bounds out of order, no views.
    """
    lo, hi = (float(b) for b in xi_bounds)
    if not (0.0 <= lo <= hi):
        raise ValueError(f"xi bounds must satisfy 0 <= lo <= hi, got {xi_bounds}")
    if not corners:
        raise ValueError("no views to refine")
    hold = set()
    for name in fixed:
        key = name.strip().lower()
        if key in FIX_GROUPS:
            hold.update(FIX_GROUPS[key])
        elif key in INTRINSICS:
            hold.add(key)
        else:
            raise ValueError(f"unknown parameter {name!r} to fix")
    p0 = _intrinsics(cam)
    p0[5] = min(max(p0[5], lo), hi)
    if lo == hi:
        hold.add("xi")
    free = np.array([n not in hold for n in INTRINSICS])
    nf, nv = int(free.sum()), len(corners)
    corners = [np.asarray(c, float) for c in corners]
    x0 = np.concatenate([p0[free]] + [np.r_[np.ravel(r), np.ravel(t)] for r, t in zip(rvecs, tvecs)])
    rows = np.cumsum([0] + [2 * len(c) for c in corners])

    def unpack(x):
        p = p0.copy()
        p[free] = x[:nf]
        return p

    cache: dict = {}

    def evaluate(x):
        key = x.tobytes()
        if key not in cache:
            cache.clear()
            p = unpack(x)
            res = np.empty(rows[-1])
            jac = np.zeros((rows[-1], len(x)))
            for k in range(nv):
                pose = x[nf + 6 * k: nf + 6 * k + 6]
                img, J = _project(obj, pose[:3], pose[3:], p)
                res[rows[k]:rows[k + 1]] = (img - corners[k]).ravel()
                jac[rows[k]:rows[k + 1], :nf] = J[:, 6:][:, free]
                jac[rows[k]:rows[k + 1], nf + 6 * k: nf + 6 * k + 6] = J[:, :6]
            cache[key] = (res, jac)
        return cache[key]

    lb = np.full(len(x0), -np.inf)
    ub = np.full(len(x0), np.inf)
    if free[5]:
        j = int(np.flatnonzero(free).tolist().index(5))
        lb[j], ub[j] = lo, hi
        # trf needs a strictly feasible start
        x0[j] = min(max(x0[j], lo + 1e-9), hi - 1e-9)
    sol = least_squares(lambda x: evaluate(x)[0], x0, jac=lambda x: evaluate(x)[1], bounds=(lb, ub),
                        method="trf", x_scale="jac", max_nfev=2000, **_TOL)
    p = unpack(sol.x)
    if free[5]:
        p[5] = min(max(p[5], lo), hi)
        for bound in (lo, hi):  # trf stops a hair inside an active bound: put it on it
            if abs(p[5] - bound) < 1e-7:
                p[5] = bound
    res = [sol.fun[rows[k]:rows[k + 1]].reshape(-1, 2) for k in range(nv)]
    allres = np.concatenate(res)
    xi_std = float("nan")
    if free[5]:
        J = sol.jac
        sigma2 = float(sol.fun @ sol.fun) / max(len(sol.fun) - len(x0), 1)
        j = int(np.flatnonzero(free).tolist().index(5))
        cov = np.linalg.pinv(J.T @ J)
        xi_std = float(np.sqrt(max(cov[j, j] * sigma2, 0.0)))
    return Refined(
        camera=_camera(cam, p),
        rvecs=[sol.x[nf + 6 * k: nf + 6 * k + 3].copy() for k in range(nv)],
        tvecs=[sol.x[nf + 6 * k + 3: nf + 6 * k + 6].copy() for k in range(nv)],
        residuals=res, rms_px=view_rms(allres), xi_bounds=(lo, hi),
        xi_at_bound=bool(p[5] == lo or p[5] == hi),
        n_params=len(x0), xi_std=xi_std)


@dataclass
class XiSupport:
    """How well the images determine ξ: the profile of the fit along ξ.

    Attributes:
        lo, hi: the ξ range the images cannot tell apart from the best fit at
            ``level`` (profile likelihood; corner errors taken as independent and
            Gaussian with the fit's own residual variance).
        lo_open, hi_open: the range reaches the model's limit on that side (0 or
            1.5), so the images do not bound ξ there at all.
        best_xi: the images' own best ξ within the model's range (the lowest profile
            point, polished with ξ free).
        level: the confidence level.
        profile: (ξ, RMS px) of every point evaluated, sorted by ξ.
        fits: the fit of each profile point, in the same order.
        minima: every local minimum of the profile as (ξ, Δχ²): its sum of squares above the
            lowest one's in units of σ̂² (the best point's residual variance), lowest first.
            Two minima a fraction of a unit apart are two answers the images do not choose
            between: which one a solver reports depends on its start and on the corner
            detector, so only the supported range [lo, hi] is the result.
    """

    lo: float
    hi: float
    lo_open: bool
    hi_open: bool
    best_xi: float
    level: float
    profile: list[tuple[float, float]]
    fits: list[Refined] = field(default_factory=list, repr=False)
    minima: list[tuple[float, float]] = field(default_factory=list)


def profile_minima(xi: Sequence[float], sse: Sequence[float], sigma2: float) -> list[tuple[float, float]]:
    """The local minima of a profile (ξ sorted ascending, its sums of squares) as (ξ, Δχ²), lowest
    first; Δχ² = (SSE − min SSE)/σ̂².  An end point counts when it is below its one neighbour (the
    profile may be cut by the model's limit there).

    >>> profile_minima([0.9, 1.0, 1.1, 1.2, 1.3], [5.0, 1.0, 3.0, 1.5, 4.0], 2.0)
    [(1.0, 0.0), (1.2, 0.25)]
    """
    x, y = np.asarray(xi, float), np.asarray(sse, float)
    if len(x) == 0:
        return []
    lower_left = np.r_[True, y[1:] < y[:-1]]
    lower_right = np.r_[y[:-1] < y[1:], True]
    idx = np.flatnonzero(lower_left & lower_right) if len(x) > 1 else np.array([0])
    best = float(y.min())
    out = [(float(x[i]), float((y[i] - best) / sigma2)) for i in idx]
    return sorted(out, key=lambda m: m[1])


def xi_support(fit: Refined, obj: np.ndarray, corners: Sequence[np.ndarray], fixed: Sequence[str] = ("skew",),
               level: float = 0.95, step: float | None = None,
               limits: tuple[float, float] = MIRRORS["free"]) -> XiSupport:
    """Profile the fit along ξ: refit with ξ held at steps away from the fit's ξ.

    Walks down and up from ``fit``'s ξ until the sum of squares rises by more than
    χ²₁(level)·σ̂² (σ̂² = SSE/(m − p) of the best point) or a limit is reached, then
    bisects the crossing to 1 % of the step.  Each point starts from its neighbour.
    The step defaults to the fit's own standard error of ξ (clipped to 0.002–0.05).
    """
    n_res = 2 * sum(len(c) for c in corners)
    dof = max(n_res - fit.n_params, 1)
    if step is None:
        step = float(np.clip(fit.xi_std if np.isfinite(fit.xi_std) else 0.02, 0.002, 0.05))
    points: dict[float, Refined] = {round(fit.camera.xi, 12): fit}

    def at(xi: float, start: Refined) -> Refined:
        r = refine(start.camera.with_changes(xi=xi), obj, corners, start.rvecs, start.tvecs, fixed, (xi, xi))
        points[round(xi, 12)] = r
        return r

    def excess(r: Refined) -> float:
        """ΔSSE above the best point so far, minus the threshold (> 0: outside)."""
        best = min(p.sse for p in points.values())
        return r.sse - best - chi2.ppf(level, 1) * best / dof

    def walk(start: Refined) -> tuple[list[float], list[bool]]:
        ends, open_ = [], []
        for direction, limit in ((-1, limits[0]), (+1, limits[1])):
            prev, xi = start, start.camera.xi
            end, reached = None, False
            while end is None:
                nxt = xi + direction * step
                if (nxt - limit) * direction > 0:
                    nxt = limit
                if abs(nxt - xi) < 1e-12:
                    end, reached = xi, True
                    break
                cur = at(nxt, prev)
                if excess(cur) > 0:
                    a, ra, b = xi, prev, nxt  # inside at a, outside at b
                    while abs(b - a) > 0.01 * step:
                        m = 0.5 * (a + b)
                        rm = at(m, ra)
                        if excess(rm) > 0:
                            b = m
                        else:
                            a, ra = m, rm
                    end = 0.5 * (a + b)
                prev, xi = cur, nxt
            ends.append(end)
            open_.append(reached)
        return ends, open_

    start = fit
    for _ in range(3):
        ends, open_ = walk(start)
        best = min(points.values(), key=lambda r: r.sse)
        # The grid's best is only as fine as the step: polish it with ξ free over the
        # model's range, so best_xi is the images' own optimum whatever the bounds were.
        polished = refine(best.camera, obj, corners, best.rvecs, best.tvecs, fixed, limits)
        if polished.sse < best.sse:
            best = polished
            points[round(polished.camera.xi, 12)] = polished
        if start.sse - best.sse < 0.1 * chi2.ppf(level, 1) * best.sse / dof:
            break
        # That walk started from a clearly worse fit (one held at a bound, far from the
        # optimum) and measured its first crossings against it: walk again from the optimum.
        start = best
    keys = sorted(points)
    minima = profile_minima(keys, [points[k].sse for k in keys], best.sse / dof)
    return XiSupport(lo=float(ends[0]), hi=float(ends[1]), lo_open=open_[0], hi_open=open_[1],
                     best_xi=float(best.camera.xi), level=level, profile=[(k, points[k].rms_px) for k in keys],
                     fits=[points[k] for k in keys], minima=minima)


def fit_all_views(cam: CameraModel, obj: np.ndarray, corners: Sequence[np.ndarray], rvecs: Sequence[np.ndarray],
                  tvecs: Sequence[np.ndarray], fixed: Sequence[str] = ("skew",),
                  xi_bounds: tuple[float, float] = MIRRORS["catadioptric"],
                  level: float = 0.95) -> tuple[Refined, XiSupport]:
    """:func:`refine`, then its profile along ξ, and a restart where the profile found better.

    The reprojection error is nearly flat along (ξ, focal, k1) and has shallow
    local minima there (on the shipped parabolic images: one at ξ = 1.23, 0.00006 px
    above the best at ξ ≈ 1.03), so a local solver keeps whatever ξ it starts
    near.  The profile walks the valley; when a profile point inside the bounds
    fits better than the local optimum, the fit restarts from it.

    Returns:
        (the refined fit, the XiSupport of the images over the model's whole ξ range).
    """
    fit = refine(cam, obj, corners, rvecs, tvecs, fixed, xi_bounds)
    support = xi_support(fit, obj, corners, fixed, level=level)
    lo, hi = fit.xi_bounds
    held = lo == hi or any(f.strip().lower() == "xi" for f in fixed)
    if not held:
        inside = [r for r in support.fits if lo - 1e-12 <= r.camera.xi <= hi + 1e-12]
        start = min(inside, key=lambda r: r.rms_px, default=None)
        if start is not None and start.rms_px < fit.rms_px - 1e-9:
            again = refine(start.camera, obj, corners, start.rvecs, start.tvecs, fixed, xi_bounds)
            if again.sse < fit.sse:
                fit = again
    return fit, support
