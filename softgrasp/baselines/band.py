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

import numpy as np

from softgrasp.camera.model import CameraModel
from softgrasp.hardware.base import Pose
from softgrasp.stages.band import BandCrop, band_crop, crop_image
from softgrasp.stages.base import View
from softgrasp.stages.cones import Cone, SilhouetteCones
from softgrasp.stages.scan.circle import ScanResult

__all__ = ["BandCrop", "band_crop", "crop_image", "band_view", "perceive", "perceive_band", "perceive_full"]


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
