"""Cones: each view's silhouette cone in the grasp plane.

The two scan-curve points are lifted to rays with the camera model, rotated into
the world with the view's pose, and projected onto the horizontal plane: two
half-lines from the camera centre (X_ci, Y_ci).  The cone is the wedge swept
clockwise (seen from above) from the entering ray to the leaving one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import shapely
from shapely.geometry import Polygon

from softgrasp.camera.model import CameraModel, camera_to_world
from softgrasp.errors import StageError
from softgrasp.stages.base import View, ViewStage, by_camera, register

__all__ = ["Cone", "Silhouettes", "SilhouetteCones", "cone_from_pixels", "cone_from_bearings", "wedge_polygon",
           "wedge_polygons"]

_TILTS: dict = {}  # mounting rotation per tilt_rpy_deg: CameraModel.tilt rebuilds it at every read


@dataclass(frozen=True)
class Cone:
    """A silhouette wedge; directions are unit vectors in the world xy plane."""

    view: int
    apex: np.ndarray  # (2,) camera centre, world mm
    dir_s: np.ndarray  # (2,) ray through the entering edge
    dir_e: np.ndarray  # (2,) ray through the leaving edge

    @property
    def width_rad(self) -> float:
        """Clockwise angle from dir_s to dir_e, radians in (0, 2π)."""
        a_s = np.arctan2(self.dir_s[1], self.dir_s[0])
        a_e = np.arctan2(self.dir_e[1], self.dir_e[0])
        return float((a_s - a_e) % (2 * np.pi))

    def lines(self) -> np.ndarray:
        """(2, 4): the two silhouette lines as (x0, y0, dx, dy)."""
        return np.array([[*self.apex, *self.dir_s], [*self.apex, *self.dir_e]])


def _horizontal(ray_world: np.ndarray, view: int) -> np.ndarray:
    x, y = float(ray_world[0]), float(ray_world[1])
    norm = math.hypot(x, y)
    if norm < 1e-6:
        raise StageError("cones", "an edge ray is vertical: the scan point does not see the grasp plane", view)
    return np.array([x / norm, y / norm])


def _tilt(cam: CameraModel) -> np.ndarray:
    key = tuple(cam.tilt_rpy_deg)
    if key not in _TILTS:
        if len(_TILTS) > 64:
            _TILTS.clear()
        t = cam.tilt
        t.flags.writeable = False  # shared by every cone of this camera
        _TILTS[key] = t
    return _TILTS[key]


def cone_from_pixels(cam: CameraModel, pose_xyz_yaw, p_s: np.ndarray, p_e: np.ndarray, view: int,
                     lifted: np.ndarray | None = None) -> Cone:
    """Lift the scan's two pixels (u, v) to world half-lines from the camera at ``pose``.

    ``pose_xyz_yaw`` = (x_mm, y_mm, z_mm, yaw_deg) of the camera centre.  ``lifted`` (2, 3): the two
    pixels' camera rays when already lifted (:func:`cones_from_pixels` lifts many views' at once).
    """
    x, y, _, yaw = pose_xyz_yaw
    R = camera_to_world(np.deg2rad(yaw), _tilt(cam))
    rays = (cam.lift(np.stack([p_s, p_e])) if lifted is None else lifted) @ R.T
    cone = Cone(view, np.array([x, y], float), _horizontal(rays[0], view), _horizontal(rays[1], view))
    if not (0.0 < cone.width_rad < np.pi):
        raise StageError("cones", f"the silhouette spans {np.rad2deg(cone.width_rad):.1f}°, "
                         "not a wedge narrower than 180° (camera inside the object?)", view)
    return cone


def cones_from_pixels(cam: CameraModel, poses: list, pixels: list[tuple[np.ndarray, np.ndarray]], views: list[int]
                      ) -> list[Cone | StageError]:
    """:func:`cone_from_pixels` of many views of one camera, their pixels lifted in one call (the same
    rays: lifting is row by row, unless the lens's distortion is undone by iterations that stop on the
    whole batch's convergence; then each view is lifted alone)."""
    lifted = None
    if not any(cam.dist):
        lifted = cam.lift(np.array([[p_s, p_e] for p_s, p_e in pixels], float).reshape(-1, 2)).reshape(-1, 2, 3)
    out: list = []
    for q, (pose, (p_s, p_e), view) in enumerate(zip(poses, pixels, views)):
        try:
            out.append(cone_from_pixels(cam, pose, p_s, p_e, view, None if lifted is None else lifted[q]))
        except StageError as e:
            out.append(e)
    return out


def cone_from_bearings(apex: np.ndarray, angle_s: float, angle_e: float, view: int = -1) -> Cone:
    """A cone from world angles (rad, CCW from +x) of its two edges; dir_e is clockwise of dir_s."""
    return Cone(view, np.asarray(apex, float), np.array([np.cos(angle_s), np.sin(angle_s)]),
                np.array([np.cos(angle_e), np.sin(angle_e)]))


def wedge_polygons(cones: list[Cone], reach_mm: float) -> np.ndarray:
    """Each cone's wedge truncated at ``reach_mm`` from its apex (an arc of 4 chords), as an array of
    shapely polygons built in one call (a polygon at a time cost the hull two thirds of its time)."""
    apex = np.array([c.apex for c in cones], float).reshape(-1, 2)
    d_s = np.array([c.dir_s for c in cones], float).reshape(-1, 2)
    d_e = np.array([c.dir_e for c in cones], float).reshape(-1, 2)
    a_s = np.arctan2(d_s[:, 1], d_s[:, 0])
    width = (a_s - np.arctan2(d_e[:, 1], d_e[:, 0])) % (2 * np.pi)  # Cone.width_rad
    sweep = np.arange(5) * (width[:, None] / 4)  # np.linspace(0, width, 5), row by row
    sweep[:, -1] = width
    angs = a_s[:, None] - sweep
    far = apex[:, None, :] + reach_mm * np.stack([np.cos(angs), np.sin(angs)], axis=2)
    return shapely.polygons(np.concatenate([apex[:, None, :], far], axis=1))


def wedge_polygon(cone: Cone, reach_mm: float) -> Polygon:
    """The wedge truncated at ``reach_mm`` from the apex, as a shapely polygon."""
    return wedge_polygons([cone], reach_mm)[0]


@dataclass
class Silhouettes:
    """Every view after the per-view stages: the cones of the used ones, in view order.

    views: every captured view (``status`` used / skipped, ``error`` for a skipped one);
    n_captured: how many views the capture gave; dataset: the replayed dataset's name, if any.
    """

    views: list[View]
    cones: list[Cone]
    n_captured: int
    dataset: str | None = None
    source: Any = field(default=None, repr=False)

    @property
    def used(self) -> list[View]:
        return [v for v in self.views if v.status == "used"]


@register("cones", "silhouette")
@dataclass
class SilhouetteCones(ViewStage):
    """Lift the scan's two pixels to world half-lines from the camera (the view's pose)."""

    name = "cones"
    band_ok = True  # it reads no pixels: the scan's two, lifted through the view's camera

    def __call__(self, view: View) -> Cone:
        sc = view.scan
        if sc is None:
            raise StageError(self.name, "no scan of this view (is a scan stage before the cones in "
                                        "pipeline.stages?)", view.index)
        return cone_from_pixels(view.camera, view.pose.as_tuple(), sc.p_s, sc.p_e, view.index)

    def batch(self, views: list[View]) -> list[Cone | StageError]:
        """The cones of many views at once (:func:`cones_from_pixels`), each as ``self(view)`` gives
        it, or the StageError it raises, in its place."""
        out, groups = by_camera(views, lambda v: None if v.scan is not None else StageError(
            self.name, "no scan of this view (is a scan stage before the cones in pipeline.stages?)", v.index))
        for ks in groups:
            got = cones_from_pixels(views[ks[0]].camera, [views[k].pose.as_tuple() for k in ks],
                                    [(views[k].scan.p_s, views[k].scan.p_e) for k in ks], [views[k].index for k in ks])
            for k, r in zip(ks, got):
                out[k] = r
        return out
