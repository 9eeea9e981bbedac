"""Band-only perception: segment and scan only the pixels the scan needs.

The scan reads the image along the grasp plane's curve (samples, and a few pixel
rows across each silhouette edge).  So the image is cropped to the curve's bounding
box plus a margin covering the scan's reach and the morphology's, and the run's *own*
view stages (the segment, scan and cones stage objects the pipeline builds) run on the
crop, handed as a :class:`~softgrasp.stages.base.View` whose camera model has its
principal point shifted by the crop's origin: a pixel of the crop lifts to exactly the
ray its full-image pixel lifts to.  (A connected component cut by the crop's border is
measured by its part inside the crop; the object's arc on the curve is far larger than
``min_area_px``, and the benchmark checks that the scan angles agree with the
full-image path.)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from softgrasp.camera.model import CameraModel
from softgrasp.hardware.base import Pose
from softgrasp.stages.base import View
from softgrasp.stages.cones import Cone, SilhouetteCones
from softgrasp.stages.scan.circle import ScanResult

__all__ = ["BandCrop", "band_crop", "crop_image", "band_view", "perceive", "perceive_band", "perceive_full"]


@dataclass(frozen=True)
class BandCrop:
    x0: int
    y0: int
    x1: int  # exclusive
    y1: int
    camera: CameraModel  # the crop's camera: same model, principal point shifted
    fraction: float  # share of the full image's pixels in the crop


def band_crop(cam: CameraModel, scan, segment, samples: int | None = None) -> BandCrop:
    """The crop holding every pixel ``scan`` can read on ``cam``'s images, and its camera.

    ``scan`` and ``segment`` are the run's scan and segment stages (``window_px``, ``level_px``;
    ``open_px``, ``close_px``: how far they reach); ``samples`` defaults to the scan's.
    """
    n = int(scan.samples) if samples is None else int(samples)
    pts = cam.scan_curve(np.arange(n) * (2 * np.pi / n))
    # _refine_2d reads ceil(window + level + 1) pixels either side of an edge and 3 rows
    # up/down; morphology reaches open_px + close_px further; +2 for rounding.
    reach = int(np.ceil(float(scan.window_px) + float(scan.level_px[1]) + 1)) + 4
    margin = reach + int(segment.open_px) + int(segment.close_px) + 2
    x0 = max(int(np.floor(pts[:, 0].min())) - margin, 0)
    y0 = max(int(np.floor(pts[:, 1].min())) - margin, 0)
    x1 = min(int(np.ceil(pts[:, 0].max())) + margin + 1, cam.width)
    y1 = min(int(np.ceil(pts[:, 1].max())) + margin + 1, cam.height)
    crop_cam = cam.with_changes(width=x1 - x0, height=y1 - y0, cx=cam.cx - x0, cy=cam.cy - y0)
    return BandCrop(x0, y0, x1, y1, crop_cam, (x1 - x0) * (y1 - y0) / (cam.width * cam.height))


def crop_image(image: np.ndarray, crop: BandCrop) -> np.ndarray:
    """The crop's pixels (a view, no copy)."""
    return image[crop.y0:crop.y1, crop.x0:crop.x1]


def band_view(view: View, crop: BandCrop) -> View:
    """``view`` as the band-only path hands it to the view stages: the crop's pixels (no copy) and
    the crop's camera; same index and pose."""
    bg = None if view.background is None else crop_image(view.background, crop)
    return View(index=view.index, image=crop_image(view.image, crop), pose=view.pose, camera=crop.camera,
                background=bg, planned=view.planned)


def perceive(view: View, stages) -> View:
    """Run the view stages on ``view`` in order, as the pipeline does (each result attached for the next)."""
    for st in stages:
        view.attach(st(view))
    return view


def _view(image: np.ndarray, cam: CameraModel, pose, index: int) -> View:
    pose = pose if isinstance(pose, Pose) else Pose(*(float(v) for v in pose))
    return View(index=index, image=image, pose=pose, camera=cam)


def perceive_band(image: np.ndarray, crop: BandCrop, pose, segment, scan, cones=None,
                  view: int = 0) -> tuple[ScanResult, Cone]:
    """segment → scan → cone on the crop only: the given stage objects (``cones`` defaults to the
    silhouette cones).  ``pose``: the camera's :class:`~softgrasp.hardware.base.Pose` or (x, y, z, yaw)."""
    v = perceive(_view(crop_image(image, crop), crop.camera, pose, view), [segment, scan, cones or SilhouetteCones()])
    return v.scan, v.cone


def perceive_full(image: np.ndarray, cam: CameraModel, pose, segment, scan, cones=None,
                  view: int = 0) -> tuple[ScanResult, Cone]:
    """segment → scan → cone on the whole image, as the pipeline (and the paper) does."""
    v = perceive(_view(image, cam, pose, view), [segment, scan, cones or SilhouetteCones()])
    return v.scan, v.cone
